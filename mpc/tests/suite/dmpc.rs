//! Decentralized MPC (Algorithm 4.1) on the Section 4.5 two-mass problem and random
//! teams: Theorem 4.1 (every subproblem feasible, coupled constraints hold) and the
//! ordering centralized ≤ decentralized in control energy (Table 4.1).

use crate::common;

use mpc::controller::{ControllerOptions, RobustMpc};
use mpc::cost::StageCost;
use mpc::dmpc::{Dmpc, SubsystemSpec, TeamDesign, TeamSpec};
use mpc::error::{TerminalCheck, TightenedSet};
use mpc::policy::PolicySpec;
use mpc::sets::{ConvexSet, HPolytope, SampleMode, SetSampler};
use mpc::solver::SolverSettings;
use mpc::system::LinearSystem;
use mpc::terminal::TerminalSpec;
use mpc::tightening::{OutputConstraints, TighteningMethod};
use mpc::MpcError;
use nalgebra::{DMatrix, DVector};
use rand::SeedableRng;

fn masses(p: usize, kick: f64) -> TeamSpec {
    common::masses(p, kick)
}

/// The literal reading of Section 4.5's "disturbance force of up to 0.2" (a force
/// through B, held over the step) tightens the separation row by more than its bound:
/// the design must be refused with a clear error, not run on empty sets.
#[test]
fn literal_force_reading_of_section_4_5_is_refused() {
    let spec = mpc::dmpc::point_masses(&mpc::dmpc::MassesParams {
        count: 2,
        position_bound: 1.0,
        input_bound: 1.0,
        separation: 0.3,
        kick: 0.0,
        force: 0.2,
        horizon: 10,
        pairs: mpc::dmpc::PairCoupling::Outputs,
    })
    .unwrap();
    match TeamDesign::new(&spec, &[0, 1]) {
        Err(MpcError::TightenedSetEmpty(TightenedSet::Team { .. })) => {}
        Err(e) => panic!("expected an empty tightened set Y_k(j) of (4.7), got {e:?}"),
        Ok(_) => panic!("a design with empty tightened sets was accepted"),
    }
}

struct Run {
    energy: f64,
    /// Largest |y_i| over the pairwise separation rows (fraction of the 0.3 bound).
    max_coupled: f64,
    /// Largest |y_i| over all rows.
    max_output: f64,
    fallbacks: usize,
    infeasible: usize,
}

#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Method {
    Centralized,
    Decentralized,
    /// Each mass alone with |pos| ≤ 0.15, which implies |pos_a − pos_b| ≤ 0.3 (§4.5).
    Decoupled,
}

/// One mass on its own: outputs (pos, u), |pos| ≤ 0.15, |u| ≤ 1.
fn decoupled_design(
    s: &SubsystemSpec,
    horizon: usize,
) -> std::sync::Arc<mpc::design::RobustDesign> {
    let sys = LinearSystem::new(
        s.system.a.clone(),
        s.system.b.clone(),
        DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, 0.0]),
        DMatrix::from_row_slice(2, 1, &[0.0, 1.0]),
    )
    .unwrap();
    let spec = mpc::design::DesignSpec {
        system: sys,
        disturbance: s.disturbance.clone(),
        constraints: OutputConstraints::polytopic(
            HPolytope::symmetric_box(&DVector::from_vec(vec![0.15, 1.0])).unwrap(),
        ),
        horizon,
        policy: PolicySpec::Nilpotent,
        terminal: TerminalSpec::Origin,
        tightening: TighteningMethod::Exact,
        robust: true,
    };
    std::sync::Arc::new(mpc::design::RobustDesign::new(&spec).unwrap())
}

