//! Where a UAV can be at each step of a plan that enters its goal box at a fixed step:
//! the positions reachable from its state, intersected with those from which the goal
//! box can still be reached in the steps left. Used by the minimum-time ascent, which
//! asks one fixed arrival at a time: a separation face that no position of the tube can
//! meet is ruled out, one that every position meets needs no binary, and the big-M of
//! the others shrinks to the tube.
//!
//! The bound is outer (every plan of the fixed-arrival subproblem stays inside it): with
//! the speed polygon `P_V = V·P` and force polygon `P_F = F·P` (`P = {v : G v ≤ 1}`, the
//! unit polygon of [`PointMass::polygon`](crate::uav::PointMass::polygon)) and an arrival
//! `x(t+1) ∈ Q(t+1)`,
//! - `r(1) = r(0) + T v(0) + ½T² u(0) ∈ r(0) + T v(0) ⊕ ½T²F·P`;
//! - for `i < t` both `v(i)` and `v(i+1)` are constrained, so the move
//!   `r(i+1) − r(i) = T (v(i) + v(i+1)) / 2 ∈ TV·P`; the last move
//!   `r(t+1) − r(t) = T v(t) + ½T² u(t) ∈ (TV + ½T²F)·P`.
//!
//! Hence `r(j) ∈ r(0) + T v(0) ⊕ (½T²F + (j−1)TV)·P` forward (`+ ½T²F` more at
//! `j = t+1 ≥ 2`); by the force alone, `r(j) = r(0) + jT v(0) + T² Σ_{i<j} (j−i−½) u(i)
//! ∈ r(0) + jT v(0) ⊕ ½T²F j²·P`, which is the tighter of the two for the first few
//! steps (the velocity cannot turn at once); and
//! `r(j) ∈ G ⊕ ((t−j+1)TV + ½T²F)·P` backward (`G` the goal box of `Q(t+1)`, `P`
//! symmetric). The tightened sets `Y(j) ⊆ Y` only shrink the true set.

use nalgebra::{DMatrix, DVector};

/// Slack added to every half-plane so that rounding never cuts a feasible position.
const TUBE_SLACK: f64 = 1e-7;

/// A convex polygon by its vertices (counter-clockwise).
type Polygon = Vec<[f64; 2]>;

/// The positions a fixed-arrival plan can occupy: `ranges[j][axis] = (min, max)` for
/// `j = 0..=t+1`.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct ArrivalTube {
    ranges: Vec<[(f64, f64); 2]>,
}

/// What the tube needs of the vehicle and its goal.
pub(super) struct TubeData<'a> {
    /// `G`: the unit polygon's normals (`sides × 2`).
    pub normals: &'a DMatrix<f64>,
    pub dt: f64,
    pub max_speed: f64,
    pub max_force: f64,
    /// The goal box `[x_lo, x_hi] × [y_lo, y_hi]` of `Q(t+1)`.
    pub goal: [(f64, f64); 2],
}

impl ArrivalTube {
    /// The tube of a plan from state `x` arriving at step `t + 1`; `None` when it is
    /// empty at some step (no plan of the UAV alone arrives then).
    pub(super) fn new(data: &TubeData, x: &DVector<f64>, t: usize) -> Option<Self> {
        let [(xl, xh), (yl, yh)] = data.goal;
        if xl > xh + TUBE_SLACK || yl > yh + TUBE_SLACK {
            return None;
        }
        let unit = unit_vertices(data.normals);
        let h = data.dt;
        let half_f = 0.5 * h * h * data.max_force;
        let step_v = h * data.max_speed;
        let c1 = [x[0] + h * x[2], x[1] + h * x[3]];
        let corners = [[xl, yl], [xh, yl], [xh, yh], [xl, yh]];
        let box_support = |n: [f64; 2]| {
            corners
                .iter()
                .map(|c| n[0] * c[0] + n[1] * c[1])
                .fold(f64::NEG_INFINITY, f64::max)
        };
        let unit_support = |n: [f64; 2]| {
            unit.iter()
                .map(|v| n[0] * v[0] + n[1] * v[1])
                .fold(f64::NEG_INFINITY, f64::max)
        };
        let axes = [[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]];
        let mut ranges = vec![[(x[0], x[0]), (x[1], x[1])]];
        for j in 1..=t + 1 {
            // forward: a scaled copy of P around the ballistic point (the last move of a
            // plan, t → t+1, may add ½T²F to the speed's move)
            let last = if j == t + 1 && t >= 1 { half_f } else { 0.0 };
            let alpha = half_f + (j - 1) as f64 * step_v + last;
            let mut poly: Polygon = unit
                .iter()
                .map(|v| [c1[0] + alpha * v[0], c1[1] + alpha * v[1]])
                .collect();
            // backward: the goal box grown by β·P (its faces: the box's and P's normals)
            let beta = if j == t + 1 {
                0.0
            } else {
                (t + 1 - j) as f64 * step_v + half_f
            };
            for n in axes {
                poly = clip(
                    &poly,
                    n,
                    box_support(n) + beta * unit_support(n) + TUBE_SLACK,
                );
            }
            // the force alone: r(j) = r(0) + jT v(0) + T² Σ_{i<j} (j − i − ½) u(i), with
            // Σ (j − i − ½) = j²/2, so r(j) ∈ r(0) + jT v(0) ⊕ ½T²F j²·P
            let drift = [x[0] + j as f64 * h * x[2], x[1] + j as f64 * h * x[3]];
            let reach_f = half_f * (j * j) as f64;
            for k in 0..data.normals.nrows() {
                let n = [data.normals[(k, 0)], data.normals[(k, 1)]];
                poly = clip(&poly, n, box_support(n) + beta + TUBE_SLACK);
                let at_drift = n[0] * drift[0] + n[1] * drift[1];
                poly = clip(&poly, n, at_drift + reach_f + TUBE_SLACK);
            }
            if poly.is_empty() {
                return None;
            }
            let range = |axis: usize| {
                poly.iter()
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
                        (lo.min(v[axis] - TUBE_SLACK), hi.max(v[axis] + TUBE_SLACK))
                    })
            };
            ranges.push([range(0), range(1)]);
        }
        Some(Self { ranges })
    }

    /// `(min, max)` of `s·r(j)_axis` over the tube; `None` past the arrival step.
    pub(super) fn signed_range(&self, j: usize, axis: usize, s: f64) -> Option<(f64, f64)> {
        let (lo, hi) = self.ranges.get(j)?[axis];
        Some(if s > 0.0 { (lo, hi) } else { (-hi, -lo) })
    }
}

