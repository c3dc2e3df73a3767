//! `[run]`: how the distributed runtime (`dmpc run`) drives a team of any kind as
//! separate processes — the clock, steps, seed, period and deadline, `[run.timing]`'s
//! offsets, reorders — validated into [`RunSettings`].

use crate::scenario::{Ctx, ScenarioError};
use serde::Deserialize;

/// `[run]`: how `dmpc run` drives the team as separate processes.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RunFile {
    /// "lockstep" (virtual time, each step waits for every command) or "realtime".
    pub clock: Clock,
    /// Steps to run (default: `sim.steps`).
    pub steps: Option<usize>,
    /// Disturbance seed (default: `sim.seed`).
    pub seed: Option<u64>,
    /// Wall-clock length of one step in the realtime clock, ms (one model step `dt`).
    pub period_ms: f64,
    /// Time an agent has from the token to its plan, ms; after it the coordinator
    /// applies the agent's candidate plan (4.39).
    pub deadline_ms: f64,
    /// How long the processes may take to design and connect, s.
    pub startup_timeout_s: f64,
    /// Planning-order changes between steps (Remark 4.3).
    pub reorder: Vec<ReorderFile>,
    /// Lockstep only: the least wall time of one step, ms (0: as fast as possible). For
    /// demos and fault-injection; the result does not depend on it.
    pub pace_ms: f64,
    /// Algorithm 4.2 (thesis Section 4.8): when each subsystem measures and how long it
    /// may compute before its control applies.
    pub timing: Option<TimingFile>,
    /// How long agents and the plant wait for the coordinator before they fly the
    /// candidate continuation without it, ms (default: see `RunSettings::coordinator_timeout`).
    pub coordinator_timeout_ms: Option<f64>,
}

/// `[run.timing]`: per subsystem, the measurement offset `t_p` and the computation
/// allowance `t̄_p − t_p` within the period (both in ms of `run.period_ms`).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TimingFile {
    /// `t_p`, ms after the step start, one per subsystem.
    pub measure_ms: Vec<f64>,
    /// `t̄_p − t_p`, ms: the control applies from `t_p` plus this.
    pub allowance_ms: Vec<f64>,
    /// Measurement error half-widths per state (default: exact measurements).
    pub noise: Option<Vec<f64>>,
    /// true: Algorithm 4.2 (propagate each measurement over its allowance, (4.14), and
    /// tighten by the errors (4.22)); false: the baseline that plans on the raw delayed
    /// measurement with the undelayed design.
    #[serde(default = "yes")]
    pub compensate: bool,
}

impl TimingFile {
    /// Checks the offsets for a team of `np` members whose planning order is `order`
    /// (`noun`: what the members are called in messages): one entry per member, finite and >= 0,
    /// allowances > 0, and Section 4.8's layout: each measured after the one planning
    /// before it has applied its control, all applying within the period.
    pub fn check_offsets(
        &self,
        cx: &Ctx,
        np: usize,
        order: &[usize],
        period_ms: f64,
        noun: &str,
    ) -> Result<(), ScenarioError> {
        for (field, v) in [
            ("run.timing.measure_ms", &self.measure_ms),
            ("run.timing.allowance_ms", &self.allowance_ms),
        ] {
            if v.len() != np {
                return Err(cx.err(
                    field,
                    format!("has {} entries, the team has {np} {noun}s", v.len()),
                ));
            }
            if let Some(x) = v.iter().find(|x| !(x.is_finite() && **x >= 0.0)) {
                return Err(cx.err(field, format!("entries must be finite and >= 0, got {x}")));
            }
        }
        if let Some(x) = self.allowance_ms.iter().find(|x| **x <= 0.0) {
            return Err(cx.err(
                "run.timing.allowance_ms",
                format!("entries must be > 0, got {x}"),
            ));
        }
        let mut prev_apply = 0.0;
        for &q in order.iter().filter(|&&q| q < np) {
            let (t0, t1) = (
                self.measure_ms[q],
                self.measure_ms[q] + self.allowance_ms[q],
            );
            if t0 < prev_apply {
                return Err(cx.err(
                    &format!("run.timing.measure_ms[{q}]"),
                    format!(
                        "{noun} {q} measures at {t0} ms, before the {noun} planning before it applies its control ({prev_apply} ms)"
                    ),
                ));
            }
            if t1 >= period_ms {
                return Err(cx.err(
                    &format!("run.timing.allowance_ms[{q}]"),
                    format!(
                        "{noun} {q} would apply its control at {t1} ms, not within the period of {period_ms} ms"
                    ),
                ));
            }
            prev_apply = t1;
        }
        Ok(())
    }
}

fn yes() -> bool {
    true
}

/// The runtime's clock (`run.clock`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Clock {
    /// Virtual time: each step waits for every command (the default).
    Lockstep,
    /// Wall-clock time: one step per `run.period_ms`.
    Realtime,
}

/// `[[run.reorder]]`: a change of the planning order.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReorderFile {
    /// The new order applies from this step on.
    pub at: usize,
    /// The new planning order (a permutation of the member indices).
    pub order: Vec<usize>,
}

