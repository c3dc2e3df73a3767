//! Theorem 4.1 on the Section 4.5 masses and random teams, Algorithm 4.1 run by the
//! protocol's machines on the simulator: every subproblem stays feasible and the true
//! coupled constraints hold under disturbances at the vertices of W, random planning
//! orders, reorderings between steps (Remark 4.3), norm-bound sets (Remark 4.4),
//! terminal polytopes with gains (4.9), and subproblems whose solver fails (the
//! candidates alone carry the team: a fault the simulator injects).

use crate::common;

use dmpc_runtime::closed_loop::simulate_team;
use dmpc_runtime::sim::{lockstep_settings, simulate, Action, Fault, Outcome, Schedule, SimConfig};
use mpc::dmpc::{Method, TeamDesign, TeamRun, TeamSimConfig, TeamSpec};
use mpc::sets::SampleMode;
use mpc::solver::SolverSettings;
use mpc::team_kind::masses::{MassTeam, TrueMasses};
use mpc::tightening::TighteningMethod;
use nalgebra::DVector;
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};

fn config(method: Method, x0: &[DVector<f64>], steps: usize, mode: SampleMode) -> TeamSimConfig {
    TeamSimConfig {
        method,
        x0: x0.to_vec(),
        steps,
        mode,
        settings: SolverSettings::default(),
        reorder: Vec::new(),
    }
}

/// Largest |y_i| of the true summed outputs (4.4) over all rows, and over the coupled
/// rows (those after each subsystem's own 2: the pair separations).
fn outputs(spec: &TeamSpec, states: &[Vec<Vec<f64>>], controls: &[Vec<Vec<f64>>]) -> (f64, f64) {
    let np = spec.subsystems.len();
    let (mut all, mut coupled) = (0.0_f64, 0.0_f64);
    for (xs, us) in states.iter().zip(controls) {
        let mut y = DVector::zeros(spec.constraints.polytope.dim());
        for (p, s) in spec.subsystems.iter().enumerate() {
            let (x, u) = (
                DVector::from_column_slice(&xs[p]),
                DVector::from_column_slice(&us[p]),
            );
            y += s.system.output(&x, &u);
        }
        all = all.max(y.amax());
        if y.len() > 2 * np {
            coupled = coupled.max(y.rows(2 * np, y.len() - 2 * np).amax());
        }
    }
    (all, coupled)
}

/// A decentralized run and its largest outputs, checked against Theorem 4.1: no
/// infeasible subproblem, no true violation, every output within its bound (1).
fn decentralized(team: &TeamDesign, cfg: &TeamSimConfig, seed: u64, what: &str) -> (TeamRun, f64) {
    let r = simulate_team(team, cfg, seed).unwrap();
    assert_eq!(r.infeasible_at, None, "{what}");
    assert_eq!(r.true_violations, 0, "{what}");
    assert_eq!(r.states.len(), cfg.steps, "{what}: the run ended early");
    let (all, coupled) = outputs(&team.spec, &r.states, &r.controls);
    assert!(all <= 1.0 + 1e-6, "{what}: an output reached {all}");
    (r, coupled)
}

fn two_masses_x0() -> Vec<DVector<f64>> {
    vec![
        DVector::from_vec(vec![0.1, 0.0]),
        DVector::from_vec(vec![-0.1, 0.0]),
    ]
}

/// Section 4.5's two masses, 80 steps, uniform and vertex disturbances: no subproblem
/// needs its candidate, the coupled constraint holds and is actually exercised (the
/// separation reaches more than 90 % of its bound). Table 4.1's ordering of the three
/// methods is `team_methods`'s test.
#[test]
fn two_masses_keep_theorem_4_1_at_the_vertices_of_w() {
    let team = TeamDesign::new(&common::masses(2, 0.2), &[0, 1]).unwrap();
    let mut reached = 0.0_f64;
    for seed in 0..4 {
        for mode in [SampleMode::Uniform, SampleMode::Vertices] {
            let cfg = config(Method::Decentralized, &two_masses_x0(), 80, mode);
            let (r, coupled) = decentralized(&team, &cfg, seed, &format!("seed {seed} {mode:?}"));
            assert_eq!(r.fallbacks, 0, "seed {seed} {mode:?}");
            reached = reached.max(coupled);
        }
    }
    assert!(reached > 0.9, "max |pos1 − pos2| / 0.3 = {reached}");
}

