//! The referee's side of a UAV team: the true step `x⁺ = A x + B (u + f̃)`, the
//! separation along the exact paths and the speed and force polygons.

use super::UavTeamDesign;
use crate::error::Result;
use crate::tightening::OutputConstraints;
use nalgebra::DVector;

/// One step of the true UAVs: `x⁺ = A x + B (u + f̃)` for those flying (the force held
/// over the step); an arrived UAV stays where it is. Returns the next states and the
/// true accelerations `u + f̃` (zero for arrived UAVs).
pub fn advance(
    d: &UavTeamDesign,
    xs: &[DVector<f64>],
    flying: &[usize],
    controls: &[Option<DVector<f64>>],
    forces: &[DVector<f64>],
) -> (Vec<DVector<f64>>, Vec<DVector<f64>>) {
    let sys = &d.vehicles[0].spec.system;
    let mut next = xs.to_vec();
    let mut acc = vec![DVector::zeros(2); xs.len()];
    for &p in flying {
        if let Some(u) = &controls[p] {
            next[p] = &sys.a * &xs[p] + &sys.b * (u + &forces[p]);
            acc[p] = u + &forces[p];
        }
    }
    (next, acc)
}

/// The exact state of a point mass `tau` after `start` under piecewise-constant
/// accelerations `(duration, acceleration)` (the last piece extended): a command that
/// came late, or a UAV's control interval across the referee's window.
pub fn path_at(start: &DVector<f64>, pieces: &[(f64, [f64; 2])], tau: f64) -> [f64; 4] {
    let (mut r, mut v) = ([start[0], start[1]], [start[2], start[3]]);
    let mut left = tau;
    let n = pieces.len();
    for (i, (d, a)) in pieces.iter().enumerate() {
        let s = if i + 1 == n { left } else { d.min(left) };
        for ax in 0..2 {
            r[ax] += v[ax] * s + 0.5 * a[ax] * s * s;
            v[ax] += a[ax] * s;
        }
        left -= s;
        if left <= 0.0 {
            break;
        }
    }
    [r[0], r[1], v[0], v[1]]
}

/// The referee's separation check of one step, for the pairs both flying.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SeparationCheck {
    /// Smallest `‖r_p − r_q‖∞` at the sample `kT`.
    pub at_sample: f64,
    /// Smallest along the exact paths over `[kT, (k+1)T]` (21 points).
    pub continuous: f64,
    /// Instants (of the 21 per pair) closer than `L`.
    pub violations: usize,
    /// The pair at the sample's smallest separation (`None` with fewer than two flying).
    pub closest: Option<[usize; 2]>,
}

impl SeparationCheck {
    /// The check over the pairs of `flying`, with `at(i, τ)` UAV i's true position at
    /// τ ∈ [0, dt] into the step, judged at 21 instants (ends included) against `separation`.
    pub fn over(
        flying: &[usize],
        separation: f64,
        dt: f64,
        at: impl Fn(usize, f64) -> [f64; 2],
    ) -> Self {
        let instants: Vec<f64> = (0..=20).map(|t| t as f64 / 20.0 * dt).collect();
        Self::at_instants(flying, separation, &instants, 0.0, |i, tau| {
            Some(at(i, tau))
        })
    }

    /// The check over the pairs of `present` at the given `instants`, with `at(i, τ)`
    /// UAV i's true position at τ (`None`: not there then, e.g. before its first
    /// interval); `sample` is the instant whose separations are the sample's. The one
    /// pairwise loop of every UAV referee (with delays the instants are the team's
    /// common timeline).
    pub fn at_instants(
        present: &[usize],
        separation: f64,
        instants: &[f64],
        sample: f64,
        at: impl Fn(usize, f64) -> Option<[f64; 2]>,
    ) -> Self {
        let mut out = SeparationCheck {
            at_sample: f64::INFINITY,
            continuous: f64::INFINITY,
            violations: 0,
            closest: None,
        };
        for &tau in instants {
            let pos: Vec<Option<[f64; 2]>> = present.iter().map(|&p| at(p, tau)).collect();
            for a in 0..present.len() {
                for b in a + 1..present.len() {
                    let (Some(rp), Some(rq)) = (pos[a], pos[b]) else {
                        continue;
                    };
                    let sep = (rp[0] - rq[0]).abs().max((rp[1] - rq[1]).abs());
                    if tau == sample && sep < out.at_sample {
                        out.at_sample = sep;
                        out.closest = Some([present[a], present[b]]);
                    }
                    out.continuous = out.continuous.min(sep);
                    if sep < separation - 1e-9 {
                        out.violations += 1;
                    }
                }
            }
        }
        out
    }
}

/// Separation between the UAVs `flying` from states `xs` with true accelerations `acc`
/// held over the step (the double integrator's exact path is quadratic in time).
pub fn separation_check(
    d: &UavTeamDesign,
    xs: &[DVector<f64>],
    acc: &[DVector<f64>],
    flying: &[usize],
) -> SeparationCheck {
    SeparationCheck::over(flying, d.spec.separation, d.spec.vehicle.dt, |i, tau| {
        let (x, a) = (&xs[i], &acc[i]);
        [
            x[0] + x[2] * tau + 0.5 * a[0] * tau * tau,
            x[1] + x[3] * tau + 0.5 * a[1] * tau * tau,
        ]
    })
}

/// True when UAV `p`'s applied control `u` at `x` leaves the speed or force polygons.
pub fn limits_violated(d: &UavTeamDesign, x: &DVector<f64>, u: &DVector<f64>) -> Result<bool> {
    let y = OutputConstraints::polytopic(d.spec.vehicle.constraints()?);
    let sys = &d.vehicles[0].spec.system;
    Ok(y.violated(&sys.output(x, u), crate::simulate::VIOLATION_TOL))
}
