//! Plans to messages and back. A plan message is a [`PlanHeader`] and a slice holding the
//! flat plan of [`mpc::team_kind::PlanRecord`]: the state it was made from, states,
//! inputs, the shared output rows and values. The receiver reads it in place as a
//! [`PlanView`] and the team kind rebuilds exactly the plan the sender had (values are
//! copied, not recomputed).

use dmpc_protocol::PlanHeader;
use mpc::team_kind::{PlanRecord, PlanView};

/// Fields of a plan message besides the plan itself.
#[derive(Debug, Clone, Copy)]
pub struct PlanMeta {
    /// The step the plan was made at.
    pub step: u64,
    /// The subsystem it is for.
    pub subsystem: u32,
    /// Who made it: `SOURCE_*`.
    pub source: u32,
    /// How it was made: `STATUS_*`.
    pub status: u32,
    /// When the coordinator sent the token (ns, CLOCK_MONOTONIC).
    pub token_sent_ns: u64,
    /// When the agent woke for it (ns, CLOCK_MONOTONIC).
    pub woke_ns: u64,
    /// How long the solve took (ns).
    pub solve_ns: u64,
}

/// The slice length of a plan.
pub fn plan_len(r: &PlanRecord) -> usize {
    r.from.len() + r.x.len() + r.u.len() + r.rows.len() + r.shared.len()
}

/// Writes a plan into a message in place (`payload` has [`plan_len`] elements),
/// stamped with this process's clock and host.
pub fn write_plan(h: &mut PlanHeader, payload: &mut [f64], meta: PlanMeta, r: &PlanRecord) {
    fill_plan(h, payload, meta, r);
    h.published_ns = dmpc_protocol::now_ns();
    h.host = dmpc_protocol::this_host();
}

/// A plan as a message kept whole, unstamped (the state machines' plans: their driver
/// stamps a message when it sends it).
pub fn plan_copy(meta: PlanMeta, r: &PlanRecord) -> PlanCopy {
    let mut header = PlanHeader::default();
    let mut payload = vec![0.0; plan_len(r)];
    fill_plan(&mut header, &mut payload, meta, r);
    PlanCopy { header, payload }
}

/// [`write_plan`] without the stamps.
fn fill_plan(h: &mut PlanHeader, payload: &mut [f64], meta: PlanMeta, r: &PlanRecord) {
    h.step = meta.step;
    h.subsystem = meta.subsystem;
    h.source = meta.source;
    h.status = meta.status;
    h.token_sent_ns = meta.token_sent_ns;
    h.woke_ns = meta.woke_ns;
    h.solve_ns = meta.solve_ns;
    h.nx = r.nx as u32;
    h.nu = r.nu as u32;
    h.nstates = (r.x.len() / r.nx.max(1)) as u32;
    h.ninputs = (r.u.len() / r.nu.max(1)) as u32;
    h.nrows = r.rows.len() as u32;
    h.nshared = r.shared.len() as u32;
    h.arrival = r.arrival as u32;
    h.cost = r.cost;
    let mut at = 0;
    let mut put = |v: &mut dyn Iterator<Item = f64>| {
        for x in v {
            payload[at] = x;
            at += 1;
        }
    };
    put(&mut r.from.iter().copied());
    put(&mut r.x.iter().copied());
    put(&mut r.u.iter().copied());
    put(&mut r.rows.iter().map(|&i| f64::from(i)));
    put(&mut r.shared.iter().copied());
}

/// The plan of a message, read where it lies; `None` when the header's lengths do not
/// match the slice (a corrupt or foreign message).
pub fn view<'a>(h: &PlanHeader, payload: &'a [f64]) -> Option<PlanView<'a>> {
    if h.payload_len() != Some(payload.len()) {
        return None;
    }
    let (nx, nu) = (h.nx as usize, h.nu as usize);
    let (from, rest) = payload.split_at(nx);
    let (x, rest) = rest.split_at(h.nstates as usize * nx);
    let (u, rest) = rest.split_at(h.ninputs as usize * nu);
    let (rows, shared) = rest.split_at(h.nrows as usize);
    Some(PlanView {
        nx,
        nu,
        from,
        x,
        u,
        rows,
        shared,
        arrival: h.arrival as usize,
        cost: h.cost,
    })
}

/// A plan message kept whole (the coordinator replays accepted plans to a restarted
/// agent).
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct PlanCopy {
    /// The header, stamps included.
    #[serde(with = "crate::serde_io::PlanHeaderDef")]
    pub header: PlanHeader,
    /// The flat plan.
    pub payload: Vec<f64>,
}

/// Equal headers (every field, the stamps too) and payloads.
impl PartialEq for PlanCopy {
    fn eq(&self, other: &Self) -> bool {
        let fields = |h: &PlanHeader| {
            (
                [
                    h.subsystem,
                    h.source,
                    h.status,
                    h.nx,
                    h.nu,
                    h.nstates,
                    h.ninputs,
                    h.nrows,
                    h.nshared,
                    h.arrival,
                    h.host,
                ],
                [
                    h.step,
                    h.token_sent_ns,
                    h.woke_ns,
                    h.published_ns,
                    h.solve_ns,
                ],
                h.cost.to_bits(),
            )
        };
        fields(&self.header) == fields(&other.header) && self.payload == other.payload
    }
}