/// Closed loop with the given method on the true plant; disturbances from `seed`, drawn
/// in the same order for every method, so all see the same sequence.
fn run(
    team: &TeamDesign,
    x0: &[DVector<f64>],
    steps: usize,
    seed: u64,
    mode: SampleMode,
    method: Method,
) -> Run {
    let centralized = method == Method::Centralized;
    let np = team.num_subsystems();
    let samplers: Vec<SetSampler> = team
        .spec
        .subsystems
        .iter()
        .map(|s| SetSampler::new(&s.disturbance, mode).unwrap())
        .collect();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut xs = x0.to_vec();
    let mut out = Run {
        energy: 0.0,
        max_coupled: 0.0,
        max_output: 0.0,
        fallbacks: 0,
        infeasible: 0,
    };
    let mut dmpc = (method == Method::Decentralized)
        .then(|| Dmpc::start(team.clone(), &xs, SolverSettings::default()).unwrap());
    let mut alone: Vec<RobustMpc> = if method == Method::Decoupled {
        team.spec
            .subsystems
            .iter()
            .map(|s| {
                RobustMpc::new(
                    decoupled_design(s, team.spec.horizon),
                    s.cost.clone(),
                    ControllerOptions::default(),
                )
                .unwrap()
            })
            .collect()
    } else {
        Vec::new()
    };
    let mut central = centralized.then(|| {
        RobustMpc::new(
            team.centralized.clone(),
            team.centralized_cost.clone(),
            ControllerOptions::default(),
        )
        .unwrap()
    });
    for k in 0..steps {
        let us: Vec<DVector<f64>> = if let Some(d) = dmpc.as_mut() {
            if k > 0 {
                let r = d.step(&xs).unwrap();
                out.fallbacks += r.subsystems.iter().filter(|s| s.fallback).count();
                out.infeasible += r.subsystems.iter().filter(|s| !s.feasible).count();
            }
            d.controls()
        } else if method == Method::Decoupled {
            alone
                .iter_mut()
                .zip(&xs)
                .map(|(c, x)| {
                    c.step(x)
                        .unwrap()
                        .control
                        .expect("decoupled robust MPC stays feasible")
                })
                .collect()
        } else {
            let c = central.as_mut().unwrap();
            let r = c.step(&TeamDesign::stack(&xs)).unwrap();
            let u = r.control.expect("centralized robust MPC stays feasible");
            (0..np)
                .map(|p| team.split(&u, &team.input_offsets, p))
                .collect()
        };
        // true summed outputs (4.4)
        let mut y = DVector::zeros(team.spec.constraints.polytope.dim());
        for p in 0..np {
            y += team.spec.subsystems[p].system.output(&xs[p], &us[p]);
        }
        out.max_output = out.max_output.max(y.amax());
        out.max_coupled = out.max_coupled.max(y.rows(2 * np, y.len() - 2 * np).amax());
        for p in 0..np {
            out.energy += us[p].norm_squared();
            xs[p] =
                team.spec.subsystems[p].system.step(&xs[p], &us[p]) + samplers[p].sample(&mut rng);
        }
    }
    if let Some(d) = &dmpc {
        assert_eq!(
            d.centralized_solves(),
            1,
            "Algorithm 4.1 solved P_C after the start"
        );
    }
    out
}

#[test]
fn two_masses_theorem_4_1_and_table_4_1_ordering() {
    let team = TeamDesign::new(&masses(2, 0.2), &[0, 1]).unwrap();
    let x0 = vec![
        DVector::from_vec(vec![0.1, 0.0]),
        DVector::from_vec(vec![-0.1, 0.0]),
    ];
    let (mut dec, mut cen, mut unc, mut coupled) = (0.0, 0.0, 0.0, 0.0_f64);
    for seed in 0..4 {
        for mode in [SampleMode::Uniform, SampleMode::Vertices] {
            let d = run(&team, &x0, 80, seed, mode, Method::Decentralized);
            assert_eq!(d.infeasible, 0, "seed {seed}");
            assert_eq!(d.fallbacks, 0, "seed {seed}");
            assert!(
                d.max_output <= 1.0 + 1e-6,
                "seed {seed}: an output reached {}",
                d.max_output
            );
            let c = run(&team, &x0, 80, seed, mode, Method::Centralized);
            let u = run(&team, &x0, 80, seed, mode, Method::Decoupled);
            assert!(u.max_output <= 1.0 + 1e-6);
            assert!(c.max_output <= 1.0 + 1e-6);
            coupled = coupled.max(d.max_coupled);
            if mode == SampleMode::Uniform {
                dec += d.energy;
                cen += c.energy;
                unc += u.energy;
            }
        }
    }
    eprintln!("control energy over 4 runs: centralized {cen:.3}, decentralized {dec:.3}, decoupled {unc:.3}; max |pos1 − pos2| / 0.3 = {coupled:.4}");
    // the coupling constraint is actually exercised
    assert!(coupled > 0.9, "{coupled}");
    assert!(
        cen <= dec * (1.0 + 1e-6),
        "centralized {cen} > decentralized {dec}"
    );
}

