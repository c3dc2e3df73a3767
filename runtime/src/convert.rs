//! Plans to messages and back. A message carries the flat plan of
//! [`mpc::team_kind::PlanRecord`]: states, inputs, the state it was made from, the shared
//! output rows; the receiver reads it in place as a [`PlanView`] and the team kind
//! rebuilds exactly the plan the sender had (values are copied, not recomputed).

use dmpc_protocol::{PlanMsg, MAX_HORIZON, MAX_NU, MAX_NX, MAX_ROWS};
use mpc::team_kind::{PlanRecord, PlanView};

/// Fields of a plan message besides the plan itself.
#[derive(Debug, Clone, Copy)]
pub struct PlanMeta {
    pub step: u64,
    pub subsystem: u32,
    pub source: u32,
    pub status: u32,
    pub token_sent_ns: u64,
    pub woke_ns: u64,
    pub solve_ns: u64,
}

/// Writes a plan into a message in place; an error (nothing written) when the plan
/// does not fit the message's capacities.
pub fn write_plan(msg: &mut PlanMsg, meta: PlanMeta, r: &PlanRecord) -> Result<(), String> {
    let fits = r.nx <= MAX_NX
        && r.nu <= MAX_NU
        && r.from.len() <= MAX_NX
        && r.x.len() <= msg.x.len()
        && r.u.len() <= msg.u.len()
        && r.rows.len() <= MAX_ROWS
        && r.shared.len() <= msg.y.len();
    if !fits {
        return Err(format!(
            "plan of subsystem {} does not fit the message (nx {}, nu {}, {} states, {} inputs, {} shared rows; limits nx {MAX_NX}, nu {MAX_NU}, horizon {MAX_HORIZON}, rows {MAX_ROWS})",
            meta.subsystem,
            r.nx,
            r.nu,
            r.x.len() / r.nx.max(1),
            r.u.len() / r.nu.max(1),
            r.rows.len()
        ));
    }
    msg.step = meta.step;
    msg.subsystem = meta.subsystem;
    msg.source = meta.source;
    msg.status = meta.status;
    msg.token_sent_ns = meta.token_sent_ns;
    msg.woke_ns = meta.woke_ns;
    msg.solve_ns = meta.solve_ns;
    msg.nx = r.nx as u32;
    msg.nu = r.nu as u32;
    msg.nstates = (r.x.len() / r.nx.max(1)) as u32;
    msg.ninputs = (r.u.len() / r.nu.max(1)) as u32;
    msg.horizon = msg.ninputs.saturating_sub(1);
    msg.nrows = r.rows.len() as u32;
    msg.nshared = r.shared.len() as u32;
    msg.arrival = r.arrival as u32;
    msg.cost = r.cost;
    msg.from[..r.from.len()].copy_from_slice(&r.from);
    msg.x[..r.x.len()].copy_from_slice(&r.x);
    msg.u[..r.u.len()].copy_from_slice(&r.u);
    msg.rows[..r.rows.len()].copy_from_slice(&r.rows);
    msg.y[..r.shared.len()].copy_from_slice(&r.shared);
    msg.published_ns = dmpc_protocol::now_ns();
    Ok(())
}

/// The plan of a message, read where it lies. Lengths come from the message but are
/// clamped to its arrays, so a corrupt message cannot make a reader go out of bounds.
pub fn view(msg: &PlanMsg) -> PlanView<'_> {
    let nx = (msg.nx as usize).min(MAX_NX);
    let nu = (msg.nu as usize).min(MAX_NU);
    let take = |a: &'_ [f64], n: usize| -> usize { n.min(a.len()) };
    PlanView {
        nx,
        nu,
        from: &msg.from[..nx],
        x: &msg.x[..take(&msg.x, msg.nstates as usize * nx)],
        u: &msg.u[..take(&msg.u, msg.ninputs as usize * nu)],
        rows: &msg.rows[..(msg.nrows as usize).min(MAX_ROWS)],
        shared: &msg.y[..take(&msg.y, msg.nshared as usize)],
        arrival: msg.arrival as usize,
        cost: msg.cost,
    }
}
