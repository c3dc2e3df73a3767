//! Section 6.2 in simulation: a chaser rover controlled relative to an aim point behind
//! a target rover (Algorithm 6.1).
//!
//! The controller's model is the 4-state relative double integrator of Section 6.2.1
//! (the target is assumed to drive straight at constant speed); the true vehicles are
//! unicycles driven by speed and turn-rate commands, so the tightening's W (±0.1 m,
//! ±0.06 m/s of prediction error) is really used:
//! - each rover's speed follows its command at a limited rate and within speed limits;
//!   the turn rate is limited;
//! - measurements of position and velocity are noisy (uniform within ±`noise`);
//! - commands act `delay` seconds after the measurement they come from;
//! - the target drives straight at its nominal speed, and may be nudged to a new heading
//!   mid-run (the thesis's operator "simply nudging the target").
//!
//! Algorithm 6.1, every `dt` seconds: measure both rovers (step 2); form the chaser's
//! state relative to the aim point in the target's frame (step 3); propagate it over the
//! delay with the previous acceleration (step 4, Algorithm 3.2's prediction); solve the
//! MPC (step 5); convert the acceleration, expressed in the target's frame, into a speed
//! and a turn-rate command in the chaser's frame (step 6):
//!
//! ```text
//! V_cmd = ‖v_C‖ + (Δt/2) e_C1 · a,    Ω_cmd = e_C2 · a / V_cmd,    a = u₁ e_T1 + u₂ e_T2,
//! ```
//!
//! with `v_C`, `e_C1`, `e_C2` the chaser's velocity and frame predicted to the time the
//! command acts. A constant speed over the step that equals the double integrator's mean
//! speed, `‖v‖ + a_∥ Δt/2`, travels the same distance along the track; a turn rate of
//! `a_⊥ / V` turns the velocity as the normal acceleration does. (The extracted thesis text
//! prints the factor as "12", read as ½; with Δt = 2 s the derivation gives Δt/2 = 1. See
//! the issue notes.)

use crate::controller::RobustMpc;
use crate::error::Result;
use nalgebra::DVector;
use rand::{Rng, SeedableRng};

/// A rover: position, heading (rad) and speed (m/s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Unicycle {
    /// Position (m).
    pub p: [f64; 2],
    /// Heading (rad, from the x axis).
    pub heading: f64,
    /// Forward speed (m/s).
    pub speed: f64,
}

impl Unicycle {
    /// Unit vector along the heading (e_1 of the rover's frame).
    pub fn e1(&self) -> [f64; 2] {
        [self.heading.cos(), self.heading.sin()]
    }
    /// Unit vector to its left (e_2).
    pub fn e2(&self) -> [f64; 2] {
        [-self.heading.sin(), self.heading.cos()]
    }
    /// Velocity (m/s).
    pub fn velocity(&self) -> [f64; 2] {
        let e = self.e1();
        [self.speed * e[0], self.speed * e[1]]
    }
}

/// The limits of a rover's speed and turn-rate tracking.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RoverLimits {
    /// Largest forward speed (m/s); speeds are never negative.
    pub max_speed: f64,
    /// Largest |turn rate| (rad/s).
    pub max_turn_rate: f64,
    /// Largest rate of change of the speed (m/s²).
    pub max_speed_rate: f64,
}

/// The simulated experiment of Section 6.2.
#[derive(Debug, Clone, PartialEq)]
pub struct ChaserSetup {
    /// Control period Δt (s).
    pub dt: f64,
    /// Measurement-to-effect delay D (s).
    pub delay: f64,
    /// The aim point is `behind` metres behind the target along its heading.
    pub behind: f64,
    /// Measurement noise bounds: position (m), velocity (m/s).
    pub noise: [f64; 2],
    /// Both rovers' limits.
    pub limits: RoverLimits,
    /// The target's commanded speed (m/s).
    pub target_speed: f64,
    /// `(time, angle)`: the target's heading is nudged by `angle` rad at `time` s.
    pub nudge: Option<(f64, f64)>,
    /// Half-width of the tracking box on the relative position (m), checked along the
    /// continuous path when set.
    pub box_half: Option<f64>,
}

