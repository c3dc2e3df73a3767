//! Section 6.1: explicit MPC by mp-LP (the Spheres fuel-optimal law) and mp-QP (the
//! Section 2.5.1 controller), checked against the online solve, with the exported C
//! header and Rust table compiled and compared.

use super::common::*;
use mpc::design::RobustDesign;
use mpc::error::{ExplicitError, MpcError};
use mpc::explicit::{export, ExplicitLaw, ExploreSettings, PointLocation};
use mpc::problem::MpcProblem;
use mpc::sets::HPolytope;
use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};

fn spheres_problem() -> MpcProblem {
    let design = RobustDesign::new(&spheres_axis_spec()).unwrap();
    MpcProblem::build(&design, &spheres_fuel_cost()).unwrap()
}

fn spheres_law() -> (MpcProblem, ExplicitLaw) {
    let problem = spheres_problem();
    let law = ExplicitLaw::compute(&problem, &ExploreSettings::default()).unwrap();
    (problem, law)
}

/// Random states in the law's bounding box (a quarter of them outside the feasible set).
fn states(law: &ExplicitLaw, count: usize, seed: u64) -> Vec<DVector<f64>> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    (0..count)
        .map(|_| {
            DVector::from_fn(law.dim(), |i, _| {
                let (lo, hi) = (law.lower[i], law.upper[i]);
                rng.gen_range(lo - 0.05 * (hi - lo)..=hi + 0.05 * (hi - lo))
            })
        })
        .collect()
}

/// No two regions share interior points: the Chebyshev ball of every pairwise
/// intersection is below 1e-9 (exact, by LP, not sampled).
fn assert_no_overlaps(law: &ExplicitLaw) {
    for i in 0..law.regions.len() {
        for j in i + 1..law.regions.len() {
            let a = law.regions[i].polytope().unwrap();
            let b = law.regions[j].polytope().unwrap();
            if let Some((_, r)) = a.intersect(&b).unwrap().chebyshev_center().unwrap() {
                assert!(
                    r <= 1e-9,
                    "regions {i} and {j} overlap (inscribed radius {r:e})"
                );
            }
        }
    }
}

#[test]
fn spheres_mp_lp_equals_the_online_lp_at_ten_thousand_states() {
    let (problem, law) = spheres_law();
    // Fig. 6-2: the feasible set spans the ±10 cm box and about ±6 cm/s
    assert!((law.upper[0] - 0.1).abs() < 1e-8 && (law.lower[0] + 0.1).abs() < 1e-8);
    assert!(
        law.upper[1] > 0.05 && law.upper[1] < 0.065,
        "{}",
        law.upper[1]
    );
    let report = law.check(&problem, 10_000, 1).unwrap();
    assert_eq!(report.samples, 10_000);
    assert_eq!(report.uncovered, 0, "{report:?}");
    assert_eq!(report.overlaps, 0, "{report:?}");
    assert_eq!(report.covered_infeasible, 0, "{report:?}");
    assert!(report.max_cost_error <= 1e-8, "{report:?}");
    // where the inputs differ the LP has ties: the law's plan is feasible and as cheap
    assert!(report.max_violation <= 1e-9, "{report:?}");
    assert_no_overlaps(&law);
    // the four kinds of Fig. 6-2 all occur: +Umax, −Umax, zero and intermediate
    let umax = 0.028;
    let kinds: Vec<(bool, bool, bool)> = (0..law.regions.len())
        .map(|r| {
            let (f, g) = law.input_map(r);
            let flat = f.amax() < 1e-9;
            (
                flat && (g[0] - umax).abs() < 1e-9,
                flat && (g[0] + umax).abs() < 1e-9,
                flat && g[0].abs() < 1e-9,
            )
        })
        .collect();
    assert!(kinds.iter().any(|k| k.0) && kinds.iter().any(|k| k.1) && kinds.iter().any(|k| k.2));
    assert!(kinds.iter().any(|k| !k.0 && !k.1 && !k.2));
}

