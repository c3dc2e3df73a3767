//! Drawing disturbances from a set: uniformly, or from its extreme points
//! (the worst-case "vertices" mode).

use super::{ConvexSet, HPolytope};
use crate::error::{MpcError, Result, SetError};
use nalgebra::{DMatrix, DVector};
use rand::Rng;

/// How disturbances are drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SampleMode {
    /// Uniform on boxes, balls and polytopes (rejection sampling); images map a uniform
    /// sample; sums add independent samples of their parts.
    Uniform,
    /// A random extreme point: box corners, points on a ball's sphere, polytope vertices
    /// (2-D), images/sums/products of those.
    Vertices,
}

/// A sampler prepared once for a set (bounding boxes and vertex lists precomputed).
#[derive(Debug, Clone)]
pub struct SetSampler {
    node: Node,
    dim: usize,
}

#[derive(Debug, Clone)]
enum Node {
    Box(DVector<f64>, DVector<f64>),
    Ball(DVector<f64>, f64),
    Point(DVector<f64>),
    Image(DMatrix<f64>, Box<Node>),
    Sum(Vec<Node>),
    Product(Vec<Node>),
    Rejection(HPolytope, DVector<f64>, DVector<f64>),
    Finite(Vec<DVector<f64>>),
}

impl SetSampler {
    /// Prepares a sampler for `set` in `mode` (errors for an empty polytope, one with
    /// equalities or without interior, or one too thin for rejection from its bounding box).
    pub fn new(set: &ConvexSet, mode: SampleMode) -> Result<Self> {
        Ok(Self {
            node: build(set, mode)?,
            dim: set.dim(),
        })
    }

    /// Dimension of the samples.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// One draw from the set.
    pub fn sample<R: Rng + ?Sized>(&self, rng: &mut R) -> DVector<f64> {
        draw(&self.node, rng)
    }
}

fn build(set: &ConvexSet, mode: SampleMode) -> Result<Node> {
    Ok(match (set, mode) {
        (ConvexSet::Box { lower, upper }, SampleMode::Uniform) => {
            Node::Box(lower.clone(), upper.clone())
        }
        (ConvexSet::Box { .. }, SampleMode::Vertices) => finite(set.vertices()?)?,
        (ConvexSet::Ball { center, radius }, _) => Node::Ball(
            center.clone(),
            if mode == SampleMode::Vertices {
                -radius
            } else {
                *radius
            },
        ),
        (ConvexSet::Point(p), _) => Node::Point(p.clone()),
        (ConvexSet::Image { map, set }, _) => Node::Image(map.clone(), Box::new(build(set, mode)?)),
        (ConvexSet::Sum(parts), _) => Node::Sum(
            parts
                .iter()
                .map(|p| build(p, mode))
                .collect::<Result<_>>()?,
        ),
        (ConvexSet::Product(parts), _) => Node::Product(
            parts
                .iter()
                .map(|p| build(p, mode))
                .collect::<Result<_>>()?,
        ),
        (ConvexSet::Polytope(p), SampleMode::Uniform) => {
            let (lo, hi) = set.bounding_box()?;
            if p.e.nrows() > 0 {
                return Err(MpcError::Set(SetError::Other("uniform sampling of a polytope with equalities is not supported; give the disturbance as a linear image of a box".into())));
            }
            if let Some((_, r)) = p.chebyshev_center()? {
                if r <= 1e-9 * (&hi - &lo).amax().max(1.0) {
                    return Err(MpcError::Set(SetError::Other(
                        "cannot sample uniformly from a polytope without interior".into(),
                    )));
                }
            } else {
                return Err(MpcError::Set(SetError::SampleEmpty));
            }
            // rejection from the bounding box must accept often enough to terminate
            let volume_ratio = acceptance_estimate(p, &lo, &hi);
            if volume_ratio < 1e-4 {
                return Err(MpcError::Set(SetError::Other(format!(
                    "polytope fills only {volume_ratio:.1e} of its bounding box: too thin for rejection sampling; \
                     give the disturbance as a linear image of a box"
                ))));
            }
            Node::Rejection(p.clone(), lo, hi)
        }
        (ConvexSet::Polytope(_), SampleMode::Vertices) => finite(set.vertices()?)?,
    })
}

