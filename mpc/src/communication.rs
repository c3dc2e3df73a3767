//! Communication requirements of decentralized MPC (Remark 4.2): which rows of the
//! team-wide output each subsystem must include, and which it must exchange.

use crate::error::{dim_err, Result};
use nalgebra::DMatrix;

/// Per-subsystem output-row pattern, from the zero structure of `C_p`, `D_p`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CommunicationPattern {
    /// `relevant[p]`: rows on which subsystem p's outputs act (Remark 4.2(a): the others
    /// can be left out of subproblem p entirely).
    pub relevant: Vec<Vec<usize>>,
    /// `shared[p]`: rows of `relevant[p]` that other subsystems also act on; only these
    /// are sent and received (Remark 4.2(b)). This fixes the runtime's message sizes.
    pub shared: Vec<Vec<usize>>,
}

/// Computes the pattern for output maps `(C_p, D_p)`, `p = 1..P`, which must all have
/// the same number of rows (the team-wide output dimension).
pub fn communication_pattern(
    maps: &[(&DMatrix<f64>, &DMatrix<f64>)],
) -> Result<CommunicationPattern> {
    let ny = maps.first().map_or(0, |(c, _)| c.nrows());
    for (p, (c, d)) in maps.iter().enumerate() {
        if c.nrows() != ny || d.nrows() != ny {
            return Err(dim_err(
                format!("output rows of C_{p}, D_{p}"),
                ny,
                c.nrows().max(d.nrows()),
            ));
        }
    }
    let acts = |p: usize, i: usize| {
        let (c, d) = maps[p];
        c.row(i).iter().chain(d.row(i).iter()).any(|v| *v != 0.0)
    };
    let relevant: Vec<Vec<usize>> = (0..maps.len())
        .map(|p| (0..ny).filter(|&i| acts(p, i)).collect())
        .collect();
    let shared = relevant
        .iter()
        .enumerate()
        .map(|(p, rows)| {
            rows.iter()
                .copied()
                .filter(|&i| (0..maps.len()).any(|q| q != p && acts(q, i)))
                .collect()
        })
        .collect();
    Ok(CommunicationPattern { relevant, shared })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Section 4.5: y1, y2 depend only on mass 1, y3, y4 only on mass 2, and only y5 (the
    /// separation) is exchanged.
    #[test]
    fn two_mass_pattern_of_section_4_5() {
        let s = 1.0 / 0.3;
        let c1 = DMatrix::from_row_slice(5, 2, &[1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, s, 0.0]);
        let d1 = DMatrix::from_row_slice(5, 1, &[0.0, 1.0, 0.0, 0.0, 0.0]);
        let c2 = DMatrix::from_row_slice(5, 2, &[0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, -s, 0.0]);
        let d2 = DMatrix::from_row_slice(5, 1, &[0.0, 0.0, 0.0, 1.0, 0.0]);
        let p = communication_pattern(&[(&c1, &d1), (&c2, &d2)]).unwrap();
        assert_eq!(p.relevant, vec![vec![0, 1, 4], vec![2, 3, 4]]);
        assert_eq!(p.shared, vec![vec![4], vec![4]]);
        let bad = DMatrix::zeros(4, 2);
        assert!(communication_pattern(&[(&c1, &d1), (&bad, &d2)]).is_err());
    }
}
