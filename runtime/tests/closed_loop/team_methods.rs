//! Section 4.5's comparison of the three methods over the same disturbance sequences,
//! Algorithm 4.1 run by the protocol's machines, the other two by the library.

use crate::common;

use dmpc_runtime::closed_loop::monte_carlo_team;
use mpc::dmpc::TeamDesign;
use mpc::sets::SampleMode;
use mpc::solver::SolverSettings;
use nalgebra::DVector;

fn masses(p: usize, kick: f64) -> mpc::dmpc::TeamSpec {
    common::masses(p, kick)
}

/// The library's team simulation: decoupled shares reproduce the thesis's |pos| ≤ 0.15,
/// and the three methods order as in Table 4.1 over the same disturbance sequences.
#[test]
fn team_simulation_methods_and_decoupled_shares() {
    use mpc::dmpc::{decoupled_design, Method as M};
    let spec = masses(2, 0.2);
    let d = decoupled_design(&spec, 0).unwrap();
    // separation row (pos1 − pos2)/0.3 ≤ 1 shared by both: each gets 0.5, i.e. |pos| ≤ 0.15
    assert!(
        (d.constraints.polytope.q[4] - 0.5).abs() < 1e-12
            && (d.constraints.polytope.q[0] - 1.0).abs() < 1e-12
    );
    let team = TeamDesign::new(&spec, &[0, 1]).unwrap();
    let x0 = vec![
        DVector::from_vec(vec![0.1, 0.0]),
        DVector::from_vec(vec![-0.1, 0.0]),
    ];
    let energy = |m: M| {
        let cfg = mpc::dmpc::TeamSimConfig {
            method: m,
            x0: x0.clone(),
            steps: 80,
            mode: SampleMode::Uniform,
            settings: SolverSettings::default(),
            reorder: Vec::new(),
        };
        let runs = monte_carlo_team(&team, &cfg, 4, 7).unwrap();
        for r in &runs {
            assert_eq!(r.infeasible_at, None, "{m:?}");
            assert_eq!(r.true_violations, 0, "{m:?}");
            assert!(r.max_coupled <= 1.0 + 1e-6, "{m:?}: {}", r.max_coupled);
        }
        if m == M::Decentralized {
            assert!(runs.iter().all(|r| r.fallbacks == 0));
        }
        runs.iter()
            .map(|r| r.control_energy.iter().sum::<f64>())
            .sum::<f64>()
            / runs.len() as f64
    };
    let (c, d, u) = (
        energy(M::Centralized),
        energy(M::Decentralized),
        energy(M::Decoupled),
    );
    eprintln!("mean control energy: centralized {c:.3}, decentralized {d:.3}, decoupled {u:.3}");
    assert!(c <= d * (1.0 + 1e-6) && d < u);
}

/// The two forms of the separation constraints ([`mpc::dmpc::PairCoupling`]) are the
/// same problem: the same tightened bound on every pair (in the units of each form), the
/// same closed loop under the same disturbances (to the solver tolerance), and in the row form each mass
/// publishes one output row where Section 4.5's form publishes P − 1.
#[test]
fn pair_rows_and_pair_outputs_are_the_same_team() {
    use mpc::dmpc::{Method as M, PairCoupling};
    let p = 4;
    let spec_of = |pairs| common::masses_with(p, 0.2, pairs);
    let (outputs, rows) = (spec_of(PairCoupling::Outputs), spec_of(PairCoupling::Rows));
    assert_eq!(outputs.constraints.polytope.dim(), 2 * p + p * (p - 1) / 2);
    assert_eq!(rows.constraints.polytope.dim(), 2 * p);
    let order: Vec<usize> = (0..p).collect();
    let (to, tr) = (
        TeamDesign::new(&outputs, &order).unwrap(),
        TeamDesign::new(&rows, &order).unwrap(),
    );
    // pair k = (a, b): row 2p + k of the box [I; −I] (units of 0.3) against row 4p + 2k
    // of the row form (units of position_bound = 1): q_rows = 0.3 · q_outputs, for every
    // position in the order and every j
    for (so, sr) in (0..p).map(|q| (to.subproblem(q), tr.subproblem(q))) {
        for j in 0..=10 {
            for k in 0..p * (p - 1) / 2 {
                let qo = so.outputs.offsets[j][2 * p + k];
                let qr = sr.outputs.offsets[j][4 * p + 2 * k];
                assert!(
                    (0.3 * qo - qr).abs() < 1e-12,
                    "j {j}, pair {k}: {qo} vs {qr}"
                );
            }
        }
    }
    let ex = tr.exchange().unwrap();
    assert!(
        ex.publish
            .iter()
            .enumerate()
            .all(|(q, r)| r == &vec![2 * q]),
        "{:?}",
        ex.publish
    );
    assert!(to
        .exchange()
        .unwrap()
        .publish
        .iter()
        .all(|r| r.len() == p - 1));
    let x0: Vec<DVector<f64>> = (0..p)
        .map(|i| DVector::from_vec(vec![0.1 * (i as f64 - 1.5), 0.0]))
        .collect();
    let cfg = mpc::dmpc::TeamSimConfig {
        method: M::Decentralized,
        x0,
        steps: 30,
        mode: SampleMode::Uniform,
        settings: SolverSettings::default(),
        reorder: Vec::new(),
    };
    let (ro, rr) = (
        monte_carlo_team(&to, &cfg, 2, 11).unwrap(),
        monte_carlo_team(&tr, &cfg, 2, 11).unwrap(),
    );
    for (a, b) in ro.iter().zip(&rr) {
        assert_eq!((a.infeasible_at, b.infeasible_at), (None, None));
        assert_eq!((a.true_violations, b.true_violations), (0, 0));
        // the first step solves the same QP up to the interior-point tolerance (measured
        // 3e-8); later steps feed each mass's plan to the others, which carries such
        // differences along (measured up to 4e-4), so the runs are compared by energy
        for (ua, ub) in a.controls[0].iter().zip(&b.controls[0]) {
            assert!((ua[0] - ub[0]).abs() < 1e-6, "{ua:?} vs {ub:?}");
        }
        let energy = |r: &mpc::dmpc::TeamRun| r.control_energy.iter().sum::<f64>();
        let (ea, eb) = (energy(a), energy(b));
        assert!((ea - eb).abs() <= 1e-3 * ea, "{ea} vs {eb}");
    }
}
