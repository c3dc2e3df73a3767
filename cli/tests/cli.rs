//! End-to-end tests of the `dmpc` command on the shipped scenarios and on bad input.

use std::path::PathBuf;
use std::process::Command;

fn dmpc(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_dmpc"))
        .args(args)
        .current_dir(root())
        .output()
        .expect("run dmpc");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn json(args: &[&str]) -> serde_json::Value {
    let (ok, out, err) = dmpc(args);
    assert!(ok, "dmpc {args:?} failed: {err}");
    serde_json::from_str(&out).unwrap_or_else(|e| panic!("bad JSON ({e}): {out}"))
}

#[test]
fn design_reproduces_section_2_5_1() {
    let v = json(&[
        "design",
        "deploy/scenarios/robust-feasibility.toml",
        "--json",
    ]);
    let k = &v["K"][0][0];
    assert!(
        (k[0].as_f64().unwrap() + 1.0).abs() < 1e-9 && (k[1].as_f64().unwrap() + 1.5).abs() < 1e-9
    );
    let q = |j: usize, i: usize| v["offsets"][j][i].as_f64().unwrap();
    for (j, e) in [
        (0, [1.0, 1.0, 1.0]),
        (1, [0.85, 0.7, 0.4]),
        (2, [0.7, 0.4, 0.1]),
        (10, [0.7, 0.4, 0.1]),
    ] {
        for (i, ei) in e.iter().enumerate() {
            assert!((q(j, i) - ei).abs() < 1e-9, "q({j})[{i}] = {}", q(j, i));
        }
    }
    assert_eq!(v["rows"].as_array().unwrap().len(), 6);
    assert!((v["delta_max"].as_f64().unwrap() - 1.0 / 0.9).abs() < 1e-6);
    assert!(v["alpha"].as_f64().unwrap() > 0.0);
    assert_eq!(v["beta"].as_f64().unwrap(), 0.0);
}

#[test]
fn sim_robust_vs_nominal() {
    let r = json(&["sim", "deploy/scenarios/robust-feasibility.toml", "--json"]);
    assert_eq!(r["runs"], 100);
    assert_eq!(r["infeasible_runs"], 0);
    assert_eq!(r["true_violations"], 0);
    assert!(r["solve_time_us"]["median"].as_f64().unwrap() > 0.0);
    let n = json(&[
        "sim",
        "deploy/scenarios/robust-feasibility.toml",
        "--nominal",
        "--json",
    ]);
    let bad = n["infeasible_runs"].as_u64().unwrap();
    assert!(bad >= 80, "nominal MPC infeasible in only {bad} runs");
    assert_eq!(n["infeasible_steps"].as_array().unwrap().len() as u64, bad);
    // most nominal runs stop with the state already outside the position/velocity box
    assert!(n["true_violations"].as_u64().unwrap() >= bad / 2, "{n}");
}

#[test]
fn sim_writes_a_plot_and_vertex_mode_stays_feasible() {
    let plot = std::env::temp_dir().join(format!("dmpc-test-{}.svg", std::process::id()));
    let p = plot.to_str().unwrap();
    let r = json(&[
        "sim",
        "deploy/scenarios/robust-feasibility.toml",
        "--runs",
        "8",
        "--steps",
        "60",
        "--vertices",
        "--json",
        "--plot",
        p,
    ]);
    assert_eq!(r["infeasible_runs"], 0);
    assert_eq!(r["true_violations"], 0);
    let svg = std::fs::read_to_string(&plot).unwrap();
    assert!(svg.contains("<svg") && svg.contains("Position") && svg.contains("cumulative fuel"));
    std::fs::remove_file(&plot).ok();
    // per-run step log: one JSON object per run, each with its steps
    let log = std::env::temp_dir().join(format!("dmpc-test-{}.jsonl", std::process::id()));
    let (ok, _, err) = dmpc(&[
        "sim",
        "deploy/scenarios/robust-feasibility.toml",
        "--runs",
        "3",
        "--steps",
        "7",
        "--log",
        log.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    let text = std::fs::read_to_string(&log).unwrap();
    std::fs::remove_file(&log).ok();
    let lines: Vec<serde_json::Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 3);
    for (i, v) in lines.iter().enumerate() {
        assert_eq!(v["run"], i);
        assert_eq!(v["steps"].as_array().unwrap().len(), 7);
        assert!(v["steps"][0]["solve_time_us"].as_f64().unwrap() > 0.0);
    }
}

#[test]
fn every_shipped_scenario_designs() {
    for entry in std::fs::read_dir(root().join("deploy/scenarios")).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            let (ok, _, err) = dmpc(&["design", path.to_str().unwrap()]);
            assert!(ok, "{}: {err}", path.display());
        }
    }
}

/// Writes a variant of the 2.5.1 scenario with one textual replacement.
fn variant(name: &str, edits: &[(&str, &str)]) -> PathBuf {
    let mut text =
        std::fs::read_to_string(root().join("deploy/scenarios/robust-feasibility.toml")).unwrap();
    for (from, to) in edits {
        assert!(text.contains(from), "pattern {from:?} not in base scenario");
        text = text.replacen(from, to, 1);
    }
    let path = std::env::temp_dir().join(format!("dmpc-{name}-{}.toml", std::process::id()));
    std::fs::write(&path, text).unwrap();
    path
}

/// Runs `design` on a broken variant: must fail cleanly with a message naming the file
/// and containing every `needle`.
fn rejects(name: &str, from: &str, to: &str, needles: &[&str]) {
    rejects_edits(name, &[(from, to)], needles)
}

fn rejects_edits(name: &str, edits: &[(&str, &str)], needles: &[&str]) {
    let path = variant(name, edits);
    let (ok, _, err) = dmpc(&["design", path.to_str().unwrap()]);
    std::fs::remove_file(&path).ok();
    assert!(!ok, "{name}: accepted");
    assert!(!err.contains("panicked"), "{name}: panicked: {err}");
    assert!(
        err.contains(path.file_name().unwrap().to_str().unwrap()),
        "{name}: file not named: {err}"
    );
    for n in needles {
        assert!(err.contains(n), "{name}: {n:?} missing from: {err}");
    }
}

#[test]
fn bad_input_is_a_clear_error() {
    rejects(
        "unknown-field",
        "horizon = 10",
        "horizon = 10\nhorizn = 3",
        &["unknown field", "horizn"],
    );
    rejects(
        "dimension",
        "B = [[0.5], [1.0]]",
        "B = [[0.5], [1.0], [2.0]]",
        &["system", "B rows"],
    );
    rejects(
        "ragged",
        "A = [[1.0, 1.0], [0.0, 1.0]]",
        "A = [[1.0, 1.0], [0.0]]",
        &["system.A", "row 1"],
    );
    rejects(
        "uncontrollable",
        "B = [[0.5], [1.0]]",
        "B = [[1.0], [0.0]]",
        &["not controllable", "nilpotent"],
    );
    rejects(
        "too-large",
        "bound = [0.3]",
        "bound = [0.35]",
        &["disturbance too large", "delta_max = 0.952381"],
    );
    rejects(
        "set-kind",
        "kind = \"box-image\"",
        "kind = \"ellipsoid\"",
        &["disturbance.kind", "ellipsoid"],
    );
    rejects("bad-toml", "horizon = 10", "horizon = = 10", &["TOML"]);
    rejects(
        "bound-length",
        "bound = [1.0, 1.0, 1.0]",
        "bound = [1.0, 1.0]",
        &["constraints.bound", "3 rows"],
    );
    rejects(
        "negative-bound",
        "bound = [0.3]",
        "bound = [-0.3]",
        &["disturbance.bound", ">= 0"],
    );
    rejects("x0-length", "x0 = [0.0, 0.0]", "x0 = [0.0]", &["sim.x0"]);
    rejects(
        "cost-kind",
        "kind = \"quadratic\"",
        "kind = \"cubic\"",
        &["cost.kind"],
    );
    rejects(
        "policy-kind",
        "kind = \"nilpotent\"",
        "kind = \"lqr\"",
        &["policy.Q", "missing"],
    );
    // a non-nilpotent candidate cannot use the origin terminal set (Remark 2.8)
    let lqr = ("kind = \"nilpotent\"", "kind = \"lqr\"\nQ = 1.0\nR = 5.0");
    rejects_edits(
        "not-nilpotent",
        &[lqr, ("bound = [0.3]", "bound = [0.1]")],
        &["origin", "nilpotent", "Remark 2.8"],
    );
    rejects_edits(
        "aperture-lqr",
        &[
            lqr,
            ("bound = [0.3]", "bound = [0.1]"),
            (
                "kind = \"origin\"",
                "kind = \"passive-aperture\"\nperiod = 4",
            ),
        ],
        &["passive-aperture", "Remark 2.8"],
    );
}

