//! Section 6.1: explicit MPC by mp-LP (the Spheres fuel-optimal law) and mp-QP (the
//! Section 2.5.1 controller), checked against the online solve.

use super::common::*;
use mpc::design::RobustDesign;
use mpc::explicit::{ExplicitLaw, ExploreSettings, PointLocation};
use mpc::problem::MpcProblem;
use nalgebra::DVector;

fn spheres_law() -> (MpcProblem, ExplicitLaw) {
    let design = RobustDesign::new(&spheres_axis_spec()).unwrap();
    let problem = MpcProblem::build(&design, &spheres_fuel_cost()).unwrap();
    let law = ExplicitLaw::compute(&problem, &ExploreSettings::default()).unwrap();
    (problem, law)
}

#[test]
fn spheres_mp_lp_equals_the_online_lp() {
    let t = std::time::Instant::now();
    let (problem, law) = spheres_law();
    eprintln!(
        "{} regions in {:?}; box {:?} {:?}",
        law.regions.len(),
        t.elapsed(),
        law.lower.as_slice(),
        law.upper.as_slice()
    );
    let report = law.check(&problem, 2000, 1).unwrap();
    eprintln!("{report:?}");
    assert_eq!(report.uncovered, 0);
    assert_eq!(report.overlaps, 0);
    assert_eq!(report.covered_infeasible, 0);
    assert!(report.max_cost_error <= 1e-8, "{report:?}");
    let tree = PointLocation::new(&law);
    eprintln!("tree depth {}", tree.depth());
    let mut u = [0.0];
    let x = DVector::from_vec(vec![0.05, 0.0]);
    let r = tree.evaluate(x.as_slice(), &mut u).unwrap();
    assert_eq!(Some(r), law.locate(&x));
}
