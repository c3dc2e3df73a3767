//! Serde for what the machines take in, so the flight recorder can record their inputs
//! ([`crate::recorder::Record::Input`]): vectors as lists, and the plan header as the
//! fields it has (`#[repr(C)]` on the wire, never serialized there).

use dmpc_protocol::PlanHeader;
use nalgebra::DVector;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// A `DVector<f64>` as a list of numbers.
pub mod dvec {
    use super::*;

    pub fn serialize<S: Serializer>(v: &DVector<f64>, s: S) -> Result<S::Ok, S::Error> {
        v.as_slice().serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<DVector<f64>, D::Error> {
        Vec::<f64>::deserialize(d).map(DVector::from_vec)
    }
}

/// [`PlanHeader`]'s fields, every one (the timing stamps too: a machine reads them).
#[derive(Serialize, Deserialize)]
#[serde(remote = "PlanHeader")]
pub struct PlanHeaderDef {
    pub step: u64,
    pub subsystem: u32,
    pub source: u32,
    pub status: u32,
    pub nx: u32,
    pub nu: u32,
    pub nstates: u32,
    pub ninputs: u32,
    pub nrows: u32,
    pub nshared: u32,
    pub arrival: u32,
    pub host: u32,
    pub token_sent_ns: u64,
    pub woke_ns: u64,
    pub published_ns: u64,
    pub solve_ns: u64,
    pub cost: f64,
}
