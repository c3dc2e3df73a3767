//! Convex sets used by the tightening recursion (eq. 2.8) and terminal sets (eq. 2.13):
//! H-polytopes with optional equalities, and support-function sets (boxes, balls,
//! points, linear images, Minkowski sums, Cartesian products).

mod convex_set;
mod lifted;
mod polytope;
mod projection;
mod sampling;
mod vertices;

pub use convex_set::ConvexSet;
pub use polytope::HPolytope;
pub use projection::FM_MAX_ROWS;
pub use sampling::{SampleMode, SetSampler};
pub use vertices::MAX_VERTEX_BASES;

/// Absolute tolerance for membership tests and redundancy decisions on normalised rows.
pub const SET_TOL: f64 = 1e-9;
