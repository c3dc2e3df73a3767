//! Summaries of Monte Carlo runs: the figures `dmpc sim --json` prints and the Python
//! package returns, computed once here so that both give the same keys and values.
//!
//! [`SimSummary`] summarizes closed loops of Algorithm 2.1 ([`crate::simulate`]),
//! [`TeamSummary`] those of a team ([`crate::dmpc::simulate`]) and [`PredictSummary`]
//! one prediction of Algorithm 5.2 ([`crate::performance`]). They serialize with serde;
//! the field names are the JSON keys.

use crate::dmpc::{Method, TeamRun};
use crate::performance::{Prediction, Predictor, Region};
use crate::simulate::RunRecord;
use serde::Serialize;

/// The `p`-quantile of sorted values (nearest rank), NaN when empty.
pub fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let idx = ((sorted.len() as f64 - 1.0) * p).round() as usize;
    sorted[idx]
}

/// Sorts finite values, dropping the others (a step that was not solved records NaN).
fn sorted_finite(values: impl IntoIterator<Item = f64>) -> Vec<f64> {
    let mut v: Vec<f64> = values.into_iter().filter(|x| x.is_finite()).collect();
    v.sort_by(f64::total_cmp);
    v
}

/// Median, 99th percentile and (where reported) largest of a set of times, µs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Quantiles {
    /// Median (nearest rank); NaN (JSON null) when there are no samples.
    pub median: f64,
    /// 99th percentile (nearest rank).
    pub p99: f64,
    /// The largest sample, when the summary reports it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max: Option<f64>,
}

impl Quantiles {
    fn of(sorted: &[f64], with_max: bool) -> Self {
        Quantiles {
            median: percentile(sorted, 0.5),
            p99: percentile(sorted, 0.99),
            max: with_max.then(|| sorted.last().copied().unwrap_or(f64::NAN)),
        }
    }
}

/// A run that stopped infeasible, and the step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct InfeasibleStep {
    /// Run index (stream `i` of the seed).
    pub run: usize,
    /// First step with no feasible plan.
    pub step: usize,
}

/// Monte Carlo summary of a single system's closed loops (Section 2.5's claims:
/// infeasible runs, true-constraint violations, fallbacks of Remark 2.4).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SimSummary {
    /// Runs simulated.
    pub runs: usize,
    /// Steps each run was asked for.
    pub steps: usize,
    /// Runs that met a step with no feasible plan.
    pub infeasible_runs: usize,
    /// Of those, the runs infeasible at step 0 (a start outside the feasible set).
    pub infeasible_at_start: usize,
    /// Every infeasible run and its step.
    pub infeasible_steps: Vec<InfeasibleStep>,
    /// True-constraint violations over all runs.
    pub true_violations: usize,
    /// Steps that applied the candidate solution (2.15).
    pub fallbacks: usize,
    /// Mean over runs of the closed-loop cost.
    pub mean_cost: f64,
    /// Mean over runs of Σ‖u‖₁.
    pub mean_fuel: f64,
    /// Smallest true margin (bound − value) over all runs.
    pub min_true_margin: f64,
    /// Solve times of every step, µs.
    pub solve_time_us: Quantiles,
    /// The online solver (`auto` resolved).
    pub solver: Option<String>,
}

impl SimSummary {
    /// Summarizes runs of `steps` steps each.
    pub fn of(results: &[RunRecord], steps: usize) -> Self {
        let infeasible_steps: Vec<InfeasibleStep> = results
            .iter()
            .enumerate()
            .filter_map(|(run, r)| r.infeasible_at.map(|step| InfeasibleStep { run, step }))
            .collect();
        let times = sorted_finite(
            results
                .iter()
                .flat_map(|r| r.steps.iter().map(|s| s.solve_time_us)),
        );
        let n = results.len() as f64;
        SimSummary {
            runs: results.len(),
            steps,
            infeasible_runs: infeasible_steps.len(),
            infeasible_at_start: results
                .iter()
                .filter(|r| r.infeasible_at == Some(0))
                .count(),
            infeasible_steps,
            true_violations: results.iter().map(|r| r.true_violations).sum(),
            fallbacks: results.iter().map(|r| r.fallbacks).sum(),
            mean_cost: results.iter().map(|r| r.total_cost).sum::<f64>() / n,
            mean_fuel: results.iter().map(|r| r.fuel).sum::<f64>() / n,
            min_true_margin: results
                .iter()
                .map(RunRecord::min_margin)
                .fold(f64::INFINITY, f64::min),
            solve_time_us: Quantiles::of(&times, true),
            solver: results.first().map(|r| r.solver.to_string()),
        }
    }
}

/// Total and per-run mean of Σ_k Σ_p ‖u_p(k)‖².
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Energy {
    /// Summed over runs.
    pub total: f64,
    /// Mean per run.
    pub mean_per_run: f64,
}

/// One subsystem's figures in a [`TeamSummary`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SubsystemSummary {
    /// Mean per run of Σ_k ‖u_p(k)‖² (the energy of Section 4.5's comparison).
    pub control_energy: f64,
    /// RMS of u_p over every applied step (Fig. 4-5).
    pub rms_u: f64,
    /// Its solve times, µs.
    pub solve_time_us: Quantiles,
}

