//! The team's terminal sets (4.9)–(4.10): each subsystem's Q_p and the joint output
//! admissibility (4.10b).

use super::TeamSpec;
use crate::error::{MpcError, Result, TerminalCheck};
use crate::sets::{ConvexSet, HPolytope};
use crate::terminal::{terminal_set, TerminalSet, TerminalSpec};
use crate::tightening::TightenedOutputs;
use nalgebra::{DMatrix, DVector};

/// (4.10b): the summed terminal outputs of the subsystems lie in Y_Np(N).
pub(super) fn check_joint_terminal(
    spec: &TeamSpec,
    centralized_sets: &TightenedOutputs,
) -> Result<()> {
    let n = spec.horizon;
    // (4.10b): Σ_p (C_p + D_p K_f,p) x_p ∈ Y_Np(N) for every x_p ∈ R_p (the candidate's
    // terminal step acts at x̃_p(N) ∈ Q_p ⊕ L_p(N)W_p ⊆ R_p — the thesis writes Q_p,
    // which is the same set only when L_p(N) = 0), row by row with support functions
    // (C_p + D_p K_f,p)ᵀ once per subsystem with a terminal polytope (the origin
    // contributes nothing)
    let terminal_maps: Vec<(&HPolytope, DMatrix<f64>)> = spec
        .subsystems
        .iter()
        .filter_map(|s| match &s.terminal {
            TerminalSpec::Polytope { set, .. } => {
                let k = terminal_gain(&s.terminal, s.system.nu(), s.system.nx());
                Some((set, (&s.system.c + &s.system.d * &k).transpose()))
            }
            _ => None,
        })
        .collect();
    for i in 0..spec.constraints.polytope.p.nrows() {
        if terminal_maps.is_empty() {
            break;
        }
        let pi = crate::linalg::row(&spec.constraints.polytope.p, i);
        let mut h = 0.0;
        for (set, mt) in &terminal_maps {
            h += set.support(&(mt * &pi))?;
        }
        if h > centralized_sets.offsets[n][i] + crate::sets::SET_TOL {
            return Err(MpcError::TerminalInadmissible(TerminalCheck::JointRow {
                row: i,
                reach: h,
                bound: centralized_sets.offsets[n][i],
            }));
        }
    }
    // cones of Y_Np(N): Σ_p max over R_p of ‖S (C_p + D_p K_f,p) x_p‖₂ bounds the norm of
    // the summed terminal output (triangle inequality; each max is exact over R_p's
    // vertices in 2-D, a bounding-box bound otherwise)
    for (k, (sel, &rad)) in centralized_sets
        .soc_selectors
        .iter()
        .zip(&centralized_sets.soc_radii[n])
        .enumerate()
    {
        let mut h = 0.0;
        for s in &spec.subsystems {
            if let TerminalSpec::Polytope {
                set,
                gain: Some(kf),
            } = &s.terminal
            {
                let map = sel * (&s.system.c + &s.system.d * kf);
                h += ConvexSet::Polytope(set.clone()).max_norm_of_image(&map)?;
            }
        }
        if h > rad + crate::sets::SET_TOL {
            return Err(MpcError::TerminalInadmissible(TerminalCheck::JointCone {
                cone: k,
                reach: h,
                radius: rad,
            }));
        }
    }
    Ok(())
}

/// Each subsystem's terminal set with its own checks: nilpotency for the origin,
/// (4.10a) invariance for R_p.
pub(super) fn subsystem_terminals(
    spec: &TeamSpec,
    transitions: &[Vec<DMatrix<f64>>],
    team_rows: &std::sync::Arc<crate::tightening::SharedRows>,
    centralized_sets: &TightenedOutputs,
) -> Result<Vec<TerminalSet>> {
    let (np, n) = (spec.subsystems.len(), spec.horizon);
    let ncones = spec.constraints.socs.len();
    let mut terminals: Vec<TerminalSet> = Vec::with_capacity(np);
    for (p, s) in spec.subsystems.iter().enumerate() {
        // per-subsystem checks: nilpotency for the origin, (4.10a) invariance for R_p.
        // The output admissibility is the joint (4.10b) above, so the subsystem's own
        // check runs against unbounded outputs.
        let unbounded = TightenedOutputs {
            rows: team_rows.clone(),
            offsets: vec![DVector::from_element(team_rows.nrows(), f64::INFINITY); n + 1],
            soc_selectors: centralized_sets.soc_selectors.clone(),
            soc_radii: vec![vec![f64::INFINITY; ncones]; n + 1],
        };
        terminals.push(terminal_set(
            &s.terminal,
            &s.system,
            transitions[p].last().expect("L(N)"),
            &s.disturbance,
            &unbounded,
            true,
        )?);
    }
    Ok(terminals)
}

/// The terminal law's gain: 0 for the origin, K_f for a terminal polytope.
pub(super) fn terminal_gain(t: &TerminalSpec, nu: usize, nx: usize) -> DMatrix<f64> {
    match t {
        TerminalSpec::Polytope { gain: Some(k), .. } => k.clone(),
        _ => DMatrix::zeros(nu, nx),
    }
}