#[test]
fn the_law_is_symmetric_and_zero_at_rest() {
    let (_, law) = spheres_law();
    // the problem is symmetric under x → −x: so is the unique least-norm law
    for x in states(&law, 500, 3) {
        match (law.evaluate(&x), law.evaluate(&-&x)) {
            (Some(u), Some(v)) => assert!((u[0] + v[0]).abs() <= 1e-9, "{x} {u} {v}"),
            (None, None) => {}
            (a, b) => panic!("feasibility not symmetric at {x}: {a:?} {b:?}"),
        }
    }
    let u = law.evaluate(&DVector::from_vec(vec![0.0, 0.0])).unwrap();
    assert!(u[0].abs() <= 1e-12);
}

#[test]
fn search_tree_equals_sequential_search() {
    let (_, law) = spheres_law();
    let tree = PointLocation::new(&law);
    assert!(tree.depth() < law.regions.len(), "depth {}", tree.depth());
    let mut u = [0.0];
    for x in states(&law, 10_000, 2) {
        let seq = law.evaluate(&x);
        let got = tree.evaluate(x.as_slice(), &mut u);
        match (seq, got) {
            (Some(v), Some(_)) => {
                assert!((v[0] - u[0]).abs() <= 1e-12, "{x}: {} vs {}", v[0], u[0])
            }
            (None, None) => {}
            (a, b) => panic!("at {x}: sequential {a:?}, tree {b:?}"),
        }
    }
}