/// Random teams of 2 to 4 masses in random planning orders, vertex disturbances.
#[test]
fn random_teams_and_orders_stay_feasible() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(99);
    for trial in 0..6 {
        let p = rng.gen_range(2..=4);
        let mut order: Vec<usize> = (0..p).collect();
        order.shuffle(&mut rng);
        let team = TeamDesign::new(&common::masses(p, 0.05), &order).unwrap();
        let x0: Vec<DVector<f64>> = (0..p)
            .map(|i| DVector::from_vec(vec![0.05 * i as f64 - 0.05, 0.0]))
            .collect();
        let cfg = config(Method::Decentralized, &x0, 40, SampleMode::Vertices);
        decentralized(
            &team,
            &cfg,
            trial,
            &format!("trial {trial}: P = {p}, order {order:?}"),
        );
    }
}

/// Remark 4.3: the planning order may change between steps (here every third step, to
/// a random permutation); feasibility is kept and no subproblem needs its candidate.
#[test]
fn reordering_between_steps_keeps_feasibility() {
    let team = TeamDesign::new(&common::masses(3, 0.1), &[0, 1, 2]).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(31);
    let x0: Vec<DVector<f64>> = (0..3)
        .map(|i| DVector::from_vec(vec![0.1 * i as f64 - 0.1, 0.0]))
        .collect();
    let mut cfg = config(Method::Decentralized, &x0, 60, SampleMode::Vertices);
    let mut order = vec![0, 1, 2];
    for k in (3..60).step_by(3) {
        order.shuffle(&mut rng);
        cfg.reorder.push((k, order.clone()));
    }
    let (r, _) = decentralized(&team, &cfg, 31, "reordered every third step");
    assert_eq!(r.fallbacks, 0);
    // the reorders acted: the same disturbances in the fixed order give another run
    let fixed = config(Method::Decentralized, &x0, 60, SampleMode::Vertices);
    let (f, _) = decentralized(&team, &fixed, 31, "fixed order");
    assert_ne!(r.controls, f.controls, "the reorders changed nothing");
}

/// Remark 4.4: norm-bound set approximations keep Algorithm 4.1 feasible.
#[test]
fn norm_bound_sets_keep_feasibility() {
    let mut spec = common::masses(2, 0.2);
    spec.tightening = TighteningMethod::NormBound;
    let team = TeamDesign::new(&spec, &[0, 1]).unwrap();
    let cfg = config(
        Method::Decentralized,
        &two_masses_x0(),
        60,
        SampleMode::Vertices,
    );
    decentralized(&team, &cfg, 3, "norm-bound sets");
}

/// Terminal polytopes with gains (4.9): Algorithm 4.1 and centralized MPC both keep the
/// constraints of the scalar pair from a start near the bounds.
#[test]
fn terminal_polytopes_with_gains_keep_feasibility() {
    let team = TeamDesign::new(&common::scalar_pair(0.25, -0.25), &[1, 0]).unwrap();
    let x0 = vec![
        DVector::from_element(1, 0.5),
        DVector::from_element(1, -0.4),
    ];
    for (seed, mode) in [
        (1, SampleMode::Vertices),
        (2, SampleMode::Uniform),
        (3, SampleMode::Vertices),
    ] {
        let cfg = config(Method::Decentralized, &x0, 60, mode);
        let (r, _) = decentralized(&team, &cfg, seed, &format!("seed {seed}"));
        assert_eq!(r.fallbacks, 0, "seed {seed}");
        let c = simulate_team(&team, &config(Method::Centralized, &x0, 60, mode), seed).unwrap();
        assert_eq!(
            (c.infeasible_at, c.true_violations),
            (None, 0),
            "seed {seed}"
        );
        assert!(outputs(&team.spec, &c.states, &c.controls).0 <= 1.0 + 1e-6);
    }
}