#[test]
fn the_literal_force_reading_is_refused() {
    // force through B: the separation row loses 2 × 0.667 of its bound (see masses())
    let mut spec = masses(2, 0.2);
    for s in &mut spec.subsystems {
        s.disturbance = ConvexSet::image(
            s.system.b.clone(),
            ConvexSet::symmetric_box(DVector::from_vec(vec![0.2])),
        )
        .unwrap();
    }
    match TeamDesign::new(&spec, &[0, 1]) {
        Err(MpcError::TightenedSetEmpty(TightenedSet::Team { .. })) => {}
        other => panic!("expected an empty-set error, got {:?}", other.map(|_| ())),
    }
}

#[test]
fn random_teams_and_orders_stay_feasible() {
    use rand::seq::SliceRandom;
    use rand::Rng;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(99);
    for trial in 0..6 {
        let p = rng.gen_range(2..=4);
        let mut order: Vec<usize> = (0..p).collect();
        order.shuffle(&mut rng);
        let team = TeamDesign::new(&masses(p, 0.05), &order).unwrap();
        let x0: Vec<DVector<f64>> = (0..p)
            .map(|i| DVector::from_vec(vec![0.05 * i as f64 - 0.05, 0.0]))
            .collect();
        let r = run(
            &team,
            &x0,
            40,
            trial,
            SampleMode::Vertices,
            Method::Decentralized,
        );
        assert_eq!(r.infeasible, 0, "trial {trial}: P = {p}, order {order:?}");
        assert!(
            r.max_output <= 1.0 + 1e-6,
            "trial {trial}: {}",
            r.max_output
        );
    }
}

/// Remark 4.3: the planning order may change between steps; feasibility is kept after
/// arbitrary reorderings.
#[test]
fn reordering_between_steps_keeps_feasibility() {
    use rand::seq::SliceRandom;
    let spec = masses(3, 0.1);
    let team = TeamDesign::new(&spec, &[0, 1, 2]).unwrap();
    let samplers: Vec<SetSampler> = spec
        .subsystems
        .iter()
        .map(|s| SetSampler::new(&s.disturbance, SampleMode::Vertices).unwrap())
        .collect();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(31);
    let mut xs: Vec<DVector<f64>> = (0..3)
        .map(|i| DVector::from_vec(vec![0.1 * i as f64 - 0.1, 0.0]))
        .collect();
    let mut d = Dmpc::start(team, &xs, SolverSettings::default()).unwrap();
    let mut order = vec![0, 1, 2];
    for k in 0..60 {
        if k > 0 {
            if k % 3 == 0 {
                order.shuffle(&mut rng);
                d.set_order(&order, SolverSettings::default()).unwrap();
            }
            let r = d.step(&xs).unwrap();
            assert!(
                r.feasible() && r.subsystems.iter().all(|s| !s.fallback),
                "step {k}, order {order:?}"
            );
        }
        let us = d.controls();
        let mut y = DVector::zeros(spec.constraints.polytope.dim());
        for p in 0..3 {
            y += spec.subsystems[p].system.output(&xs[p], &us[p]);
            xs[p] = spec.subsystems[p].system.step(&xs[p], &us[p]) + samplers[p].sample(&mut rng);
        }
        assert!(y.amax() <= 1.0 + 1e-6, "step {k}: {}", y.amax());
    }
}