/// The vertices of `{v : G v ≤ 1}` for normals ordered by angle (consecutive faces meet
/// at a vertex), counter-clockwise.
fn unit_vertices(g: &DMatrix<f64>) -> Polygon {
    let s = g.nrows();
    (0..s)
        .map(|k| {
            let (a, b) = (g.row(k), g.row((k + 1) % s));
            let det = a[0] * b[1] - a[1] * b[0];
            [(b[1] - a[1]) / det, (a[0] - b[0]) / det]
        })
        .collect()
}

/// `poly ∩ {r : n·r ≤ h}` (Sutherland–Hodgman for one half-plane).
fn clip(poly: &Polygon, n: [f64; 2], h: f64) -> Polygon {
    let side = |v: &[f64; 2]| n[0] * v[0] + n[1] * v[1] - h;
    let mut out = Vec::with_capacity(poly.len() + 1);
    for (i, a) in poly.iter().enumerate() {
        let b = &poly[(i + 1) % poly.len()];
        let (sa, sb) = (side(a), side(b));
        if sa <= 0.0 {
            out.push(*a);
        }
        if (sa < 0.0 && sb > 0.0) || (sa > 0.0 && sb < 0.0) {
            let w = sa / (sa - sb);
            out.push([a[0] + w * (b[0] - a[0]), a[1] + w * (b[1] - a[1])]);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::uav::PointMass;

    fn data(normals: &DMatrix<f64>, goal: [(f64, f64); 2]) -> TubeData<'_> {
        TubeData {
            normals,
            dt: 1.0,
            max_speed: 0.7,
            max_force: 0.35,
            goal,
        }
    }

    #[test]
    fn unit_polygon_vertices_meet_two_faces() {
        let g = PointMass {
            dt: 1.0,
            max_speed: 1.0,
            max_force: 1.0,
            sides: 8,
        }
        .polygon();
        let v = unit_vertices(&g);
        assert_eq!(v.len(), 8);
        let r = 1.0 / (std::f64::consts::PI / 8.0).cos();
        for (k, p) in v.iter().enumerate() {
            assert!(((p[0] * p[0] + p[1] * p[1]).sqrt() - r).abs() < 1e-12);
            let tight = (0..8)
                .filter(|&i| (g[(i, 0)] * p[0] + g[(i, 1)] * p[1] - 1.0).abs() < 1e-12)
                .count();
            assert_eq!(tight, 2, "vertex {k}");
        }
    }

    #[test]
    fn a_too_early_arrival_has_no_tube_and_the_tube_narrows_to_the_goal() {
        let g = PointMass {
            dt: 1.0,
            max_speed: 0.7,
            max_force: 0.35,
            sides: 8,
        }
        .polygon();
        let x = DVector::from_vec(vec![-5.0, 0.0, 0.5, 0.0]);
        let goal = [(4.8, 5.2), (-0.2, 0.2)];
        let d = data(&g, goal);
        // to x ≥ 4.8: r(1) ≤ −4.5 + 0.175, then 0.7 per step and 0.175 more on the last:
        // r(t+1) ≤ −4.15 + 0.7 t reaches 4.8 first at t = 13
        assert!(ArrivalTube::new(&d, &x, 12).is_none());
        let tube = ArrivalTube::new(&d, &x, 13).expect("reachable");
        let (lo, hi) = tube.signed_range(14, 0, 1.0).unwrap();
        assert!(lo >= 4.8 - 1e-6 && hi <= 5.2 + 1e-6);
        assert!(tube.signed_range(15, 0, 1.0).is_none());
        // backward at step 13: at least 4.8 − 0.875
        let (lo, _) = tube.signed_range(13, 0, 1.0).unwrap();
        assert!((lo - 3.925).abs() < 1e-6, "{lo}");
        // x(1) within ½T²F of the ballistic point
        let (lo, hi) = tube.signed_range(1, 0, 1.0).unwrap();
        assert!(lo >= -4.5 - 0.175 - 1e-6 && hi <= -4.5 + 0.175 + 1e-6);
        let (nlo, nhi) = tube.signed_range(1, 0, -1.0).unwrap();
        assert!((nlo + hi).abs() < 1e-12 && (nhi + lo).abs() < 1e-12);
    }
}
