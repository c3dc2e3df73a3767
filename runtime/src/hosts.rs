//! A team split over several hosts: the hosts file (`dmpc run --hosts FILE`,
//! `dmpc host --hosts FILE --name B`), checked whole before anything starts.
//!
//! ```toml
//! team = "six-mass"          # the Zenoh key space of this team (default: the file's stem)
//! [[hosts]]
//! name = "A"
//! endpoint = "tcp/127.0.0.1:7447"   # where this host's link listens (Zenoh, peer mode)
//! processes = ["plant", "coordinator", "agent-0", "agent-1", "agent-2"]
//! [[hosts]]
//! name = "B"
//! endpoint = "tcp/127.0.0.1:7448"
//! processes = ["agent-3..5"]        # agent-3, agent-4, agent-5
//! ```
//!
//! Every process of the run is on exactly one host. Each host's link connects to
//! every other host's endpoint; nothing else is scouted.

use serde::Deserialize;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};

/// A Zenoh TCP endpoint `tcp/ADDR:PORT` with a numeric address (no resolver at run
/// time) and a fixed port.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Endpoint {
    /// The numeric IP address and the port.
    pub addr: SocketAddr,
}

impl Endpoint {
    /// Parses `tcp/ADDR:PORT`; the error says what is wrong with it.
    pub fn parse(s: &str) -> Result<Self, String> {
        let Some(rest) = s.strip_prefix("tcp/") else {
            return Err(format!(
                "`{s}` is not a Zenoh TCP endpoint: expected tcp/ADDR:PORT, e.g. tcp/192.168.1.20:7447"
            ));
        };
        let addr: SocketAddr = rest.parse().map_err(|_| {
            format!("`{s}`: `{rest}` is not ADDR:PORT with a numeric IP address and a port")
        })?;
        if addr.port() == 0 {
            return Err(format!("`{s}`: port 0 is not a fixed port"));
        }
        Ok(Self { addr })
    }
}

impl std::fmt::Display for Endpoint {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "tcp/{}", self.addr)
    }
}

/// One host of the team.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Host {
    /// The host's name, unique in the file.
    pub name: String,
    /// Where its link listens.
    pub endpoint: Endpoint,
    /// The processes it runs, by their run names (`plant`, `coordinator`, `agent-P`).
    pub processes: Vec<String>,
}