#[test]
fn missing_file_is_a_clear_error() {
    let (ok, _, err) = dmpc(&["design", "no/such/file.toml"]);
    assert!(
        !ok && err.contains("no/such/file.toml") && err.contains("cannot read"),
        "{err}"
    );
}

#[test]
fn infeasible_start_is_reported_not_hidden() {
    let path = variant("bad-start", &[("x0 = [0.0, 0.0]", "x0 = [5.0, 0.0]")]);
    let p = path.to_str().unwrap();
    let v = json(&["sim", p, "--runs", "3", "--steps", "5", "--json"]);
    assert_eq!(v["infeasible_runs"], 3);
    assert_eq!(v["infeasible_at_start"], 3);
    let (ok, out, _) = dmpc(&["sim", p, "--runs", "3", "--steps", "5"]);
    std::fs::remove_file(&path).ok();
    assert!(ok && out.contains("infeasible at step 0"), "{out}");
}

#[test]
fn matrix_fields_report_type_errors_with_location() {
    rejects(
        "matrix-type",
        "Q = 0.001",
        "Q = \"big\"",
        &["line", "expected a number"],
    );
    rejects(
        "matrix-entry",
        "A = [[1.0, 1.0], [0.0, 1.0]]",
        "A = [[1.0, \"x\"], [0.0, 1.0]]",
        &["line", "entries must be numbers"],
    );
}

#[test]
fn polytope_fields_parse_and_are_checked() {
    // Y as P y <= q (the same box), W as a polytope (the segment B·[-0.3, 0.3] widened)
    let p_box = "P = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]]\nq = [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]";
    let w_poly = "kind = \"polytope\"\nP = [[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]]\nq = [0.05, 0.05, 0.1, 0.1]";
    let edits = [("bound = [1.0, 1.0, 1.0]", p_box), ("kind = \"box-image\"                  # W = {B z : |z| <= 0.3} (E defaults to B)\nbound = [0.3]", w_poly)];
    let path = variant("polytopes", &edits);
    let (ok, out, err) = dmpc(&["design", path.to_str().unwrap(), "--json"]);
    std::fs::remove_file(&path).ok();
    assert!(ok, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["rows"].as_array().unwrap().len(), 6);
    // a mis-sized P and q name their fields
    rejects_edits(
        "poly-cols",
        &[("bound = [1.0, 1.0, 1.0]", "P = [[1.0, 0.0]]\nq = [1.0]")],
        &["constraints.P", "2 columns"],
    );
    rejects_edits(
        "poly-rows",
        &[(
            "bound = [1.0, 1.0, 1.0]",
            "P = [[1.0, 0.0, 0.0]]\nq = [1.0, 2.0]",
        )],
        &["constraints.q", "2 entries"],
    );
}

#[test]
fn non_finite_and_misplaced_fields_are_refused() {
    rejects("nan-weight", "Q = 0.001", "Q = nan", &["cost.Q", "finite"]);
    rejects(
        "inf-weight",
        "R = 100.0",
        "R = [inf]",
        &["cost.R", "finite"],
    );
    rejects(
        "nan-x0",
        "x0 = [0.0, 0.0]",
        "x0 = [nan, 0.0]",
        &["sim.x0", "finite"],
    );
    rejects(
        "inf-upper",
        "bound = [1.0, 1.0, 1.0]",
        "lower = [-1.0, -1.0, -1.0]\nupper = [inf, 1.0, 1.0]",
        &["constraints", "finite"],
    );
    rejects(
        "misplaced-E",
        "kind = \"nilpotent\"",
        "kind = \"nilpotent\"\nsteps = 3",
        &["policy.steps", "does not apply"],
    );
    rejects(
        "misplaced-period",
        "kind = \"origin\"",
        "kind = \"origin\"\nperiod = 90",
        &["terminal.period", "does not apply"],
    );
    rejects(
        "misplaced-dt",
        "A = [[1.0, 1.0], [0.0, 1.0]]",
        "A = [[1.0, 1.0], [0.0, 1.0]]\ndt = 1.0",
        &["system.dt", "does not apply"],
    );
    rejects(
        "bad-box",
        "phase_box = [-1.0, 1.0, -1.0, 1.0]",
        "phase_box = [1.0, -1.0, -1.0, 1.0]",
        &["plot.phase_box"],
    );
}

#[test]
fn mass_scenarios_design_and_simulate() {
    let d = json(&["design", "deploy/scenarios/two-mass.toml", "--json"]);
    assert_eq!(d["sets"].as_array().unwrap().len(), 2);
    assert_eq!(d["communication"]["shared"], serde_json::json!([[4], [4]]));
    let energy = |m: &str| {
        let v = json(&[
            "sim",
            "deploy/scenarios/two-mass.toml",
            "--method",
            m,
            "--json",
        ]);
        assert_eq!(v["infeasible_runs"], 0, "{m}");
        assert_eq!(v["true_violations"], 0, "{m}");
        assert!(v["max_coupled"].as_f64().unwrap() <= 1.0 + 1e-6, "{m}");
        assert_eq!(v["per_subsystem"].as_array().unwrap().len(), 2);
        if m == "decentralized" {
            assert_eq!(v["centralized_solves_after_start"], 0);
        }
        v["control_energy"]["mean_per_run"].as_f64().unwrap()
    };
    let (c, d, u) = (
        energy("centralized"),
        energy("decentralized"),
        energy("decoupled"),
    );
    assert!(
        c <= d * (1.0 + 1e-6) && d < u,
        "Table 4.1 ordering: {c} {d} {u}"
    );
    let six = json(&[
        "sim",
        "deploy/scenarios/six-mass.toml",
        "--runs",
        "1",
        "--steps",
        "30",
        "--json",
    ]);
    assert_eq!(six["infeasible_runs"], 0);
    assert_eq!(six["per_subsystem"].as_array().unwrap().len(), 6);
}

#[test]
fn mass_scenario_errors_name_the_subsystem() {
    let base = std::fs::read_to_string(root().join("deploy/scenarios/two-mass.toml")).unwrap();
    let path = std::env::temp_dir().join(format!("dmpc-team-bad-{}.toml", std::process::id()));
    // follower with a 4-row C
    let bad = base.replacen(
        "C = [[0.0, 0.0], [0.0, 0.0], [1.0, 0.0], [0.0, 0.0], [-3.3333333333333335, 0.0]]",
        "C = [[0.0, 0.0], [0.0, 0.0], [1.0, 0.0], [0.0, 0.0]]",
        1,
    );
    std::fs::write(&path, bad).unwrap();
    let (ok, _, err) = dmpc(&["design", path.to_str().unwrap()]);
    assert!(!ok && err.contains("subsystem[1].system"), "{err}");
    let (ok, _, err) = dmpc(&[
        "sim",
        "deploy/scenarios/two-mass.toml",
        "--method",
        "psychic",
    ]);
    assert!(!ok && err.contains("--method"), "{err}");
    let (ok, _, err) = dmpc(&[
        "sim",
        "deploy/scenarios/robust-feasibility.toml",
        "--method",
        "decentralized",
    ]);
    assert!(!ok && err.contains("team scenarios only"), "{err}");
    std::fs::remove_file(&path).ok();
}

#[test]
fn scale_reports_time_and_rms_per_team_size() {
    let v = json(&[
        "scale",
        "deploy/scenarios/n-mass.toml",
        "--sizes",
        "2,3",
        "--steps",
        "6",
        "--json",
    ]);
    let sizes = v["sizes"].as_array().unwrap();
    assert_eq!(sizes.len(), 2);
    for (s, p) in sizes.iter().zip([2, 3]) {
        assert_eq!(s["subsystems"], p);
        for m in ["centralized", "decentralized"] {
            assert!(s[m]["step_time_us_median"].as_f64().unwrap() > 0.0);
            assert_eq!(s[m]["rms_u"].as_array().unwrap().len(), p);
            assert_eq!(s[m]["infeasible"], false);
            assert_eq!(s[m]["true_violations"], 0);
        }
    }
    let (ok, _, err) = dmpc(&["scale", "deploy/scenarios/two-mass.toml"]);
    assert!(!ok && err.contains("[masses]"), "{err}");
}

