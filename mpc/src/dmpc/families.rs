//! The Section 4.5 family of teams: point masses with pairwise separation limits.

use super::team::{SubsystemSpec, TeamSpec};
use crate::cost::StageCost;
use crate::error::{MpcError, Result};
use crate::policy::PolicySpec;
use crate::sets::{ConvexSet, HPolytope};
use crate::system::{double_integrator, LinearSystem};
use crate::terminal::TerminalSpec;
use crate::tightening::{OutputConstraints, TighteningMethod};
use nalgebra::{DMatrix, DVector};

/// Parameters of [`point_masses`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MassesParams {
    /// Number of masses P (≥ 1).
    pub count: usize,
    /// Position limit `|pos| ≤ position_bound` (> 0); the position outputs are scaled by it.
    pub position_bound: f64,
    /// Input limit `|u| ≤ input_bound` (> 0); the input outputs are scaled by it.
    pub input_bound: f64,
    /// Every pair of positions within this distance.
    pub separation: f64,
    /// Velocity kick of at most this per step (W_p = {0} × [−kick, kick]).
    pub kick: f64,
    /// Force of at most this, held over each step and entering like the control
    /// (W_p = B·[−force, force]); added to the kick. A held force is what the delayed
    /// team of Section 4.8 ([`super::delays`]) models.
    pub force: f64,
    /// Horizon N of every subsystem's plan.
    pub horizon: usize,
    /// Where the pairwise separations live.
    pub pairs: PairCoupling,
}

impl MassesParams {
    /// Section 4.5's team of `count` masses: |pos| ≤ 1, |u| ≤ 1, every pair within 0.3,
    /// a velocity kick of up to 0.2 per step, N = 10, the pairs as team outputs.
    pub fn section_4_5(count: usize) -> Self {
        Self {
            count,
            position_bound: 1.0,
            input_bound: 1.0,
            separation: 0.3,
            kick: 0.2,
            force: 0.0,
            horizon: 10,
            pairs: PairCoupling::Outputs,
        }
    }
}

/// Two ways to write the same separation constraints `|pos_a − pos_b| ≤ separation`
/// (the tightened sets and the plans are the same; the sizes are not).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PairCoupling {
    /// Section 4.5's form: one team output per pair, `(pos_a − pos_b)/separation`, in a
    /// box ‖y‖∞ ≤ 1. Each mass publishes its P − 1 pair outputs; the team output has
    /// 2P + P(P−1)/2 entries, so the box has ~P⁴ dense coefficients (P = 100: 0.4 GB).
    #[default]
    Outputs,
    /// The outputs are only the masses' own (position/bound, input/bound) and the team
    /// polytope carries a row `±(y_a − y_b) ≤ separation/position_bound` per pair.
    /// Each mass publishes one row; the polytope has 4P box rows and P(P−1) pair rows
    /// (O(P²)) over 2P outputs. For large teams.
    Rows,
}

/// `count` masses with the Section 2.5.1 dynamics, outputs per mass (position/bound,
/// input/bound) and, with [`PairCoupling::Outputs`], one row per pair
/// (pos_a − pos_b)/separation, all within ‖y‖∞ ≤ 1 (with [`PairCoupling::Rows`] the
/// pairs are rows of the team polytope instead);
/// control-energy cost, nilpotent candidates, origin terminal sets. Two masses give the
/// 5-output C_1, D_1, C_2, D_2 of Section 4.5.
pub fn point_masses(m: &MassesParams) -> Result<TeamSpec> {
    if m.count == 0 {
        return Err(MpcError::Design("a team of masses needs count >= 1".into()));
    }
    for (name, v) in [
        ("position bound", m.position_bound),
        ("input bound", m.input_bound),
        ("separation", m.separation),
    ] {
        if !(v.is_finite() && v > 0.0) {
            return Err(MpcError::OutOfRange {
                what: format!("masses: {name}"),
                requirement: "finite and > 0",
                value: v,
            });
        }
    }
    for (name, v) in [("kick", m.kick), ("force", m.force)] {
        if !(v.is_finite() && v >= 0.0) {
            return Err(MpcError::OutOfRange {
                what: format!("masses: {name}"),
                requirement: "finite and >= 0",
                value: v,
            });
        }
    }
    let p = m.count;
    let pairs: Vec<(usize, usize)> = (0..p)
        .flat_map(|a| ((a + 1)..p).map(move |b| (a, b)))
        .collect();
    let pair_outputs = match m.pairs {
        PairCoupling::Outputs => pairs.len(),
        PairCoupling::Rows => 0,
    };
    let ny = 2 * p + pair_outputs;
    let (a, b) = double_integrator(1.0);
    let mut subsystems = Vec::with_capacity(p);
    for i in 0..p {
        let mut c = DMatrix::zeros(ny, 2);
        let mut d = DMatrix::zeros(ny, 1);
        c[(2 * i, 0)] = 1.0 / m.position_bound;
        d[(2 * i + 1, 0)] = 1.0 / m.input_bound;
        for (k, &(pa, pb)) in pairs.iter().enumerate().take(pair_outputs) {
            if pa == i {
                c[(2 * p + k, 0)] = 1.0 / m.separation;
            } else if pb == i {
                c[(2 * p + k, 0)] = -1.0 / m.separation;
            }
        }
        let kick = ConvexSet::Box {
            lower: DVector::from_vec(vec![0.0, -m.kick]),
            upper: DVector::from_vec(vec![0.0, m.kick]),
        };
        let disturbance = if m.force > 0.0 {
            let force = ConvexSet::image(
                b.clone(),
                ConvexSet::symmetric_box(DVector::from_element(1, m.force)),
            )?;
            if m.kick > 0.0 {
                ConvexSet::sum(vec![kick, force])?
            } else {
                force
            }
        } else {
            kick
        };
        subsystems.push(SubsystemSpec {
            system: LinearSystem::new(a.clone(), b.clone(), c, d)?,
            disturbance,
            policy: PolicySpec::Nilpotent,
            terminal: TerminalSpec::Origin,
            cost: StageCost::Quadratic {
                q: DMatrix::zeros(2, 2),
                r: DMatrix::identity(1, 1),
            },
        });
    }
    let unit_box = HPolytope::symmetric_box(&DVector::from_element(ny, 1.0))?;
    let polytope = match m.pairs {
        PairCoupling::Outputs => unit_box,
        PairCoupling::Rows => {
            // ±(pos_a − pos_b)/position_bound ≤ separation/position_bound
            let rows = unit_box.p.nrows() + 2 * pairs.len();
            let mut pm = DMatrix::zeros(rows, ny);
            pm.rows_mut(0, unit_box.p.nrows()).copy_from(&unit_box.p);
            let mut q = DVector::from_element(rows, m.separation / m.position_bound);
            q.rows_mut(0, unit_box.q.len()).copy_from(&unit_box.q);
            for (k, &(pa, pb)) in pairs.iter().enumerate() {
                for (r, sign) in [
                    (unit_box.p.nrows() + 2 * k, 1.0),
                    (unit_box.p.nrows() + 2 * k + 1, -1.0),
                ] {
                    pm[(r, 2 * pa)] = sign;
                    pm[(r, 2 * pb)] = -sign;
                }
            }
            HPolytope::new(pm, q)?
        }
    };
    Ok(TeamSpec {
        subsystems,
        constraints: OutputConstraints::polytopic(polytope),
        horizon: m.horizon,
        tightening: TighteningMethod::Exact,
    })
}