/// Anytime fallback across the team: with one interior-point iteration allowed every
/// subproblem fails, every subsystem applies its candidate (shifted plan + K L w), and
/// the coupled constraints still hold — the recursion of Theorem 4.1 alone.
#[test]
fn failing_subproblems_fall_back_on_candidates() {
    let spec = masses(2, 0.2);
    let team = TeamDesign::new(&spec, &[1, 0]).unwrap();
    let samplers: Vec<SetSampler> = spec
        .subsystems
        .iter()
        .map(|s| SetSampler::new(&s.disturbance, SampleMode::Vertices).unwrap())
        .collect();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(8);
    let mut xs = vec![
        DVector::from_vec(vec![0.1, 0.0]),
        DVector::from_vec(vec![-0.1, 0.0]),
    ];
    let mut d = Dmpc::start(team, &xs, SolverSettings::default()).unwrap();
    // rebuild the subproblems with a solver that cannot finish
    d.set_order(
        &[1, 0],
        SolverSettings {
            max_iter: 1,
            active_set_max_iter: 0,
            ..Default::default()
        },
    )
    .unwrap();
    for k in 0..50 {
        if k > 0 {
            let r = d.step(&xs).unwrap();
            assert!(r.feasible(), "step {k}");
            assert!(
                r.subsystems
                    .iter()
                    .all(|s| s.fallback && s.status == mpc::solver::SolveStatus::MaxIterations),
                "step {k}"
            );
        }
        let us = d.controls();
        let mut y = DVector::zeros(spec.constraints.polytope.dim());
        for p in 0..2 {
            y += spec.subsystems[p].system.output(&xs[p], &us[p]);
            xs[p] = spec.subsystems[p].system.step(&xs[p], &us[p]) + samplers[p].sample(&mut rng);
        }
        assert!(y.amax() <= 1.0 + 1e-6, "step {k}: {}", y.amax());
    }
}

/// Remark 4.2 on the §4.5 matrices: only the separation row is exchanged.
#[test]
fn two_mass_communication() {
    let team = TeamDesign::new(&masses(2, 0.2), &[0, 1]).unwrap();
    let c = team.communication().unwrap();
    assert_eq!(c.shared, vec![vec![4], vec![4]]);
    assert_eq!(c.relevant, vec![vec![0, 1, 4], vec![2, 3, 4]]);
}

/// Remark 4.4: norm-bound set approximations are conservative (offsets no larger than
/// exact) and keep Algorithm 4.1 feasible.
#[test]
fn norm_bound_sets_are_conservative_and_feasible() {
    let exact = TeamDesign::new(&masses(2, 0.2), &[0, 1]).unwrap();
    let mut spec = masses(2, 0.2);
    spec.tightening = TighteningMethod::NormBound;
    let approx = TeamDesign::new(&spec, &[0, 1]).unwrap();
    for p in 0..2 {
        for j in 0..=10 {
            let (a, e) = (
                &approx.subproblem(p).outputs.offsets[j],
                &exact.subproblem(p).outputs.offsets[j],
            );
            assert!(a.iter().zip(e.iter()).all(|(x, y)| x <= &(y + 1e-12)));
        }
    }
    let x0 = vec![
        DVector::from_vec(vec![0.1, 0.0]),
        DVector::from_vec(vec![-0.1, 0.0]),
    ];
    let r = run(
        &approx,
        &x0,
        60,
        3,
        SampleMode::Vertices,
        Method::Decentralized,
    );
    assert_eq!(r.infeasible, 0);
    assert!(r.max_output <= 1.0 + 1e-6);
}

