//! Section 6.1.2 in simulation: a SPHERES satellite on an air table, position-held by
//! the explicit fuel-optimal law of one axis applied to both axes.
//!
//! The true vehicle is richer than the controller's model (a free double integrator
//! per axis with impulsive ΔV, Section 6.1.1), so the tightening's margins are really
//! used:
//! - the table's slope: a small constant acceleration (the thesis's Sphere drifts to the
//!   table's edge in about 20 s when uncontrolled);
//! - the thrust magnitude error: the ΔV applied is the command times `1 + ε`,
//!   `|ε| ≤ thrust_error`, drawn per firing;
//! - the minimum firing time: a command below `min_impulse` is not fired;
//! - measurement noise: uniform within ±`noise` on position and velocity;
//! - the delay: measured at `t_k`, fired at `t_k + delay`. Before the law, the estimate
//!   is propagated over the delay with the controller's model (Algorithm 3.2's
//!   prediction; nothing fires in between).
//!
//! The referee checks the *true* position against the error box along the continuous
//! path (the path is a parabola between firings, checked at its ends and its vertex),
//! and the prediction errors the controller sees, `x̂(k+1) − (A x̂(k) + B u(k))`, are
//! recorded against the design's W.

use crate::explicit::PointLocation;
use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};

/// The simulated air table and Sphere.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AirTable {
    /// Constant acceleration of the slope, x and y (m/s²).
    pub slope: [f64; 2],
    /// Bound of the relative thrust error ε.
    pub thrust_error: f64,
    /// Smallest ΔV a firing can produce (m/s): smaller commands are not fired.
    pub min_impulse: f64,
    /// Measurement noise bounds: position (m), velocity (m/s).
    pub noise: [f64; 2],
    /// Time from measurement to firing (s).
    pub delay: f64,
    /// Control period (s).
    pub dt: f64,
    /// Half-width of the error box (m), per axis.
    pub half_box: f64,
}

/// One control step of a run.
#[derive(Debug, Clone, PartialEq)]
pub struct SphereStep {
    /// Firing time `t_k + delay` (s).
    pub time: f64,
    /// The estimate the law saw (propagated over the delay): x, y axes, (pos, vel).
    pub estimate: [[f64; 2]; 2],
    /// ΔV commanded per axis (0 when the law had no feasible input).
    pub command: [f64; 2],
    /// ΔV fired per axis.
    pub fired: [f64; 2],
    /// True when the law was infeasible at the estimate (per axis).
    pub infeasible: [bool; 2],
    /// `x̂(k) − (A x̂(k−1) + B u(k−1))` per axis (NaN at the first step).
    pub prediction_error: [[f64; 2]; 2],
}

/// One run: the true path and the control steps.
#[derive(Debug, Clone, PartialEq)]
pub struct SphereRun {
    /// Sample times of the true path (s).
    pub times: Vec<f64>,
    /// True state `(x, y, vx, vy)` relative to the box centre at those times.
    pub path: Vec<[f64; 4]>,
    /// The control steps.
    pub steps: Vec<SphereStep>,
    /// Largest |position| per axis along the continuous path.
    pub max_abs_position: [f64; 2],
    /// Path samples (and parabola vertices) outside the error box.
    pub box_violations: usize,
}

impl SphereRun {
    /// Steps where the law was infeasible on some axis.
    pub fn infeasible_steps(&self) -> usize {
        self.steps
            .iter()
            .filter(|s| s.infeasible.iter().any(|&b| b))
            .count()
    }
    /// Total |ΔV| fired, both axes (m/s).
    pub fn fuel(&self) -> f64 {
        self.steps
            .iter()
            .map(|s| s.fired[0].abs() + s.fired[1].abs())
            .sum()
    }
    /// Firings (non-zero ΔV, counted per axis).
    pub fn firings(&self) -> usize {
        self.steps
            .iter()
            .map(|s| s.fired.iter().filter(|f| **f != 0.0).count())
            .sum()
    }
    /// Largest |prediction error| per axis and component (pos, vel).
    pub fn max_prediction_error(&self) -> [[f64; 2]; 2] {
        let mut m = [[0.0f64; 2]; 2];
        for s in &self.steps {
            for (row, errors) in m.iter_mut().zip(&s.prediction_error) {
                for (cell, e) in row.iter_mut().zip(errors) {
                    if e.is_finite() {
                        *cell = f64::max(*cell, e.abs());
                    }
                }
            }
        }
        m
    }
}

