//! Constraint tightening by hand (thesis (2.8)): the Pontryagin difference of an output
//! set and the image of a disturbance set, and the same set from the design.
//!
//! `cargo run --release -p mpc --example tightened_sets`

use mpc::sets::{ConvexSet, HPolytope};
use nalgebra::{DMatrix, DVector};

fn main() -> mpc::Result<()> {
    // Y = {‖y‖∞ ≤ 1} in 2-D; the disturbance reaches the outputs through M = [[0.5], [1]]
    let y = HPolytope::symmetric_box(&DVector::from_element(2, 1.0))?;
    let m = DMatrix::from_row_slice(2, 1, &[0.5, 1.0]);
    let w = ConvexSet::image(m, ConvexSet::symmetric_box(DVector::from_vec(vec![0.3])))?;
    // Y ∼ M W: each face moves in by the support of M W along its normal
    let tightened = y.pontryagin_difference(&w)?;
    println!(
        "Y ∼ MW: {} rows, offsets {:?}",
        tightened.q.len(),
        tightened.q.as_slice()
    );
    for i in 0..tightened.q.len() {
        let normal = tightened.p.row(i).transpose();
        let support = w.support(&normal)?;
        let expected = 1.0 - support;
        assert!((tightened.q[i] - expected).abs() < 1e-12);
    }
    // the position faces lose 0.15, the velocity faces 0.3
    let mut q: Vec<f64> = tightened.q.iter().copied().collect();
    q.sort_by(f64::total_cmp);
    assert!((q[0] - 0.7).abs() < 1e-12 && (q[3] - 0.85).abs() < 1e-12);
    println!(
        "contains (0.84, 0.69): {}",
        tightened.contains(&DVector::from_vec(vec![0.84, 0.69]), 0.0)
    );
    assert!(tightened.contains(&DVector::from_vec(vec![0.84, 0.69]), 0.0));
    assert!(!tightened.contains(&DVector::from_vec(vec![0.86, 0.0]), 0.0));
    Ok(())
}
