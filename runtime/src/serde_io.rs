//! Serde for what the machines take in, so the flight recorder can record their inputs
//! ([`crate::recorder::Record::Input`]): vectors as lists, and the plan header as the
//! fields it has (`#[repr(C)]` on the wire, never serialized there).

use dmpc_protocol::PlanHeader;
use nalgebra::DVector;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// A `DVector<f64>` as a list of numbers.
pub mod dvec {
    use super::*;

    /// Writes `v` as a list.
    pub fn serialize<S: Serializer>(v: &DVector<f64>, s: S) -> Result<S::Ok, S::Error> {
        v.as_slice().serialize(s)
    }

    /// Reads a list as a vector.
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<DVector<f64>, D::Error> {
        Vec::<f64>::deserialize(d).map(DVector::from_vec)
    }
}

/// [`PlanHeader`]'s fields, every one (the timing stamps too: a machine reads them).
#[derive(Serialize, Deserialize)]
#[serde(remote = "PlanHeader")]
pub struct PlanHeaderDef {
    /// The step the plan was made at.
    pub step: u64,
    /// The subsystem the plan is for.
    pub subsystem: u32,
    /// Who made it: `SOURCE_*`.
    pub source: u32,
    /// How it was made: `STATUS_*`.
    pub status: u32,
    /// State dimension.
    pub nx: u32,
    /// Input dimension.
    pub nu: u32,
    /// Number of states in the slice.
    pub nstates: u32,
    /// Number of inputs in the slice.
    pub ninputs: u32,
    /// Number of shared output rows.
    pub nrows: u32,
    /// Number of shared values in the slice.
    pub nshared: u32,
    /// A variable-horizon plan's arrival step N(k); 0 otherwise.
    pub arrival: u32,
    /// The host whose clock made the stamps.
    pub host: u32,
    /// When the coordinator sent the token (ns, CLOCK_MONOTONIC).
    pub token_sent_ns: u64,
    /// When the agent woke for the token (ns, CLOCK_MONOTONIC).
    pub woke_ns: u64,
    /// When the plan was sent (ns, CLOCK_MONOTONIC).
    pub published_ns: u64,
    /// How long the solve took (ns).
    pub solve_ns: u64,
    /// The plan's cost.
    pub cost: f64,
}
