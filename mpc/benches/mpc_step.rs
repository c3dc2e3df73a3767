//! One robust MPC step (Algorithm 2.1) for the Section 2.5.1 and Section 2.5.2 problems:
//! offline setup and per-step solve measured separately; the same QP solved by the dense
//! active-set solver, clarabel and warm-started OSQP 0.6 in the same run; and the size at
//! which the active-set solver stops being the faster one (`crossover_2_5_1`).
//!
//! States are taken from a recorded closed-loop trajectory so that every iteration
//! solves a realistic, different problem (as the controller does).

#[path = "../tests/suite/common.rs"]
mod common;

use criterion::{black_box, criterion_group, criterion_main, BenchmarkId, Criterion};
use mpc::controller::{ControllerOptions, RobustMpc};
use mpc::cost::StageCost;
use mpc::design::RobustDesign;
use mpc::problem::{Formulation, MpcProblem};
use mpc::sets::{SampleMode, SetSampler};
use mpc::simulate::{simulate_run, SimConfig};
use mpc::solver::{Cone, SolverKind, SolverSettings};
use mpc::terminal::TerminalSpec;
use nalgebra::DVector;
use rand::SeedableRng;
use std::sync::Arc;

/// States visited by the robust controller in one closed-loop run.
fn trajectory(design: &Arc<RobustDesign>, cost: &StageCost, steps: usize) -> Vec<DVector<f64>> {
    let sampler = SetSampler::new(&design.disturbance, SampleMode::Uniform).unwrap();
    let cfg = SimConfig {
        x0: DVector::zeros(design.system.nx()),
        steps,
        mode: SampleMode::Uniform,
        options: ControllerOptions::default(),
    };
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let run = simulate_run(design, cost, &cfg, &sampler, &mut rng).unwrap();
    assert!(run.infeasible_at.is_none());
    run.steps
        .iter()
        .map(|s| DVector::from_vec(s.x.clone()))
        .collect()
}

/// The condensed QP as an OSQP problem `l ≤ A x ≤ u` (equalities: l = u = b;
/// inequalities: u = b, l = −∞). Only the right-hand side and q change per step.
struct OsqpStep {
    problem: osqp::Problem,
    lower: Vec<f64>,
    upper: Vec<f64>,
    q: Vec<f64>,
    zero_rows: usize,
}

impl OsqpStep {
    fn new(mpc: &MpcProblem, eps: f64) -> Self {
        let c = &mpc.conic;
        assert!(
            c.cones.iter().all(|k| !matches!(k, Cone::SecondOrder(_))),
            "OSQP has no second-order cones"
        );
        let zero_rows = c
            .cones
            .iter()
            .map(|k| if let Cone::Zero(n) = k { *n } else { 0 })
            .sum();
        let (pc, pr, pv) = c.p.csc_parts(true);
        let (ac, ar, av) = c.a.csc_parts(false);
        let p = osqp::CscMatrix {
            nrows: c.num_vars(),
            ncols: c.num_vars(),
            indptr: pc.into(),
            indices: pr.into(),
            data: pv.into(),
        };
        let a = osqp::CscMatrix {
            nrows: c.num_rows(),
            ncols: c.num_vars(),
            indptr: ac.into(),
            indices: ar.into(),
            data: av.into(),
        };
        let mut lower = vec![-f64::INFINITY; c.num_rows()];
        lower[..zero_rows].copy_from_slice(&c.b[..zero_rows]);
        let settings = osqp::Settings::default()
            .verbose(false)
            .warm_start(true)
            .polish(true)
            .eps_abs(eps)
            .eps_rel(eps)
            .max_iter(20_000);
        let problem =
            osqp::Problem::new(&p, &c.q, &a, &lower, &c.b, &settings).expect("osqp setup");
        Self {
            problem,
            lower,
            upper: c.b.clone(),
            q: c.q.clone(),
            zero_rows,
        }
    }

    fn solve(&mut self, mpc: &MpcProblem, x: &DVector<f64>) -> f64 {
        mpc.rhs_into(x, &mut self.upper);
        self.lower[..self.zero_rows].copy_from_slice(&self.upper[..self.zero_rows]);
        mpc.linear_cost_into(x, &mut self.q);
        self.problem.update_lin_cost(&self.q);
        self.problem.update_bounds(&self.lower, &self.upper);
        match self.problem.solve() {
            osqp::Status::Solved(s) | osqp::Status::SolvedInaccurate(s) => s.x()[0],
            _ => panic!("osqp failed"),
        }
    }
}