/// The exported C header, compiled with `cc`, and the Rust source, compiled with `rustc`,
/// give the library's inputs at 10⁴ states.
#[test]
fn exported_c_header_and_rust_table_give_the_same_inputs() {
    let (_, law) = spheres_law();
    let tree = PointLocation::new(&law);
    let dir = std::env::temp_dir().join(format!("dmpc-explicit-export-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let xs = states(&law, 10_000, 4);
    let input: String = xs
        .iter()
        .map(|x| format!("{:?} {:?}\n", x[0], x[1]))
        .collect();
    std::fs::write(dir.join("states.txt"), &input).unwrap();
    std::fs::write(dir.join("law.h"), export::c_header(&tree, "spheres test")).unwrap();
    std::fs::write(
        dir.join("main.c"),
        "#include <stdio.h>\n#include \"law.h\"\nint main(void) { double x[2], u[1];\n\
         while (scanf(\"%lf %lf\", &x[0], &x[1]) == 2) { u[0] = 0.0; int r = dmpc_explicit_eval(x, u);\n\
         printf(\"%d %.17g\\n\", r, u[0]); } return 0; }\n",
    )
    .unwrap();
    std::fs::write(
        dir.join("law.rs"),
        export::rust_source(&tree, "spheres test"),
    )
    .unwrap();
    std::fs::write(
        dir.join("main.rs"),
        "#[path = \"law.rs\"] mod law;\nuse std::io::BufRead;\nfn main() {\n\
         for line in std::io::stdin().lock().lines() { let line = line.unwrap();\n\
         let v: Vec<f64> = line.split_whitespace().map(|s| s.parse().unwrap()).collect();\n\
         let mut u = [0.0]; let r = law::evaluate(&[v[0], v[1]], &mut u);\n\
         println!(\"{} {:?}\", r.map(|r| r as i64).unwrap_or(-1), u[0]); } }\n",
    )
    .unwrap();
    let run = |program: &str, args: &[&str]| {
        let out = std::process::Command::new(program)
            .args(args)
            .current_dir(&dir)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{program} {args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    };
    run(
        "cc",
        &[
            "-std=c99", "-O2", "-Wall", "-Werror", "-o", "law_c", "main.c",
        ],
    );
    run(
        "rustc",
        &["--edition", "2021", "-O", "-o", "law_rs", "main.rs"],
    );
    for exe in ["./law_c", "./law_rs"] {
        let out = std::process::Command::new(exe)
            .current_dir(&dir)
            .stdin(std::fs::File::open(dir.join("states.txt")).unwrap())
            .output()
            .unwrap();
        assert!(out.status.success());
        let text = String::from_utf8(out.stdout).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), xs.len(), "{exe}");
        for (x, line) in xs.iter().zip(&lines) {
            let mut it = line.split_whitespace();
            let r: i64 = it.next().unwrap().parse().unwrap();
            let u: f64 = it.next().unwrap().parse().unwrap();
            let mut want = [0.0];
            let region = tree.evaluate(x.as_slice(), &mut want);
            assert_eq!(region.map(|r| r as i64).unwrap_or(-1), r, "{exe} at {x}");
            assert_eq!(
                want[0].to_bits(),
                u.to_bits(),
                "{exe} at {x}: {} vs {u}",
                want[0]
            );
        }
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// The Section 2.5.1 controller (quadratic cost, N = 10) made explicit by mp-QP.
#[test]
fn section_2_5_1_mp_qp_equals_the_online_qp() {
    let design = section_2_5_1(true);
    let problem = MpcProblem::build(&design, &section_2_5_1_cost()).unwrap();
    let law = ExplicitLaw::compute(&problem, &ExploreSettings::default()).unwrap();
    let report = law.check(&problem, 3000, 5).unwrap();
    assert_eq!(report.uncovered, 0, "{report:?}");
    assert_eq!(report.overlaps, 0, "{report:?}");
    assert_eq!(report.covered_infeasible, 0, "{report:?}");
    // a strictly convex QP has one optimizer: the inputs agree too
    assert!(report.max_cost_error <= 1e-8 * 100.0, "{report:?}");
    assert!(report.max_input_difference <= 1e-5, "{report:?}");
    assert_no_overlaps(&law);
}

/// Primal degeneracy on purpose: every row of the Spheres LP twice, and one row as a
/// positive multiple of another. The law is unchanged.
#[test]
fn duplicated_rows_change_nothing() {
    let problem = spheres_problem();
    let base = problem.parametric().unwrap();
    let mut p = base.clone();
    let m = p.g.nrows();
    let rows: Vec<usize> = (0..m).chain(0..m).chain([3]).collect();
    let scale = |i: usize| if i == 2 * m { 2.5 } else { 1.0 };
    p.g = DMatrix::from_fn(rows.len(), p.g.ncols(), |r, c| {
        base.g[(rows[r], c)] * scale(r)
    });
    p.s = DMatrix::from_fn(rows.len(), p.s.ncols(), |r, c| {
        base.s[(rows[r], c)] * scale(r)
    });
    p.w = DVector::from_fn(rows.len(), |r, _| base.w[rows[r]] * scale(r));
    let law = ExplicitLaw::from_program(p, &ExploreSettings::default()).unwrap();
    let reference = ExplicitLaw::from_program(base, &ExploreSettings::default()).unwrap();
    assert_eq!(law.regions.len(), reference.regions.len());
    for x in states(&law, 2000, 6) {
        match (law.evaluate(&x), reference.evaluate(&x)) {
            (Some(u), Some(v)) => assert!((u[0] - v[0]).abs() <= 1e-9),
            (None, None) => {}
            (a, b) => panic!("at {x}: {a:?} vs {b:?}"),
        }
    }
}

#[test]
fn second_order_cones_are_refused() {
    // the rover's speed and acceleration limits are cones (Section 6.2)
    let mut spec = spheres_axis_spec();
    spec.constraints.socs.push(mpc::tightening::SocConstraint {
        selector: DMatrix::identity(2, 2),
        radius: 0.2,
    });
    let design = RobustDesign::new(&spec).unwrap();
    let problem = MpcProblem::build(&design, &spheres_fuel_cost()).unwrap();
    let err = ExplicitLaw::compute(&problem, &ExploreSettings::default()).unwrap_err();
    assert!(
        matches!(err, MpcError::Explicit(ExplicitError::NotLinear { .. })),
        "{err}"
    );
}

#[test]
fn an_unbounded_feasible_set_is_an_error_naming_the_state() {
    // min t  s.t.  t ≥ |u|, |u| ≤ 1: no row holds the state, every state is feasible
    let spheres = spheres_problem().parametric().unwrap();
    let g = DMatrix::from_row_slice(4, 2, &[1.0, -1.0, -1.0, -1.0, 1.0, 0.0, -1.0, 0.0]);
    let program = mpc::problem::ParametricProgram {
        h: DMatrix::zeros(2, 2),
        f0: DVector::from_vec(vec![0.0, 1.0]),
        f_theta: DMatrix::zeros(2, 2),
        w: DVector::from_vec(vec![0.0, 0.0, 1.0, 1.0]),
        s: DMatrix::zeros(4, 2),
        g,
        e: DMatrix::zeros(0, 2),
        e0: DVector::zeros(0),
        e_theta: DMatrix::zeros(0, 2),
        theta_rows: DMatrix::zeros(0, 2),
        theta_offsets: DVector::zeros(0),
        nu: spheres.nu,
        steps: 1,
    };
    match ExplicitLaw::from_program(program, &ExploreSettings::default()) {
        Err(MpcError::Explicit(ExplicitError::Unbounded { axis: 0 })) => {}
        Err(other) => panic!("{other}"),
        Ok(law) => panic!("no error, {} regions", law.regions.len()),
    }
}

mod properties {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig { cases: 8, ..ProptestConfig::default() })]
        /// Any box, thrust limit and disturbance level of the Spheres family: the law
        /// covers the feasible set, never overlaps and has the LP's cost.
        #[test]
        fn spheres_family_laws_equal_the_lp(
            box_half in 0.05f64..0.3, dv in 0.01f64..0.05, w_scale in 0.2f64..1.0, horizon in 3usize..7
        ) {
            let mut spec = spheres_axis_spec();
            spec.constraints = mpc::tightening::OutputConstraints::polytopic(
                HPolytope::symmetric_box(&DVector::from_vec(vec![box_half, dv])).unwrap(),
            );
            spec.disturbance = mpc::sets::ConvexSet::symmetric_box(DVector::from_vec(vec![0.01 * w_scale, 0.005 * w_scale]));
            spec.horizon = horizon;
            let Ok(design) = RobustDesign::new(&spec) else { return Ok(()) };
            let problem = MpcProblem::build(&design, &spheres_fuel_cost()).unwrap();
            let law = ExplicitLaw::compute(&problem, &ExploreSettings::default()).unwrap();
            let report = law.check(&problem, 1500, 9).unwrap();
            prop_assert_eq!(report.uncovered, 0, "{:?}", report);
            prop_assert_eq!(report.overlaps, 0, "{:?}", report);
            prop_assert_eq!(report.covered_infeasible, 0, "{:?}", report);
            prop_assert!(report.max_cost_error <= 1e-8, "{:?}", report);
        }
    }
}

