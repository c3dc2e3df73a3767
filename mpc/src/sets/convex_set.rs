//! Convex sets described by their support functions.

use super::lifted::Lifted;
use super::HPolytope;
use crate::error::{dim_err, MpcError, Result, SetError};
use nalgebra::{DMatrix, DVector};

/// Most vertices a vertex enumeration may produce (guards `2^n` blow-ups).
pub const MAX_VERTICES: usize = 1 << 16;

/// A compact convex set, represented so that its support function
/// `h_S(c) = max {cᵀs : s ∈ S}` is cheap (closed form) or one LP (polytopes).
#[derive(Debug, Clone, PartialEq)]
pub enum ConvexSet {
    /// H-polytope (support by LP).
    Polytope(HPolytope),
    /// `{x : lower ≤ x ≤ upper}`.
    Box {
        /// Lower corner, one entry per coordinate (finite).
        lower: DVector<f64>,
        /// Upper corner, one entry per coordinate (finite, ≥ `lower`).
        upper: DVector<f64>,
    },
    /// `{x : ‖x − center‖₂ ≤ radius}`.
    Ball {
        /// Centre of the ball.
        center: DVector<f64>,
        /// Euclidean radius (finite, ≥ 0).
        radius: f64,
    },
    /// A single point.
    Point(DVector<f64>),
    /// Linear image `M·S` (eq. 2.12).
    Image {
        /// The linear map M, `m × dim S`.
        map: DMatrix<f64>,
        /// The set S being mapped.
        set: Box<ConvexSet>,
    },
    /// Minkowski sum `S₁ ⊕ S₂ ⊕ …`.
    Sum(Vec<ConvexSet>),
    /// Cartesian product `S₁ × S₂ × …`.
    Product(Vec<ConvexSet>),
}

impl ConvexSet {
    /// `{x : |x_i| ≤ h_i}`.
    pub fn symmetric_box(half_widths: DVector<f64>) -> Self {
        ConvexSet::Box {
            lower: -&half_widths,
            upper: half_widths,
        }
    }

    /// `M·S`, checking dimensions.
    pub fn image(map: DMatrix<f64>, set: ConvexSet) -> Result<Self> {
        if map.ncols() != set.dim() {
            return Err(dim_err(
                "linear image: columns of the map (= set dimension)",
                set.dim(),
                map.ncols(),
            ));
        }
        Ok(ConvexSet::Image {
            map,
            set: Box::new(set),
        })
    }

    /// Minkowski sum, checking dimensions.
    pub fn sum(parts: Vec<ConvexSet>) -> Result<Self> {
        let d = parts.first().map_or(0, |p| p.dim());
        if let Some(p) = parts.iter().find(|p| p.dim() != d) {
            return Err(dim_err("Minkowski sum operand", d, p.dim()));
        }
        if parts.is_empty() {
            return Err(MpcError::Set(SetError::Other(
                "Minkowski sum of no sets".into(),
            )));
        }
        Ok(ConvexSet::Sum(parts))
    }

    /// Checks a disturbance set W of a system with `nx` states: [`ConvexSet::validate`]
    /// and `dim W = nx`.
    pub fn validate_disturbance(&self, nx: usize) -> Result<()> {
        self.validate()?;
        if self.dim() != nx {
            return Err(dim_err(
                "disturbance set W dimension (= states)",
                nx,
                self.dim(),
            ));
        }
        Ok(())
    }

    /// Checks the internal consistency of a set built by hand (box bounds ordered,
    /// radius non-negative, dimensions of images and sums).
    pub fn validate(&self) -> Result<()> {
        match self {
            ConvexSet::Polytope(_) | ConvexSet::Point(_) => Ok(()),
            ConvexSet::Box { lower, upper } => {
                if lower.len() != upper.len() {
                    return Err(dim_err("box bounds", lower.len(), upper.len()));
                }
                if let Some(i) = (0..lower.len()).find(|&i| {
                    !(lower[i].is_finite() && upper[i].is_finite() && lower[i] <= upper[i])
                }) {
                    return Err(MpcError::Set(SetError::Other(format!(
                        "box coordinate {i}: need finite lower <= upper, got [{}, {}]",
                        lower[i], upper[i]
                    ))));
                }
                Ok(())
            }
            ConvexSet::Ball { radius, .. } => {
                if !(radius.is_finite() && *radius >= 0.0) {
                    return Err(MpcError::Set(SetError::Other(format!(
                        "ball radius must be finite and >= 0, got {radius}"
                    ))));
                }
                Ok(())
            }
            ConvexSet::Image { map, set } => {
                if map.ncols() != set.dim() {
                    return Err(dim_err("linear image map columns", set.dim(), map.ncols()));
                }
                set.validate()
            }
            ConvexSet::Sum(parts) => {
                let d = self.dim();
                for p in parts {
                    if p.dim() != d {
                        return Err(dim_err("Minkowski sum operand", d, p.dim()));
                    }
                    p.validate()?;
                }
                Ok(())
            }
            ConvexSet::Product(parts) => parts.iter().try_for_each(|p| p.validate()),
        }
    }