fn bench_2_5_1(c: &mut Criterion) {
    let design = Arc::new(common::section_2_5_1(true));
    let cost = common::section_2_5_1_cost();
    let states = trajectory(&design, &cost, 200);

    let mut g = c.benchmark_group("setup_2_5_1");
    g.bench_function("design", |b| {
        b.iter(|| RobustDesign::new(black_box(&common::section_2_5_1_spec(true))).unwrap())
    });
    g.bench_function("problem_and_solver", |b| {
        b.iter(|| {
            RobustMpc::new(design.clone(), cost.clone(), ControllerOptions::default()).unwrap()
        })
    });
    g.finish();

    // Accuracy levels: clarabel's default (feasibility 1e-8, gap 1e-6) against OSQP at
    // eps 1e-6, and both strict (1e-8) — with the solutions compared once, below.
    let clarabel = SolverSettings {
        kind: SolverKind::Clarabel,
        ..Default::default()
    };
    let levels = [
        ("default", clarabel, 1e-6),
        (
            "strict",
            SolverSettings {
                optimality_tol: 1e-8,
                ..clarabel
            },
            1e-8,
        ),
    ];
    let problem = MpcProblem::build(&design, &cost).unwrap();
    let mut g = c.benchmark_group("step_2_5_1");
    // The dense active-set solver: exact on its working set, so one accuracy level.
    let active = ControllerOptions {
        solver: SolverSettings {
            kind: SolverKind::ActiveSet,
            ..Default::default()
        },
        ..Default::default()
    };
    let mut fast =
        RobustMpc::from_problem(design.clone(), cost.clone(), problem.clone(), active).unwrap();
    let mut strict = RobustMpc::from_problem(
        design.clone(),
        cost.clone(),
        problem.clone(),
        ControllerOptions {
            solver: levels[1].1,
            ..Default::default()
        },
    )
    .unwrap();
    let du = states
        .iter()
        .map(|x| {
            let a = fast.solve(x).unwrap().1.unwrap().u[0][0];
            let b = strict.solve(x).unwrap().1.unwrap().u[0][0];
            (a - b).abs()
        })
        .fold(0.0, f64::max);
    eprintln!("step_2_5_1/active_set: max |u0(active set) - u0(clarabel strict)| = {du:.2e}");
    let mut i = 0;
    g.bench_function(BenchmarkId::new("active_set", "exact"), |b| {
        b.iter(|| {
            i = (i + 1) % states.len();
            fast.solve(black_box(&states[i])).unwrap()
        })
    });
    // The QP alone (what DAQP's own solve-time counter measures): right-hand sides made
    // beforehand, then update and solve.
    let rhs: Vec<(Vec<f64>, Vec<f64>)> = states
        .iter()
        .map(|x| {
            let mut b = vec![0.0; problem.num_rows()];
            problem.rhs_into(x, &mut b);
            let mut q = vec![0.0; problem.num_vars()];
            problem.linear_cost_into(x, &mut q);
            (b, q)
        })
        .collect();
    let mut qp =
        mpc::solver::ActiveSetSolver::new(&problem.conic, &SolverSettings::default()).unwrap();
    let mut i = 0;
    g.bench_function(BenchmarkId::new("active_set", "qp_only"), |b| {
        b.iter(|| {
            i = (i + 1) % rhs.len();
            mpc::solver::ConicSolver::update_b(&mut qp, black_box(&rhs[i].0)).unwrap();
            mpc::solver::ConicSolver::update_q(&mut qp, black_box(&rhs[i].1)).unwrap();
            mpc::solver::ConicSolver::solve(&mut qp)
        })
    });
    let mut i = 0;
    g.bench_function(BenchmarkId::new("controller_step", "active_set"), |b| {
        b.iter(|| {
            i = (i + 1) % states.len();
            fast.step(black_box(&states[i])).unwrap()
        })
    });
    for (name, settings, eps) in levels {
        let options = ControllerOptions {
            solver: settings,
            ..Default::default()
        };
        let mut ctl =
            RobustMpc::from_problem(design.clone(), cost.clone(), problem.clone(), options)
                .unwrap();
        let mut osqp = OsqpStep::new(&problem, eps);
        let du = states
            .iter()
            .map(|x| {
                let (_, plan, _, _) = ctl.solve(x).unwrap();
                (plan.unwrap().u[0][0] - osqp.solve(&problem, x)).abs()
            })
            .fold(0.0, f64::max);
        eprintln!("step_2_5_1/{name}: {} rows, {} variables; max |u0(clarabel) - u0(osqp eps {eps:e})| = {du:.2e}", problem.num_rows(), problem.num_vars());
        let mut i = 0;
        g.bench_function(BenchmarkId::new("clarabel", name), |b| {
            b.iter(|| {
                i = (i + 1) % states.len();
                ctl.solve(black_box(&states[i])).unwrap()
            })
        });
        // the full controller step: solve, check the plan against every constraint, keep it
        let mut i = 0;
        g.bench_function(BenchmarkId::new("controller_step", name), |b| {
            b.iter(|| {
                i = (i + 1) % states.len();
                ctl.step(black_box(&states[i])).unwrap()
            })
        });
        let mut i = 0;
        g.bench_function(BenchmarkId::new("osqp_warm", name), |b| {
            b.iter(|| {
                i = (i + 1) % states.len();
                osqp.solve(&problem, black_box(&states[i]))
            })
        });
    }
    g.finish();
}