/// Theorem 4.1 for P = 2 … 8 (all pairs coupled), random small initial states, random
/// planning orders, uniform and vertex disturbances, and subproblem failures at random
/// steps (the subproblems are rebuilt with a one-iteration solver on those steps).
fn theorem_4_1_with_random_failures(sizes: std::ops::RangeInclusive<usize>, seed: u64) {
    use rand::seq::SliceRandom;
    use rand::Rng;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    for p in sizes {
        let spec = masses(p, 0.05);
        let mut order: Vec<usize> = (0..p).collect();
        order.shuffle(&mut rng);
        let team = TeamDesign::new(&spec, &order).unwrap();
        let mode = if p % 2 == 0 {
            SampleMode::Vertices
        } else {
            SampleMode::Uniform
        };
        let samplers: Vec<SetSampler> = spec
            .subsystems
            .iter()
            .map(|s| SetSampler::new(&s.disturbance, mode).unwrap())
            .collect();
        let mut xs: Vec<DVector<f64>> = (0..p)
            .map(|_| {
                DVector::from_vec(vec![rng.gen_range(-0.05..0.05), rng.gen_range(-0.02..0.02)])
            })
            .collect();
        let mut d = Dmpc::start(team, &xs, SolverSettings::default()).unwrap();
        let failing = SolverSettings {
            max_iter: 1,
            active_set_max_iter: 0,
            ..Default::default()
        };
        let (mut failed_steps, mut fallbacks, mut failing_now) = (0, 0, false);
        for k in 0..30 {
            if k > 0 {
                let fail = rng.gen_bool(0.3);
                if fail != failing_now {
                    d.set_order(
                        &order,
                        if fail {
                            failing
                        } else {
                            SolverSettings::default()
                        },
                    )
                    .unwrap();
                    failing_now = fail;
                }
                let r = d.step(&xs).unwrap();
                assert!(r.feasible(), "P = {p}, step {k}");
                if fail {
                    failed_steps += 1;
                    assert!(
                        r.subsystems.iter().all(|s| s.fallback),
                        "P = {p}, step {k}: a failed subproblem did not fall back"
                    );
                }
                fallbacks += r.subsystems.iter().filter(|s| s.fallback).count();
            }
            let us = d.controls();
            let mut y = DVector::zeros(spec.constraints.polytope.dim());
            for q in 0..p {
                y += spec.subsystems[q].system.output(&xs[q], &us[q]);
                xs[q] =
                    spec.subsystems[q].system.step(&xs[q], &us[q]) + samplers[q].sample(&mut rng);
            }
            assert!(y.amax() <= 1.0 + 1e-6, "P = {p}, step {k}: {}", y.amax());
        }
        assert_eq!(fallbacks, failed_steps * p, "P = {p}");
    }
}

#[test]
fn theorem_4_1_for_teams_of_two_to_five_with_random_failures() {
    theorem_4_1_with_random_failures(2..=5, 4242);
}

/// The same for P = 6 … 8 (about a minute): `make test-heavy`.
#[test]
#[ignore]
fn theorem_4_1_for_teams_of_six_to_eight_with_random_failures() {
    theorem_4_1_with_random_failures(6..=8, 4243);
}