/// Monte Carlo summary of a team's closed loops (Section 4.5: centralized,
/// decentralized by Algorithm 4.1, or decoupled).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TeamSummary {
    /// How the team was controlled.
    pub method: Method,
    /// Runs simulated.
    pub runs: usize,
    /// Steps each run was asked for.
    pub steps: usize,
    /// Runs that met a step with no feasible plan.
    pub infeasible_runs: usize,
    /// True-constraint violations of the summed outputs.
    pub true_violations: usize,
    /// Candidate solutions applied, summed over subsystems.
    pub fallbacks: usize,
    /// The team's control energy.
    pub control_energy: Energy,
    /// Per subsystem, in index order.
    pub per_subsystem: Vec<SubsystemSummary>,
    /// Largest coupled output as a fraction of its bound (≤ 1: every team constraint held).
    pub max_coupled: f64,
    /// Centralized solves after step 0 (0 for Algorithm 4.1).
    pub centralized_solves_after_start: usize,
    /// Wall time of a step's controller calls, µs; step 0 (no solve for decentralized
    /// MPC) left out; parallel runs share the cores.
    pub step_wall_time_us: Quantiles,
}

impl TeamSummary {
    /// Summarizes runs of `steps` steps of a team of `subsystems`.
    pub fn of(results: &[TeamRun], subsystems: usize, method: Method, steps: usize) -> Self {
        let n = results.len() as f64;
        let per_subsystem = (0..subsystems)
            .map(|p| {
                let times = sorted_finite(
                    results
                        .iter()
                        .flat_map(|r| r.solve_time_us.iter().map(move |s| s[p])),
                );
                let samples: usize = results.iter().map(|r| r.controls.len()).sum();
                let energy: f64 = results.iter().map(|r| r.control_energy[p]).sum();
                SubsystemSummary {
                    control_energy: energy / n,
                    rms_u: (energy / samples.max(1) as f64).sqrt(),
                    solve_time_us: Quantiles::of(&times, false),
                }
            })
            .collect();
        let total: f64 = results
            .iter()
            .map(|r| r.control_energy.iter().sum::<f64>())
            .sum();
        let step_times = sorted_finite(
            results
                .iter()
                .flat_map(|r| r.step_time_us.iter().skip(1).copied()),
        );
        TeamSummary {
            method,
            runs: results.len(),
            steps,
            infeasible_runs: results.iter().filter(|r| r.infeasible_at.is_some()).count(),
            true_violations: results.iter().map(|r| r.true_violations).sum(),
            fallbacks: results.iter().map(|r| r.fallbacks).sum(),
            control_energy: Energy {
                total,
                mean_per_run: total / n,
            },
            per_subsystem,
            max_coupled: results
                .iter()
                .map(|r| r.max_coupled)
                .fold(f64::NEG_INFINITY, f64::max),
            centralized_solves_after_start: results
                .iter()
                .map(|r| r.centralized_solves_after_start)
                .sum(),
            step_wall_time_us: Quantiles::of(&step_times, false),
        }
    }
}

/// One analytical prediction of Algorithm 5.2 at `(W_a, W_p)`, with the predictor's
/// gains and limits (what `dmpc predict --json` prints).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PredictSummary {
    /// Actual disturbance level W_a.
    pub wa: f64,
    /// The level W_p the controller is designed for.
    pub wp: f64,
    /// Where (W_a, W_p) lies (Fig. 5-1(b)).
    pub region: Region,
    /// W_max (5.26): the largest W_p with a feasible controller.
    pub w_max: f64,
    /// W_C(W_p) (5.30): the largest W_a at which the constraints never bind; for a
    /// W_p beyond W_max, at W_max.
    pub w_c: f64,
    /// G(K_L): RMS per unit disturbance of the unconstrained law.
    pub g_kl: f64,
    /// G(K_H): RMS per unit disturbance of the nilpotent law.
    pub g_kh: f64,
    /// The interpolation weight λ (5.31).
    pub lambda: f64,
    /// The predicted RMS of the performance output.
    pub rms: f64,
    /// The unconstrained law K_L, row-major.
    pub k_l: Vec<f64>,
    /// The nilpotent law K_H, row-major.
    pub k_h: Vec<f64>,
}

impl PredictSummary {
    /// The figures of prediction `r` = `p.predict(wa, wp)`.
    pub fn of(p: &Predictor, wa: f64, wp: f64, r: &Prediction) -> Self {
        PredictSummary {
            wa,
            wp,
            region: r.region,
            w_max: p.w_max,
            w_c: if r.w_c.is_nan() {
                p.w_c(wp.min(p.w_max))
            } else {
                r.w_c
            },
            g_kl: p.g_kl,
            g_kh: p.g_kh,
            lambda: r.lambda,
            rms: r.rms,
            k_l: p.k_l.transpose().iter().copied().collect(),
            k_h: p.k_h.transpose().iter().copied().collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentile_is_the_nearest_rank() {
        let v = [1.0, 2.0, 3.0, 4.0, 5.0];
        assert_eq!(percentile(&v, 0.5), 3.0);
        assert_eq!(percentile(&v, 0.99), 5.0);
        assert_eq!(percentile(&v, 0.0), 1.0);
        assert!(percentile(&[], 0.5).is_nan());
    }

    #[test]
    fn unsolved_steps_do_not_enter_the_quantiles() {
        let v = sorted_finite([3.0, f64::NAN, 1.0, f64::INFINITY, 2.0]);
        assert_eq!(v, vec![1.0, 2.0, 3.0]);
        let q = Quantiles::of(&v, true);
        assert_eq!((q.median, q.p99, q.max), (2.0, 3.0, Some(3.0)));
        assert_eq!(Quantiles::of(&v, false).max, None);
    }
}
