//! The team model and its offline design: tightening recursion (4.7), terminal sets
//! (4.9–4.10), centralized problem (4.6) and subproblem designs (4.11).

mod recursion;
mod stacked;
mod terminal;

use crate::cost::StageCost;
use crate::design::RobustDesign;
use crate::error::{InputError, MpcError, Result};
use crate::policy::{CandidatePolicy, PolicySpec};
use crate::sets::ConvexSet;
use crate::system::LinearSystem;
use crate::terminal::{TerminalSet, TerminalSpec};
use crate::tightening::{OutputConstraints, TightenedOutputs, TighteningMethod};
use nalgebra::{DMatrix, DVector};
use recursion::{check_nonempty, cone_radii, subsystem_parts, PositionOffsets, SubsystemParts};
use stacked::stacked;
use std::sync::{Arc, OnceLock};
use terminal::{check_joint_terminal, subsystem_terminals};

/// One subsystem p: dynamics (4.1), outputs `y_p = C_p x_p + D_p u_p` on the team-wide
/// output space (4.3), disturbance set W_p (4.2), candidate policy, terminal set, cost.
#[derive(Debug, Clone, PartialEq)]
pub struct SubsystemSpec {
    /// Dynamics `(A_p, B_p)` (4.1) and output maps `(C_p, D_p)` onto the team output space (4.3).
    pub system: LinearSystem,
    /// Disturbance set `W_p` (4.2), in the subsystem's state space.
    pub disturbance: ConvexSet,
    /// Candidate policy `K_p(j)` for the tightening recursion (4.7).
    pub policy: PolicySpec,
    /// Terminal set `R_p` for `Q_p = R_p ∼ L_p(N) W_p` (4.9): the origin or a robust invariant
    /// polytope with a gain.
    pub terminal: TerminalSpec,
    /// Stage cost ℓ_p (4.5); every subsystem's cost has the same kind.
    pub cost: StageCost,
}

/// The team: subsystems coupled through `Σ_p y_p ∈ Y` (4.4).
#[derive(Debug, Clone, PartialEq)]
pub struct TeamSpec {
    /// The subsystems p = 0..P−1; every output map has the team's `Ny` rows.
    pub subsystems: Vec<SubsystemSpec>,
    /// The team constraint set Y on the summed outputs `Σ_p y_p` (4.4).
    pub constraints: OutputConstraints,
    /// Horizon N, shared by every subsystem.
    pub horizon: usize,
    /// How the Pontryagin differences of the recursion (4.7) are evaluated.
    pub tightening: TighteningMethod,
}

/// The offline design of a team for one planning order.
#[derive(Debug, Clone)]
pub struct TeamDesign {
    /// The team specification the design was made from.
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
    /// Start of each subsystem's inputs in the stacked input of P_C.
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
            return Err(MpcError::MustBeAtLeastOne { what: "horizon N" });
        }
        let ny = spec.constraints.polytope.dim();
        spec.constraints.validate(ny)?;
        let n = spec.horizon;
        let SubsystemParts {
            policies,
            transitions,
            steps,
        } = subsystem_parts(spec, ny)?;
        let last = np - 1;
        let r = cone_radii(spec, order, &steps);
        let offsets = PositionOffsets {
            top: spec.constraints.polytope.q.clone(),
            order: order.to_vec(),
            steps,
            horizon: n,
        };
        let team_rows = Arc::new(crate::tightening::SharedRows::new(
            spec.constraints.polytope.p.clone(),
        ));
        let team_constraints = Arc::new(spec.constraints.clone());
        check_nonempty(spec, order, &offsets, &r)?;
        // P_C's output sets are those of the last planning position, Y_{N_p}(j)
        let centralized_sets = TightenedOutputs {
            rows: team_rows.clone(),
            offsets: offsets.at(last),
            soc_selectors: spec
                .constraints
                .socs
                .iter()
                .map(|c| c.selector.clone())
                .collect(),
            soc_radii: r[last].clone(),
        };
        check_joint_terminal(spec, &centralized_sets)?;
        // subproblem designs: terminal sets now (their checks are part of the design),
        // the rest when first asked for
        let position: Vec<usize> = (0..np)
            .map(|p| order.iter().position(|&s| s == p).expect("permutation"))
            .collect();
        let terminals = subsystem_terminals(spec, &transitions, &team_rows, &centralized_sets)?;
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

    /// Number of subsystems P.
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
    rows: Arc<crate::tightening::SharedRows>,
    constraints: Arc<OutputConstraints>,
    policies: Vec<CandidatePolicy>,
    transitions: Vec<Vec<DMatrix<f64>>>,
    terminals: Vec<TerminalSet>,
    /// Planning position of each subsystem.
    position: Vec<usize>,
}

/// Checks that a planning order is a permutation of `0..np`.
pub fn check_order(order: &[usize], np: usize) -> Result<()> {
    let mut seen = vec![false; np];
    if order.len() != np
        || order
            .iter()
            .any(|&p| p >= np || std::mem::replace(&mut seen[p], true))
    {
        return Err(MpcError::InvalidInput(InputError::PlanningOrder {
            order: order.to_vec(),
            subsystems: np,
        }));
    }
    Ok(())
}
