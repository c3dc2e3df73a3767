//! The team model and its offline design: tightening recursion (4.7), terminal sets
//! (4.9–4.10), centralized problem (4.6) and subproblem designs (4.11).

use crate::cost::StageCost;
use crate::design::RobustDesign;
use crate::error::{dim_err, MpcError, Result};
use crate::policy::{CandidatePolicy, PolicySpec};
use crate::sets::{ConvexSet, HPolytope};
use crate::system::LinearSystem;
use crate::terminal::{terminal_set, TerminalLaw, TerminalSet, TerminalSpec};
use crate::tightening::{
    tightening_steps, OutputConstraints, TightenedOutputs, TighteningMethod, TighteningSteps,
};
use nalgebra::{DMatrix, DVector};
use std::sync::{Arc, OnceLock};

/// One subsystem p: dynamics (4.1), outputs `y_p = C_p x_p + D_p u_p` on the team-wide
/// output space (4.3), disturbance set W_p (4.2), candidate policy, terminal set, cost.
#[derive(Debug, Clone, PartialEq)]
pub struct SubsystemSpec {
    pub system: LinearSystem,
    pub disturbance: ConvexSet,
    pub policy: PolicySpec,
    pub terminal: TerminalSpec,
    pub cost: StageCost,
}

/// The team: subsystems coupled through `Σ_p y_p ∈ Y` (4.4).
#[derive(Debug, Clone, PartialEq)]
pub struct TeamSpec {
    pub subsystems: Vec<SubsystemSpec>,
    pub constraints: OutputConstraints,
    pub horizon: usize,
    pub tightening: TighteningMethod,
}

/// The offline design of a team for one planning order.
#[derive(Debug, Clone)]
pub struct TeamDesign {
    pub spec: TeamSpec,
    /// `order[k]` is the subsystem that plans `k`-th.
    pub order: Vec<usize>,
    /// What the subproblem designs are made of: see [`TeamDesign::subproblem`].
    subproblems: Subproblems,
    /// The centralized problem P_C (4.6): the stacked system with the sets `Y_{N_p}(j)`
    /// and terminal set `Q_1 × … × Q_P`.
    pub centralized: Arc<RobustDesign>,
    /// The stacked stage cost of P_C.
    pub centralized_cost: StageCost,
    /// State offsets of each subsystem in the stacked state, and input offsets.
    pub state_offsets: Vec<usize>,
    pub input_offsets: Vec<usize>,
}

impl TeamDesign {
    /// Designs the team for the planning order `order` (a permutation of `0..P`).
    pub fn new(spec: &TeamSpec, order: &[usize]) -> Result<Self> {
        let np = spec.subsystems.len();
        if np == 0 {
            return Err(MpcError::Design(
                "a team needs at least one subsystem".into(),
            ));
        }
        check_order(order, np)?;
        if spec.horizon == 0 {
            return Err(MpcError::Design("horizon N must be >= 1".into()));
        }
        let ny = spec.constraints.polytope.dim();
        spec.constraints.validate(ny)?;
        let n = spec.horizon;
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
        let offsets = PositionOffsets {
            top: spec.constraints.polytope.q.clone(),
            order: order.to_vec(),
            steps,
            horizon: n,
        };
        let team_rows = Arc::new(spec.constraints.polytope.p.clone());
        let team_constraints = Arc::new(spec.constraints.clone());
        let sets = |offsets: Vec<DVector<f64>>, k: usize| TightenedOutputs {
            rows: team_rows.clone(),
            offsets,
            soc_selectors: spec
                .constraints
                .socs
                .iter()
                .map(|c| c.selector.clone())
                .collect(),
            soc_radii: r[k].clone(),
        };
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
                    return Err(MpcError::Design(format!(
                        "the tightened set Y_{}(j = {j}) of (4.7) is empty: the disturbances are too large for this team \
                         (planning position {k}, subsystem {})",
                        k + 1,
                        order[k]
                    )));
                }
            }
        }
        let centralized_sets = sets(offsets.at(last), last);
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
                return Err(MpcError::Design(format!(
                    "terminal sets are not jointly admissible (4.10b): row {i} of the summed output reaches {h:.6} > {:.6} in Y_Np(N)",
                    centralized_sets.offsets[n][i]
                )));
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
                return Err(MpcError::Design(format!(
                    "terminal sets are not jointly admissible (4.10b): cone {k} of the summed output reaches {h:.6} > {rad:.6} in Y_Np(N)"
                )));
            }
        }
        // subproblem designs: terminal sets now (their checks are part of the design),
        // the rest when first asked for
        let position: Vec<usize> = (0..np)
            .map(|p| order.iter().position(|&s| s == p).expect("permutation"))
            .collect();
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
        let (centralized, centralized_cost, state_offsets, input_offsets) = stacked(
            spec,
            &policies,
            &transitions,
            &terminals,
            centralized_sets,
            team_constraints.clone(),
        )?;
        let subproblems = Subproblems {
            built: vec![OnceLock::new(); np],
            offsets,
            radii: r,
            rows: team_rows,
            constraints: team_constraints,
            policies,
            transitions,
            terminals,
            position,
        };
        Ok(Self {
            spec: spec.clone(),
            order: order.to_vec(),
            subproblems,
            centralized: Arc::new(centralized),
            centralized_cost,
            state_offsets,
            input_offsets,
        })
    }

    /// Subsystem p's subproblem design (indexed by subsystem, not position): its output
    /// sets are `Y_k(j)` of its position k (4.7), its terminal set `Q_p` (4.9). Built on
    /// first use and kept.
    pub fn subproblem(&self, p: usize) -> &Arc<RobustDesign> {
        let parts = &self.subproblems;
        parts.built[p].get_or_init(|| {
            let s = &self.spec.subsystems[p];
            let k = parts.position[p];
            Arc::new(RobustDesign {
                system: s.system.clone(),
                disturbance: s.disturbance.clone(),
                constraints: parts.constraints.clone(),
                horizon: self.spec.horizon,
                policy: parts.policies[p].clone(),
                transitions: parts.transitions[p].clone(),
                outputs: TightenedOutputs {
                    rows: parts.rows.clone(),
                    offsets: parts.offsets.at(k),
                    soc_selectors: self
                        .spec
                        .constraints
                        .socs
                        .iter()
                        .map(|c| c.selector.clone())
                        .collect(),
                    soc_radii: parts.radii[k].clone(),
                },
                terminal: parts.terminals[p].clone(),
                delta_max: f64::NAN,
                robust: true,
            })
        })
    }

    /// Which output rows each subsystem uses and must exchange (Remark 4.2).
    pub fn communication(&self) -> Result<crate::communication::CommunicationPattern> {
        let maps: Vec<(&DMatrix<f64>, &DMatrix<f64>)> = self
            .spec
            .subsystems
            .iter()
            .map(|s| (&s.system.c, &s.system.d))
            .collect();
        crate::communication::communication_pattern(&maps)
    }

    /// The output rows each subsystem receives and publishes at run time (Remark 4.2).
    pub fn exchange(&self) -> Result<crate::communication::Exchange> {
        Ok(self.communication()?.exchange(&self.spec.constraints))
    }

    pub fn num_subsystems(&self) -> usize {
        self.spec.subsystems.len()
    }

    /// Subsystem p's part of a stacked vector (states or inputs).
    pub fn split(&self, v: &DVector<f64>, offsets: &[usize], p: usize) -> DVector<f64> {
        let end = offsets.get(p + 1).copied().unwrap_or(v.len());
        v.rows(offsets[p], end - offsets[p]).into_owned()
    }

    /// Stacks the subsystems' states.
    pub fn stack(parts: &[DVector<f64>]) -> DVector<f64> {
        DVector::from_iterator(
            parts.iter().map(|p| p.len()).sum(),
            parts.iter().flat_map(|p| p.iter().copied()),
        )
    }
}