/// The masses team `team` from `x0` under `faults` for `steps` steps.
fn faulted(
    team: &TeamDesign,
    x0: &[DVector<f64>],
    mode: SampleMode,
    steps: usize,
    seed: u64,
    faults: Vec<Fault>,
) -> Outcome {
    let kind =
        MassTeam::from_design(team.clone(), Vec::new(), None, SolverSettings::default()).unwrap();
    let np = team.num_subsystems();
    let world = TrueMasses::new(&team.spec, x0, vec![None; np], None, mode).unwrap();
    let run = lockstep_settings(steps, seed);
    let schedule = Schedule {
        seed,
        faults,
        ..Schedule::default()
    };
    simulate(&kind, &world, &run, &SimConfig::default(), &schedule)
}

/// A solver failure of every subsystem at `step`.
fn all_fail(np: usize, step: u64) -> Vec<Fault> {
    (0..np)
        .map(|p| Fault {
            step,
            after_ms: 0.0,
            action: Action::SolverFails {
                subsystem: p,
                steps: 1,
            },
        })
        .collect()
}

/// Theorem 4.1's recursion alone: no subproblem's solver ever succeeds after the initial
/// plans, every subsystem applies its candidate (shifted plan + K L w) at every step,
/// and the true coupled constraints still hold under vertex disturbances.
#[test]
fn failing_subproblems_fall_back_on_candidates() {
    let team = TeamDesign::new(&common::masses(2, 0.2), &[1, 0]).unwrap();
    let steps = 50;
    let faults = (1..steps as u64).flat_map(|k| all_fail(2, k)).collect();
    let o = faulted(
        &team,
        &two_masses_x0(),
        SampleMode::Vertices,
        steps,
        8,
        faults,
    );
    assert!(o.completed(), "{:?} {:?}", o.failures, o.hung);
    assert_eq!(o.infeasible_at, None);
    assert_eq!(o.violations, 0);
    assert_eq!(o.solver_failures, 2 * (steps - 1));
    assert_eq!(o.fallbacks, 2 * (steps - 1));
    assert_eq!(
        o.stand_ins, 0,
        "an injected failure is the agent's own fallback"
    );
    assert!(outputs(&team.spec, &o.states, &o.controls).0 <= 1.0 + 1e-6);
}

/// Theorem 4.1 for P = 2 … 5 (all pairs coupled): random small initial states, random
/// planning orders, uniform and vertex disturbances, and every subproblem's solver
/// failing at random steps (30 %).
fn theorem_4_1_with_random_failures(sizes: std::ops::RangeInclusive<usize>, seed: u64) {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    for p in sizes {
        let mut order: Vec<usize> = (0..p).collect();
        order.shuffle(&mut rng);
        let team = TeamDesign::new(&common::masses(p, 0.05), &order).unwrap();
        let mode = if p % 2 == 0 {
            SampleMode::Vertices
        } else {
            SampleMode::Uniform
        };
        let x0: Vec<DVector<f64>> = (0..p)
            .map(|_| {
                DVector::from_vec(vec![rng.gen_range(-0.05..0.05), rng.gen_range(-0.02..0.02)])
            })
            .collect();
        let failing: Vec<u64> = (1..30).filter(|_| rng.gen_bool(0.3)).collect();
        let faults = failing.iter().flat_map(|&k| all_fail(p, k)).collect();
        let o = faulted(&team, &x0, mode, 30, rng.gen(), faults);
        assert!(o.completed(), "P = {p}: {:?} {:?}", o.failures, o.hung);
        assert_eq!(o.infeasible_at, None, "P = {p}");
        assert_eq!(o.violations, 0, "P = {p}");
        assert_eq!(o.solver_failures, failing.len() * p, "P = {p}");
        assert_eq!(
            o.fallbacks,
            failing.len() * p,
            "P = {p}: a fallback without a failure"
        );
        let (all, _) = outputs(&team.spec, &o.states, &o.controls);
        assert!(all <= 1.0 + 1e-6, "P = {p}: {all}");
    }
}

#[test]
fn theorem_4_1_for_teams_of_two_to_five_with_random_failures() {
    theorem_4_1_with_random_failures(2..=5, 4242);
}

/// The same for P = 6 … 8 (4 s on the simulator; the library's in-process loop it
/// replaced took a minute, rebuilding every subproblem at each change of solver).
#[test]
fn theorem_4_1_for_teams_of_six_to_eight_with_random_failures() {
    theorem_4_1_with_random_failures(6..=8, 4243);
}
