//! Two iceoryx2 domains on this machine for the link's tests: separate roots and
//! prefixes (nothing shared in memory), every service of a small run created in each,
//! and an endpoint per domain on 127.0.0.1.

use dmpc_protocol::ports::RunServices;
use dmpc_protocol::{ipc_config, Ports, RunDir, Sizes};
use iceoryx2::prelude::Config;
use std::net::SocketAddr;

pub fn sizes() -> Sizes {
    Sizes::new(2, 4, 2, 1, 1)
}

pub struct TwoDomains {
    cfg_a: Config,
    cfg_b: Config,
    ea: SocketAddr,
    eb: SocketAddr,
    dirs: [RunDir; 2],
    services: Option<[RunServices; 2]>,
}

impl TwoDomains {
    /// Domains `<tag><pid>a` and `…b`; ports from `base` + pid (kept below Linux's
    /// ephemeral range, 32768–60999: give each test file its own `base`).
    pub fn new(tag: &str, base: u16) -> Self {
        let pid = std::process::id();
        let port = base + (pid % 9000) as u16;
        let a = RunDir::new(&format!("{tag}{pid}a")).unwrap();
        let b = RunDir::new(&format!("{tag}{pid}b")).unwrap();
        a.claim(pid).unwrap();
        b.claim(pid).unwrap();
        let (cfg_a, cfg_b) = (ipc_config(&a).unwrap(), ipc_config(&b).unwrap());
        let create = |cfg: &Config| {
            Ports::new(cfg, "launcher", sizes())
                .unwrap()
                .create_all()
                .unwrap()
        };
        let services = Some([create(&cfg_a), create(&cfg_b)]);
        Self {
            ea: format!("127.0.0.1:{port}").parse().unwrap(),
            eb: format!("127.0.0.1:{}", port + 1).parse().unwrap(),
            cfg_a,
            cfg_b,
            dirs: [a, b],
            services,
        }
    }
}

impl TwoDomains {
    /// Each domain's iceoryx2 configuration and endpoint: `(cfg_a, cfg_b, ea, eb)`.
    pub fn parts(&self) -> (Config, Config, SocketAddr, SocketAddr) {
        (self.cfg_a.clone(), self.cfg_b.clone(), self.ea, self.eb)
    }
}

impl Drop for TwoDomains {
    fn drop(&mut self) {
        self.services = None;
        for d in &self.dirs {
            d.remove();
        }
    }
}
