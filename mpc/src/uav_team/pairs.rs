//! The pair rows of the UAV MILPs: another UAV's plan as data (at the common instants
//! with delays), the four face binaries per pair and step with their margins, the shared
//! faces between consecutive samples, the reachable-set pruning, and the face binaries a
//! candidate point takes.

use super::tube::ArrivalTube;
use super::{UavTeamDesign, FACES};
use crate::milp::Milp;
use crate::variable_horizon::{big_m, Layout, VhDesign, VhPlan};
use nalgebra::DVector;

/// Another UAV's plan with its index.
pub type Indexed<'a> = (usize, &'a VhPlan);

/// Another UAV's plan as data: its positions `r(0..=N)` and its arrival step.
#[derive(Debug, Clone, PartialEq)]
pub struct Intent {
    /// Positions `r(j)` (at the common instants with delays), from step 0 of a current plan or
    /// step 1 of a shifted one.
    pub positions: Vec<[f64; 2]>,
    /// The plan's arrival step (one less when shifted).
    pub arrival: usize,
}

impl Intent {
    /// The plan as made (a UAV before p in this step's order); positions `0..=N+1`,
    /// at the common instants `Δ` after the plan's samples ([`super::delays`]).
    pub fn current(plan: &VhPlan, delta: f64) -> Self {
        Self {
            positions: common_positions(plan, 0, delta),
            arrival: plan.arrival,
        }
    }

    /// The previous plan shifted by one step (a UAV after p), arrival one sooner.
    pub fn shifted(plan: &VhPlan, delta: f64) -> Self {
        Self {
            positions: common_positions(plan, 1, delta),
            arrival: plan.arrival.saturating_sub(1),
        }
    }
}

/// A plan's positions from step `skip` on, at `Δ` after its samples:
/// `r(j) + Δ v(j) + ½ Δ² u(j)` (the force of step j acts over the shift; past the last
/// input none). `Δ = 0`: the sampled positions.
fn common_positions(plan: &VhPlan, skip: usize, delta: f64) -> Vec<[f64; 2]> {
    let h = 0.5 * delta * delta;
    plan.x
        .iter()
        .enumerate()
        .skip(skip)
        .map(|(j, x)| {
            if delta == 0.0 {
                return [x[0], x[1]];
            }
            let u = plan.u.get(j);
            let at = |ax: usize| x[ax] + delta * x[2 + ax] + u.map_or(0.0, |u| h * u[ax]);
            [at(0), at(1)]
        })
        .collect()
}

/// The columns and coefficients of `s·r̃_axis(j)`, the position at the common instant
/// `Δ` after sample `j` of a vehicle at `lay`: `s (r(j) + Δ v(j) + ½ Δ² u(j))`.
fn common_terms(lay: &Layout, j: usize, ax: usize, s: f64, delta: f64) -> Vec<(usize, f64)> {
    let mut t = vec![(lay.x(j, ax), s)];
    if delta != 0.0 {
        t.push((lay.x(j, 2 + ax), s * delta));
        if j <= lay.n {
            t.push((lay.u(j, ax), s * 0.5 * delta * delta));
        }
    }
    t
}

/// Pair rows of one MILP: vehicle `p` (columns at `lp`) against `q` (free columns at
/// `lq`, or fixed `data`), with margins `margin(j)`.
pub(super) struct Pair<'a> {
    pub(super) team: &'a UavTeamDesign,
    /// Vehicle p: its index, columns, design and state.
    pub(super) p: usize,
    pub(super) lp: &'a Layout,
    pub(super) dp: &'a VhDesign,
    pub(super) xp: &'a DVector<f64>,
    pub(super) other: Other<'a>,
}

pub(super) enum Other<'a> {
    Free {
        q: usize,
        lq: &'a Layout,
        dq: &'a VhDesign,
        xq: &'a DVector<f64>,
    },
    /// The other's positions, already at the common instants.
    Fixed(&'a Intent),
}