/// Moves one axis `(p, v)` for `t` seconds under constant acceleration `a`, returning the
/// largest |p| along the way (ends and, if inside, the vertex of the parabola).
fn coast(p: &mut f64, v: &mut f64, a: f64, t: f64) -> f64 {
    let mut peak = p.abs();
    if a != 0.0 {
        let tv = -*v / a;
        if tv > 0.0 && tv < t {
            peak = peak.max((*p + *v * tv + 0.5 * a * tv * tv).abs());
        }
    }
    *p += *v * t + 0.5 * a * t * t;
    *v += a * t;
    peak.max(p.abs())
}

/// Runs the Sphere for `duration` seconds from `x0 = (x, y, vx, vy)` (relative to the box
/// centre), with the one-axis law `law` on both axes and the controller's model
/// `(a, b)` of one axis (for the prediction over the delay and the prediction errors).
pub fn simulate_sphere(
    law: &PointLocation,
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    table: &AirTable,
    x0: [f64; 4],
    duration: f64,
    seed: u64,
) -> SphereRun {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut p = [x0[0], x0[1]];
    let mut v = [x0[2], x0[3]];
    let mut t = 0.0;
    let samples_per_step = 25;
    let mut run = SphereRun {
        times: vec![0.0],
        path: vec![x0],
        steps: Vec::new(),
        max_abs_position: [x0[0].abs(), x0[1].abs()],
        box_violations: 0,
    };
    let mut previous: Option<([[f64; 2]; 2], [f64; 2])> = None;
    let advance =
        |p: &mut [f64; 2], v: &mut [f64; 2], t: &mut f64, span: f64, run: &mut SphereRun| {
            let n = ((span / table.dt) * samples_per_step as f64)
                .ceil()
                .max(1.0) as usize;
            let h = span / n as f64;
            for _ in 0..n {
                for ax in 0..2 {
                    let peak = coast(&mut p[ax], &mut v[ax], table.slope[ax], h);
                    run.max_abs_position[ax] = run.max_abs_position[ax].max(peak);
                    if peak > table.half_box {
                        run.box_violations += 1;
                    }
                }
                *t += h;
                run.times.push(*t);
                run.path.push([p[0], p[1], v[0], v[1]]);
            }
        };
    while t + table.delay < duration - 1e-9 {
        // measure at t_k, then coast over the delay while the law is evaluated
        let measured: [[f64; 2]; 2] = std::array::from_fn(|ax| {
            [
                p[ax] + rng.gen_range(-table.noise[0]..=table.noise[0]),
                v[ax] + rng.gen_range(-table.noise[1]..=table.noise[1]),
            ]
        });
        let step_start = t;
        advance(&mut p, &mut v, &mut t, table.delay, &mut run);
        let mut step = SphereStep {
            time: t,
            estimate: [[0.0; 2]; 2],
            command: [0.0; 2],
            fired: [0.0; 2],
            infeasible: [false; 2],
            prediction_error: [[f64::NAN; 2]; 2],
        };
        for ax in 0..2 {
            // Algorithm 3.2's prediction over the delay: no firing in between
            let est = [
                measured[ax][0] + table.delay * measured[ax][1],
                measured[ax][1],
            ];
            step.estimate[ax] = est;
            let mut u = [0.0];
            match law.evaluate(&est, &mut u) {
                Some(_) => step.command[ax] = u[0],
                None => step.infeasible[ax] = true,
            }
            if let Some((prev_est, prev_u)) = &previous {
                let x = DVector::from_column_slice(&prev_est[ax]);
                let pred = a * x + b * prev_u[ax];
                step.prediction_error[ax] = [est[0] - pred[0], est[1] - pred[1]];
            }
            let c = step.command[ax];
            let fired = if c.abs() < table.min_impulse {
                0.0
            } else {
                c * (1.0 + rng.gen_range(-table.thrust_error..=table.thrust_error))
            };
            step.fired[ax] = fired;
            v[ax] += fired;
        }
        previous = Some((step.estimate, step.command));
        run.steps.push(step);
        // coast to the next measurement
        let rest = step_start + table.dt - t;
        advance(&mut p, &mut v, &mut t, rest, &mut run);
    }
    run
}
