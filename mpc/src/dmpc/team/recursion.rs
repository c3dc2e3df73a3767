//! The team's tightening recursion (4.7): each subsystem's candidate policy and
//! tightening steps, the cone radii and row offsets of every planning position, and
//! the check that the tightened sets are not empty.

use super::terminal::terminal_gain;
use super::TeamSpec;
use crate::error::{dim_err, MpcError, Result, TightenedSet};
use crate::policy::{CandidatePolicy, PolicySpec};
use crate::sets::HPolytope;
use crate::terminal::TerminalSpec;
use crate::tightening::{tightening_steps, TighteningSteps};
use nalgebra::{DMatrix, DVector};

/// What the recursion needs of each subsystem.
pub(super) struct SubsystemParts {
    pub(super) policies: Vec<CandidatePolicy>,
    /// L_p(j), j = 0..N.
    pub(super) transitions: Vec<Vec<DMatrix<f64>>>,
    pub(super) steps: Vec<SparseSteps>,
}

/// Each subsystem's checks, its candidate policy with L_p(j) and its tightening steps
/// (4.7) for j = 0..N.
pub(super) fn subsystem_parts(spec: &TeamSpec, ny: usize) -> Result<SubsystemParts> {
    let (np, n) = (spec.subsystems.len(), spec.horizon);
    // per-subsystem policies, L_p(j) and tightening steps for j = 0..N (4.7b needs j = N)
    let mut policies = Vec::with_capacity(np);
    let mut transitions = Vec::with_capacity(np);
    // each subsystem's tightening steps, kept sparse: a subsystem acts on few of a
    // large team's rows (P masses: ~2P of ~P²), and P dense copies were most of a
    // big team's memory
    let mut steps: Vec<SparseSteps> = Vec::with_capacity(np);
    for (p, s) in spec.subsystems.iter().enumerate() {
        let sys = &s.system;
        if sys.ny() != ny {
            return Err(dim_err(
                format!("subsystem {p}: rows of C_p (= team outputs)"),
                ny,
                sys.ny(),
            ));
        }
        s.disturbance.validate()?;
        if s.disturbance.dim() != sys.nx() {
            return Err(dim_err(
                format!("subsystem {p}: disturbance set dimension"),
                sys.nx(),
                s.disturbance.dim(),
            ));
        }
        s.cost.validate(sys.nx(), sys.nu())?;
        if !matches!(
            s.terminal,
            TerminalSpec::Origin | TerminalSpec::Polytope { gain: Some(_), .. }
        ) {
            return Err(MpcError::Design(format!(
                "subsystem {p}: DMPC supports the origin or a terminal polytope R_p with a gain K_f in this version"
            )));
        }
        if matches!(
            s.policy,
            PolicySpec::Nilpotent | PolicySpec::NilpotentSteps { .. }
        ) {
            sys.require_controllable(&format!("subsystem {p}'s nilpotent candidate policy"))?;
        }
        let policy = CandidatePolicy::design(&sys.a, &sys.b, &s.policy, n)?;
        let l = policy.transition_matrices(&sys.a, &sys.b);
        // (4.7b) at j = N uses K_p(N) := the terminal law (κ_p = 0 for the origin,
        // κ_p = K_f x for a terminal polytope), as in the candidate's last step
        let mut extended = policy.clone();
        extended
            .gains
            .push(terminal_gain(&s.terminal, sys.nu(), sys.nx()));
        steps.push(SparseSteps::from(tightening_steps(
            &sys.c,
            &sys.d,
            &extended,
            &l,
            &s.disturbance,
            &spec.constraints,
            spec.tightening,
        )?));
        policies.push(policy);
        transitions.push(l);
    }
    Ok(SubsystemParts {
        policies,
        transitions,
        steps,
    })
}

/// The cone radii `r[k][j]` of planning position k (0-based) at step j, by the
/// recursion (4.7).
pub(super) fn cone_radii(
    spec: &TeamSpec,
    order: &[usize],
    steps: &[SparseSteps],
) -> Vec<Vec<Vec<f64>>> {
    let (np, n) = (spec.subsystems.len(), spec.horizon);
    // recursion (4.7) over positions k = 0..P−1 (thesis index p = k + 1): the cone
    // radii here (few), the row offsets q_k(j) per position on demand
    // ([`PositionOffsets`]): P positions × (N+1) × rows is most of a big team's
    // memory, and a process planning for one subsystem needs one position's
    let last = np - 1;
    let ncones = spec.constraints.socs.len();
    let mut r = vec![vec![vec![0.0; ncones]; n + 1]; np];
    r[last][0] = spec.constraints.socs.iter().map(|c| c.radius).collect();
    for j in 0..=n {
        for k in (1..=last).rev() {
            let sub = order[k];
            r[k - 1][j] = r[k][j]
                .iter()
                .zip(&steps[sub].cones[j])
                .map(|(a, b)| a - b)
                .collect();
        }
        if j < n {
            let first = order[0];
            r[last][j + 1] = r[0][j]
                .iter()
                .zip(&steps[first].cones[j])
                .map(|(a, b)| a - b)
                .collect();
        }
    }
    r
}

