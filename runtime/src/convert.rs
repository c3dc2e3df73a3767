//! Plans to messages and back. The message carries the plan's inputs and states in full
//! and its outputs on the published rows, so the receiver rebuilds exactly the
//! [`SharedPlan`] the sender computed (bit for bit: values are copied, not recomputed).

use dmpc_protocol::PlanMsg;
use mpc::cost::StageCost;
use mpc::design::RobustDesign;
use mpc::dmpc::SharedPlan;
use mpc::problem::Plan;
use mpc::variable_horizon::VhPlan;
use nalgebra::DVector;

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

/// Writes `plan` (and its shared part) into a message in place.
pub fn write_plan(msg: &mut PlanMsg, meta: PlanMeta, plan: &Plan, shared: &SharedPlan) {
    write_trajectory(msg, meta, &plan.u, &plan.x, plan.cost);
    msg.nrows = shared.rows.len() as u32;
    for (d, &r) in msg.rows.iter_mut().zip(&shared.rows) {
        *d = r as u32;
    }
    msg.y[..shared.values.len()].copy_from_slice(&shared.values);
    msg.published_ns = dmpc_protocol::now_ns();
}

/// The fields every plan message has: the meta data, inputs `u(0..=N)`, states and cost.
fn write_trajectory(
    msg: &mut PlanMsg,
    meta: PlanMeta,
    u: &[DVector<f64>],
    x: &[DVector<f64>],
    cost: f64,
) {
    msg.step = meta.step;
    msg.subsystem = meta.subsystem;
    msg.source = meta.source;
    msg.status = meta.status;
    msg.token_sent_ns = meta.token_sent_ns;
    msg.woke_ns = meta.woke_ns;
    msg.solve_ns = meta.solve_ns;
    msg.horizon = (u.len() - 1) as u32;
    msg.nu = u[0].len() as u32;
    msg.nx = x[0].len() as u32;
    msg.cost = cost;
    for (j, v) in u.iter().enumerate() {
        msg.u[j * v.len()..(j + 1) * v.len()].copy_from_slice(v.as_slice());
    }
    for (j, v) in x.iter().enumerate() {
        msg.x[j * v.len()..(j + 1) * v.len()].copy_from_slice(v.as_slice());
    }
}

/// The shared part of a plan message.
pub fn shared_of(msg: &PlanMsg) -> SharedPlan {
    SharedPlan {
        rows: msg.rows().iter().map(|&r| r as usize).collect(),
        values: msg.outputs().to_vec(),
    }
}

/// The full plan of a message, for the subsystem with `design` and `cost`: inputs and
/// initial state as sent, the rest completed by the model (the same computation that
/// made the plan, so the same numbers).
pub fn plan_of(msg: &PlanMsg, design: &RobustDesign, cost: &StageCost) -> Plan {
    let (nu, nx) = (msg.nu as usize, msg.nx as usize);
    let u = msg
        .inputs()
        .chunks(nu)
        .map(DVector::from_column_slice)
        .collect();
    let x0 = DVector::from_column_slice(&msg.states()[..nx]);
    Plan::from_inputs(design, cost, &x0, u)
}

/// Writes a variable-horizon plan (a UAV's: states, inputs, arrival, cost) in place.
/// No rows are shared: the other UAVs read the positions from the states.
pub fn write_vh_plan(msg: &mut PlanMsg, meta: PlanMeta, plan: &VhPlan) {
    write_trajectory(msg, meta, &plan.u, &plan.x, plan.cost);
    msg.nrows = 0;
    msg.arrival = plan.arrival as u32;
    msg.published_ns = dmpc_protocol::now_ns();
}

/// The variable-horizon plan of a message, exactly as sent (no face choices: UAV
/// teams have no obstacles, and their candidates recompute the separation faces).
pub fn vh_plan_of(msg: &PlanMsg) -> VhPlan {
    let (nu, nx) = (msg.nu as usize, msg.nx as usize);
    VhPlan {
        arrival: msg.arrival as usize,
        u: msg
            .inputs()
            .chunks(nu)
            .map(DVector::from_column_slice)
            .collect(),
        x: msg
            .states()
            .chunks(nx)
            .map(DVector::from_column_slice)
            .collect(),
        faces: Vec::new(),
        cost: msg.cost,
    }
}
