//! The centralized problem P_C of a team (4.6), stacked from the subsystems.

use super::TeamSpec;
use crate::cost::StageCost;
use crate::design::RobustDesign;
use crate::error::{MpcError, Result};
use crate::linalg::hstack;
use crate::policy::CandidatePolicy;
use crate::sets::{ConvexSet, HPolytope};
use crate::system::LinearSystem;
use crate::terminal::{TerminalLaw, TerminalSet};
use crate::tightening::{OutputConstraints, TightenedOutputs};
use nalgebra::{DMatrix, DVector};
use std::sync::Arc;

/// The block-diagonal matrix of `blocks`.
fn block_diag(blocks: &[&DMatrix<f64>]) -> DMatrix<f64> {
    let (r, c) = blocks
        .iter()
        .fold((0, 0), |(r, c), b| (r + b.nrows(), c + b.ncols()));
    let mut out = DMatrix::zeros(r, c);
    let (mut i, mut j) = (0, 0);
    for b in blocks {
        out.view_mut((i, j), (b.nrows(), b.ncols())).copy_from(b);
        i += b.nrows();
        j += b.ncols();
    }
    out
}

/// The centralized problem (4.6): block-diagonal dynamics, `C = [C_1 … C_P]`,
/// `D = [D_1 … D_P]`, `W = W_1 × … × W_P`, block-diagonal candidate gains, output sets
/// `Y_{N_p}(j)`, terminal set `Q_1 × … × Q_P`, and the summed stage cost (4.5).
pub(super) type Stacked = (RobustDesign, StageCost, Vec<usize>, Vec<usize>);

pub(super) fn stacked(
    spec: &TeamSpec,
    policies: &[CandidatePolicy],
    transitions: &[Vec<DMatrix<f64>>],
    terminals: &[TerminalSet],
    outputs: TightenedOutputs,
    constraints: Arc<OutputConstraints>,
) -> Result<Stacked> {
    let subs = &spec.subsystems;
    let a = block_diag(&subs.iter().map(|s| &s.system.a).collect::<Vec<_>>());
    let b = block_diag(&subs.iter().map(|s| &s.system.b).collect::<Vec<_>>());
    // C = [C_1 … C_P], D = [D_1 … D_P]: every subsystem acts on the team outputs
    let c = hstack(&subs.iter().map(|s| &s.system.c).collect::<Vec<_>>());
    let d = hstack(&subs.iter().map(|s| &s.system.d).collect::<Vec<_>>());
    let system = LinearSystem::new(a, b, c, d)?;
    let n = spec.horizon;
    let gains = (0..n)
        .map(|j| block_diag(&policies.iter().map(|p| &p.gains[j]).collect::<Vec<_>>()))
        .collect();
    let ls = (0..=n)
        .map(|j| block_diag(&transitions.iter().map(|l| &l[j]).collect::<Vec<_>>()))
        .collect();
    let e = block_diag(&terminals.iter().map(|t| &t.polytope.e).collect::<Vec<_>>());
    let f = DVector::from_iterator(
        e.nrows(),
        terminals.iter().flat_map(|t| t.polytope.f.iter().copied()),
    );
    let p = block_diag(&terminals.iter().map(|t| &t.polytope.p).collect::<Vec<_>>());
    let qv = DVector::from_iterator(
        p.nrows(),
        terminals.iter().flat_map(|t| t.polytope.q.iter().copied()),
    );
    let terminal = TerminalSet {
        polytope: HPolytope::with_equalities(p, qv, e, f)?,
        cones: Vec::new(),
        law: TerminalLaw::Linear(block_diag(
            &terminals
                .iter()
                .zip(subs)
                .map(|(t, s)| match &t.law {
                    TerminalLaw::Linear(k) => k.clone(),
                    _ => DMatrix::zeros(s.system.nu(), s.system.nx()),
                })
                .collect::<Vec<_>>()
                .iter()
                .collect::<Vec<_>>(),
        )),
    };
    // the summed stage cost (4.5): block-diagonal weights, all subsystems of one kind
    let one_norm = matches!(subs[0].cost, StageCost::OneNorm { .. });
    let (mut qs, mut rs) = (Vec::new(), Vec::new());
    for (i, s) in subs.iter().enumerate() {
        let (q, r, kind) = match &s.cost {
            StageCost::Quadratic { q, r } => (q, r, false),
            StageCost::OneNorm { q, r } => (q, r, true),
        };
        if kind != one_norm {
            return Err(MpcError::Design(format!(
                "subsystem {i}: all stage costs must be of the same kind"
            )));
        }
        qs.push(q);
        rs.push(r);
    }
    let (q, r) = (block_diag(&qs), block_diag(&rs));
    let cost = if one_norm {
        StageCost::OneNorm { q, r }
    } else {
        StageCost::Quadratic { q, r }
    };
    let mut state_offsets = Vec::new();
    let mut input_offsets = Vec::new();
    let (mut so, mut io) = (0, 0);
    for s in subs {
        state_offsets.push(so);
        input_offsets.push(io);
        so += s.system.nx();
        io += s.system.nu();
    }
    let design = RobustDesign {
        system,
        disturbance: ConvexSet::Product(subs.iter().map(|s| s.disturbance.clone()).collect()),
        constraints,
        horizon: n,
        policy: CandidatePolicy { gains },
        transitions: ls,
        outputs,
        terminal,
        delta_max: f64::NAN,
        robust: true,
    };
    Ok((design, cost, state_offsets, input_offsets))
}