/// `dmpc predict` (Algorithm 5.2) on the four Section 5.6.1 scenarios: the JSON keys
/// scripts rely on, the regions of Fig. 5-1(b), and W_max ≈ the end of Fig. 5-2's axes.
#[test]
fn predict_reports_regions_and_limits() {
    for (file, w_max) in [
        ("predict-a1-control", 0.5),
        ("predict-a1-position", 0.5),
        ("predict-a2-control", 0.5556),
        ("predict-a2-position", 0.5556),
    ] {
        let path = format!("deploy/scenarios/{file}.toml");
        let v = json(&["predict", &path, "--wa", "0.05", "--wp", "0.3", "--json"]);
        for key in ["region", "w_max", "w_c", "g_kl", "g_kh", "rms"] {
            assert!(!v[key].is_null(), "{file}: {key} missing in {v}");
        }
        assert_eq!(v["region"], "unconstrained", "{file}");
        assert!(
            (v["w_max"].as_f64().unwrap() - w_max).abs() < 1e-3,
            "{file}: {v}"
        );
        let rms = v["rms"].as_f64().unwrap();
        assert!((rms - 0.05 * v["g_kl"].as_f64().unwrap()).abs() < 1e-12);
        assert_eq!(
            json(&["predict", &path, "--wa", "0.4", "--wp", "0.3", "--json"])["region"],
            "not_robust"
        );
        assert_eq!(
            json(&["predict", &path, "--wa", "0.1", "--wp", "0.6", "--json"])["region"],
            "infeasible"
        );
        assert_eq!(
            json(&["predict", &path, "--wa", "0.49", "--wp", "0.5", "--json"])["region"],
            "transition"
        );
    }
}

/// `dmpc study`: a 2-D prediction grid with simulation beside it, and the errors of a
/// bad sweep, a non-prediction scenario, and simulation with estimation error.
#[test]
fn study_sweeps_predicts_and_simulates() {
    let v = json(&[
        "study",
        "deploy/scenarios/predict-a2-control.toml",
        "--sweep",
        "wa=0:0.5:4",
        "--sweep",
        "wp=0.1:0.5:3",
        "--simulate",
        "--steps",
        "400",
        "--json",
    ]);
    let points = v["points"].as_array().unwrap();
    assert_eq!(points.len(), 12);
    let simulated: Vec<&serde_json::Value> = points
        .iter()
        .filter(|p| p["simulated"].is_number())
        .collect();
    assert!(!simulated.is_empty());
    for p in &simulated {
        assert!(p["wa"].as_f64().unwrap() <= p["wp"].as_f64().unwrap());
        let (pr, si) = (p["rms"].as_f64().unwrap(), p["simulated"].as_f64().unwrap());
        if p["region"] == "unconstrained" && pr > 0.0 {
            assert!((si - pr).abs() <= 0.2 * pr, "{p}");
        }
    }
    assert!(v["speedup"].as_f64().unwrap() > 1.0);
    // horizon and bound sweeps rebuild the predictor per point
    let h = json(&["study", "deploy/scenarios/study-horizon.toml", "--json"]);
    assert_eq!(h["points"].as_array().unwrap().len(), 19 * 11);
    let (ok, _, err) = dmpc(&[
        "study",
        "deploy/scenarios/predict-a1-control.toml",
        "--sweep",
        "speed=0:1:3",
    ]);
    assert!(!ok && err.contains("unknown variable `speed`"), "{err}");
    let (ok, _, err) = dmpc(&["study", "deploy/scenarios/two-mass.toml"]);
    assert!(!ok && err.contains("[predict]"), "{err}");
    let (ok, _, err) = dmpc(&[
        "study",
        "deploy/scenarios/study-estimation.toml",
        "--simulate",
    ]);
    assert!(!ok && err.contains("output-feedback"), "{err}");
}