impl Default for RunFile {
    fn default() -> Self {
        Self {
            clock: Clock::Lockstep,
            steps: None,
            seed: None,
            period_ms: 100.0,
            deadline_ms: 2000.0,
            startup_timeout_s: 120.0,
            reorder: Vec::new(),
            pace_ms: 0.0,
            timing: None,
            coordinator_timeout_ms: None,
        }
    }
}

/// The validated `[run]` settings.
#[derive(Debug, Clone, PartialEq)]
pub struct RunSettings {
    /// Lockstep or realtime.
    pub clock: Clock,
    /// Steps to run.
    pub steps: usize,
    /// Disturbance seed.
    pub seed: u64,
    /// Wall-clock length of one step in the realtime clock (ms).
    pub period_ms: f64,
    /// Time an agent has from the token to its plan (ms).
    pub deadline_ms: f64,
    /// How long the processes may take to design and connect (s).
    pub startup_timeout_s: f64,
    /// `(step, order)`, ascending in step.
    pub reorder: Vec<(usize, Vec<usize>)>,
    /// Lockstep only: the least wall time of one step (ms; 0: as fast as possible).
    pub pace_ms: f64,
    /// How long agents and the plant wait for the coordinator before they call it lost
    /// and fly the candidate continuation (ms); `None`: [`RunSettings::coordinator_timeout`].
    pub coordinator_timeout_ms: Option<f64>,
}

impl RunSettings {
    /// How long the agents and the plant wait for a token or a commit before they call
    /// the coordinator lost (a dead coordinator's pid is noticed sooner): the setting,
    /// else 1 s or twice the longest a step can take with every agent at its deadline,
    /// whichever is longer, so that slow agents never look like a lost coordinator.
    pub fn coordinator_timeout(&self, subsystems: usize) -> std::time::Duration {
        let ms = self
            .coordinator_timeout_ms
            .unwrap_or_else(|| (2.0 * self.deadline_ms * subsystems as f64).max(1000.0));
        std::time::Duration::from_secs_f64(ms.min(MAX_DURATION_MS) / 1e3)
    }
}

/// Validates `[run]`; `steps` and `seed` default to the scenario's `[sim]` values.
pub(crate) fn run_settings(
    cx: &Ctx,
    r: &RunFile,
    default_steps: usize,
    default_seed: u64,
    np: usize,
) -> Result<RunSettings, ScenarioError> {
    for (field, v, max) in [
        ("run.period_ms", r.period_ms, MAX_DURATION_MS),
        ("run.deadline_ms", r.deadline_ms, MAX_DURATION_MS),
        (
            "run.startup_timeout_s",
            r.startup_timeout_s,
            MAX_DURATION_MS / 1e3,
        ),
    ] {
        check_duration(v, false, max).map_err(|reason| cx.err(field, reason))?;
    }
    check_duration(r.pace_ms, true, MAX_DURATION_MS)
        .map_err(|reason| cx.err("run.pace_ms", reason))?;
    if let Some(t) = r.coordinator_timeout_ms {
        check_duration(t, false, MAX_DURATION_MS)
            .map_err(|reason| cx.err("run.coordinator_timeout_ms", reason))?;
    }
    let steps = r.steps.unwrap_or(default_steps);
    if steps == 0 {
        return Err(cx.err("run.steps", "must be >= 1"));
    }
    let mut reorder = Vec::new();
    let mut last = 0;
    for (k, o) in r.reorder.iter().enumerate() {
        let field = format!("run.reorder[{k}]");
        if o.at == 0 || o.at <= last {
            return Err(cx.err(
                &format!("{field}.at"),
                "must be >= 1 and increase from one entry to the next",
            ));
        }
        if mpc::dmpc::check_order(&o.order, np).is_err() {
            return Err(cx.err(
                &format!("{field}.order"),
                format!("must be a permutation of 0..{np}"),
            ));
        }
        last = o.at;
        reorder.push((o.at, o.order.clone()));
    }
    Ok(RunSettings {
        clock: r.clock,
        steps,
        seed: r.seed.unwrap_or(default_seed),
        period_ms: r.period_ms,
        deadline_ms: r.deadline_ms,
        startup_timeout_s: r.startup_timeout_s,
        reorder,
        pace_ms: r.pace_ms,
        coordinator_timeout_ms: r.coordinator_timeout_ms,
    })
}

/// The longest wall time a `[run]` setting may ask for (one day, in ms): longer ones
/// are mistakes, and durations near the limits of the clock types would overflow.
pub const MAX_DURATION_MS: f64 = 86_400_000.0;

/// A number as a person reads it back: `1e300`, not three hundred digits.
fn readable(v: f64) -> String {
    if v.is_finite() && v.abs() >= 1e12 {
        format!("{v:e}")
    } else {
        v.to_string()
    }
}

/// A duration setting: finite, > 0 (or >= 0 when `zero_ok`) and at most `max`; the
/// reason when it is not.
pub fn check_duration(v: f64, zero_ok: bool, max: f64) -> Result<(), String> {
    let low_ok = if zero_ok { v >= 0.0 } else { v > 0.0 };
    if !(v.is_finite() && low_ok) {
        return Err(format!(
            "must be finite and {} 0, got {}",
            if zero_ok { ">=" } else { ">" },
            readable(v)
        ));
    }
    if v > max {
        return Err(format!(
            "must be at most {max} (one day), got {}",
            readable(v)
        ));
    }
    Ok(())
}