fn e_axis(axis: usize, s: f64) -> DVector<f64> {
    let mut e = DVector::zeros(4);
    e[axis] = s;
    e
}

/// The four (binary column, row) of one pair step.
type FaceGroup = [(usize, usize); 4];

/// The pair rows of one MILP: the face groups, and the continuous "shared face"
/// columns `o_f(j) ≤ c_f(j), c_f(j+1)` (with the two binaries) for the candidate.
#[derive(Default)]
pub(super) struct PairRows {
    pub(super) groups: Vec<FaceGroup>,
    pub(super) shared: Vec<(usize, usize, usize)>,
    /// With delays: `(n_f, c_f(1), row)`: the binary "face f of step 1 holds at step 0",
    /// its face binary and its row.
    pub(super) now: Vec<(usize, usize, usize)>,
}

impl PairRows {
    pub(super) fn extend(&mut self, other: PairRows) {
        self.groups.extend(other.groups);
        self.shared.extend(other.shared);
        self.now.extend(other.now);
    }
}

/// Adds the avoidance rows of a pair for steps `1..=N` with `margin(j)`.
///
/// Between samples: the plans keep one face of the separation square at consecutive
/// steps (`Σ_f o_f(j) ≥ 1`, `o_f(j) ≤ c_f(j), c_f(j+1)`), and the face of step 1 must
/// already hold at step 0 for the current positions, by `margin(0)` (for a later UAV
/// `a_q(1)`: its shifted plan is where it was to be, up to `a_q(1)` from where its
/// next plan puts it; with delays also `ε_p + ε_q`). Along one
/// face the separation between samples dips below the chord by at most
/// `⅛ a_rel T²` ([`UavTeamDesign::interval_dip`]), which `L′ − L` covers. A step is
/// left out only when some face holds for every reachable plan with room
/// `D` = the largest relative move in a step to spare: then both neighbouring
/// intervals are safe whatever the other endpoint does (1-Lipschitz ∞-norm).
pub(super) fn add_pair(
    m: &mut Milp,
    pair: &Pair,
    sep: f64,
    margin: &dyn Fn(usize) -> f64,
    tube: Option<&ArrivalTube>,
) -> PairRows {
    let n = pair.dp.spec.horizon;
    let d = pair.team;
    let spare = 2.0 * d.step_displacement();
    // with delays, the rows are on the positions at the common instants, up to
    // `shift_reach` from the samples the reachable sets and the tube bound
    let (shift_p, reach_p) = (d.shift(pair.p), d.shift_reach(pair.p));
    let (shift_q, reach_q) = match &pair.other {
        Other::Free { q, .. } => (d.shift(*q), d.shift_reach(*q)),
        Other::Fixed(_) => (0.0, 0.0),
    };
    let widen = reach_p + reach_q;
    let mut out = PairRows::default();
    let mut prev: Option<FaceGroup> = None;
    let last_j = match &pair.other {
        Other::Fixed(i) => (i.arrival + 1).min(i.positions.len().saturating_sub(1)),
        Other::Free { .. } => n + 1,
    };
    for j in 1..=(n + 1).min(last_j) {
        let need = sep + margin(j);
        // with the arrival fixed, the rows bind only up to it and only over the tube
        let in_tube = |ax: usize, s: f64| tube.map(|t| t.signed_range(j, ax, s));
        if in_tube(0, 1.0) == Some(None) {
            break;
        }
        // min over the reachable sets of s·(r_p − r_q) for each face
        let lows: Vec<f64> = FACES
            .iter()
            .map(|&(ax, s)| {
                let e = e_axis(ax, s);
                let mut low_p = -pair.dp.reach_max(pair.xp, &(-&e), None, j);
                if let Some(Some((lo, _))) = in_tube(ax, s) {
                    low_p = low_p.max(lo);
                }
                let high_q = match &pair.other {
                    Other::Free { dq, xq, .. } => dq.reach_max(xq, &e, None, j),
                    Other::Fixed(i) => s * i.positions[j][ax],
                };
                low_p - high_q - widen
            })
            .collect();
        // the same with the speed limits (valid up to the arrival, where the rows bind)
        let speed_low = |ax: usize, s: f64| {
            let low_p = d.axis_range(pair.xp, ax, s, j).0;
            let high_q = match &pair.other {
                Other::Free { xq, .. } => d.axis_range(xq, ax, s, j).1,
                Other::Fixed(i) => s * i.positions[j][ax],
            };
            low_p - high_q - widen
        };
        let far = FACES
            .iter()
            .enumerate()
            .any(|(f, &(ax, s))| lows[f].max(speed_low(ax, s)) >= need + spare);
        // over the tube: a face that holds at j and at both neighbours keeps both
        // intervals next to j on that face, whatever the neighbours' binaries choose
        let clear = match (tube, &pair.other) {
            (Some(tube), Other::Fixed(i)) => FACES.iter().any(|&(ax, s)| {
                (j - 1..=j + 1).all(|k| {
                    if k == 0 {
                        return now_low(pair, ax, s) - s * i.positions[0][ax] >= sep + margin(0);
                    }
                    match tube.signed_range(k, ax, s) {
                        Some((lo, _)) if k <= last_j => {
                            lo - reach_p - s * i.positions[k][ax] >= sep + margin(k)
                        }
                        _ => true, // one of the two has left by step k
                    }
                })
            }),
            _ => false,
        };
        if far || clear {
            prev = None;
            continue; // no reachable plan comes near: no binaries needed
        }
        let mut group = [(0, 0); 4];
        let mut pick = Vec::with_capacity(4);
        for (f, &(ax, s)) in FACES.iter().enumerate() {
            let big = big_m(-lows[f], -need);
            let c = m.binary(0.0);
            pick.push((c, 1.0));
            // a face no position of the tube meets is ruled out
            if let (Some(Some((_, hi))), Other::Fixed(i)) = (in_tube(ax, s), &pair.other) {
                if hi + reach_p - s * i.positions[j][ax] < need {
                    m.set_upper(c, 0.0);
                }
            }
            // s·(r_p − r_q) ≥ need − M(1 − c) − M·(arrived before j)
            // (the rows hold through the arrival step N + 1, so that the last
            // interval before a UAV leaves is protected too)
            let mut t = common_terms(pair.lp, j, ax, s, shift_p);
            t.push((c, -big));
            t.extend((0..j.saturating_sub(1)).map(|k| (pair.lp.b(k), big)));
            let mut rhs = need - big;
            match &pair.other {
                Other::Free { lq, .. } => {
                    t.extend(common_terms(lq, j, ax, -s, shift_q));
                    t.extend((0..j.saturating_sub(1)).map(|k| (lq.b(k), big)));
                }
                Other::Fixed(i) => rhs += s * i.positions[j][ax],
            }
            group[f] = (c, m.num_rows());
            m.ge(&t, rhs);
        }
        m.ge(&pick, 1.0);
        if j == 1 {
            out.now
                .extend(face_holds_now(m, pair, &group, sep + margin(0)));
        }
        if let Some(pg) = prev {
            let mut any = Vec::with_capacity(4);
            for f in 0..4 {
                let o = m.var(0.0, 0.0, 1.0);
                m.le(&[(o, 1.0), (pg[f].0, -1.0)], 0.0);
                m.le(&[(o, 1.0), (group[f].0, -1.0)], 0.0);
                any.push((o, 1.0));
                out.shared.push((o, pg[f].0, group[f].0));
            }
            m.ge(&any, 1.0);
        }
        prev = Some(group);
        out.groups.push(group);
    }
    out
}