/// Refuses a team whose tightened sets Y_k(j) of (4.7) are empty.
pub(super) fn check_nonempty(
    spec: &TeamSpec,
    order: &[usize],
    offsets: &PositionOffsets,
    r: &[Vec<Vec<f64>>],
) -> Result<()> {
    let (np, n) = (spec.subsystems.len(), spec.horizon);
    // The recursion only shrinks the sets when every tightening step is ≥ 0 (the
    // usual case: 0 ∈ W_p): Y_P(0) ⊇ … ⊇ Y_1(0) ⊇ Y_P(1) ⊇ … ⊇ Y_1(N). Then only the
    // last, Y_1(N), needs the emptiness LP; it is non-empty exactly when all are.
    // (The check was P (N+1) LPs on polytopes of P² rows for P masses: most of a
    // team design's time.)
    let nested = offsets.steps.iter().all(|s| {
        s.rows.iter().all(|v| v.iter().all(|&(_, x)| x >= 0.0))
            && s.cones.iter().all(|v| v.iter().all(|&x| x >= 0.0))
    });
    let smallest_ok = nested && {
        let q0 = offsets.at(0).pop().expect("N + 1 sets");
        let poly = HPolytope::new(spec.constraints.polytope.p.clone(), q0)?;
        r[0][n].iter().all(|&x| x >= 0.0) && !poly.is_empty()?
    };
    for k in 0..np {
        if smallest_ok {
            break;
        }
        for (j, qkj) in offsets.at(k).into_iter().enumerate() {
            let poly = HPolytope::new(spec.constraints.polytope.p.clone(), qkj)?;
            if r[k][j].iter().any(|&x| x < 0.0) || poly.is_empty()? {
                return Err(MpcError::TightenedSetEmpty(TightenedSet::Team {
                    step: j,
                    position: k,
                    subsystem: order[k],
                }));
            }
        }
    }
    Ok(())
}

/// The row offsets `q_k(j)` of the recursion (4.7), made per position on demand.
#[derive(Debug, Clone)]
pub(super) struct PositionOffsets {
    /// `q` of the team set Y: `q_P(0)`.
    pub(super) top: DVector<f64>,
    pub(super) order: Vec<usize>,
    pub(super) steps: Vec<SparseSteps>,
    pub(super) horizon: usize,
}

impl PositionOffsets {
    /// `q_k(j)`, `j = 0..N`, for planning position `k` (0-based): the recursion run
    /// from Y, subtracting the steps in the order (4.7) does — positions P−1 … 1 at each
    /// j, then position 0's step into j + 1 — so each value is the same float as a
    /// recursion over every position would give.
    pub(super) fn at(&self, k: usize) -> Vec<DVector<f64>> {
        let last = self.order.len() - 1;
        let mut cur = self.top.clone(); // q_last(0)
        let mut out = Vec::with_capacity(self.horizon + 1);
        for j in 0..=self.horizon {
            if k == last {
                out.push(cur.clone());
            }
            for pos in (1..=last).rev() {
                self.steps[self.order[pos]].subtract_in_place(&mut cur, j);
                if pos - 1 == k {
                    out.push(cur.clone());
                }
            }
            if j < self.horizon {
                self.steps[self.order[0]].subtract_in_place(&mut cur, j);
            }
        }
        out
    }
}

/// A subsystem's tightening steps (4.7) with the rows' zeros left out.
#[derive(Debug, Clone)]
pub(super) struct SparseSteps {
    /// `rows[j]`: `(row, h)` for the rows with a non-zero step at `j`.
    pub(super) rows: Vec<Vec<(usize, f64)>>,
    pub(super) cones: Vec<Vec<f64>>,
}

impl From<TighteningSteps> for SparseSteps {
    fn from(t: TighteningSteps) -> Self {
        Self {
            rows: t
                .rows
                .iter()
                .map(|v| {
                    v.iter()
                        .copied()
                        .enumerate()
                        .filter(|&(_, h)| h != 0.0)
                        .collect()
                })
                .collect(),
            cones: t.cones,
        }
    }
}

impl SparseSteps {
    /// `q ← q − step(j)` (subtracting the zeros would change nothing).
    fn subtract_in_place(&self, q: &mut DVector<f64>, j: usize) {
        for &(i, h) in &self.rows[j] {
            q[i] -= h;
        }
    }
}