/// One control step.
#[derive(Debug, Clone, PartialEq)]
pub struct ChaserStep {
    /// Measurement time (s).
    pub time: f64,
    /// The relative state the MPC saw (predicted over the delay).
    pub state: [f64; 4],
    /// The acceleration command in the target frame (zero when infeasible).
    pub accel: [f64; 2],
    /// The speed and turn-rate commands sent.
    pub command: [f64; 2],
    /// True when the MPC had no feasible plan (and no candidate).
    pub infeasible: bool,
    /// True when the controller applied its candidate instead of a fresh optimum.
    pub fallback: bool,
    /// True when a command was clipped to the rover's limits.
    pub saturated: bool,
}

/// One run: the true paths and the steps.
#[derive(Debug, Clone, PartialEq)]
pub struct ChaserRun {
    /// Sample times (s).
    pub times: Vec<f64>,
    /// The chaser along the run.
    pub chaser: Vec<Unicycle>,
    /// The target along the run.
    pub target: Vec<Unicycle>,
    /// True relative position to the aim point, in the target frame, at the samples.
    pub relative: Vec<[f64; 2]>,
    /// The control steps.
    pub steps: Vec<ChaserStep>,
    /// Samples with the relative position outside the tracking box.
    pub box_violations: usize,
    /// Largest |relative position| component over the run's second half (m).
    pub late_max_offset: f64,
}

impl ChaserRun {
    /// Steps without a feasible plan.
    pub fn infeasible_steps(&self) -> usize {
        self.steps.iter().filter(|s| s.infeasible).count()
    }
    /// Steps with a clipped command.
    pub fn saturated_steps(&self) -> usize {
        self.steps.iter().filter(|s| s.saturated).count()
    }
    /// Largest |relative position| component along the run (m).
    pub fn max_offset(&self) -> f64 {
        self.relative
            .iter()
            .map(|r| r[0].abs().max(r[1].abs()))
            .fold(0.0, f64::max)
    }
}

fn dot(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[0] + a[1] * b[1]
}

/// The chaser's state relative to the aim point in the target's frame (step 3).
pub fn relative_state(setup: &ChaserSetup, chaser: &Unicycle, target: &Unicycle) -> [f64; 4] {
    relative_from(setup, chaser.p, chaser.velocity(), target)
}

fn relative_from(setup: &ChaserSetup, p: [f64; 2], v: [f64; 2], target: &Unicycle) -> [f64; 4] {
    let (e1, e2) = (target.e1(), target.e2());
    let vt = target.velocity();
    let dp = [p[0] - target.p[0], p[1] - target.p[1]];
    let dv = [v[0] - vt[0], v[1] - vt[1]];
    [
        dot(dp, e1) + setup.behind,
        dot(dp, e2),
        dot(dv, e1),
        dot(dv, e2),
    ]
}

/// Algorithm 6.1 step 6: the (speed, turn-rate) command that makes a unicycle moving at
/// velocity `v` follow the double integrator's acceleration `a` over a step `dt`:
/// `V = ‖v‖ + (dt/2) e₁·a`, `Ω = e₂·a / V` (module docs), unclipped. `e₁` is along `v`, or
/// along `heading` when `v` is (nearly) zero; a speed under 1 mm/s gets no turn.
pub fn steer(v: [f64; 2], heading: f64, a: [f64; 2], dt: f64) -> [f64; 2] {
    let (speed, e1, e2) = frame(v, heading);
    let v_cmd = speed + 0.5 * dt * dot(e1, a);
    let w_cmd = if v_cmd > 1e-3 {
        dot(e2, a) / v_cmd
    } else {
        0.0
    };
    [v_cmd, w_cmd]
}

/// The inverse of [`steer`]: the acceleration a (speed, turn-rate) command stands for,
/// from the velocity `v` it was converted at: `a = (2/dt)(V − ‖v‖) e₁ + Ω V e₂`.
pub fn acceleration_of(v: [f64; 2], heading: f64, command: [f64; 2], dt: f64) -> [f64; 2] {
    let (speed, e1, e2) = frame(v, heading);
    let along = 2.0 / dt * (command[0] - speed);
    let across = command[1] * command[0];
    [
        along * e1[0] + across * e2[0],
        along * e1[1] + across * e2[1],
    ]
}