/// `dmpc sets` on the six Section 2.5.3 scenarios: the JSON keys, X_next ⊆ X_feas in
/// every case, terminal set I's feasible set larger than II's, and filling C∞ for A1, A2.
#[test]
fn sets_reproduce_the_graphical_proof() {
    for sys in ["a1", "a2", "a3"] {
        let area = |t: &str| {
            let v = json(&[
                "sets",
                &format!("deploy/scenarios/sets-{sys}-{t}.toml"),
                "--json",
            ]);
            for key in ["c_inf", "x_f", "x_feas", "x_next"] {
                assert!(v[key]["facets"].as_u64().unwrap() > 0, "{sys}-{t}: {key}");
                assert!(v[key]["P"].is_array() && v[key]["q"].is_array());
            }
            assert_eq!(v["x_next_subset_x_feas"], true, "{sys}-{t}");
            (
                v["x_feas"]["area"].as_f64().unwrap(),
                v["x_feas_fills_c_inf"].as_f64().unwrap(),
            )
        };
        let (i, fill) = area("mrci");
        let (ii, _) = area("mroa");
        assert!(i > ii, "{sys}: X_feas(I) {i} vs X_feas(II) {ii}");
        if sys != "a3" {
            assert!(fill >= 0.99, "{sys}: fill {fill}");
        }
    }
    let dir = std::env::temp_dir().join(format!("dmpc-sets-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let svg = dir.join("f.svg");
    let (ok, _, err) = dmpc(&[
        "sets",
        "deploy/scenarios/sets-a2-mrci.toml",
        "--plot",
        svg.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    assert!(std::fs::read_to_string(&svg).unwrap().contains("<svg"));
    let (ok, _, err) = dmpc(&["sets", "deploy/scenarios/two-mass.toml"]);
    assert!(!ok && err.contains("single-system"), "{err}");
}

/// The polytope calculator: each operation on a small JSON input, and bad input.
/// Issue 20: bad polytope input is an error naming the field, never a panic or a
/// silent answer.
#[test]
fn polytope_bad_input_is_refused() {
    let dir = std::env::temp_dir().join(format!("dmpc-poly-bad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let input = dir.join("in.json");
    for (op, text, expect) in [
        ("volume", r#"{"a":{"box":[]}}"#, "at least one dimension"),
        (
            "volume",
            r#"{"a":{"P":[],"q":[]}}"#,
            "at least one dimension",
        ),
        ("volume", r#"{"a":{"box":[1,-1]}}"#, "half-widths"),
        (
            "volume",
            r#"{"a":{"box":[1,1]},"bogus":1}"#,
            "unknown field `bogus`",
        ),
        (
            "volume",
            r#"{"a":{"box":[1,1],"x":2}}"#,
            "unknown field `x`",
        ),
        (
            "contains",
            r#"{"a":{"box":[1,1]},"point":[0.5]}"#,
            "1 coordinates for a set of dimension 2",
        ),
        ("volume", r#"[1, 2]"#, "expected a JSON object"),
    ] {
        std::fs::write(&input, text).unwrap();
        let (ok, _, err) = dmpc(&["polytope", op, "--json-in", input.to_str().unwrap()]);
        assert!(!ok, "{text} accepted");
        assert!(
            err.contains(expect) && !err.contains("panicked"),
            "{text}: {err}"
        );
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// Issue 20: a simulation too large to record is refused up front, naming the limit
/// (an absurd --steps used to panic with `capacity overflow`), and zero runs or steps
/// are errors, not silently one.
#[test]
fn simulations_too_large_or_empty_are_refused() {
    let file = root().join("deploy/scenarios/robust-feasibility.toml");
    let file = file.to_str().unwrap();
    for (flags, expect) in [
        (
            vec!["--runs", "1", "--steps", "18446744073709551615"],
            "100000000",
        ),
        (
            vec!["--runs", "1000", "--steps", "1000000"],
            "1000000000 recorded steps",
        ),
        (vec!["--runs", "0"], "sim.runs"),
        (vec!["--steps", "0"], "sim.steps"),
    ] {
        let mut args = vec!["sim", file];
        args.extend(flags.iter().copied());
        let (ok, _, err) = dmpc(&args);
        assert!(
            !ok && err.contains(expect) && !err.contains("panicked"),
            "{flags:?}: {err}"
        );
    }
    let team = root().join("deploy/scenarios/two-mass.toml");
    let (ok, _, err) = dmpc(&["sim", team.to_str().unwrap(), "--runs", "0"]);
    assert!(!ok && err.contains("sim.runs"), "{err}");
}

/// Issue 20: a key missing from the top level is named as such (toml points at line 1,
/// column 1, whatever the file starts with); one missing from a table names the table.
#[test]
fn missing_fields_point_where_they_belong() {
    let text =
        std::fs::read_to_string(root().join("deploy/scenarios/robust-feasibility.toml")).unwrap();
    let line = text.lines().find(|l| l.starts_with("horizon")).unwrap();
    rejects(
        "no-horizon",
        line,
        "",
        &["missing field `horizon` at the top level"],
    );
    rejects(
        "no-bound",
        "bound = [1.0, 1.0, 1.0]",
        "",
        &["field `constraints`", "bound"],
    );
}

/// Issue 20: `dmpc predict`'s text has the gains (JSON had them) and says what the
/// region means, so a λ of 2e-6 "in transition" reads as just past W_C.
#[test]
fn predict_text_explains_itself() {
    let file = root().join("deploy/scenarios/predict-a1-control.toml");
    let (ok, out, err) = dmpc(&["predict", file.to_str().unwrap()]);
    assert!(ok, "{err}");
    for n in [
        "K_L        [-0.121257, -0.541800]",
        "K_H        [-1.000000, -1.500000]",
        "W_C < W_a ≤ W_p",
        "λ = ((W_a − W_C)/W_a)^power",
    ] {
        assert!(out.contains(n), "{n:?} missing from:\n{out}");
    }
    assert!(!out.contains("Array ["), "{out}");
}

/// Issue 20: volumes of boxes are exact in any dimension (a 7-D box took 38 s), and a
/// general polytope past the recursion's limit is refused with the reason.
#[test]
fn volumes_of_boxes_are_fast_and_large_dimensions_are_refused() {
    let dir = std::env::temp_dir().join(format!("dmpc-poly-vol-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let input = dir.join("in.json");
    std::fs::write(&input, r#"{"a":{"box":[1,1,1,1,1,1,1,1,1,0.5]}}"#).unwrap();
    let v = json(&["polytope", "volume", "--json-in", input.to_str().unwrap()]);
    assert!((v["value"].as_f64().unwrap() - 512.0).abs() < 1e-9, "{v}");
    // the 7-D simplex x ≥ 0, Σx ≤ 1
    let mut rows: Vec<String> = (0..7)
        .map(|i| {
            format!(
                "[{}]",
                (0..7)
                    .map(|j| if i == j { "-1" } else { "0" })
                    .collect::<Vec<_>>()
                    .join(",")
            )
        })
        .collect();
    rows.push(format!("[{}]", ["1"; 7].join(",")));
    let text = format!(
        r#"{{"a":{{"P":[{}],"q":[0,0,0,0,0,0,0,1]}}}}"#,
        rows.join(",")
    );
    std::fs::write(&input, text).unwrap();
    let (ok, _, err) = dmpc(&["polytope", "volume", "--json-in", input.to_str().unwrap()]);
    assert!(
        !ok && err.contains("7 dimensions") && err.contains("up to 6"),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// Issue 20: an unbounded result says so (it was reported as area 0 with one vertex).
#[test]
fn unbounded_sets_are_reported_as_unbounded() {
    let dir = std::env::temp_dir().join(format!("dmpc-poly-unb-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let input = dir.join("in.json");
    std::fs::write(
        &input,
        r#"{"a":{"P":[[1,0],[0,1]],"q":[1,1]},"b":{"box":[0.1,0.1]}}"#,
    )
    .unwrap();
    for op in ["minimal", "pdiff", "minkowski"] {
        let v = json(&["polytope", op, "--json-in", input.to_str().unwrap()]);
        assert_eq!(v["bounded"], false, "{op}: {v}");
        assert_eq!(v["area"], "inf", "{op}: {v}");
        assert!(v.get("vertices").is_none(), "{op}: {v}");
    }
    std::fs::write(&input, r#"{"a":{"box":[1,1]}}"#).unwrap();
    let v = json(&["polytope", "minimal", "--json-in", input.to_str().unwrap()]);
    assert_eq!(v["bounded"], true, "{v}");
    std::fs::remove_dir_all(&dir).ok();
}

/// Issue 20: a horizon whose problem cannot be built in memory is refused at once,
/// with the size and the limit (`horizon = 10000` used to exhaust the memory).
#[test]
fn a_horizon_too_long_to_build_is_refused() {
    let path = variant("huge-horizon", &[("horizon = 10", "horizon = 10000")]);
    let (ok, _, err) = dmpc(&["sim", path.to_str().unwrap(), "--runs", "1", "--steps", "2"]);
    std::fs::remove_file(&path).ok();
    assert!(!ok && !err.contains("panicked"), "{err}");
    for n in [
        "horizon N = 10000",
        "dense coefficients",
        "shorten the horizon",
    ] {
        assert!(err.contains(n), "{n:?} missing from: {err}");
    }
}

/// Issue 20: an output that cannot be written says so (it said "cannot read").
#[test]
fn unwritable_outputs_are_reported_as_such() {
    let file = root().join("deploy/scenarios/robust-feasibility.toml");
    for flag in ["--plot", "--log"] {
        let target = format!(
            "/nonexistent-dmpc-dir/out.{}",
            if flag == "--plot" { "svg" } else { "jsonl" }
        );
        let (ok, _, err) = dmpc(&["sim", file.to_str().unwrap(), "--runs", "2", flag, &target]);
        assert!(
            !ok && err.contains(&target) && err.contains("cannot write"),
            "{flag}: {err}"
        );
    }
}

#[test]
fn polytope_calculator() {
    let dir = std::env::temp_dir().join(format!("dmpc-poly-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let input = dir.join("in.json");
    std::fs::write(
        &input,
        r#"{"a": {"box": [1.0, 1.0]}, "b": {"box": {"lower": [-0.1, -0.2], "upper": [0.1, 0.2]}},
            "keep": [1], "map": [[2.0, 0.0], [0.0, 1.0]], "point": [0.9, -0.9],
            "A": [[1, 1], [0, 1]], "B": [[0.5], [1]], "C": [[0.1, 0], [0, 0.1], [0, 0]],
            "D": [[0], [0], [1]], "Y": {"box": [1, 1, 1]}, "W": {"box": [0.1, 0.1]}, "K": [[-0.3, -0.8]]}"#,
    )
    .unwrap();
    let run = |op: &str| json(&["polytope", op, "--json-in", input.to_str().unwrap()]);
    assert!((run("pdiff")["area"].as_f64().unwrap() - 1.8 * 1.6).abs() < 1e-9);
    assert!((run("minkowski")["area"].as_f64().unwrap() - 2.2 * 2.4).abs() < 1e-9);
    assert!((run("map")["area"].as_f64().unwrap() - 8.0).abs() < 1e-9);
    assert_eq!(run("project")["q"], serde_json::json!([1.0, 1.0]));
    assert!((run("intersect")["area"].as_f64().unwrap() - 0.08).abs() < 1e-9);
    assert_eq!(run("contains")["value"], true);
    assert_eq!(run("minimal")["facets"], 4);
    assert!((run("volume")["value"].as_f64().unwrap() - 4.0).abs() < 1e-9);
    assert!(run("mrci")["iterations"].as_u64().unwrap() >= 1);
    assert!(run("mroa")["facets"].as_u64().unwrap() >= 4);
    std::fs::write(&input, r#"{"a": {"P": [[1, 0]], "q": [1, 2]}}"#).unwrap();
    let (ok, _, err) = dmpc(&["polytope", "minimal", "--json-in", input.to_str().unwrap()]);
    assert!(!ok && err.contains("in.json"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Output feedback (Section 3.2.4): the error-set boxes in `dmpc design --json`, and a
/// Monte Carlo run of Algorithm 3.1 with every error inside its bound.
#[test]
fn output_feedback_scenario() {
    let v = json(&["design", "deploy/scenarios/output-feedback.toml", "--json"]);
    let b = |k: &str| -> Vec<f64> {
        v[k].as_array()
            .unwrap_or_else(|| panic!("{k} missing"))
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect()
    };
    let (e, s, c) = (
        b("estimation_error_box"),
        b("prediction_error_box_simple"),
        b("prediction_error_box_correlated"),
    );
    assert!(e[0] < 0.05 && e[1] < 0.1);
    assert!(
        s[0] * s[1] > 3.0 * c[0] * c[1],
        "(3.7) {s:?} vs (3.20) {c:?}"
    );
    let r = json(&[
        "sim",
        "deploy/scenarios/output-feedback.toml",
        "--runs",
        "6",
        "--steps",
        "80",
        "--json",
    ]);
    assert_eq!(r["infeasible_runs"], 0);
    assert_eq!(r["true_violations"], 0);
    assert_eq!(r["estimation_errors_outside_box"], 0);
    assert_eq!(r["prediction_errors_outside_box"], 0);
}

/// Section 3.2.6: with the delay compensated (Algorithm 3.2) every run stays feasible
/// and inside the true constraints; ignoring it loses feasibility. And `dmpc bound`.
#[test]
fn time_delay_scenarios_and_bound() {
    let c = json(&[
        "sim",
        "deploy/scenarios/time-delay.toml",
        "--runs",
        "4",
        "--steps",
        "300",
        "--json",
    ]);
    assert_eq!(c["infeasible_runs"], 0, "{c}");
    assert_eq!(c["true_violations"], 0, "{c}");
    let i = json(&[
        "sim",
        "deploy/scenarios/time-delay-ignore.toml",
        "--runs",
        "4",
        "--steps",
        "300",
        "--json",
    ]);
    assert!(i["infeasible_runs"].as_u64().unwrap() >= 1, "{i}");
    let g = json(&[
        "bound",
        "1.0",
        "--n",
        "100",
        "--m",
        "100",
        "--lambda",
        "0.95",
        "--sigma-min",
        "1",
        "--sigma-max",
        "3",
        "--json",
    ]);
    let g = g["g"].as_f64().unwrap();
    assert!((3.0..3.7).contains(&g), "{g}");
    let (ok, _, err) = dmpc(&[
        "bound",
        "1.0",
        "--n",
        "100",
        "--m",
        "100",
        "--lambda",
        "1.5",
        "--sigma-min",
        "1",
        "--sigma-max",
        "3",
    ]);
    assert!(!ok && err.contains("λ"), "{err}");
}

/// Section 3.3.3: adaptive MPC from the shipped scenario (shortened): updates shrink the
/// set, no run becomes infeasible.
#[test]
fn adaptive_scenario() {
    let v = json(&[
        "sim",
        "deploy/scenarios/adaptive.toml",
        "--runs",
        "2",
        "--steps",
        "3000",
        "--json",
    ]);
    assert_eq!(v["infeasible_runs"], 0, "{v}");
    assert_eq!(v["true_violations"], 0, "{v}");
    let ups = v["updates_first_run"].as_array().unwrap();
    assert!(ups.len() >= 2, "{v}");
    let q = |i: usize| -> Vec<f64> {
        ups[i]["q"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect()
    };
    for i in 1..ups.len() {
        assert!(q(i).iter().zip(q(i - 1)).all(|(a, b)| *a <= b));
    }
}

/// `dmpc sim` of a `[run.timing]` team (thesis Section 4.8): Algorithm 4.2 keeps every
/// subproblem feasible and the true constraints, and ignoring the delays on the same
/// seeds gives larger prediction errors.
#[test]
fn timed_team_sim_compares_algorithm_4_2_with_ignoring_the_delay() {
    let v = json(&[
        "sim",
        "deploy/scenarios/two-mass-delays.toml",
        "--runs",
        "4",
        "--steps",
        "60",
        "--json",
    ]);
    let (comp, ign) = (
        &v["results"]["algorithm_4_2"],
        &v["results"]["delay_ignored"],
    );
    assert_eq!(comp["infeasible_runs"], 0, "{v}");
    assert_eq!(comp["true_violations"], 0, "{v}");
    assert!(comp["max_coupled"].as_f64().unwrap() <= 1.0 + 1e-6, "{v}");
    let (ec, ei) = (
        comp["max_prediction_error"].as_f64().unwrap(),
        ign["max_prediction_error"].as_f64().unwrap(),
    );
    assert!(ec > 0.0 && ei > 1.2 * ec, "compensated {ec}, ignored {ei}");
    assert_eq!(v["apply"][1].as_f64().unwrap(), 0.65);
}

#[test]
fn bad_run_timing_is_a_clear_error() {
    let base =
        std::fs::read_to_string(root().join("deploy/scenarios/two-mass-delays.toml")).unwrap();
    let cases: &[(&str, &str, &[&str])] = &[
        (
            "measure_ms = [0.0, 35.0]",
            "measure_ms = [0.0]",
            &["run.timing.measure_ms", "2 subsystems"],
        ),
        (
            "measure_ms = [0.0, 35.0]",
            "measure_ms = [0.0, 20.0]",
            &["run.timing.measure_ms[1]", "before"],
        ),
        (
            "allowance_ms = [30.0, 30.0]",
            "allowance_ms = [30.0, 70.0]",
            &["run.timing.allowance_ms[1]", "period"],
        ),
        (
            "allowance_ms = [30.0, 30.0]",
            "allowance_ms = [0.0, 30.0]",
            &["run.timing.allowance_ms", "> 0"],
        ),
        (
            "force = 0.05",
            "kick = 0.05",
            &["masses.force", "held force"],
        ),
        (
            "compensate = true",
            "compensate = true\nnoise = [0.01]",
            &["run.timing.noise"],
        ),
        // a force too large for Algorithm 4.2's tighter sets
        ("force = 0.05", "force = 0.5", &["empty", "too large"]),
    ];
    rejects_cases(&base, "timing-bad", &["sim", "--runs", "1"], cases);
}

/// Writes each edited copy of `base` (one textual replacement per case), runs
/// `dmpc <command[0]> FILE <command[1..]>` on it and checks that it fails cleanly,
/// names the file and says every needle.
fn rejects_cases(base: &str, tag: &str, command: &[&str], cases: &[(&str, &str, &[&str])]) {
    for (k, (from, to, needles)) in cases.iter().enumerate() {
        assert!(base.contains(from), "{from}");
        let name = format!("dmpc-{tag}-{k}-{}.toml", std::process::id());
        let path = std::env::temp_dir().join(&name);
        std::fs::write(&path, base.replacen(from, to, 1)).unwrap();
        let mut args = vec![command[0], path.to_str().unwrap()];
        args.extend_from_slice(&command[1..]);
        let (ok, _, err) = dmpc(&args);
        std::fs::remove_file(&path).ok();
        assert!(!ok && !err.contains("panicked"), "case {k}: {err}");
        assert!(err.contains(&name), "case {k}: file not named: {err}");
        for n in *needles {
            assert!(err.contains(n), "case {k}: {n:?} missing from: {err}");
        }
    }
}

/// Thesis Section 2.7.1 (Figs. 2-12, 2-13): robust variable-horizon MPC of the
/// rendezvous: every run enters the target box within N_max of Theorem 2.4, the
/// line-of-sight cone is never left, and at every step the optimal cost falls by at
/// least λ (2.58). Without the tightening (nominal), some runs lose feasibility.
#[test]
fn rendezvous_reaches_the_box_inside_the_cone_with_the_cost_falling_by_lambda() {
    let v = json(&[
        "sim",
        "deploy/scenarios/rendezvous.toml",
        "--runs",
        "100",
        "--json",
    ]);
    assert_eq!(v["runs"], 100, "{v}");
    assert_eq!(v["reached"], 100, "{v}");
    assert_eq!(v["reached_within_n_max"], 100, "{v}");
    assert_eq!(v["infeasible_runs"], 0, "{v}");
    assert_eq!(v["true_violations"], 0, "{v}");
    assert_eq!(v["cost_fell_by_lambda"], true, "{v}");
    assert!((v["lambda"].as_f64().unwrap() - 0.7012).abs() < 1e-3, "{v}");
    let nominal = json(&[
        "sim",
        "deploy/scenarios/rendezvous.toml",
        "--runs",
        "40",
        "--nominal",
        "--json",
    ]);
    assert!(
        nominal["infeasible_runs"].as_u64().unwrap() >= 1,
        "{nominal}"
    );
}

/// Thesis Section 2.7.2 (Fig. 2-14): every UAV run avoids both obstacles and ends in the
/// target box, also with worst-case (vertex) disturbances; nominal MPC, whose plans
/// graze the unenlarged obstacles, loses feasibility.
#[test]
fn uav_avoids_the_obstacles_and_reaches_the_target() {
    for extra in [&[][..], &["--vertices"][..]] {
        let mut args = vec![
            "sim",
            "deploy/scenarios/uav-obstacles.toml",
            "--runs",
            "60",
            "--json",
        ];
        args.extend_from_slice(extra);
        let v = json(&args);
        assert_eq!(v["reached"], 60, "{extra:?}: {v}");
        assert_eq!(v["infeasible_runs"], 0, "{extra:?}: {v}");
        assert_eq!(v["obstacle_violations"], 0, "{extra:?}: {v}");
        assert_eq!(v["path_incursions"], 0, "{extra:?}: {v}");
        assert_eq!(v["true_violations"], 0, "{extra:?}: {v}");
        assert_eq!(v["cost_fell_by_lambda"], true, "{extra:?}: {v}");
    }
    let nominal = json(&[
        "sim",
        "deploy/scenarios/uav-obstacles.toml",
        "--runs",
        "20",
        "--nominal",
        "--json",
    ]);
    assert!(
        nominal["infeasible_runs"].as_u64().unwrap() >= 1,
        "{nominal}"
    );
}

#[test]
fn variable_horizon_design_reports_lambda_and_the_completion_bound() {
    let v = json(&["design", "deploy/scenarios/uav-obstacles.toml", "--json"]);
    assert_eq!(v["lambda"], 1.0, "{v}");
    let (cost, arrival) = (
        v["first_cost"].as_f64().unwrap(),
        v["first_arrival"].as_u64().unwrap(),
    );
    // minimum time: J* = N(0) + 1, and N_max = ⌊J*/λ⌋
    assert_eq!(cost, arrival as f64 + 1.0, "{v}");
    assert_eq!(v["n_max"].as_u64().unwrap(), cost as u64, "{v}");
    // obstacle faces move out by the accumulated disturbance effect, monotonically
    let o = v["obstacle_offsets"][0].as_array().unwrap();
    let first: Vec<f64> = serde_json::from_value(o[0].clone()).unwrap();
    let last: Vec<f64> = serde_json::from_value(o[o.len() - 1].clone()).unwrap();
    assert!(first.iter().zip(&last).all(|(a, b)| b > a), "{v}");
}

#[test]
fn bad_variable_horizon_scenarios_are_clear_errors() {
    let base = std::fs::read_to_string(root().join("deploy/scenarios/uav-obstacles.toml")).unwrap();
    let cases: &[(&str, &str, &[&str])] = &[
        (
            "target_upper = [5.5, 0.5]",
            "target_upper = [4.5, 0.5]",
            &["variable_horizon.target_lower", "lower < upper"],
        ),
        (
            "target_states = [0, 1]",
            "target_states = [0, 7]",
            &["target_states", "state 7"],
        ),
        (
            "max_force = 0.35",
            "max_force = -1.0",
            &["vehicle", "force limit"],
        ),
        ("bound = [0.035, 0.035]", "bound = [0.4, 0.4]", &["empty"]),
        (
            "x0 = [-3.0, 0.0, 0.0, 0.0]",
            "x0 = [-3.0, 0.0]",
            &["sim.x0", "4 finite"],
        ),
        (
            "upper = [0.5, 1.0]",
            "upper = [-2.0, 1.0]",
            &["obstacles.box[0]"],
        ),
        // the start inside an obstacle: no feasible plan (Theorem 2.3 needs one)
        (
            "x0 = [-3.0, 0.0, 0.0, 0.0]",
            "x0 = [0.0, 0.0, 0.0, 0.0]",
            &["no feasible plan"],
        ),
    ];
    rejects_cases(&base, "vh-bad", &["design"], cases);
}

/// The thesis's 900 rendezvous runs (Fig. 2-12); `make test-heavy`, about 2 minutes on
/// 2 cores.
#[test]
#[ignore]
fn rendezvous_900_runs() {
    let v = json(&[
        "sim",
        "deploy/scenarios/rendezvous.toml",
        "--runs",
        "900",
        "--json",
    ]);
    assert_eq!(v["reached_within_n_max"], 900, "{v}");
    assert_eq!(v["infeasible_runs"], 0, "{v}");
    assert_eq!(v["true_violations"], 0, "{v}");
    assert_eq!(v["cost_fell_by_lambda"], true, "{v}");
}

/// Section 4.7 (Table 4.2, Fig. 4-9): CMPC and DMPC on the same random instances; every
/// UAV reaches its goal, no separation violation at or between the samples, and the
/// JSON has the keys the study promises.
#[test]
fn uav_study_compares_centralized_and_decentralized() {
    let v = json(&[
        "study",
        "deploy/scenarios/uav-team.toml",
        "--sizes",
        "2,3",
        "--instances",
        "2",
        "--json",
    ]);
    let sizes = v["sizes"].as_array().unwrap();
    assert_eq!(sizes.len(), 2, "{v}");
    for (row, p) in sizes.iter().zip([2u64, 3]) {
        assert_eq!(row["size"], p, "{row}");
        assert_eq!(row["instances"], 2);
        assert_eq!(row["infeasible"], 0, "{row}");
        assert_eq!(row["separation_violations"], 0, "{row}");
        assert_eq!(row["reached_goal"], 2 * p, "{row}");
        for k in ["cmpc_time_s", "dmpc_time_s"] {
            for s in ["min", "mean", "max", "std"] {
                assert!(row[k][s].as_f64().unwrap() >= 0.0, "{k}.{s}: {row}");
            }
        }
        for s in ["mean", "min", "max"] {
            assert!(row["flight_time_diff_steps"][s].is_number(), "{row}");
        }
    }
}

/// Section 4.7.3: UAV 3's goal moves at step 3; DMPC stays feasible and every UAV,
/// including UAV 3 at its new goal, arrives with the separation kept.
#[test]
fn uav_goal_change_keeps_dmpc_feasible() {
    let v = json(&[
        "sim",
        "deploy/scenarios/uav-goal-change.toml",
        "--runs",
        "1",
        "--json",
    ]);
    assert_eq!(v["infeasible"], 0, "{v}");
    assert_eq!(v["reached_goal"], 3, "{v}");
    assert_eq!(v["separation_violations"], 0, "{v}");
    assert!(
        v["min_sample_separation"].as_f64().unwrap() >= 0.75 - 1e-6,
        "{v}"
    );
}

/// Fig. 2-15: six seeded random obstacle fields, ten disturbance streams each: every
/// run reaches the target, never inside an obstacle at or between the samples.
#[test]
fn random_obstacle_fields_are_avoided() {
    let base =
        std::fs::read_to_string(root().join("deploy/scenarios/uav-obstacle-field.toml")).unwrap();
    assert!(base.contains("seed = 1\n"));
    for field in 1..=6 {
        let path =
            std::env::temp_dir().join(format!("dmpc-field-{field}-{}.toml", std::process::id()));
        std::fs::write(
            &path,
            base.replacen("seed = 1\n", &format!("seed = {field}\n"), 1),
        )
        .unwrap();
        let v = json(&["sim", path.to_str().unwrap(), "--runs", "10", "--json"]);
        std::fs::remove_file(&path).ok();
        assert_eq!(v["reached"], 10, "field {field}: {v}");
        assert_eq!(v["infeasible_runs"], 0, "field {field}: {v}");
        assert_eq!(v["obstacle_violations"], 0, "field {field}: {v}");
        assert_eq!(v["path_incursions"], 0, "field {field}: {v}");
    }
}

/// `dmpc … | head`: a reader that closes the pipe early ends dmpc quietly (SIGPIPE),
/// without a panic on stderr.
#[test]
fn closed_stdout_is_not_a_panic() {
    use std::process::Stdio;
    let mut child = Command::new(env!("CARGO_BIN_EXE_dmpc"))
        .args([
            "design",
            "deploy/scenarios/robust-feasibility.toml",
            "--json",
        ])
        .current_dir(root())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("run dmpc");
    drop(child.stdout.take()); // the reader is gone before dmpc writes
    let out = child.wait_with_output().expect("wait");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!err.contains("panicked"), "{err}");
}

/// `--solver` and `[solver] kind` choose the online QP solver (issue 18); both solvers
/// give the same verdicts on §2.5.1, and bad choices are clear errors.
#[test]
fn the_online_solver_is_chosen_and_reported() {
    let file = "deploy/scenarios/robust-feasibility.toml";
    let runs = ["--runs", "20"];
    let auto = json(&["sim", file, runs[0], runs[1], "--json"]);
    assert_eq!(auto["solver"], "active-set", "{auto}");
    let clarabel = json(&[
        "sim", file, runs[0], runs[1], "--json", "--solver", "clarabel",
    ]);
    assert_eq!(clarabel["solver"], "clarabel");
    for key in ["infeasible_runs", "true_violations"] {
        assert_eq!(auto[key], clarabel[key], "{key}");
    }
    let nominal = |solver: &str| {
        json(&["sim", file, "--nominal", "--json", "--solver", solver])["infeasible_runs"].clone()
    };
    assert_eq!(nominal("active-set"), nominal("clarabel"));
    // a one-norm cost is an LP: auto takes clarabel, forcing the active set is an error
    let lp = "deploy/scenarios/spacecraft-origin.toml";
    let r = json(&["sim", lp, "--runs", "1", "--steps", "5", "--json"]);
    assert_eq!(r["solver"], "clarabel", "{r}");
    let (ok, _, err) = dmpc(&[
        "sim",
        lp,
        "--runs",
        "1",
        "--steps",
        "5",
        "--solver",
        "active-set",
    ]);
    assert!(!ok && err.contains("not positive definite"), "{err}");
    // an unknown name, on the command line and in the file
    let (ok, _, err) = dmpc(&["sim", file, "--solver", "daqp"]);
    assert!(
        !ok && err.contains("daqp") && err.contains("active-set"),
        "{err}"
    );
    rejects(
        "solver-kind",
        "[plot]",
        "[solver]\nkind = \"daqp\"\n\n[plot]",
        &["solver", "daqp"],
    );
    // MILP scenarios have no QP solver to choose
    let (ok, _, err) = dmpc(&[
        "sim",
        "deploy/scenarios/uav-team.toml",
        "--solver",
        "clarabel",
    ]);
    assert!(
        !ok && err.contains("--solver") && err.contains("HiGHS"),
        "{err}"
    );
}

/// Section 6.1, Fig. 6-2: the Spheres law from the shipped scenario, checked by the
/// command itself against the online LP; the four kinds of region all occur.
#[test]
fn explicit_spheres_law_equals_the_online_lp() {
    let dir = std::env::temp_dir().join(format!("dmpc-cli-explicit-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (h, rs, svg) = (
        dir.join("law.h"),
        dir.join("law.rs"),
        dir.join("fig6-2.svg"),
    );
    let v = json(&[
        "explicit",
        "deploy/scenarios/spheres.toml",
        "--json",
        "--samples",
        "2000",
        "--export-c",
        h.to_str().unwrap(),
        "--export-rust",
        rs.to_str().unwrap(),
        "--plot",
        svg.to_str().unwrap(),
    ]);
    assert_eq!(v["method"], "mp-LP");
    let regions = v["regions"].as_u64().unwrap();
    assert!((4..200).contains(&regions), "{regions} regions");
    assert_eq!(v["law"].as_array().unwrap().len() as u64, regions);
    let c = &v["check"];
    assert_eq!(c["samples"], 2000);
    assert_eq!(c["uncovered"], 0);
    assert_eq!(c["overlaps"], 0);
    assert_eq!(c["covered_infeasible"], 0);
    assert!(c["max_cost_error"].as_f64().unwrap() <= 1e-8, "{c}");
    assert!(v["eval_ns"].as_f64().unwrap() > 0.0);
    let kinds: Vec<&str> = v["law"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["kind"].as_str().unwrap())
        .collect();
    for k in ["+Umax", "-Umax", "zero", "intermediate"] {
        assert!(kinds.contains(&k), "no {k} region: {kinds:?}");
    }
    // Fig. 6-2's axes: ±10 cm of position, about ±6 cm/s of velocity
    let upper = v["feasible_box"]["upper"].as_array().unwrap();
    assert!((upper[0].as_f64().unwrap() - 0.1).abs() < 1e-8);
    assert!((0.04..0.07).contains(&upper[1].as_f64().unwrap()));
    let header = std::fs::read_to_string(&h).unwrap();
    assert!(header.contains("static int dmpc_explicit_eval(const double *x, double *u)"));
    assert!(std::fs::read_to_string(&rs)
        .unwrap()
        .contains("pub fn evaluate(x: &[f64; NX], u: &mut [f64; NU]) -> Option<usize>"));
    assert!(std::fs::read_to_string(&svg).unwrap().contains("<svg"));
    std::fs::remove_dir_all(&dir).ok();
}

/// Section 6.1.2, Figs. 6-3 and 6-4: the robust law keeps the simulated Sphere (slope,
/// thrust error, minimum firing, noise, delay) in its box in every run, with prediction
/// errors inside W; the nominal law lets every run leave it.
#[test]
fn sim_spheres_robust_stays_in_the_box_nominal_does_not() {
    let r = json(&["sim", "deploy/scenarios/spheres.toml", "--json"]);
    assert_eq!(r["mode"], "robust");
    assert_eq!(r["runs"], 20);
    assert_eq!(r["box_violations"], 0, "{r}");
    assert_eq!(r["infeasible_steps"], 0, "{r}");
    let e = &r["max_prediction_error"];
    for axis in ["x", "y"] {
        for c in 0..2 {
            let seen = e[axis][c].as_f64().unwrap();
            let bound = e["w_bound"][c].as_f64().unwrap();
            assert!(seen > 0.0 && seen <= bound, "{axis}[{c}]: {seen} > {bound}");
        }
    }
    // it drifts to the edge it is pushed to and stays near it ("bouncing", Fig. 6-4)
    assert!(r["max_abs_position"][0].as_f64().unwrap() > 0.08, "{r}");
    let n = json(&[
        "sim",
        "deploy/scenarios/spheres.toml",
        "--json",
        "--nominal",
    ]);
    assert_eq!(n["mode"], "nominal");
    assert_eq!(n["runs_leaving_box"], 20, "{n}");
    assert!(n["infeasible_steps"].as_u64().unwrap() > 0);
}

#[test]
fn explicit_refuses_cones_teams_and_bad_flags() {
    let (ok, _, err) = dmpc(&["explicit", "deploy/scenarios/rover-tracking.toml"]);
    assert!(!ok);
    assert!(
        err.contains("rover-tracking.toml") && err.contains("second-order cone"),
        "{err}"
    );
    let (ok, _, err) = dmpc(&["explicit", "deploy/scenarios/six-mass.toml"]);
    assert!(!ok && err.contains("single-system scenario"), "{err}");
    let (ok, _, err) = dmpc(&[
        "explicit",
        "deploy/scenarios/spheres.toml",
        "--samples",
        "0",
    ]);
    assert!(!ok && err.contains("--samples"), "{err}");
    let (ok, _, err) = dmpc(&[
        "explicit",
        "deploy/scenarios/spheres.toml",
        "--max-regions",
        "2",
    ]);
    assert!(!ok && err.contains("more than 2 regions"), "{err}");
}

/// Writes `scenario` with each `(from, to)` edit in turn and checks that `dmpc sim`
/// refuses it naming the file and `field`.
fn refused_with_field(scenario: &str, tag: &str, edits: &[(&str, &str, &str)]) {
    let dir = std::env::temp_dir().join(format!("dmpc-cli-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let base = std::fs::read_to_string(root().join(scenario)).unwrap();
    for (from, to, field) in edits {
        assert!(base.contains(from), "{from}");
        let p = dir.join("bad.toml");
        std::fs::write(&p, base.replace(from, to)).unwrap();
        let (ok, _, err) = dmpc(&["sim", p.to_str().unwrap()]);
        assert!(
            !ok && err.contains(field) && err.contains("bad.toml"),
            "{field}: {err}"
        );
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bad_sphere_tables_are_refused_with_the_field() {
    refused_with_field(
        "deploy/scenarios/spheres.toml",
        "sphere",
        &[
            ("delay = 0.3 ", "delay = 7.0 ", "sphere.delay"),
            (
                "thrust_error = 0.02 ",
                "thrust_error = -0.1 ",
                "sphere.thrust_error",
            ),
            (
                "initial = [0.0, 0.0, 0.0, 0.008]",
                "initial = [0.0, 0.0]",
                "sphere.initial",
            ),
            (
                "slope = [-0.0002, 0.00003]",
                "slope = [-0.0002]",
                "sphere.slope",
            ),
        ],
    );
}

/// Section 6.2, Figs. 6-7, 6-8: Algorithm 6.1 on unicycle rovers; from eight offsets and
/// headings about 1 m from the aim point, the chaser converges and follows the target.
#[test]
fn sim_rover_approach_converges_from_every_start() {
    let r = json(&["sim", "deploy/scenarios/rover-approach.toml", "--json"]);
    assert_eq!(r["runs"], 8);
    assert_eq!(r["following"], 8, "{r}");
    assert_eq!(r["infeasible_steps"], 0, "{r}");
    assert!(r["max_offset_second_half"].as_f64().unwrap() < 0.1, "{r}");
    // the starts really are about a metre away
    assert!(r["max_offset"].as_f64().unwrap() > 0.8, "{r}");
}

/// Section 6.2, Figs. 6-9, 6-10: tracking in the 50 cm box through a 10° nudge of the
/// target that the chaser is not told of; refereed along the continuous path.
#[test]
fn sim_rover_tracking_stays_in_the_box() {
    let r = json(&[
        "sim",
        "deploy/scenarios/rover-tracking-unicycle.toml",
        "--json",
    ]);
    assert_eq!(r["runs"], 15);
    assert_eq!(r["box_violations"], 0, "{r}");
    assert_eq!(r["runs_leaving_box"], 0, "{r}");
    assert_eq!(r["infeasible_steps"], 0, "{r}");
    assert!((r["box_half_width"].as_f64().unwrap() - 0.25).abs() < 1e-6);
    // the nudge moves the aim point by 0.6 sin 10° ≈ 0.10 m at once: it shows
    assert!(r["max_offset"].as_f64().unwrap() > 0.09, "{r}");
}

#[test]
fn bad_rover_tables_are_refused_with_the_field() {
    refused_with_field(
        "deploy/scenarios/rover-tracking-unicycle.toml",
        "rover",
        &[
            ("delay = 0.8", "delay = 3.0", "rover.delay"),
            (
                "target_speed = 0.2",
                "target_speed = 0.9",
                "rover.target_speed",
            ),
            ("nudge = [20.0, 10.0]", "nudge = [20.0]", "rover.nudge"),
            (
                "target_start = [8.0, 0.0, 180.0]",
                "target_start = [8.0, 0.0]",
                "rover.target_start",
            ),
            (
                "max_turn_rate_deg = 60.0",
                "max_turn_rate_deg = -1.0",
                "rover.max_turn_rate_deg",
            ),
        ],
    );
    let (ok, _, err) = dmpc(&["sim", "deploy/scenarios/rover-approach.toml", "--runs", "3"]);
    assert!(!ok && err.contains("--runs"), "{err}");
}

/// Robust feasibility of Algorithm 6.1 on the unicycles, over 60 random starts in the
/// box (offsets up to ±0.12 m, headings up to ±8°) with a −8° nudge, each with its own
/// noise: no infeasible step and the true relative position never leaves the box.
#[test]
fn rover_tracking_random_starts_never_leave_the_box() {
    let dir = std::env::temp_dir().join(format!("dmpc-cli-rover-mc-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let base =
        std::fs::read_to_string(root().join("deploy/scenarios/rover-tracking-unicycle.toml"))
            .unwrap();
    let i = base.find("starts = [[").unwrap();
    // a small LCG: the starts are fixed, not a hidden seed
    let mut s: u64 = 12345;
    let mut next = || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((s >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    };
    let starts: Vec<String> = (0..60)
        .map(|_| {
            format!(
                "[{:.4}, {:.4}, {:.3}]",
                0.12 * next(),
                0.12 * next(),
                8.0 * next()
            )
        })
        .collect();
    let text = format!("{}starts = [{}]\n", &base[..i], starts.join(", "))
        .replace("nudge = [20.0, 10.0]", "nudge = [16.0, -8.0]");
    let p = dir.join("mc.toml");
    std::fs::write(&p, text).unwrap();
    let r = json(&["sim", p.to_str().unwrap(), "--json"]);
    assert_eq!(r["runs"], 60);
    assert_eq!(r["infeasible_steps"], 0, "{r}");
    assert_eq!(r["box_violations"], 0, "{r}");
    std::fs::remove_dir_all(&dir).ok();
}

/// Section 6.3, Figs. 6-12 and 6-13: 12 two-rover and 12 three-rover random placements
/// and the swap, each rover a unicycle steered by the chord conversion, in one process.
/// Every rover reaches its target box with no separation violation on the continuous
/// paths and no infeasible subproblem. With Algorithm 6.1's own conversion two of the 36
/// three-rover arrivals leave their box a few cm outside: for the sharp last turns of
/// minimum-time plans its arc misses the plan by more than W.
#[test]
fn rover_teams_reach_their_targets_without_a_separation_violation() {
    let dir = std::env::temp_dir().join(format!("dmpc-cli-rover-teams-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let text = std::fs::read_to_string(root().join("deploy/scenarios/rovers-3.toml")).unwrap();
    let thesis = dir.join("rovers-3-thesis.toml");
    std::fs::write(
        &thesis,
        // placements 5 to 8, where its misses are
        text.replace("conversion = \"chord\"", "conversion = \"thesis\"")
            .replace("instance_seed = 1\n", "instance_seed = 5\n")
            .replace("runs = 12\n", "runs = 4\n"),
    )
    .unwrap();
    for (file, runs, rovers, outside) in [
        ("deploy/scenarios/rovers-2.toml", 12, 2, 0..=0),
        ("deploy/scenarios/rovers-3.toml", 12, 3, 0..=0),
        ("deploy/scenarios/rovers-swap.toml", 1, 3, 0..=0),
        (thesis.to_str().unwrap(), 4, 3, 1..=3),
    ] {
        let r = json(&["sim", file, "--json"]);
        assert_eq!(r["runs"], runs, "{file}");
        assert_eq!(r["reached_goal"], runs * rovers, "{file}: {r}");
        assert_eq!(r["infeasible"], 0, "{file}: {r}");
        assert_eq!(r["separation_violations"], 0, "{file}: {r}");
        assert!(
            r["min_continuous_separation"].as_f64().unwrap() > 0.5,
            "{file}: {r}"
        );
        assert!(
            outside.contains(&r["true_violations"].as_u64().unwrap()),
            "{file}: {r}"
        );
        // the realized prediction errors: positions inside the stated ±0.2 m; velocities
        // not always inside ±0.04 m/s (a speed held over the step misses the final
        // speed by a_∥ T/2, up to 0.084 m/s at the force limit)
        let e = &r["prediction_error"];
        if file == thesis.to_str().unwrap() {
            continue;
        }
        assert!(e["samples"].as_u64().unwrap() > 10, "{file}: {e}");
        assert!(e["max_position"].as_f64().unwrap() < 0.2, "{file}: {e}");
        assert!(e["max_velocity"].as_f64().unwrap() < 0.11, "{file}: {e}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bad_rover_team_tables_are_refused_with_the_field() {
    // the good one first: `dmpc design` shows the rovers and the stated W
    let d = json(&["design", "deploy/scenarios/rovers-3.toml", "--json"]);
    assert_eq!(d["rovers"]["conversion"], "chord", "{d}");
    assert_eq!(d["rovers"]["max_turn_rate_deg"], 8.0, "{d}");
    assert_eq!(d["prediction_error"], serde_json::json!([0.2, 0.04]), "{d}");
    assert_eq!(d["uavs"], 3, "{d}");
    refused_with_field(
        "deploy/scenarios/rovers-2.toml",
        "rovers-2",
        &[
            (
                "max_turn_rate_deg = 8.0",
                "max_turn_rate_deg = 0.0",
                "rovers.max_turn_rate_deg",
            ),
            ("speed_error = 0.02", "speed_error = 1.5", "rovers.speed_error"),
            (
                "conversion = \"chord\"",
                "conversion = \"arc\"",
                "rovers.conversion",
            ),
            (
                "prediction_error = [0.2, 0.04]",
                "prediction_error = [0.2]",
                "uav_team.prediction_error",
            ),
            (
                "start_region = [2.0, 7.0, 0.0, 2.0]",
                "start_region = [7.0, 2.0, 0.0, 2.0]",
                "uav_team.start_region",
            ),
            (
                "[run.timing]\nmeasure_ms = [0.0, 800.0]\nallowance_ms = [800.0, 800.0]\nnoise = [0.01, 0.005]",
                "",
                "rovers",
            ),
        ],
    );
}

/// `dmpc chaos`: the summary's keys, a split team's network faults, one schedule file
/// (a regression passes), and bad flags.
#[test]
fn chaos_runs_schedules_and_reports_them() {
    let six = "deploy/scenarios/six-mass.toml";
    let s = json(&[
        "chaos",
        six,
        "--schedules",
        "12",
        "--seed",
        "3",
        "--steps",
        "20",
        "--json",
    ]);
    for key in [
        "schedules",
        "failures",
        "faults",
        "steps",
        "wall_s",
        "schedules_per_s",
    ] {
        assert!(s.get(key).is_some(), "no `{key}` in {s}");
    }
    assert_eq!(
        (s["schedules"].as_u64(), s["failures"].as_u64()),
        (Some(12), Some(0))
    );
    assert_eq!(s["seed"], 3);
    let split = json(&[
        "chaos",
        six,
        "--hosts",
        "deploy/hosts/loopback-2.toml",
        "--schedules",
        "40",
        "--seed",
        "35",
        "--steps",
        "20",
        "--json",
    ]);
    let faults = split["faults"].as_object().unwrap();
    assert!(
        faults.contains_key("partition") || faults.contains_key("link_delay"),
        "a split team draws network faults: {split}"
    );
    let (ok, out, _) = dmpc(&[
        "chaos",
        six,
        "--schedule",
        "tests/chaos/six-mass-resume-storm.json",
    ]);
    assert!(ok && out.contains("every invariant holds"), "{out}");
    for (args, needle) in [
        (vec!["--schedules", "0"], "--schedules: give at least 1"),
        (vec!["--trace"], "--trace goes with --schedule"),
        (
            vec![
                "--hosts",
                "deploy/hosts/loopback-2.toml",
                "--schedule",
                "x.json",
            ],
            "--hosts goes without --schedule",
        ),
        (vec!["--hosts", "no-such-hosts.toml"], "no-such-hosts.toml"),
        (
            vec!["--schedule", "no-such-schedule.json"],
            "no-such-schedule.json",
        ),
    ] {
        let mut all = vec!["chaos", six];
        all.extend(args.iter().copied());
        let (ok, _, err) = dmpc(&all);
        assert!(!ok && err.contains(needle), "dmpc {all:?}: {err}");
    }
}