/// Two stable scalar subsystems x+ = 0.5x + u + w (|w| ≤ 0.1) with |x_p| ≤ 1, |u_p| ≤ 1,
/// |x1 − x2| ≤ 1, candidate K = 0 (so L(N) = 0.5^N ≠ 0), and terminal polytopes
/// R_p = [−r, r] with terminal gain K_f: Q_p = R_p ∼ L(N)W_p (4.9), joint admissibility
/// (4.10b), κ_p in (4.12b) and K_p(N) = K_f in (4.7b).
fn scalar_pair(r: f64, kf: f64) -> TeamSpec {
    let sub = |i: usize| {
        let mut c = DMatrix::zeros(5, 1);
        let mut d = DMatrix::zeros(5, 1);
        c[(2 * i, 0)] = 1.0;
        d[(2 * i + 1, 0)] = 1.0;
        c[(4, 0)] = if i == 0 { 1.0 } else { -1.0 };
        SubsystemSpec {
            system: LinearSystem::new(
                DMatrix::from_element(1, 1, 0.5),
                DMatrix::from_element(1, 1, 1.0),
                c,
                d,
            )
            .unwrap(),
            disturbance: ConvexSet::symmetric_box(DVector::from_element(1, 0.1)),
            policy: PolicySpec::Gains(vec![DMatrix::zeros(1, 1)]),
            terminal: TerminalSpec::Polytope {
                set: HPolytope::symmetric_box(&DVector::from_element(1, r)).unwrap(),
                gain: Some(DMatrix::from_element(1, 1, kf)),
            },
            cost: StageCost::Quadratic {
                q: DMatrix::identity(1, 1),
                r: DMatrix::identity(1, 1),
            },
        }
    };
    TeamSpec {
        subsystems: vec![sub(0), sub(1)],
        constraints: OutputConstraints::polytopic(
            HPolytope::symmetric_box(&DVector::from_element(5, 1.0)).unwrap(),
        ),
        horizon: 4,
        tightening: TighteningMethod::Exact,
    }
}

#[test]
fn terminal_polytopes_with_gains_for_teams() {
    let team = TeamDesign::new(&scalar_pair(0.25, -0.25), &[1, 0]).unwrap();
    // Q_p = R_p ∼ L(4) W_p = [−(0.25 − 0.5⁴·0.1), …]
    let q = &team.subproblem(0).terminal.polytope.q;
    assert!((q[0] - (0.25 - 0.00625)).abs() < 1e-9, "{q}");
    for (seed, mode) in [
        (1, SampleMode::Vertices),
        (2, SampleMode::Uniform),
        (3, SampleMode::Vertices),
    ] {
        let x0 = vec![
            DVector::from_element(1, 0.5),
            DVector::from_element(1, -0.4),
        ];
        let r = run(&team, &x0, 60, seed, mode, Method::Decentralized);
        assert_eq!(r.infeasible, 0, "seed {seed}");
        assert_eq!(r.fallbacks, 0, "seed {seed}");
        assert!(r.max_output <= 1.0 + 1e-6, "seed {seed}: {}", r.max_output);
        let c = run(&team, &x0, 60, seed, mode, Method::Centralized);
        assert!(c.max_output <= 1.0 + 1e-6);
    }
    // R_p too large for the coupled row at step N: |x1 − x2| could reach 1.2 (4.10b)
    match TeamDesign::new(&scalar_pair(0.6, 0.0), &[0, 1]) {
        Err(MpcError::TerminalInadmissible(TerminalCheck::JointRow { .. })) => {}
        other => panic!(
            "expected a joint-admissibility error, got {:?}",
            other.map(|_| ())
        ),
    }
    // an R_p that is not invariant under its gain (4.10a)
    assert!(TeamDesign::new(&scalar_pair(0.25, -3.0), &[0, 1]).is_err());
}

/// (4.10b) covers second-order cones too: the terminal inputs κ_p = K_f x_p of both
/// subsystems reach ‖(u1, u2)‖ = √2 · 0.0625 ≈ 0.088 over R_1 × R_2.
#[test]
fn joint_terminal_check_includes_cones() {
    use mpc::tightening::SocConstraint;
    let with_cone = |radius: f64| {
        let mut s = scalar_pair(0.25, -0.25);
        let mut sel = DMatrix::zeros(2, 5);
        sel[(0, 1)] = 1.0;
        sel[(1, 3)] = 1.0;
        s.constraints.socs.push(SocConstraint {
            selector: sel,
            radius,
        });
        s
    };
    assert!(TeamDesign::new(&with_cone(0.2), &[0, 1]).is_ok());
    match TeamDesign::new(&with_cone(0.05), &[0, 1]) {
        Err(MpcError::TerminalInadmissible(TerminalCheck::JointCone { .. })) => {}
        other => panic!(
            "expected a cone admissibility error, got {:?}",
            other.map(|_| ())
        ),
    }
}
