//! Section 2.5.2: spacecraft station-keeping with origin vs passive-aperture terminal
//! sets. Both keep the ±10 m box; the ellipse uses clearly less fuel (thesis ≈ 40 %).

use crate::common;

use mpc::controller::ControllerOptions;
use mpc::design::RobustDesign;
use mpc::error::TerminalCheck;
use mpc::sets::{SampleMode, SetSampler};
use mpc::simulate::{simulate_run, SimConfig};
use mpc::terminal::TerminalSpec;
use mpc::MpcError;
use nalgebra::DVector;
use rand::SeedableRng;
use std::sync::Arc;

fn run(terminal: TerminalSpec, steps: usize) -> mpc::simulate::RunRecord {
    let t0 = std::time::Instant::now();
    let design = Arc::new(RobustDesign::new(&common::spacecraft_spec(terminal)).unwrap());
    eprintln!(
        "design {:?}, terminal rows {}",
        t0.elapsed(),
        design.terminal.polytope.num_inequalities()
    );
    let cfg = SimConfig {
        x0: DVector::zeros(6),
        steps,
        mode: SampleMode::Uniform,
        options: ControllerOptions::default(),
    };
    let sampler = SetSampler::new(&design.disturbance, SampleMode::Uniform).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    simulate_run(&design, &common::fuel_cost(), &cfg, &sampler, &mut rng).unwrap()
}

#[test]
fn ellipse_terminal_set_saves_fuel() {
    let steps = 3000;
    let origin = run(TerminalSpec::Origin, steps);
    let ellipse = run(TerminalSpec::PassiveAperture { period: 90 }, steps);
    for r in [&origin, &ellipse] {
        assert_eq!(r.infeasible_at, None);
        assert_eq!(r.true_violations, 0);
        assert_eq!(r.steps.len(), steps);
    }
    let saving = 1.0 - ellipse.fuel / origin.fuel;
    eprintln!(
        "fuel origin {:.3}, ellipse {:.3}, saving {:.1}%",
        origin.fuel,
        ellipse.fuel,
        100.0 * saving
    );
    assert!(saving > 0.2, "saving only {saving}");
    // Fig. 2-4: the origin constraint pins the craft near the box centre; with the
    // ellipse it drifts on passive apertures, an envelope about twice as long in-track
    // as radially (the in-track offset of the ellipses stretches it a little further).
    let extent = |r: &mpc::simulate::RunRecord, i: usize| {
        r.steps.iter().map(|s| s.x[i].abs()).fold(0.0, f64::max)
    };
    let (radial, in_track) = (extent(&ellipse, 0), extent(&ellipse, 1));
    eprintln!(
        "ellipse envelope: radial {radial:.2}, in-track {in_track:.2}; origin: {:.3} x {:.3}",
        extent(&origin, 0),
        extent(&origin, 1)
    );
    assert!(extent(&origin, 0) < 1.0 && extent(&origin, 1) < 1.0);
    assert!(radial > 1.0 && in_track <= 10.0 + 1e-6);
    let ratio = in_track / radial;
    assert!((1.5..=3.5).contains(&ratio), "envelope ratio {ratio}");
}

/// A period that is almost but not exactly N_R steps leaves singular values of
/// A^{N_R} − I near the rank cut-off: refused instead of silently loosening X_F.
#[test]
fn inexact_aperture_period_is_refused() {
    let mut spec = common::spacecraft_spec(TerminalSpec::PassiveAperture { period: 90 });
    let (a, b) = mpc::system::hill_impulsive(90.000001, 1.0).unwrap();
    spec.system =
        mpc::system::LinearSystem::new(a, b, spec.system.c.clone(), spec.system.d.clone()).unwrap();
    match RobustDesign::new(&spec) {
        Err(MpcError::TerminalInadmissible(TerminalCheck::AperturePeriod {
            period: 90, ..
        })) => {}
        other => panic!("expected an inexact-period error, got {other:?}"),
    }
}
