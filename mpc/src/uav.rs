//! The UAV model of thesis Section 4.6.1 (after its Ref. \[38\]): a unit point mass in 2-D,
//! state `x = (r, v)` (position, velocity), input the force `f`, zero-order hold over the
//! step `T`. The limits `‖v‖₂ ≤ V` and `‖f‖₂ ≤ F` are polygons `G v ≤ 1V`, `G f ≤ 1F`
//! whose rows are unit vectors at `2πk/sides` (4.13a, 4.13b): the polygon circumscribes
//! the circle, so a speed of up to `V / cos(π/sides)` can occur along a vertex direction
//! (the thesis's form; more sides shrink the excess: 8 % at 8 sides, 2 % at 16).

use crate::error::{MpcError, Result};
use crate::sets::HPolytope;
use crate::system::LinearSystem;
use nalgebra::{DMatrix, DVector};

/// A unit point mass in 2-D with polygon speed and force limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointMass {
    /// Step length `T`.
    pub dt: f64,
    /// `V`.
    pub max_speed: f64,
    /// `F`.
    pub max_force: f64,
    /// Sides of both limit polygons.
    pub sides: usize,
}

impl PointMass {
    fn check(&self) -> Result<()> {
        for (name, v) in [
            ("step length T", self.dt),
            ("speed limit V", self.max_speed),
            ("force limit F", self.max_force),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(MpcError::OutOfRange {
                    what: format!("UAV {name}"),
                    requirement: "finite and > 0",
                    value: v,
                });
            }
        }
        if self.sides < 3 {
            return Err(MpcError::Design(format!(
                "UAV limit polygons need at least 3 sides, got {}",
                self.sides
            )));
        }
        Ok(())
    }

    /// The rows of `G`: unit vectors at angles `2πk/sides`. The components that are
    /// exactly zero (at multiples of 90°) are made so: `cos(π/2)` is 6e-17 in floating
    /// point, and such entries made HiGHS warn on every MILP it was given (it drops
    /// matrix entries below 1e-9) and the agents' logs overflow with the warnings.
    pub fn polygon(&self) -> DMatrix<f64> {
        DMatrix::from_fn(self.sides, 2, |k, c| {
            let a = 2.0 * std::f64::consts::PI * k as f64 / self.sides as f64;
            let v = if c == 0 { a.cos() } else { a.sin() };
            if v.abs() < 1e-12 {
                0.0
            } else {
                v
            }
        })
    }

    /// `x(k+1) = A x + B f` (ZOH), and outputs `y = ([0 G] x, G f)` so that the limits
    /// are `y ≤ (1V, 1F)`.
    pub fn system(&self) -> Result<LinearSystem> {
        self.check()?;
        let t = self.dt;
        let mut a = DMatrix::identity(4, 4);
        a[(0, 2)] = t;
        a[(1, 3)] = t;
        let mut b = DMatrix::zeros(4, 2);
        b[(0, 0)] = 0.5 * t * t;
        b[(1, 1)] = 0.5 * t * t;
        b[(2, 0)] = t;
        b[(3, 1)] = t;
        let g = self.polygon();
        let s = self.sides;
        let mut c = DMatrix::zeros(2 * s, 4);
        c.view_mut((0, 2), (s, 2)).copy_from(&g);
        let mut d = DMatrix::zeros(2 * s, 2);
        d.view_mut((s, 0), (s, 2)).copy_from(&g);
        LinearSystem::new(a, b, c, d)
    }

    /// `Y = {y : y ≤ (1V, 1F)}` for [`PointMass::system`]'s outputs.
    pub fn constraints(&self) -> Result<HPolytope> {
        self.check()?;
        let s = self.sides;
        HPolytope::new(
            DMatrix::identity(2 * s, 2 * s),
            DVector::from_fn(2 * s, |i, _| {
                if i < s {
                    self.max_speed
                } else {
                    self.max_force
                }
            }),
        )
    }

    /// `[I 0]`: the position part of the state.
    pub fn position_map() -> DMatrix<f64> {
        DMatrix::from_row_slice(2, 4, &[1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn polygon_limits_circumscribe_the_circle() {
        let m = PointMass {
            dt: 1.0,
            max_speed: 1.0,
            max_force: 0.5,
            sides: 8,
        };
        let sys = m.system().unwrap();
        let y = m.constraints().unwrap();
        // a velocity of norm V in any direction satisfies the polygon
        for k in 0..32 {
            let a = k as f64 * 0.2;
            let x = DVector::from_vec(vec![0.0, 0.0, a.cos(), a.sin()]);
            let u = DVector::from_vec(vec![0.5 * a.cos(), 0.5 * a.sin()]);
            assert!(y.contains(&sys.output(&x, &u), 1e-12));
        }
        // along a vertex direction up to V / cos(π/8)
        let a = std::f64::consts::PI / 8.0;
        let s = 1.0 / a.cos();
        let x = DVector::from_vec(vec![0.0, 0.0, s * a.cos(), s * a.sin()]);
        assert!(y.contains(&sys.output(&x, &DVector::zeros(2)), 1e-12));
        let x = x * 1.001;
        assert!(!y.contains(&sys.output(&x, &DVector::zeros(2)), 1e-12));
        // a unit force for one step from rest: position T²/2, velocity T
        let xn = sys.step(&DVector::zeros(4), &DVector::from_vec(vec![1.0, 0.0]));
        assert!((xn[0] - 0.5).abs() < 1e-15 && (xn[2] - 1.0).abs() < 1e-15);
        assert!(PointMass { sides: 2, ..m }.system().is_err());
    }
}