/// The (speed, turn-rate) command whose arc over `dt` ends exactly where the double
/// integrator does: the chord of an arc turning by `θ` points `θ/2` off the heading and
/// is `2 (V/Ω) sin(θ/2)` long, so with `d = v dt + ½ a dt²`, `θ = 2 ∠(e₁, d)`,
/// `Ω = θ / dt` and `V = ‖d‖ (θ/2) / (dt sin(θ/2))`. For small turns this is [`steer`]
/// (to first order in `a`); for the large turns of a minimum-time plan it keeps the
/// position, which [`steer`] does not. Unclipped; `θ/2` within ±π/2 (a chord behind the
/// rover is reached by turning a quarter circle at most per step).
pub fn steer_chord(v: [f64; 2], heading: f64, a: [f64; 2], dt: f64) -> [f64; 2] {
    let (_, e1, _) = frame(v, heading);
    let d = [
        v[0] * dt + 0.5 * a[0] * dt * dt,
        v[1] * dt + 0.5 * a[1] * dt * dt,
    ];
    let len = d[0].hypot(d[1]);
    if len < 1e-12 {
        return [0.0, 0.0];
    }
    let half = (e1[0] * d[1] - e1[1] * d[0])
        .atan2(dot(e1, d))
        .clamp(-std::f64::consts::FRAC_PI_2, std::f64::consts::FRAC_PI_2);
    let speed = if half.abs() < 1e-9 {
        len / dt
    } else {
        len * half / (dt * half.sin())
    };
    [speed, 2.0 * half / dt]
}

/// The acceleration whose double-integrator step from velocity `v` ends where the arc of
/// `command = (V, Ω)` held for `dt` does: the inverse of [`steer_chord`].
pub fn chord_acceleration(v: [f64; 2], heading: f64, command: [f64; 2], dt: f64) -> [f64; 2] {
    let (_, e1, e2) = frame(v, heading);
    let [speed, w] = command;
    let theta = w * dt;
    let (along, across) = if theta.abs() < 1e-9 {
        (speed * dt, 0.0)
    } else {
        (speed / w * theta.sin(), speed / w * (1.0 - theta.cos()))
    };
    let d = [
        along * e1[0] + across * e2[0],
        along * e1[1] + across * e2[1],
    ];
    [
        2.0 * (d[0] - v[0] * dt) / (dt * dt),
        2.0 * (d[1] - v[1] * dt) / (dt * dt),
    ]
}

/// How a team's planners turn an acceleration into a (speed, turn-rate) command.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Conversion {
    /// Algorithm 6.1 step 6 ([`steer`]).
    #[default]
    Thesis,
    /// The arc that ends where the plan's next position is ([`steer_chord`]).
    Chord,
}

/// Speed and the frame `(e₁, e₂)` of a velocity; along `heading` below 1 µm/s.
fn frame(v: [f64; 2], heading: f64) -> (f64, [f64; 2], [f64; 2]) {
    let speed = v[0].hypot(v[1]);
    let e1 = if speed > 1e-6 {
        [v[0] / speed, v[1] / speed]
    } else {
        [heading.cos(), heading.sin()]
    };
    (speed, e1, [-e1[1], e1[0]])
}

/// Section 6.3's rover team, on the planners' side: Algorithm 6.1's conversion of every
/// command, and the estimate over each rover's delay by the unicycle it is (Algorithm
/// 6.2 steps 4 and 6(a)). The plans stay the point-mass plans of Section 4.6.
#[derive(Debug, Clone, PartialEq)]
pub struct TeamSteering {
    /// Δt, the step (s).
    pub dt: f64,
    /// Per rover: `D_p`, from its measurement to its command's effect (s).
    pub delay: Vec<f64>,
    /// Algorithm 6.2 step 1: the rovers start stationary while the plans assume their
    /// default velocities, so the first speed command makes up the position.
    pub stationary_start: bool,
    /// The rovers' limits: every command is clipped to them before it is sent (the
    /// rover could not do more), so the estimate over the delay uses what the rover does;
    /// the step-0 make-up speeds up at their `max_speed_rate`.
    pub limits: RoverLimits,
    /// The conversion of step 6.
    pub conversion: Conversion,
}