fn finite(vertices: Vec<DVector<f64>>) -> Result<Node> {
    if vertices.is_empty() {
        return Err(MpcError::Set(SetError::VerticesOfEmpty));
    }
    Ok(Node::Finite(vertices))
}

fn draw<R: Rng + ?Sized>(node: &Node, rng: &mut R) -> DVector<f64> {
    match node {
        Node::Box(lo, hi) => DVector::from_fn(lo.len(), |i, _| {
            if hi[i] > lo[i] {
                rng.gen_range(lo[i]..=hi[i])
            } else {
                lo[i]
            }
        }),
        Node::Ball(c, r) => {
            // direction from normalised Gaussians; radius ∝ U^{1/n} for uniform volume,
            // and a negative stored radius means "on the sphere" (vertices mode)
            let n = c.len();
            let mut v = DVector::from_fn(n, |_, _| gaussian(rng));
            let nv = v.norm().max(f64::MIN_POSITIVE);
            v /= nv;
            let rad = if *r < 0.0 {
                -r
            } else {
                r * rng.gen::<f64>().powf(1.0 / n as f64)
            };
            c + v * rad
        }
        Node::Point(p) => p.clone(),
        Node::Image(m, inner) => m * draw(inner, rng),
        Node::Sum(parts) => {
            let mut it = parts.iter();
            let mut acc = draw(it.next().expect("non-empty sum"), rng);
            for p in it {
                acc += draw(p, rng);
            }
            acc
        }
        Node::Product(parts) => {
            let v: Vec<f64> = parts
                .iter()
                .flat_map(|p| draw(p, rng).iter().copied().collect::<Vec<_>>())
                .collect();
            DVector::from_vec(v)
        }
        Node::Rejection(p, lo, hi) => loop {
            let x = DVector::from_fn(lo.len(), |i, _| {
                if hi[i] > lo[i] {
                    rng.gen_range(lo[i]..=hi[i])
                } else {
                    lo[i]
                }
            });
            if p.contains(&x, 0.0) {
                break x;
            }
        },
        Node::Finite(vs) => vs[rng.gen_range(0..vs.len())].clone(),
    }
}

/// Fraction of 20 000 deterministic draws from the box that land in the polytope.
fn acceptance_estimate(p: &HPolytope, lo: &DVector<f64>, hi: &DVector<f64>) -> f64 {
    use rand::SeedableRng;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    let n = 20_000;
    let hits = (0..n)
        .filter(|_| {
            let x = DVector::from_fn(lo.len(), |i, _| {
                if hi[i] > lo[i] {
                    rng.gen_range(lo[i]..=hi[i])
                } else {
                    lo[i]
                }
            });
            p.contains(&x, 0.0)
        })
        .count();
    hits as f64 / n as f64
}

fn gaussian<R: Rng + ?Sized>(rng: &mut R) -> f64 {
    // Box–Muller
    let u1: f64 = rng.gen::<f64>().max(f64::MIN_POSITIVE);
    let u2: f64 = rng.gen();
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn samples_stay_in_the_set_and_vertices_are_extreme() {
        let b = DMatrix::from_row_slice(2, 1, &[0.5, 1.0]);
        let w =
            ConvexSet::image(b, ConvexSet::symmetric_box(DVector::from_vec(vec![0.3]))).unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let u = SetSampler::new(&w, SampleMode::Uniform).unwrap();
        let v = SetSampler::new(&w, SampleMode::Vertices).unwrap();
        for _ in 0..200 {
            let s = u.sample(&mut rng);
            assert!(s[0].abs() <= 0.15 + 1e-15 && (s[1] - 2.0 * s[0]).abs() < 1e-12);
            let t = v.sample(&mut rng);
            assert!((t[1].abs() - 0.3).abs() < 1e-15);
        }
        let poly = ConvexSet::Polytope(
            HPolytope::symmetric_box(&DVector::from_vec(vec![1.0, 2.0])).unwrap(),
        );
        let ps = SetSampler::new(&poly, SampleMode::Uniform).unwrap();
        for _ in 0..100 {
            let s = ps.sample(&mut rng);
            assert!(s[0].abs() <= 1.0 && s[1].abs() <= 2.0);
        }
    }
}