    /// True when the set has no point (only polytopes can be empty once validated).
    pub fn is_empty(&self) -> Result<bool> {
        Ok(match self {
            ConvexSet::Polytope(p) => p.is_empty()?,
            ConvexSet::Box { lower, upper } => lower.iter().zip(upper.iter()).any(|(l, u)| l > u),
            ConvexSet::Ball { radius, .. } => *radius < 0.0,
            ConvexSet::Point(_) => false,
            ConvexSet::Image { set, .. } => set.is_empty()?,
            ConvexSet::Sum(parts) | ConvexSet::Product(parts) => {
                let mut any = false;
                for p in parts {
                    any |= p.is_empty()?;
                }
                any
            }
        })
    }

    /// Ambient dimension.
    pub fn dim(&self) -> usize {
        match self {
            ConvexSet::Polytope(p) => p.dim(),
            ConvexSet::Box { lower, .. } => lower.len(),
            ConvexSet::Ball { center, .. } => center.len(),
            ConvexSet::Point(p) => p.len(),
            ConvexSet::Image { map, .. } => map.nrows(),
            ConvexSet::Sum(parts) => parts.first().map_or(0, |p| p.dim()),
            ConvexSet::Product(parts) => parts.iter().map(|p| p.dim()).sum(),
        }
    }

    /// Support function `h_S(c) = max {cᵀs : s ∈ S}`.
    pub fn support(&self, c: &DVector<f64>) -> Result<f64> {
        if c.len() != self.dim() {
            return Err(dim_err("support direction", self.dim(), c.len()));
        }
        Ok(match self {
            ConvexSet::Polytope(p) => p.support(c)?,
            ConvexSet::Box { lower, upper } => (0..c.len())
                .map(|i| {
                    if c[i] >= 0.0 {
                        c[i] * upper[i]
                    } else {
                        c[i] * lower[i]
                    }
                })
                .sum(),
            ConvexSet::Ball { center, radius } => c.dot(center) + radius * c.norm(),
            ConvexSet::Point(p) => c.dot(p),
            ConvexSet::Image { map, set } => set.support(&(map.transpose() * c))?,
            ConvexSet::Sum(parts) => {
                let mut s = 0.0;
                for p in parts {
                    s += p.support(c)?;
                }
                s
            }
            ConvexSet::Product(parts) => {
                let mut s = 0.0;
                let mut off = 0;
                for p in parts {
                    let d = p.dim();
                    s += p.support(&c.rows(off, d).into_owned())?;
                    off += d;
                }
                s
            }
        })
    }

    /// Smallest box containing the set: `(−h(−e_i), h(e_i))` per coordinate.
    pub fn bounding_box(&self) -> Result<(DVector<f64>, DVector<f64>)> {
        let n = self.dim();
        let mut lo = DVector::zeros(n);
        let mut hi = DVector::zeros(n);
        for i in 0..n {
            let mut e = DVector::zeros(n);
            e[i] = 1.0;
            hi[i] = self.support(&e)?;
            lo[i] = -self.support(&(-e))?;
        }
        Ok((lo, hi))
    }