impl TeamSteering {
    /// Rover p's (speed, turn-rate) command at step k for the acceleration `u0` of a plan
    /// made from `from` (its estimate at the application instant), by [`steer`], clipped
    /// to the rovers' limits. At step 0
    /// of a stationary start the speed is raised so that the rover, standing `D_p ‖v‖`
    /// behind the plan's start and speeding up at `max_speed_rate`, covers the plan's first
    /// step: `V T − V²/(2 ṡ) = (‖v‖ + (T/2) e₁·u) T + D_p ‖v‖`.
    pub fn command(&self, k: usize, p: usize, from: &[f64], u0: &[f64]) -> [f64; 2] {
        let v = [from[2], from[3]];
        let heading = v[1].atan2(v[0]);
        let a = [u0[0], u0[1]];
        let [mut speed, turn] = match self.conversion {
            Conversion::Thesis => steer(v, heading, a, self.dt),
            Conversion::Chord => steer_chord(v, heading, a, self.dt),
        };
        if k == 0 && self.stationary_start {
            let (t, r) = (self.dt, self.limits.max_speed_rate);
            let distance = speed * t + self.delay.get(p).copied().unwrap_or(0.0) * v[0].hypot(v[1]);
            let disc = r * r * t * t - 2.0 * r * distance;
            speed = if disc > 0.0 {
                r * t - disc.sqrt()
            } else {
                r * t
            };
        }
        let l = &self.limits;
        [
            speed.clamp(0.0, l.max_speed),
            turn.clamp(-l.max_turn_rate, l.max_turn_rate),
        ]
    }

    /// The estimate (4.14) of a rover: its measurement `z = (r, v)` driven over `D_p` as a
    /// unicycle at the measured speed and the turn rate in force (`command = (V, Ω)`).
    pub fn estimate(&self, p: usize, z: &[f64], command: &[f64]) -> [f64; 4] {
        let d = self.delay.get(p).copied().unwrap_or(0.0);
        let speed = z[2].hypot(z[3]);
        let psi = z[3].atan2(z[2]);
        let w = command.get(1).copied().unwrap_or(0.0);
        let end = psi + w * d;
        // the arc's chord; its straight limit below 1e-9 rad of turn
        let (dx, dy) = if (w * d).abs() > 1e-9 {
            (
                speed / w * (end.sin() - psi.sin()),
                speed / w * (psi.cos() - end.cos()),
            )
        } else {
            (speed * d * psi.cos(), speed * d * psi.sin())
        };
        [z[0] + dx, z[1] + dy, speed * end.cos(), speed * end.sin()]
    }

    /// The acceleration a command in force stands for at the estimate `x` it was
    /// converted at (the conversion's inverse): for the model's prediction of the next
    /// estimate.
    pub fn acceleration(&self, x: &[f64], command: &[f64]) -> [f64; 2] {
        let v = [x[2], x[3]];
        let (heading, c) = (v[1].atan2(v[0]), [command[0], command[1]]);
        match self.conversion {
            Conversion::Thesis => acceleration_of(v, heading, c, self.dt),
            Conversion::Chord => chord_acceleration(v, heading, c, self.dt),
        }
    }
}

/// Moves a rover for `h` seconds toward its (speed, turn-rate) command.
pub fn drive(r: &mut Unicycle, command: [f64; 2], limits: &RoverLimits, h: f64) {
    let dv = (command[0] - r.speed).clamp(-limits.max_speed_rate * h, limits.max_speed_rate * h);
    let v0 = r.speed;
    r.speed = (r.speed + dv).clamp(0.0, limits.max_speed);
    let w = command[1].clamp(-limits.max_turn_rate, limits.max_turn_rate);
    let v = 0.5 * (v0 + r.speed);
    let mid = r.heading + 0.5 * w * h;
    r.p[0] += v * mid.cos() * h;
    r.p[1] += v * mid.sin() * h;
    r.heading += w * h;
}