/// The parts of the subproblem designs, and the designs once built.
#[derive(Debug, Clone)]
struct Subproblems {
    built: Vec<OnceLock<Arc<RobustDesign>>>,
    offsets: PositionOffsets,
    /// Cone radii `radii[k][j]` of position k.
    radii: Vec<Vec<Vec<f64>>>,
    rows: Arc<DMatrix<f64>>,
    constraints: Arc<OutputConstraints>,
    policies: Vec<CandidatePolicy>,
    transitions: Vec<Vec<DMatrix<f64>>>,
    terminals: Vec<TerminalSet>,
    /// Planning position of each subsystem.
    position: Vec<usize>,
}

/// The row offsets `q_k(j)` of the recursion (4.7), made per position on demand.
#[derive(Debug, Clone)]
struct PositionOffsets {
    /// `q` of the team set Y: `q_P(0)`.
    top: DVector<f64>,
    order: Vec<usize>,
    steps: Vec<SparseSteps>,
    horizon: usize,
}

impl PositionOffsets {
    /// `q_k(j)`, `j = 0..N`, for planning position `k` (0-based): the recursion run
    /// from Y, subtracting the steps in the order (4.7) does — positions P−1 … 1 at each
    /// j, then position 0's step into j + 1 — so each value is the same float as a
    /// recursion over every position would give.
    fn at(&self, k: usize) -> Vec<DVector<f64>> {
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
struct SparseSteps {
    /// `rows[j]`: `(row, h)` for the rows with a non-zero step at `j`.
    rows: Vec<Vec<(usize, f64)>>,
    cones: Vec<Vec<f64>>,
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

/// The terminal law's gain: 0 for the origin, K_f for a terminal polytope.
fn terminal_gain(t: &TerminalSpec, nu: usize, nx: usize) -> DMatrix<f64> {
    match t {
        TerminalSpec::Polytope { gain: Some(k), .. } => k.clone(),
        _ => DMatrix::zeros(nu, nx),
    }
}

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
type Stacked = (RobustDesign, StageCost, Vec<usize>, Vec<usize>);

fn stacked(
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
    let c = DMatrix::from_fn(subs[0].system.ny(), a.ncols(), {
        let cs: Vec<&DMatrix<f64>> = subs.iter().map(|s| &s.system.c).collect();
        move |i, j| {
            let mut off = 0;
            for m in &cs {
                if j < off + m.ncols() {
                    return m[(i, j - off)];
                }
                off += m.ncols();
            }
            0.0
        }
    });
    let d = DMatrix::from_fn(subs[0].system.ny(), b.ncols(), {
        let ds: Vec<&DMatrix<f64>> = subs.iter().map(|s| &s.system.d).collect();
        move |i, j| {
            let mut off = 0;
            for m in &ds {
                if j < off + m.ncols() {
                    return m[(i, j - off)];
                }
                off += m.ncols();
            }
            0.0
        }
    });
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

/// Checks that a planning order is a permutation of `0..np`.
pub fn check_order(order: &[usize], np: usize) -> Result<()> {
    let mut seen = vec![false; np];
    if order.len() != np
        || order
            .iter()
            .any(|&p| p >= np || std::mem::replace(&mut seen[p], true))
    {
        return Err(MpcError::Design(format!(
            "planning order {order:?} is not a permutation of 0..{np}"
        )));
    }
    Ok(())
}