/// A checked hosts file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Hosts {
    /// The file it was read from.
    pub path: PathBuf,
    /// The Zenoh key space of the team (default: the file's stem).
    pub team: String,
    /// The hosts, in the file's order.
    pub hosts: Vec<Host>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFile {
    team: Option<String>,
    hosts: Vec<RawHost>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawHost {
    name: String,
    endpoint: String,
    processes: Vec<String>,
}

/// The run name of subsystem `p`'s agent.
pub fn agent_name(p: usize) -> String {
    format!("agent-{p}")
}

/// The names of every process of a team of `np` subsystems.
pub fn process_names(np: usize) -> Vec<String> {
    let mut v = vec!["plant".to_string(), "coordinator".to_string()];
    v.extend((0..np).map(agent_name));
    v
}

/// `agent-3..5` → agent-3, agent-4, agent-5 (inclusive); other names as they are.
fn expand(entry: &str) -> Result<Vec<String>, String> {
    let Some(range) = entry.strip_prefix("agent-").filter(|r| r.contains("..")) else {
        return Ok(vec![entry.to_string()]);
    };
    let (a, b) = range.split_once("..").expect("contains ..");
    let bad = || format!("`{entry}` is not a range agent-A..B of subsystem numbers A ≤ B");
    let a: usize = a.parse().map_err(|_| bad())?;
    let b: usize = b.parse().map_err(|_| bad())?;
    if a > b {
        return Err(bad());
    }
    Ok((a..=b).map(agent_name).collect())
}

impl Hosts {
    /// Reads and checks `path` for a team of `np` subsystems: every process on exactly
    /// one host, names and endpoints unique, endpoints well formed. Errors name the
    /// file, the field and the reason.
    pub fn load(path: &Path, np: usize) -> Result<Self, String> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| format!("{}: cannot read the hosts file: {e}", path.display()))?;
        Self::parse(path, &text, np)
    }

    /// Parses and checks `text`, the contents of hosts file `path`, as [`Hosts::load`] does.
    pub fn parse(path: &Path, text: &str, np: usize) -> Result<Self, String> {
        let f = |field: &str, why: String| format!("{}: {field}: {why}", path.display());
        let raw: RawFile =
            toml::from_str(text).map_err(|e| format!("{}: {}", path.display(), e.message()))?;
        let team = match raw.team {
            Some(t) => t,
            None => path
                .file_stem()
                .map(|s| s.to_string_lossy().to_string())
                .unwrap_or_else(|| "dmpc".into()),
        };
        if team.is_empty()
            || !team
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
        {
            return Err(f(
                "team",
                format!("`{team}` must be letters, digits, - or _ (it names Zenoh keys)"),
            ));
        }
        if raw.hosts.is_empty() {
            return Err(f("hosts", "no host is given".into()));
        }
        let known = process_names(np);
        let mut hosts: Vec<Host> = Vec::new();
        let mut owner: std::collections::HashMap<String, String> = Default::default();
        for (i, h) in raw.hosts.into_iter().enumerate() {
            let at = |field: &str| format!("hosts[{i}].{field}");
            if h.name.is_empty()
                || !h
                    .name
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
            {
                return Err(f(
                    &at("name"),
                    format!("`{}` must be letters, digits, - or _", h.name),
                ));
            }
            if let Some(j) = hosts.iter().position(|o| o.name == h.name) {
                return Err(f(
                    &at("name"),
                    format!("host `{}` is also hosts[{j}]", h.name),
                ));
            }
            let endpoint = Endpoint::parse(&h.endpoint).map_err(|e| f(&at("endpoint"), e))?;
            if let Some(o) = hosts.iter().find(|o| o.endpoint == endpoint) {
                return Err(f(
                    &at("endpoint"),
                    format!("{endpoint} is also the endpoint of host `{}`", o.name),
                ));
            }
            let mut processes = Vec::new();
            for entry in &h.processes {
                for p in expand(entry).map_err(|e| f(&at("processes"), e))? {
                    if !known.contains(&p) {
                        return Err(f(
                            &at("processes"),
                            format!(
                                "`{p}` is not a process of this team (plant, coordinator, agent-0 … agent-{})",
                                np.saturating_sub(1)
                            ),
                        ));
                    }
                    if let Some(o) = owner.get(&p) {
                        let why = if *o == h.name {
                            format!("`{p}` is listed twice")
                        } else {
                            format!("`{p}` is also on host `{o}`: a process runs on one host")
                        };
                        return Err(f(&at("processes"), why));
                    }
                    owner.insert(p.clone(), h.name.clone());
                    processes.push(p);
                }
            }
            hosts.push(Host {
                name: h.name,
                endpoint,
                processes,
            });
        }
        let missing: Vec<&String> = known.iter().filter(|p| !owner.contains_key(*p)).collect();
        if !missing.is_empty() {
            let list: Vec<&str> = missing.iter().map(|s| s.as_str()).collect();
            return Err(f(
                "hosts",
                format!(
                    "{} on no host: every process of the run needs one",
                    list.join(", ")
                ),
            ));
        }
        Ok(Self {
            path: path.to_path_buf(),
            team,
            hosts,
        })
    }

    /// The index of host `name`.
    pub fn index(&self, name: &str) -> Result<usize, String> {
        self.hosts
            .iter()
            .position(|h| h.name == name)
            .ok_or_else(|| {
                let names: Vec<&str> = self.hosts.iter().map(|h| h.name.as_str()).collect();
                format!(
                    "{}: no host `{name}` (the file names {})",
                    self.path.display(),
                    names.join(", ")
                )
            })
    }

    /// The index of the host that runs process `process`.
    pub fn host_of(&self, process: &str) -> Option<usize> {
        self.hosts
            .iter()
            .position(|h| h.processes.iter().any(|p| p == process))
    }

    /// Host index of every subsystem's agent.
    pub fn agent_hosts(&self, np: usize) -> Vec<u32> {
        (0..np)
            .map(|p| self.host_of(&agent_name(p)).unwrap_or(0) as u32)
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = r#"
team = "t"
[[hosts]]
name = "A"
endpoint = "tcp/127.0.0.1:7447"
processes = ["plant", "coordinator", "agent-0..2"]
[[hosts]]
name = "B"
endpoint = "tcp/127.0.0.1:7448"
processes = ["agent-3..5"]
"#;

    fn parse(text: &str, np: usize) -> Result<Hosts, String> {
        Hosts::parse(Path::new("h.toml"), text, np)
    }

    #[test]
    fn a_split_team_is_read_with_ranges_expanded() {
        let h = parse(GOOD, 6).unwrap();
        assert_eq!(h.team, "t");
        assert_eq!(h.hosts[1].processes, ["agent-3", "agent-4", "agent-5"]);
        assert_eq!(h.agent_hosts(6), [0, 0, 0, 1, 1, 1]);
        assert_eq!(h.host_of("coordinator"), Some(0));
        assert_eq!(h.index("B"), Ok(1));
        assert!(h.index("C").unwrap_err().contains("no host `C`"));
    }

    #[test]
    fn bad_hosts_files_name_the_field_and_the_reason() {
        let cases: Vec<(String, &str)> = vec![
            (
                GOOD.replace("agent-3..5", "agent-2..5"),
                "hosts[1].processes: `agent-2` is also on host `A`",
            ),
            (
                GOOD.replace("\"agent-3..5\"", "\"agent-3..4\""),
                "hosts: agent-5 on no host",
            ),
            (
                GOOD.replace("tcp/127.0.0.1:7448", "tcp/127.0.0.1"),
                "hosts[1].endpoint",
            ),
            (
                GOOD.replace("tcp/127.0.0.1:7448", "tcp/127.0.0.1:7447"),
                "hosts[1].endpoint: tcp/127.0.0.1:7447 is also the endpoint of host `A`",
            ),
            (
                GOOD.replace("name = \"B\"", "name = \"A\""),
                "hosts[1].name: host `A` is also hosts[0]",
            ),
            (
                GOOD.replace("agent-3..5", "agent-3..9"),
                "`agent-6` is not a process of this team",
            ),
            (GOOD.replace("agent-3..5", "agent-5..3"), "not a range"),
            (
                GOOD.replace("\"plant\", ", "\"plant\", \"plant\", "),
                "`plant` is listed twice",
            ),
            (GOOD.replace("team = \"t\"", "team = \"a b\""), "team:"),
            (
                GOOD.replace(
                    "endpoint = \"tcp/127.0.0.1:7448\"",
                    "endpoint = \"tcp/127.0.0.1:7448\"\nport = 1",
                ),
                "unknown field `port`",
            ),
        ];
        for (text, says) in cases {
            let e = parse(&text, 6).unwrap_err();
            assert!(
                e.contains(says) && e.starts_with("h.toml: "),
                "expected {says:?} in {e}"
            );
        }
    }

    #[test]
    fn the_shipped_hosts_files_are_valid() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/hosts");
        for (file, np) in [
            ("loopback-2.toml", 6),
            ("loopback-2-uav.toml", 5),
            ("two-machines.toml", 6),
        ] {
            let h = Hosts::load(&dir.join(file), np).unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(h.hosts.len(), 2, "{file}");
            assert_eq!(h.host_of("plant"), h.host_of("coordinator"), "{file}");
        }
    }

    #[test]
    fn endpoints_parse_and_print_back_or_say_why_not() {
        assert_eq!(
            Endpoint::parse("tcp/[::1]:7000").unwrap().to_string(),
            "tcp/[::1]:7000"
        );
        for (s, says) in [
            ("udp/127.0.0.1:7447", "not a Zenoh TCP endpoint"),
            ("tcp/localhost:7447", "numeric IP"),
            ("tcp/127.0.0.1:99999", "ADDR:PORT"),
            ("tcp/127.0.0.1:0", "port 0"),
        ] {
            let e = Endpoint::parse(s).unwrap_err();
            assert!(e.contains(says), "{s}: {e}");
        }
    }
}
