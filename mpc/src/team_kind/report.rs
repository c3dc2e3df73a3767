//! What a team kind reports of a run beyond what every kind reports: its own per-step
//! facts and its own totals, as associated types of [`KindReport`], so that the plant,
//! the run summary and the run table carry them through one generic path and no
//! process knows a kind's fields.
//!
//! Every kind's referee says, per step, a margin, whether a true constraint was
//! violated, the true states and the controls ([`Refereed`]); at the end of a run, the
//! disturbance draws outside W ([`TrueSummary`]). A kind adds what is its own: a UAV
//! team the UAVs still flying and the separations (Sections 4.6–4.7), its arrivals, the
//! violations of `L` and of the speed and force limits.

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use std::fmt::Debug;

/// What a kind's referee adds to every kind's facts: the type of its per-step facts
/// ([`KindReport::Step`]) and of its totals ([`KindReport::Summary`]), the lines of the
/// run table that show them and the figure of the vehicles' true paths, if they move in
/// a plane.
pub trait KindReport: 'static {
    /// The kind's facts of one refereed step (serialized beside [`Refereed`]'s fields).
    type Step: Serialize + DeserializeOwned + Clone + Debug + PartialEq + Send + Sync;
    /// The kind's totals at the end of a run (serialized beside [`TrueSummary`]'s fields).
    type Summary: Serialize + DeserializeOwned + Clone + Debug + PartialEq + Send + Sync;

    /// The run table's lines for the kind's totals (none by default).
    fn table(_summary: &Self::Summary) -> Vec<String> {
        Vec::new()
    }

    /// The vehicles' true paths in the plane, from the refereed steps and the totals
    /// (`None` by default: not a planar team).
    fn paths(_summary: &Self::Summary, _steps: &[Refereed<Self::Step>]) -> Option<PlanarPaths> {
        None
    }
}

/// A kind that reports nothing of its own.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct NothingMore {}

impl KindReport for NothingMore {
    type Step = NothingMore;
    type Summary = NothingMore;
}

/// The referee's word on one step: every kind's facts and the kind's own (`kind`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Refereed<R> {
    /// The kind's margin (masses: largest `(P y − q)_i/|q_i| + 1`, ≤ 1 holds; UAVs:
    /// `L − ` the smallest separation along the step, ≤ 0 holds).
    pub margin: f64,
    /// True when a true constraint was violated this step (masses: a team row or cone; UAVs:
    /// a separation or a speed or force limit, or with delays a UAV leaving outside its goal).
    pub violated: bool,
    /// The true states the step started from (per subsystem).
    pub states: Vec<Vec<f64>>,
    /// Controls applied over the step, per subsystem (zero for a UAV without a command).
    pub controls: Vec<Vec<f64>>,
    /// What the kind adds ([`KindReport::Step`]).
    #[serde(flatten)]
    pub kind: R,
}

/// The plant's totals at the end of a run: every kind's and the kind's own (`kind`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TrueSummary<S> {
    /// Every kind: the disturbances the plant drew that lay outside the design's W
    /// ([`super::disturbance::TrueDisturbance`]): 0 unless Theorem 4.1's assumption was
    /// broken on purpose ([`super::TrueTeam::scale_disturbance`]).
    #[serde(default)]
    pub disturbances_outside_w: usize,
    /// The first step with a draw outside W.
    #[serde(default)]
    pub first_outside_w: Option<usize>,
    /// Kinds with a mission end: every vehicle has arrived.
    #[serde(default)]
    pub mission_over: bool,
    /// What the kind adds ([`KindReport::Summary`]).
    #[serde(flatten)]
    pub kind: S,
}

impl<R> Refereed<R> {
    /// The same step with the kind's part converted by `f` (to the logs' JSON object, or
    /// back to the kind's type).
    pub fn try_map<T, E>(self, f: impl FnOnce(R) -> Result<T, E>) -> Result<Refereed<T>, E> {
        Ok(Refereed {
            margin: self.margin,
            violated: self.violated,
            states: self.states,
            controls: self.controls,
            kind: f(self.kind)?,
        })
    }
}

impl<S> TrueSummary<S> {
    /// The same totals with the kind's part converted by `f` (to the logs' JSON object,
    /// or back to the kind's type).
    pub fn try_map<T, E>(self, f: impl FnOnce(S) -> Result<T, E>) -> Result<TrueSummary<T>, E> {
        Ok(TrueSummary {
            disturbances_outside_w: self.disturbances_outside_w,
            first_outside_w: self.first_outside_w,
            mission_over: self.mission_over,
            kind: f(self.kind)?,
        })
    }

    /// [`TrueSummary::try_map`] for a conversion that cannot fail.
    pub fn map<T>(self, f: impl FnOnce(S) -> T) -> TrueSummary<T> {
        match self.try_map(|s| Ok::<T, std::convert::Infallible>(f(s))) {
            Ok(t) => t,
            Err(never) => match never {},
        }
    }
}

/// The vehicles' true paths in the plane, for a figure such as Fig. 4-6: positions per
/// step, the goals and who arrived when, and the closest approach.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanarPaths {
    /// The figure's title.
    pub title: String,
    /// What a vehicle is called in the legend (`UAV`, `rover`).
    pub noun: &'static str,
    /// `[step][vehicle]`: positions (NaN where unknown).
    pub positions: Vec<Vec<[f64; 2]>>,
    /// Each vehicle's goal at the end.
    pub goals: Vec<[f64; 2]>,
    /// Half-side of the goal box, if the kind has one.
    pub goal_tolerance: Option<f64>,
    /// The step each vehicle arrived at (`None`: not arrived).
    pub arrived_at: Vec<Option<usize>>,
    /// The separation the vehicles must keep, if any.
    pub separation: Option<f64>,
    /// The closest sampled approach: `(step, p, q, distance)`.
    pub closest: Option<(usize, usize, usize, f64)>,
    /// The smallest separation along the paths between the samples.
    pub min_continuous: Option<f64>,
}

/// Serde for a smallest distance that is `+∞` when nothing was measured (one vehicle
/// flying): JSON has no infinity, so it is `null`, read back as `+∞`.
pub mod infinite_as_null {
    use serde::{Deserialize, Deserializer, Serializer};

    /// `null` for a non-finite value.
    pub fn serialize<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
        if v.is_finite() {
            s.serialize_f64(*v)
        } else {
            s.serialize_none()
        }
    }

    /// `+∞` for `null`.
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::INFINITY))
    }
}
