//! Communication requirements of decentralized MPC (Remark 4.2): which rows of the
//! team-wide output each subsystem must include, and which it must exchange.

use crate::error::{dim_err, Result};
use crate::tightening::OutputConstraints;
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

impl CommunicationPattern {
    /// What travels at run time under the team constraints `y` (Remark 4.2 for coupled
    /// constraint rows): `receive[p]` holds every output row that shares a constraint
    /// (a row of `P` or a cone's selector) with one of p's relevant rows, because the
    /// subproblem P_p keeps that constraint with the others' outputs as data;
    /// `publish[q] = relevant[q] ∩ ⋃_{p≠q} receive[p]` are the rows q sends. For box
    /// constraints `publish` equals `shared`.
    pub fn exchange(&self, y: &OutputConstraints) -> Exchange {
        let ny = y.polytope.dim();
        let np = self.relevant.len();
        let mut groups: Vec<Vec<usize>> = (0..y.polytope.p.nrows())
            .map(|r| (0..ny).filter(|&i| y.polytope.p[(r, i)] != 0.0).collect())
            .collect();
        for c in &y.socs {
            groups.push(
                (0..ny)
                    .filter(|&i| c.selector.column(i).amax() > 0.0)
                    .collect(),
            );
        }
        let receive: Vec<Vec<usize>> = (0..np)
            .map(|p| {
                let mut mark = vec![false; ny];
                for g in groups
                    .iter()
                    .filter(|g| g.iter().any(|i| self.relevant[p].contains(i)))
                {
                    for &i in g {
                        mark[i] = true;
                    }
                }
                (0..ny).filter(|&i| mark[i]).collect()
            })
            .collect();
        let publish = (0..np)
            .map(|q| {
                self.relevant[q]
                    .iter()
                    .copied()
                    .filter(|i| (0..np).any(|p| p != q && receive[p].contains(i)))
                    .collect()
            })
            .collect();
        Exchange { receive, publish }
    }
}

/// Rows received and published by each subsystem, see [`CommunicationPattern::exchange`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Exchange {
    /// `receive[p]`: team output rows (sorted, 0-based) that subsystem p needs from the others.
    pub receive: Vec<Vec<usize>>,
    /// `publish[q]`: rows of `relevant[q]` that subsystem q sends to the others.
    pub publish: Vec<Vec<usize>>,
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
        let boxed = OutputConstraints::polytopic(
            crate::sets::HPolytope::symmetric_box(&nalgebra::DVector::from_element(5, 1.0))
                .unwrap(),
        );
        let ex = p.exchange(&boxed);
        assert_eq!(ex.publish, p.shared);
        assert_eq!(ex.receive, vec![vec![0, 1, 4], vec![2, 3, 4]]);
        // a constraint y1 + y3 ≤ 1 couples mass 1's position row with mass 2's
        let mut rows = boxed.polytope.p.clone().insert_row(10, 0.0);
        rows[(10, 0)] = 1.0;
        rows[(10, 2)] = 1.0;
        let q = boxed.polytope.q.clone().insert_row(10, 1.0);
        let coupled = OutputConstraints::polytopic(crate::sets::HPolytope::new(rows, q).unwrap());
        let ex = p.exchange(&coupled);
        assert_eq!(ex.publish, vec![vec![0, 4], vec![2, 4]]);
        let bad = DMatrix::zeros(4, 2);
        assert!(communication_pattern(&[(&c1, &d1), (&bad, &d2)]).is_err());
    }
}