    /// Finite set of points whose convex hull is the set (the vertices, possibly with some
    /// extra non-extreme points for sums and images). Available for boxes, points,
    /// images, sums and products of those, and 2-D polytopes. Balls have no finite
    /// vertex set and give an error, as do higher-dimensional H-polytopes.
    pub fn vertices(&self) -> Result<Vec<DVector<f64>>> {
        let v = match self {
            ConvexSet::Point(p) => vec![p.clone()],
            ConvexSet::Box { lower, upper } => {
                let n = lower.len();
                let free: Vec<usize> = (0..n).filter(|&i| upper[i] > lower[i]).collect();
                if free.len() > 16 {
                    return Err(MpcError::Set(SetError::Other(format!(
                        "box with {} free coordinates has too many vertices",
                        free.len()
                    ))));
                }
                (0..(1usize << free.len()))
                    .map(|mask| {
                        let mut v = lower.clone();
                        for (bit, &i) in free.iter().enumerate() {
                            if mask >> bit & 1 == 1 {
                                v[i] = upper[i];
                            }
                        }
                        v
                    })
                    .collect()
            }
            ConvexSet::Ball { .. } => {
                return Err(MpcError::Set(SetError::Other(
                    "a ball has no finite vertex set".into(),
                )));
            }
            ConvexSet::Polytope(p) => p.vertices_2d()?,
            ConvexSet::Image { map, set } => set.vertices()?.iter().map(|v| map * v).collect(),
            ConvexSet::Sum(parts) => {
                let mut acc = vec![DVector::zeros(self.dim())];
                for p in parts {
                    let vs = p.vertices()?;
                    if acc.len() * vs.len() > MAX_VERTICES {
                        return Err(MpcError::Set(SetError::Other(
                            "Minkowski sum has too many vertex combinations".into(),
                        )));
                    }
                    acc = acc
                        .iter()
                        .flat_map(|a| vs.iter().map(move |v| a + v))
                        .collect();
                }
                acc
            }
            ConvexSet::Product(parts) => {
                let mut acc: Vec<Vec<f64>> = vec![Vec::new()];
                for p in parts {
                    let vs = p.vertices()?;
                    if acc.len() * vs.len() > MAX_VERTICES {
                        return Err(MpcError::Set(SetError::Other(
                            "Cartesian product has too many vertex combinations".into(),
                        )));
                    }
                    acc = acc
                        .iter()
                        .flat_map(|a| {
                            vs.iter().map(move |v| {
                                let mut w = a.clone();
                                w.extend(v.iter());
                                w
                            })
                        })
                        .collect();
                }
                acc.into_iter().map(DVector::from_vec).collect()
            }
        };
        Ok(v)
    }

    /// Membership with absolute tolerance `tol`. Closed form for polytopes, boxes, balls
    /// and points; for images and Minkowski sums one feasibility problem
    /// `∃z: T z + t = x` (to `tol` per coordinate) over the set's lifted description.
    pub fn contains(&self, x: &DVector<f64>, tol: f64) -> Result<bool> {
        if x.len() != self.dim() {
            return Err(dim_err("membership point", self.dim(), x.len()));
        }
        Ok(match self {
            ConvexSet::Polytope(p) => p.contains(x, tol),
            ConvexSet::Box { lower, upper } => {
                (0..x.len()).all(|i| x[i] >= lower[i] - tol && x[i] <= upper[i] + tol)
            }
            ConvexSet::Ball { center, radius } => (x - center).norm() <= radius + tol,
            ConvexSet::Point(p) => (x - p).amax() <= tol,
            ConvexSet::Product(parts) => {
                let mut off = 0;
                let mut ok = true;
                for p in parts {
                    let d = p.dim();
                    ok &= p.contains(&x.rows(off, d).into_owned(), tol)?;
                    off += d;
                }
                ok
            }
            ConvexSet::Image { .. } | ConvexSet::Sum(_) => Lifted::of(self).contains(x, tol)?,
        })
    }