/// Robust feasibility on the simulated Sphere (Section 6.1.2): 1000 random runs from
/// random feasible starts, each 200 s with its own slope, noise and thrust-error draws.
/// The prediction errors stay inside W, so Theorem 2.1 applies: no infeasible step and
/// the true path never leaves the box.
#[test]
fn simulated_sphere_never_leaves_the_box() {
    let mut spec = spheres_axis_spec();
    spec.terminal = mpc::terminal::TerminalSpec::Mrci {
        max_iterations: 200,
    };
    let design = RobustDesign::new(&spec).unwrap();
    let problem = MpcProblem::build(&design, &spheres_fuel_cost()).unwrap();
    let law = ExplicitLaw::compute(&problem, &ExploreSettings::default()).unwrap();
    let tree = PointLocation::new(&law);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let mut u = [0.0];
    for run in 0..1000u64 {
        let table = mpc::spheres::AirTable {
            slope: [rng.gen_range(-2e-4..=2e-4), rng.gen_range(-2e-4..=2e-4)],
            thrust_error: 0.02,
            min_impulse: 2e-4,
            noise: [1e-3, 5e-4],
            delay: 0.3,
            dt: 5.0,
            half_box: 0.1,
        };
        // a start whose predicted state is well inside the feasible set on both axes
        let x0 = loop {
            let x: [f64; 4] = std::array::from_fn(|i| {
                if i < 2 {
                    rng.gen_range(-0.06..=0.06)
                } else {
                    rng.gen_range(-0.01..=0.01)
                }
            });
            let ok = (0..2).all(|a| {
                [-1.0, 1.0].iter().all(|s: &f64| {
                    let p = x[a] + 0.3 * x[a + 2] + s * 0.004;
                    tree.evaluate(&[p, x[a + 2] + s * 0.002], &mut u).is_some()
                })
            });
            if ok {
                break x;
            }
        };
        let r = mpc::spheres::simulate_sphere(
            &tree,
            &design.system.a,
            &design.system.b,
            &table,
            x0,
            200.0,
            run,
        );
        let e = r.max_prediction_error();
        assert!(
            e.iter().all(|a| a[0] <= 0.01 && a[1] <= 0.005),
            "run {run}: errors {e:?} beyond W"
        );
        assert_eq!(r.infeasible_steps(), 0, "run {run} from {x0:?}");
        assert_eq!(
            r.box_violations, 0,
            "run {run} from {x0:?}: max {:?}",
            r.max_abs_position
        );
    }
}