/// The §2.5.1 problem at longer horizons (N inputs, about 3N rows), solved by both
/// solvers: where the dense method's O(N·rows) work per change stops paying
/// ([`mpc::solver::AUTO_ACTIVE_SET_MAX_VARS`] is set from this).
fn bench_crossover(c: &mut Criterion) {
    let cost = common::section_2_5_1_cost();
    let mut g = c.benchmark_group("crossover_2_5_1");
    g.sample_size(20);
    for horizon in [10usize, 20, 40, 80, 160] {
        let mut spec = common::section_2_5_1_spec(true);
        spec.horizon = horizon;
        let design = Arc::new(RobustDesign::new(&spec).unwrap());
        let states = trajectory(&design, &cost, 100);
        // The condensed QP (dense rows) at every horizon; the sparse formulation (states as
        // variables, banded rows: clarabel's best case) at the long ones.
        let formulations: &[Formulation] = if horizon >= 80 {
            &[Formulation::Auto, Formulation::Sparse]
        } else {
            &[Formulation::Auto]
        };
        for &formulation in formulations {
            let problem = MpcProblem::build_with(&design, &cost, formulation).unwrap();
            let label = format!("{:?}/{horizon}", problem.formulation());
            eprintln!(
                "crossover_2_5_1/{label}: {} rows, {} variables",
                problem.num_rows(),
                problem.num_vars()
            );
            for kind in [SolverKind::ActiveSet, SolverKind::Clarabel] {
                let options = ControllerOptions {
                    solver: SolverSettings {
                        kind,
                        ..Default::default()
                    },
                    ..Default::default()
                };
                // The sparse formulation's Hessian is only semidefinite (the states carry
                // no weight of their own where the cost leaves them out): the active-set
                // solver refuses it, and `auto` takes clarabel.
                let mut ctl = match RobustMpc::from_problem(
                    design.clone(),
                    cost.clone(),
                    problem.clone(),
                    options,
                ) {
                    Ok(c) => c,
                    Err(e) => {
                        eprintln!("crossover_2_5_1/{kind}/{label}: not run: {e}");
                        continue;
                    }
                };
                let mut i = 0;
                g.bench_with_input(
                    BenchmarkId::new(kind.to_string(), &label),
                    &horizon,
                    |b, _| {
                        b.iter(|| {
                            i = (i + 1) % states.len();
                            ctl.solve(black_box(&states[i])).unwrap()
                        })
                    },
                );
            }
        }
    }
    g.finish();
}

/// The spacecraft problems are LPs (fuel cost); warm OSQP 0.6 does not return
/// `Solved` on them within 20 000 iterations, so only clarabel is timed here.
fn bench_spacecraft(c: &mut Criterion) {
    let cost = common::fuel_cost();
    let mut g = c.benchmark_group("spacecraft");
    g.sample_size(30);
    for (name, terminal) in [
        ("origin", TerminalSpec::Origin),
        ("ellipse", TerminalSpec::PassiveAperture { period: 90 }),
    ] {
        let spec = common::spacecraft_spec(terminal);
        g.bench_function(BenchmarkId::new("design", name), |b| {
            b.iter(|| RobustDesign::new(black_box(&spec)).unwrap())
        });
        let design = Arc::new(RobustDesign::new(&spec).unwrap());
        let states = trajectory(&design, &cost, 200);
        g.bench_function(BenchmarkId::new("problem_build", name), |b| {
            b.iter(|| MpcProblem::build(black_box(&design), &cost).unwrap())
        });
        for formulation in [Formulation::Auto, Formulation::Sparse] {
            let problem = MpcProblem::build_with(&design, &cost, formulation).unwrap();
            let label = format!("{name}/{:?}", problem.formulation());
            eprintln!(
                "spacecraft/{label}: {} rows, {} variables",
                problem.num_rows(),
                problem.num_vars()
            );
            let mut ctl = RobustMpc::from_problem(
                design.clone(),
                cost.clone(),
                problem,
                ControllerOptions::default(),
            )
            .unwrap();
            let mut i = 0;
            g.bench_function(BenchmarkId::new("step_clarabel", label), |b| {
                b.iter(|| {
                    i = (i + 1) % states.len();
                    ctl.solve(black_box(&states[i])).unwrap()
                })
            });
        }
    }
    g.finish();
}

criterion_group!(benches, bench_2_5_1, bench_crossover, bench_spacecraft);
criterion_main!(benches);
