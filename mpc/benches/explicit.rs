//! Section 6.1: the explicit law's point location against the online solve of the same
//! problem, for the Spheres fuel LP (one axis, terminal set I, as spheres.toml) and the
//! Section 2.5.1 QP; and the offline computation of the Spheres law.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use mpc::cost::StageCost;
use mpc::design::{DesignSpec, RobustDesign};
use mpc::explicit::{ExplicitLaw, ExploreSettings, PointLocation};
use mpc::policy::PolicySpec;
use mpc::problem::MpcProblem;
use mpc::sets::{ConvexSet, HPolytope};
use mpc::solver::{AnySolver, ConicSolver, SolverSettings};
use mpc::system::{discretize_impulsive, double_integrator, LinearSystem};
use mpc::terminal::TerminalSpec;
use mpc::tightening::{OutputConstraints, TighteningMethod};
use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};

fn spheres() -> (RobustDesign, StageCost) {
    let ac = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, 0.0, 0.0]);
    let (a, b) = discretize_impulsive(&ac, 5.0).unwrap();
    let spec = DesignSpec {
        system: LinearSystem::new(
            a,
            b,
            DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, 0.0]),
            DMatrix::from_row_slice(2, 1, &[0.0, 1.0]),
        )
        .unwrap(),
        disturbance: ConvexSet::symmetric_box(DVector::from_vec(vec![0.01, 0.005])),
        constraints: OutputConstraints::polytopic(
            HPolytope::symmetric_box(&DVector::from_vec(vec![0.1, 0.028])).unwrap(),
        ),
        horizon: 5,
        policy: PolicySpec::Nilpotent,
        terminal: TerminalSpec::Mrci {
            max_iterations: 200,
        },
        tightening: TighteningMethod::Exact,
        robust: true,
    };
    let cost = StageCost::OneNorm {
        q: DMatrix::zeros(0, 2),
        r: DMatrix::from_element(1, 1, 1.0),
    };
    (RobustDesign::new(&spec).unwrap(), cost)
}

fn section_2_5_1() -> (RobustDesign, StageCost) {
    let (a, b) = double_integrator(1.0);
    let w = ConvexSet::image(
        b.clone(),
        ConvexSet::symmetric_box(DVector::from_vec(vec![0.3])),
    )
    .unwrap();
    let spec = DesignSpec {
        system: LinearSystem::new(
            a,
            b,
            DMatrix::from_row_slice(3, 2, &[1.0, 0.0, 0.0, 1.0, 0.0, 0.0]),
            DMatrix::from_row_slice(3, 1, &[0.0, 0.0, 1.0]),
        )
        .unwrap(),
        disturbance: w,
        constraints: OutputConstraints::polytopic(
            HPolytope::symmetric_box(&DVector::from_element(3, 1.0)).unwrap(),
        ),
        horizon: 10,
        policy: PolicySpec::Nilpotent,
        terminal: TerminalSpec::Origin,
        tightening: TighteningMethod::Exact,
        robust: true,
    };
    let cost = StageCost::Quadratic {
        q: DMatrix::identity(2, 2) * 1e-3,
        r: DMatrix::identity(1, 1) * 100.0,
    };
    (RobustDesign::new(&spec).unwrap(), cost)
}

/// 1024 feasible states of the law, drawn uniformly in its bounding box.
fn states(law: &ExplicitLaw, tree: &PointLocation) -> Vec<[f64; 2]> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let mut u = [0.0];
    let mut out = Vec::new();
    while out.len() < 1024 {
        let x = [
            rng.gen_range(law.lower[0]..=law.upper[0]),
            rng.gen_range(law.lower[1]..=law.upper[1]),
        ];
        if tree.evaluate(&x, &mut u).is_some() {
            out.push(x);
        }
    }
    out
}

fn compare(c: &mut Criterion, name: &str, design: RobustDesign, cost: StageCost) {
    let problem = MpcProblem::build(&design, &cost).unwrap();
    let law = ExplicitLaw::compute(&problem, &ExploreSettings::default()).unwrap();
    let tree = PointLocation::new(&law);
    let xs = states(&law, &tree);
    eprintln!(
        "{name}: {} regions, tree depth {}",
        law.regions.len(),
        tree.depth()
    );
    let mut g = c.benchmark_group(format!("explicit/{name}"));
    let mut i = 0usize;
    let mut u = [0.0];
    g.bench_function("point_location", |b| {
        b.iter(|| {
            i = (i + 1) & 1023;
            black_box(tree.evaluate(black_box(&xs[i]), &mut u))
        })
    });
    let mut solver = AnySolver::new(&problem.conic, &SolverSettings::default()).unwrap();
    eprintln!("{name}: online solver {:?}", solver.kind());
    let mut rhs = vec![0.0; problem.num_rows()];
    let mut q = vec![0.0; problem.num_vars()];
    let mut j = 0usize;
    g.bench_function("online_solve", |b| {
        b.iter(|| {
            j = (j + 1) & 1023;
            let x = DVector::from_column_slice(&xs[j]);
            problem.rhs_into(&x, &mut rhs);
            problem.linear_cost_into(&x, &mut q);
            solver.update_b(&rhs).unwrap();
            solver.update_q(&q).unwrap();
            black_box(solver.solve())
        })
    });
    g.finish();
}

fn bench(c: &mut Criterion) {
    let (d, cost) = spheres();
    compare(c, "spheres_lp", d, cost);
    let (d, cost) = section_2_5_1();
    compare(c, "section_2_5_1_qp", d, cost);
    let (d, cost) = spheres();
    let problem = MpcProblem::build(&d, &cost).unwrap();
    let mut g = c.benchmark_group("explicit/offline");
    g.sample_size(10);
    g.bench_function("spheres_lp_compute", |b| {
        b.iter(|| black_box(ExplicitLaw::compute(&problem, &ExploreSettings::default()).unwrap()))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