/// The least `s·r̃_p(0)` along `ax`: p's position at the common instant of step 0,
/// `r + Δ v + ½ Δ² u(0)`, for any force within the limits (the position itself
/// without delays).
fn now_low(pair: &Pair, ax: usize, s: f64) -> f64 {
    let delta = pair.team.shift(pair.p);
    if delta == 0.0 {
        return s * pair.xp[ax];
    }
    s * (pair.xp[ax] + delta * pair.xp[2 + ax]) - 0.5 * delta * delta * pair.team.axis_force
}

/// A face picked at step 1 must hold already at step 0, by `need`. Without delays the
/// positions at step 0 are data: one of the faces that hold must be picked. With delays
/// the common instant of step 0 comes after p's control applies, so its position
/// depends on `u(0)`: a binary `n_f ≤ c_f(1)` per face implies the face's row at step 0,
/// and one must be set.
fn face_holds_now(
    m: &mut Milp,
    pair: &Pair,
    group: &FaceGroup,
    need: f64,
) -> Vec<(usize, usize, usize)> {
    let d = pair.team;
    let shift_p = d.shift(pair.p);
    let shift_q = match &pair.other {
        Other::Free { q, .. } => d.shift(*q),
        Other::Fixed(_) => 0.0,
    };
    let other_now = |ax: usize| match &pair.other {
        Other::Free { xq, .. } => xq[ax],
        Other::Fixed(i) => i.positions[0][ax],
    };
    if shift_p == 0.0 && shift_q == 0.0 {
        let now: Vec<(usize, f64)> = FACES
            .iter()
            .enumerate()
            .filter(|&(_, &(ax, s))| s * (pair.xp[ax] - other_now(ax)) >= need - 1e-9)
            .map(|(f, _)| (group[f].0, 1.0))
            .collect();
        m.ge(&now, 1.0);
        return Vec::new();
    }
    let mut rows = Vec::with_capacity(4);
    for (f, &(ax, s)) in FACES.iter().enumerate() {
        // s·(r̃_p(0) − r̃_q(0)) ≥ need − M(1 − c_f(1)), M from the force limits
        let mut low = now_low(pair, ax, s);
        let mut t = common_terms(pair.lp, 0, ax, s, shift_p);
        let mut rhs = need;
        match &pair.other {
            Other::Free { lq, xq, .. } => {
                let force = 0.5 * shift_q * shift_q * d.axis_force;
                low -= s * (xq[ax] + shift_q * xq[2 + ax]) + force;
                t.extend(common_terms(lq, 0, ax, -s, shift_q));
            }
            Other::Fixed(i) => {
                low -= s * i.positions[0][ax];
                rhs += s * i.positions[0][ax];
            }
        }
        let big = big_m(-low, -need);
        let n = m.binary(0.0);
        m.le(&[(n, 1.0), (group[f].0, -1.0)], 0.0);
        t.push((n, -big));
        rows.push((n, group[f].0, m.num_rows()));
        m.ge(&t, rhs - big);
    }
    let any: Vec<(usize, f64)> = rows.iter().map(|&(n, ..)| (n, 1.0)).collect();
    m.ge(&any, 1.0);
    rows
}

/// Sets the face binaries of the pair rows in a candidate point: every face whose row
/// the candidate positions meet (the proof says the shifted plan's faces do, shared
/// between consecutive steps), and the shared-face columns accordingly.
pub(super) fn faces_of_candidate(m: &Milp, pt: &mut [f64], rows: &PairRows) {
    for g in &rows.groups {
        for &(c, r) in g {
            pt[c] = 1.0;
            if m.row_violation(r, pt) > 1e-9 {
                pt[c] = 0.0;
            }
        }
    }
    for &(n, c, r) in &rows.now {
        pt[n] = pt[c];
        if pt[n] > 0.5 && m.row_violation(r, pt) > 1e-9 {
            pt[n] = 0.0;
        }
    }
    for &(o, a, b) in &rows.shared {
        pt[o] = pt[a].min(pt[b]);
    }
}
