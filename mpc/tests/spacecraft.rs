//! Section 2.5.2: spacecraft station-keeping with origin vs passive-aperture terminal
//! sets. Both keep the ±10 m box; the ellipse uses clearly less fuel (thesis ≈ 40 %).

mod common;

use mpc::controller::ControllerOptions;
use mpc::design::RobustDesign;
use mpc::sets::{SampleMode, SetSampler};
use mpc::simulate::{simulate_run, SimConfig};
use mpc::terminal::TerminalSpec;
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
    let r = simulate_run(&design, &common::fuel_cost(), &cfg, &sampler, &mut rng).unwrap();
    eprintln!("run {:?}", t0.elapsed());
    r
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
}
