//! The true disturbance of a team's plant: drawn from the design's set W, or from a
//! multiple of it when a fault injection breaks Theorem 4.1's assumption on purpose, and
//! every draw checked against W by the referee.

use crate::error::Result;
use crate::sets::{ConvexSet, SampleMode, SetSampler};
use nalgebra::DVector;
use rand::Rng;

/// Relative tolerance of the check `w ∈ W` (of `max(1, ‖w‖∞)`): a draw on W's boundary
/// (a vertex, a point on a ball's sphere) is inside up to rounding.
pub const W_TOL: f64 = 1e-9;

/// One disturbance source of the true plant (a subsystem's force, a UAV's force, a
/// rover's slip): draws from `scale · W` (`scale` = 1: W itself, the assumption of
/// Theorem 4.1 and of eq. (2.1)'s `w ∈ W`), and counts the draws that lie outside W.
#[derive(Debug, Clone)]
pub struct TrueDisturbance {
    /// W, as an H-polytope where it has one (images and sums of boxes): the check is
    /// then closed form, not a feasibility problem per draw.
    set: ConvexSet,
    sampler: SetSampler,
    scale: f64,
    outside: usize,
    first_outside: Option<usize>,
}

impl TrueDisturbance {
    /// Draws from `set` by `mode` (uniform, or its extreme points).
    pub fn new(set: &ConvexSet, mode: SampleMode) -> Result<Self> {
        let check = match set {
            ConvexSet::Image { .. } | ConvexSet::Sum(_) => set
                .to_polytope()
                .map_or_else(|_| set.clone(), ConvexSet::Polytope),
            _ => set.clone(),
        };
        Ok(Self {
            sampler: SetSampler::new(set, mode)?,
            set: check,
            scale: 1.0,
            outside: 0,
            first_outside: None,
        })
    }

    /// Step `k`'s draw: a draw of W's sampler times the scale (about the origin),
    /// checked against W. The random numbers used do not depend on the scale.
    pub fn draw<R: Rng + ?Sized>(&mut self, k: usize, rng: &mut R) -> DVector<f64> {
        let mut w = self.sampler.sample(rng);
        if self.scale != 1.0 {
            w *= self.scale;
        }
        let tol = W_TOL * w.amax().max(1.0);
        // (the point has W's dimension; a feasibility problem that fails — W a sum
        // with a ball — counts as outside: the referee does not vouch for it)
        if !self.set.contains(&w, tol).unwrap_or(false) {
            self.outside += 1;
            self.first_outside.get_or_insert(k);
        }
        w
    }

    /// Draws from `scale · W` from now on (1: W again). Above 1 a draw may leave W.
    pub fn set_scale(&mut self, scale: f64) {
        self.scale = scale;
    }

    /// Draws so far that lay outside W.
    pub fn outside(&self) -> usize {
        self.outside
    }

    /// The first step whose draw lay outside W.
    pub fn first_outside(&self) -> Option<usize> {
        self.first_outside
    }
}

/// The draws outside W of several sources, and the first step of one.
pub fn outside_of(sources: &[TrueDisturbance]) -> (usize, Option<usize>) {
    (
        sources.iter().map(TrueDisturbance::outside).sum(),
        sources
            .iter()
            .filter_map(TrueDisturbance::first_outside)
            .min(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn draws_of_w_stay_inside_and_scaled_vertices_leave_it() {
        let w = ConvexSet::symmetric_box(DVector::from_element(2, 0.5));
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut d = TrueDisturbance::new(&w, SampleMode::Vertices).expect("sampler");
        for k in 0..100 {
            let x = d.draw(k, &mut rng);
            assert_eq!(x.amax(), 0.5);
        }
        assert_eq!(d.outside(), 0);
        // every vertex of 1.1 W is outside W
        d.set_scale(1.1);
        for k in 100..110 {
            d.draw(k, &mut rng);
        }
        assert_eq!((d.outside(), d.first_outside()), (10, Some(100)));
        // just inside the tolerance still counts as inside
        d.set_scale(1.0 + 0.1 * W_TOL);
        d.draw(110, &mut rng);
        assert_eq!(d.outside(), 10);
    }

    #[test]
    fn the_scale_does_not_change_the_random_stream() {
        let w = ConvexSet::symmetric_box(DVector::from_element(3, 1.0));
        let (mut a, mut b) = (
            TrueDisturbance::new(&w, SampleMode::Uniform).expect("sampler"),
            TrueDisturbance::new(&w, SampleMode::Uniform).expect("sampler"),
        );
        b.set_scale(2.0);
        let (mut ra, mut rb) = (ChaCha8Rng::seed_from_u64(9), ChaCha8Rng::seed_from_u64(9));
        for k in 0..20 {
            assert_eq!(a.draw(k, &mut ra) * 2.0, b.draw(k, &mut rb));
        }
        // uniform draws of 2 W: about 7/8 of them leave the unit cube
        assert_eq!(a.outside(), 0);
        assert!(b.outside() >= 10, "{}", b.outside());
    }
}
