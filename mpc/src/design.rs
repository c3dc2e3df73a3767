//! The offline part of robust MPC: everything that Algorithm 2.1 needs before the first
//! step (candidate policy, `L(j)`, tightened sets `Y(j)`, terminal set, δ_max).

use crate::error::{GivenSet, MpcError, Result};
use crate::policy::{CandidatePolicy, PolicySpec};
use crate::sets::ConvexSet;
use crate::system::LinearSystem;
use crate::terminal::{terminal_set, TerminalSet, TerminalSpec};
use crate::tightening::{
    tightening_steps, untightened_output_sets, OutputConstraints, TightenedOutputs,
    TighteningMethod,
};
use nalgebra::DMatrix;
use std::sync::Arc;

/// What the designer chooses (Section 2.3).
#[derive(Debug, Clone, PartialEq)]
pub struct DesignSpec {
    /// The prediction model (A, B, C, D) of eqs. (2.1), (2.3).
    pub system: LinearSystem,
    /// Disturbance set `W ⊂ R^{nx}` (eq. 2.2).
    pub disturbance: ConvexSet,
    /// Output constraint set `Y` (eq. 2.4).
    pub constraints: OutputConstraints,
    /// Horizon `N`: the plan has inputs `u(k..k+N)` and terminal state `x(k+N+1)`.
    pub horizon: usize,
    /// Which candidate policy `K(0..N−1)` to build for the tightening (2.9).
    pub policy: PolicySpec,
    /// Which terminal set `X_F` to build (2.13).
    pub terminal: TerminalSpec,
    /// How the Pontryagin differences of the recursion (2.8) are evaluated.
    pub tightening: TighteningMethod,
    /// `false` gives nominal MPC: `Y(j) = Y` and `X_F = R` (no margins).
    pub robust: bool,
}

/// A complete, validated robust MPC design.
#[derive(Debug, Clone, PartialEq)]
pub struct RobustDesign {
    /// The prediction model (A, B, C, D) of eqs. (2.1), (2.3).
    pub system: LinearSystem,
    /// Disturbance set W (eq. 2.2) the design is robust to.
    pub disturbance: ConvexSet,
    /// Shared: a team's subsystem designs all point at the one team constraint set.
    pub constraints: Arc<OutputConstraints>,
    /// Horizon N: inputs `u(k+j|k)`, j = 0..N, terminal state `x(k+N+1|k)`.
    pub horizon: usize,
    /// The candidate policy gains `K(0..N−1)` (eq. 2.9).
    pub policy: CandidatePolicy,
    /// `L(0..N)` (eq. 2.9).
    pub transitions: Vec<DMatrix<f64>>,
    /// `Y(0..N)` (eq. 2.8).
    pub outputs: TightenedOutputs,
    /// The terminal set `X_F` (eq. 2.13) and its terminal law κ.
    pub terminal: TerminalSet,
    /// Largest disturbance scaling with non-empty `Y(N)` (Remark 2.6).
    pub delta_max: f64,
    /// `false` for nominal MPC (`Y(j) = Y`, `X_F = R`); `true` for the tightened design.
    pub robust: bool,
}

impl RobustDesign {
    /// Validates the specification and computes policy, `L(j)`, `Y(j)`, δ_max and `X_F`
    /// (errors with [`MpcError::DisturbanceTooLarge`] if a robust design has δ_max < 1).
    pub fn new(spec: &DesignSpec) -> Result<Self> {
        let sys = &spec.system;
        let (nx, ny) = (sys.nx(), sys.ny());
        if spec.horizon == 0 {
            return Err(MpcError::MustBeAtLeastOne { what: "horizon N" });
        }
        spec.disturbance.validate_disturbance(nx)?;
        spec.constraints.validate(ny)?;
        if spec.disturbance.is_empty()? {
            return Err(MpcError::EmptyGivenSet(GivenSet::Disturbance));
        }
        if spec.constraints.polytope.is_empty()? {
            return Err(MpcError::EmptyGivenSet(GivenSet::OutputConstraints));
        }
        if matches!(
            spec.policy,
            PolicySpec::Nilpotent | PolicySpec::NilpotentSteps { .. }
        ) {
            sys.require_controllable("a nilpotent candidate policy")?;
        }
        let policy = CandidatePolicy::design(&sys.a, &sys.b, &spec.policy, spec.horizon)?;
        let transitions = policy.transition_matrices(&sys.a, &sys.b);
        let steps = tightening_steps(
            &sys.c,
            &sys.d,
            &policy,
            &transitions,
            &spec.disturbance,
            &spec.constraints,
            spec.tightening,
        )?;
        let delta_max = steps.delta_max(&spec.constraints)?;
        let outputs = if spec.robust {
            if delta_max < 1.0 {
                return Err(MpcError::DisturbanceTooLarge {
                    horizon: spec.horizon,
                    delta_max,
                });
            }
            steps.output_sets(&spec.constraints)
        } else {
            untightened_output_sets(&spec.constraints, spec.horizon)
        };
        // terminal set II defaults to the candidate's own (last) gain
        let resolved = match &spec.terminal {
            TerminalSpec::Mroa {
                gain: None,
                max_iterations,
            } => TerminalSpec::Mroa {
                gain: policy.gains.last().cloned(),
                max_iterations: *max_iterations,
            },
            t => t.clone(),
        };
        let terminal = terminal_set(
            &resolved,
            sys,
            transitions.last().expect("L(N)"),
            &spec.disturbance,
            &outputs,
            spec.robust,
        )?;
        Ok(Self {
            system: sys.clone(),
            disturbance: spec.disturbance.clone(),
            constraints: Arc::new(spec.constraints.clone()),
            horizon: spec.horizon,
            policy,
            transitions,
            outputs,
            terminal,
            delta_max,
            robust: spec.robust,
        })
    }
}
