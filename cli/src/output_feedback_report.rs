//! `dmpc sim` for scenarios with an `[estimator]` (Algorithm 3.1): Monte Carlo runs of
//! output-feedback robust MPC on the true plant, with the estimation and prediction
//! errors compared with their sets (3.19), (3.20)/(3.7).

use crate::common::design_error;
use crate::scenario::{Loaded, ScenarioError};
use mpc::controller::{ControllerOptions, RobustMpc};
use mpc::design::RobustDesign;
use mpc::output_feedback::{box_half_widths, simulate_output_feedback};
use mpc::sets::{SampleMode, SetSampler};
use serde_json::json;
use std::sync::Arc;

pub fn sim(
    loaded: &Loaded,
    runs: usize,
    steps: usize,
    seed: u64,
    mode: SampleMode,
    as_json: bool,
) -> Result<(), ScenarioError> {
    let of = loaded
        .output_feedback
        .as_ref()
        .expect("called for output-feedback scenarios");
    let path = &loaded.file;
    let err = |e| design_error(path, e);
    let design = Arc::new(RobustDesign::new(&loaded.spec).map_err(err)?);
    let w = SetSampler::new(&of.true_disturbance, mode).map_err(err)?;
    let v = SetSampler::new(&of.noise, mode).map_err(err)?;
    let results = mpc::simulate::seeded_runs(runs, seed, |i, rng| {
        let mut ctl = RobustMpc::new(
            design.clone(),
            loaded.cost.clone(),
            ControllerOptions {
                solver: loaded.solver_settings(),
                ..ControllerOptions::default()
            },
        )?;
        let x0 = &loaded.starts[i % loaded.starts.len()];
        simulate_output_feedback(
            &mut ctl,
            &of.estimator,
            &of.f,
            &of.true_constraints,
            x0,
            steps,
            &w,
            &v,
            rng,
        )
    })
    .map_err(err)?;
    let e_box = box_half_widths(&of.error_set).map_err(err)?;
    let p_set = if of.correlated {
        &of.prediction_correlated
    } else {
        &of.prediction_simple
    };
    let p_box = box_half_widths(p_set).map_err(err)?;
    let nx = e_box.len();
    let max_abs =
        |sel: &dyn Fn(&mpc::output_feedback::OutputFeedbackRun) -> &Vec<nalgebra::DVector<f64>>| {
            (0..nx)
                .map(|i| {
                    results
                        .iter()
                        .flat_map(|r| sel(r).iter().map(move |e| e[i].abs()))
                        .fold(0.0, f64::max)
                })
                .collect::<Vec<f64>>()
        };
    let e_max = max_abs(&|r| &r.estimation_errors);
    let p_max = max_abs(&|r| &r.prediction_errors);
    let outside =
        |sel: &dyn Fn(&mpc::output_feedback::OutputFeedbackRun) -> &Vec<nalgebra::DVector<f64>>,
         b: &nalgebra::DVector<f64>| {
            results
                .iter()
                .flat_map(|r| sel(r).iter())
                .filter(|e| e.iter().zip(b.iter()).any(|(x, h)| x.abs() > h + 1e-9))
                .count()
        };
    let v = json!({
        "scenario": loaded.scenario.name,
        "runs": runs,
        "steps": steps,
        "output_feedback": true,
        "prediction_error_bound": if of.correlated { "correlated (3.20)" } else { "simple (3.7)" },
        "infeasible_runs": results.iter().filter(|r| r.infeasible_at.is_some()).count(),
        "true_violations": results.iter().map(|r| r.true_violations).sum::<usize>(),
        "estimation_error_box": e_box.iter().copied().collect::<Vec<f64>>(),
        "max_abs_estimation_error": e_max,
        "estimation_errors_outside_box": outside(&|r| &r.estimation_errors, &e_box),
        "prediction_error_box": p_box.iter().copied().collect::<Vec<f64>>(),
        "max_abs_prediction_error": p_max,
        "prediction_errors_outside_box": outside(&|r| &r.prediction_errors, &p_box),
    });
    if as_json {
        println!("{}", serde_json::to_string_pretty(&v).expect("json"));
    } else {
        println!(
            "{} (output feedback, Algorithm 3.1): {runs} runs × {steps} steps",
            loaded.scenario.name
        );
        println!(
            "  infeasible runs {}   true violations {}",
            v["infeasible_runs"], v["true_violations"]
        );
        println!(
            "  estimation error: max |e| {e_max:.4?} within the box of E {:.4?}",
            e_box.as_slice()
        );
        println!(
            "  prediction error: max |w̃| {p_max:.4?} within the box {:.4?} ({})",
            p_box.as_slice(),
            v["prediction_error_bound"].as_str().unwrap_or("")
        );
    }
    Ok(())
}
