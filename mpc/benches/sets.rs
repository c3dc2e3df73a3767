//! Section 2.5.3's set computations: C∞ (maximal robust control invariant set) of Y
//! under W, and X_feas / K_feas / X_next of the robust MPC with terminal set I (whose
//! design computes C∞ of Y(N) under L(N)W), for the stable, neutrally stable and
//! unstable systems. Iteration and facet counts are printed once.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use mpc::design::{DesignSpec, RobustDesign};
use mpc::feasible::feasible_sets;
use mpc::invariant::mrci;
use mpc::policy::PolicySpec;
use mpc::sets::{ConvexSet, HPolytope};
use mpc::system::LinearSystem;
use mpc::terminal::TerminalSpec;
use mpc::tightening::{OutputConstraints, TighteningMethod};
use nalgebra::{DMatrix, DVector};

fn spec(a: &[f64]) -> DesignSpec {
    DesignSpec {
        system: LinearSystem::new(
            DMatrix::from_row_slice(2, 2, a),
            DMatrix::from_row_slice(2, 1, &[0.5, 1.0]),
            DMatrix::from_row_slice(3, 2, &[0.1, 0.0, 0.0, 0.1, 0.0, 0.0]),
            DMatrix::from_row_slice(3, 1, &[0.0, 0.0, 1.0]),
        )
        .unwrap(),
        disturbance: ConvexSet::symmetric_box(DVector::from_element(2, 0.1)),
        constraints: OutputConstraints::polytopic(
            HPolytope::symmetric_box(&DVector::from_element(3, 1.0)).unwrap(),
        ),
        horizon: 4,
        policy: PolicySpec::Lqr {
            q: DMatrix::identity(2, 2),
            r: DMatrix::from_element(1, 1, 5.0),
        },
        terminal: TerminalSpec::Mrci {
            max_iterations: 200,
        },
        tightening: TighteningMethod::Exact,
        robust: true,
    }
}

fn bench(c: &mut Criterion) {
    let systems = [
        ("A1", [0.9, 0.2, 0.0, 0.8]),
        ("A2", [1.0, 1.0, 0.0, 1.0]),
        ("A3", [1.1, 1.0, 0.0, 1.3]),
    ];
    for (name, a) in systems {
        let s = spec(&a);
        let y = s.constraints.polytope.clone();
        let sys = s.system.clone();
        let w = s.disturbance.clone();
        let r = mrci(&sys.a, &sys.b, &sys.c, &sys.d, &y, &w, 200).unwrap();
        let design = RobustDesign::new(&s).unwrap();
        let f = feasible_sets(&design).unwrap();
        eprintln!(
            "{name}: C∞ {} iterations, {} facets; X_F {} facets; X_feas {} facets; X_next {} facets",
            r.iterations,
            r.set.num_inequalities(),
            design.terminal.polytope.num_inequalities(),
            f.x_feas.num_inequalities(),
            f.x_next.num_inequalities()
        );
        c.bench_function(&format!("c_inf_{name}"), |b| {
            b.iter(|| black_box(mrci(&sys.a, &sys.b, &sys.c, &sys.d, &y, &w, 200).unwrap()))
        });
        c.bench_function(&format!("feasible_sets_{name}"), |b| {
            b.iter(|| black_box(feasible_sets(&design).unwrap()))
        });
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20);
    targets = bench
}
criterion_main!(benches);