    /// Largest Euclidean norm `max {‖T s‖₂ : s ∈ S}`: exact over the vertices when they
    /// can be enumerated, exact for balls, and otherwise an upper bound (2-D: from 720
    /// support directions, inflated by 1/cos(π/720); higher dimensions: the norm of the
    /// per-coordinate support bounds). Used to tighten second-order-cone output
    /// constraints (Remark 2.7).
    pub fn max_norm_of_image(&self, t: &DMatrix<f64>) -> Result<f64> {
        if t.ncols() != self.dim() {
            return Err(dim_err("norm-bound map columns", self.dim(), t.ncols()));
        }
        if let ConvexSet::Ball { center, radius } = self {
            // ‖T(c + r v)‖ ≤ ‖Tc‖ + r σ_max(T); exact when c = 0.
            let smax = if t.nrows() == 0 {
                0.0
            } else {
                crate::linalg::singular_values(t).max()
            };
            return Ok((t * center).norm() + radius * smax);
        }
        if let Ok(vs) = self.vertices() {
            return Ok(vs.iter().map(|v| (t * v).norm()).fold(0.0, f64::max));
        }
        let img = ConvexSet::image(t.clone(), self.clone())?;
        if t.nrows() == 2 {
            let n = 720;
            let mut best = 0.0_f64;
            for k in 0..n {
                let th = 2.0 * std::f64::consts::PI * k as f64 / n as f64;
                best = best.max(img.support(&DVector::from_vec(vec![th.cos(), th.sin()]))?);
            }
            return Ok(best / (std::f64::consts::PI / n as f64).cos());
        }
        let (lo, hi) = img.bounding_box()?;
        Ok(lo
            .iter()
            .zip(hi.iter())
            .map(|(a, b)| a.abs().max(b.abs()).powi(2))
            .sum::<f64>()
            .sqrt())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn support_of_image_sum_and_product() {
        let b = DMatrix::from_row_slice(2, 1, &[0.5, 1.0]);
        let w =
            ConvexSet::image(b, ConvexSet::symmetric_box(DVector::from_vec(vec![0.3]))).unwrap();
        // h_W(e1) = 0.15, h_W(e2) = 0.3
        assert!((w.support(&DVector::from_vec(vec![1.0, 0.0])).unwrap() - 0.15).abs() < 1e-12);
        assert!((w.support(&DVector::from_vec(vec![0.0, -1.0])).unwrap() - 0.3).abs() < 1e-12);
        let s = ConvexSet::sum(vec![w.clone(), w.clone()]).unwrap();
        assert!((s.support(&DVector::from_vec(vec![0.0, 1.0])).unwrap() - 0.6).abs() < 1e-12);
        let p = ConvexSet::Product(vec![
            w,
            ConvexSet::Ball {
                center: DVector::zeros(2),
                radius: 2.0,
            },
        ]);
        assert_eq!(p.dim(), 4);
        let c = DVector::from_vec(vec![0.0, 1.0, 3.0, 4.0]);
        assert!((p.support(&c).unwrap() - (0.3 + 10.0)).abs() < 1e-12);
    }

    #[test]
    fn vertices_and_max_norm() {
        let sq = ConvexSet::symmetric_box(DVector::from_vec(vec![1.0, 1.0]));
        assert_eq!(sq.vertices().unwrap().len(), 4);
        let t = DMatrix::identity(2, 2);
        assert!((sq.max_norm_of_image(&t).unwrap() - 2f64.sqrt()).abs() < 1e-12);
        // the polygon bound for a polytope is an upper bound within 1e-4
        let poly = ConvexSet::Polytope(
            HPolytope::symmetric_box(&DVector::from_vec(vec![1.0, 1.0, 1.0])).unwrap(),
        );
        let t3 = DMatrix::from_row_slice(2, 3, &[1.0, 0.0, 0.0, 0.0, 1.0, 0.0]);
        let bound = poly.max_norm_of_image(&t3).unwrap();
        assert!(bound >= 2f64.sqrt() - 1e-9 && bound <= 2f64.sqrt() * 1.0001);
        let ball = ConvexSet::Ball {
            center: DVector::zeros(2),
            radius: 2.0,
        };
        assert!((ball.max_norm_of_image(&(t * 3.0)).unwrap() - 6.0).abs() < 1e-12);
    }

    #[test]
    fn membership_in_images_and_sums() {
        // W = {B z : |z| ≤ 0.3}: a segment in the plane
        let b = DMatrix::from_row_slice(2, 1, &[0.5, 1.0]);
        let w =
            ConvexSet::image(b, ConvexSet::symmetric_box(DVector::from_vec(vec![0.3]))).unwrap();
        assert!(w
            .contains(&DVector::from_vec(vec![0.15, 0.3]), 1e-9)
            .unwrap());
        assert!(w
            .contains(&DVector::from_vec(vec![-0.05, -0.1]), 1e-9)
            .unwrap());
        assert!(!w
            .contains(&DVector::from_vec(vec![0.15, 0.2]), 1e-6)
            .unwrap()); // off the segment
        assert!(!w
            .contains(&DVector::from_vec(vec![0.2, 0.4]), 1e-6)
            .unwrap()); // beyond its end
                        // ball ⊕ box, and a point offset
        let s = ConvexSet::sum(vec![
            ConvexSet::Ball {
                center: DVector::zeros(2),
                radius: 1.0,
            },
            ConvexSet::symmetric_box(DVector::from_vec(vec![1.0, 0.0])),
            ConvexSet::Point(DVector::from_vec(vec![0.0, 2.0])),
        ])
        .unwrap();
        assert!(s
            .contains(&DVector::from_vec(vec![1.9, 2.0]), 1e-7)
            .unwrap());
        assert!(s
            .contains(&DVector::from_vec(vec![1.0, 2.99]), 1e-7)
            .unwrap());
        assert!(!s
            .contains(&DVector::from_vec(vec![1.0, 3.1]), 1e-7)
            .unwrap());
        assert!(!s
            .contains(&DVector::from_vec(vec![2.1, 2.0]), 1e-7)
            .unwrap());
    }

    #[test]
    fn invalid_box_is_reported() {
        let b = ConvexSet::Box {
            lower: DVector::from_vec(vec![1.0]),
            upper: DVector::from_vec(vec![0.0]),
        };
        assert!(b.validate().is_err());
    }
}