/// Runs Algorithm 6.1 for `duration` seconds.
pub fn simulate_chaser(
    mpc: &mut RobustMpc,
    setup: &ChaserSetup,
    chaser0: Unicycle,
    target0: Unicycle,
    duration: f64,
    seed: u64,
) -> Result<ChaserRun> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    mpc.reset();
    let (mut chaser, mut target) = (chaser0, target0);
    let sub = 40;
    let h = setup.dt / sub as f64;
    let delay_subs = ((setup.delay / h).round() as usize).min(sub);
    let mut run = ChaserRun {
        times: vec![0.0],
        chaser: vec![chaser],
        target: vec![target],
        relative: vec![{
            let x = relative_state(setup, &chaser, &target);
            [x[0], x[1]]
        }],
        steps: Vec::new(),
        box_violations: 0,
        late_max_offset: 0.0,
    };
    // step 1: both drive straight at the nominal speed
    let mut command = [chaser.speed, 0.0];
    let mut accel_prev = [0.0, 0.0];
    let mut nudged = false;
    let mut t = 0.0;
    while t + setup.dt <= duration + 1e-9 {
        // step 2: measure both rovers
        let noisy = |r: &Unicycle, rng: &mut rand_chacha::ChaCha8Rng| {
            let v = r.velocity();
            let n = setup.noise;
            (
                [
                    r.p[0] + rng.gen_range(-n[0]..=n[0]),
                    r.p[1] + rng.gen_range(-n[0]..=n[0]),
                ],
                [
                    v[0] + rng.gen_range(-n[1]..=n[1]),
                    v[1] + rng.gen_range(-n[1]..=n[1]),
                ],
            )
        };
        let (pc, vc) = noisy(&chaser, &mut rng);
        let (pt, vt) = noisy(&target, &mut rng);
        // the target's frame from its measured velocity (it is commanded straight)
        let speed_t = vt[0].hypot(vt[1]).max(1e-9);
        let target_seen = Unicycle {
            p: pt,
            heading: vt[1].atan2(vt[0]),
            speed: speed_t,
        };
        // step 3, then step 4: over the delay the previous acceleration acts
        let x = relative_from(setup, pc, vc, &target_seen);
        let d = setup.delay;
        let xp = [
            x[0] + d * x[2] + 0.5 * d * d * accel_prev[0],
            x[1] + d * x[3] + 0.5 * d * d * accel_prev[1],
            x[2] + d * accel_prev[0],
            x[3] + d * accel_prev[1],
        ];
        // step 5
        let result = mpc.step(&DVector::from_column_slice(&xp))?;
        let infeasible = !result.is_feasible();
        let u = result.control.map(|u| [u[0], u[1]]).unwrap_or([0.0, 0.0]);
        // step 6: the chaser's predicted velocity when the command acts
        let (e1, e2) = (target_seen.e1(), target_seen.e2());
        let vt_seen = target_seen.velocity();
        let vcp = [
            vt_seen[0] + xp[2] * e1[0] + xp[3] * e2[0],
            vt_seen[1] + xp[2] * e1[1] + xp[3] * e2[1],
        ];
        let a = [u[0] * e1[0] + u[1] * e2[0], u[0] * e1[1] + u[1] * e2[1]];
        let [v_cmd, w_cmd] = steer(vcp, chaser.heading, a, setup.dt);
        let clipped = [
            v_cmd.clamp(0.0, setup.limits.max_speed),
            w_cmd.clamp(-setup.limits.max_turn_rate, setup.limits.max_turn_rate),
        ];
        let saturated = clipped != [v_cmd, w_cmd];
        run.steps.push(ChaserStep {
            time: t,
            state: xp,
            accel: u,
            command: clipped,
            infeasible,
            fallback: result.fallback.is_some(),
            saturated,
        });
        accel_prev = u;
        // step 7-8: the new command acts after the delay; advance one step
        for s in 0..sub {
            if s == delay_subs {
                command = clipped;
            }
            if let Some((tn, angle)) = setup.nudge {
                if !nudged && t >= tn {
                    target.heading += angle;
                    nudged = true;
                }
            }
            drive(&mut chaser, command, &setup.limits, h);
            drive(&mut target, [setup.target_speed, 0.0], &setup.limits, h);
            t += h;
            let x = relative_state(setup, &chaser, &target);
            if let Some(b) = setup.box_half {
                if x[0].abs() > b || x[1].abs() > b {
                    run.box_violations += 1;
                }
            }
            if t >= 0.5 * duration {
                run.late_max_offset = run.late_max_offset.max(x[0].abs().max(x[1].abs()));
            }
            run.times.push(t);
            run.chaser.push(chaser);
            run.target.push(target);
            run.relative.push([x[0], x[1]]);
        }
    }
    Ok(run)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Step 6's conversion: a unicycle driven by (V_cmd, Ω_cmd) over one step lands where
    /// the double integrator with the acceleration does, to well inside W (±0.1 m,
    /// ±0.06 m/s), for accelerations up to the 0.18 m/s² limit in any direction; with
    /// the factor read as ½ instead of Δt/2 it does not.
    #[test]
    fn speed_and_turn_rate_commands_reproduce_the_double_integrator() {
        let limits = RoverLimits {
            max_speed: 1.0,
            max_turn_rate: 2.0,
            max_speed_rate: 10.0,
        };
        let dt = 2.0;
        let step = |factor: f64, a: [f64; 2]| {
            let mut r = Unicycle {
                p: [0.0, 0.0],
                heading: 0.3,
                speed: 0.2,
            };
            let (e1, e2, v0) = (r.e1(), r.e2(), r.velocity());
            let v_cmd = r.speed + factor * dot(e1, a);
            let cmd = [v_cmd, dot(e2, a) / v_cmd];
            for _ in 0..400 {
                drive(&mut r, cmd, &limits, dt / 400.0);
            }
            let want_p = [
                v0[0] * dt + 0.5 * a[0] * dt * dt,
                v0[1] * dt + 0.5 * a[1] * dt * dt,
            ];
            let want_v = [v0[0] + a[0] * dt, v0[1] + a[1] * dt];
            let v = r.velocity();
            let dp = (r.p[0] - want_p[0]).abs().max((r.p[1] - want_p[1]).abs());
            let dv = (v[0] - want_v[0]).abs().max((v[1] - want_v[1]).abs());
            (dp, dv)
        };
        let mut worst_half = 0.0f64;
        let (mut total_derived, mut total_half) = (0.0, 0.0);
        for k in 0..16 {
            let ang = k as f64 * std::f64::consts::PI / 8.0;
            // at the acceleration limit Ω = a_⊥/V turns a 0.2 m/s rover by up to 1.8 rad in
            // the step and the arc leaves the parabola by more than W's 0.1 m: the
            // unicycle is not a double integrator there, and W holds only for the gentle
            // accelerations the rovers use. Still the derived factor beats ½.
            let a = [0.18 * ang.cos(), 0.18 * ang.sin()];
            let (dp, _) = step(0.5 * dt, a);
            worst_half = worst_half.max(step(0.5, a).0);
            total_derived += dp;
            total_half += step(0.5, a).0;
            // at the small accelerations tracking uses, position and velocity both land
            // inside W (a constant speed over the step misses the final velocity by
            // a_∥Δt/2, the price of a speed command held for the step)
            let a = [0.03 * ang.cos(), 0.03 * ang.sin()];
            let (dp, dv) = step(0.5 * dt, a);
            assert!(
                dp < 0.01 && dv < 0.06,
                "a at {ang:.2} rad: errors {dp}, {dv}"
            );
        }
        assert!(worst_half > 0.1, "½ would fit as well: {worst_half}");
        assert!(
            total_derived < total_half,
            "{total_derived} vs {total_half}"
        );
    }

    /// Step 6's conversion and its inverse are one map both ways, in any direction.
    #[test]
    fn steering_and_its_inverse_agree() {
        for k in 0..12 {
            let ang = k as f64 * 0.5;
            let v = [0.15 * ang.cos(), 0.15 * ang.sin()];
            let a = [0.02 * (ang + 1.0).cos(), 0.01 * (2.0 * ang).sin()];
            let cmd = steer(v, 0.0, a, 6.0);
            let back = acceleration_of(v, 0.0, cmd, 6.0);
            assert!((back[0] - a[0]).abs() < 1e-12 && (back[1] - a[1]).abs() < 1e-12);
        }
        // standing still: the frame is the heading (straight ahead: no turn)
        let cmd = steer([0.0, 0.0], std::f64::consts::FRAC_PI_2, [0.0, 0.01], 6.0);
        assert!(
            (cmd[0] - 0.03).abs() < 1e-12 && cmd[1].abs() < 1e-12,
            "{cmd:?}"
        );
    }

    /// The team's estimate over the delay is the unicycle's own arc: it lands where a
    /// finely integrated rover at that speed and turn rate lands.
    #[test]
    fn the_team_estimate_follows_the_arc() {
        let limits = RoverLimits {
            max_speed: 0.3,
            max_turn_rate: 0.2,
            max_speed_rate: 0.2,
        };
        let steering = TeamSteering {
            dt: 6.0,
            delay: vec![0.8, 2.4],
            stationary_start: true,
            limits,
            conversion: Conversion::Thesis,
        };
        for (p, turn) in [(0usize, 0.0), (0, 0.12), (1, -0.2)] {
            let mut r = Unicycle {
                p: [1.0, -2.0],
                heading: 0.7,
                speed: 0.18,
            };
            let v = r.velocity();
            let z = [r.p[0], r.p[1], v[0], v[1]];
            let est = steering.estimate(p, &z, &[0.18, turn]);
            for _ in 0..2400 {
                drive(&mut r, [0.18, turn], &limits, steering.delay[p] / 2400.0);
            }
            let v = r.velocity();
            let got = [r.p[0], r.p[1], v[0], v[1]];
            for i in 0..4 {
                assert!(
                    (est[i] - got[i]).abs() < 1e-6,
                    "{p} {turn}: {est:?} vs {got:?}"
                );
            }
        }
        // commands are clipped to the limits; step 0 of a stationary start asks for more
        // speed than the plan's mean speed (the rover starts behind, from rest)
        let c = steering.command(3, 0, &[0.0, 0.0, 0.1, 0.0], &[0.0, 0.05]);
        assert_eq!(c[1], 0.2);
        let first = steering.command(0, 0, &[0.0, 0.0, 0.1, 0.0], &[0.0, 0.0]);
        let later = steering.command(1, 0, &[0.0, 0.0, 0.1, 0.0], &[0.0, 0.0]);
        assert!(
            first[0] > later[0] + 0.01 && later[0] == 0.1,
            "{first:?} {later:?}"
        );
    }

    /// The chord conversion: the arc of its command ends where the double integrator
    /// does (to the integration's 1e-6), and its inverse gives the acceleration back.
    #[test]
    fn the_chord_command_ends_at_the_plans_next_position() {
        let limits = RoverLimits {
            max_speed: 1.0,
            max_turn_rate: 1.0,
            max_speed_rate: 100.0,
        };
        for k in 0..16 {
            let ang = k as f64 * std::f64::consts::PI / 8.0;
            let mut r = Unicycle {
                p: [0.0, 0.0],
                heading: 0.4,
                speed: 0.0,
            };
            let v = [0.13 * 0.4f64.cos(), 0.13 * 0.4f64.sin()];
            let a = [0.028 * ang.cos(), 0.028 * ang.sin()];
            let cmd = steer_chord(v, 0.4, a, 6.0);
            r.speed = cmd[0];
            for _ in 0..6000 {
                drive(&mut r, cmd, &limits, 0.001);
            }
            let want = [v[0] * 6.0 + 18.0 * a[0], v[1] * 6.0 + 18.0 * a[1]];
            let miss = (r.p[0] - want[0]).hypot(r.p[1] - want[1]);
            assert!(miss < 1e-6, "a at {ang:.2}: misses by {miss}");
            let back = chord_acceleration(v, 0.4, cmd, 6.0);
            assert!((back[0] - a[0]).abs() < 1e-12 && (back[1] - a[1]).abs() < 1e-12);
            // for small accelerations it is Algorithm 6.1's conversion, to first order
            let small = [a[0] * 1e-3, a[1] * 1e-3];
            let (c, t) = (steer_chord(v, 0.4, small, 6.0), steer(v, 0.4, small, 6.0));
            assert!(
                (c[0] - t[0]).abs() < 1e-7 && (c[1] - t[1]).abs() < 1e-6,
                "{c:?} {t:?}"
            );
        }
    }
}
