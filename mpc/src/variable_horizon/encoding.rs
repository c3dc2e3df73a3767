//! The MILP encoding of one vehicle's variable-horizon plan (Section 2.6.3), shared by
//! Algorithm 2.2's controller and the UAV teams: the column layout, the rows of (2.50)
//! with big-M from the reachable set, the candidate (2.52) as a MILP point, the plan read
//! back from a solution.

use super::{VhDesign, VhPlan, BIG_M_MARGIN};
use crate::error::{dim_err, Result};
use crate::milp::Milp;
use nalgebra::DVector;

pub(crate) fn big_m(reach: f64, bound: f64) -> f64 {
    (reach - bound).max(0.0) * (1.0 + BIG_M_MARGIN) + BIG_M_MARGIN * (1.0 + bound.abs())
}

/// Column layout of one vehicle's part of a MILP.
#[derive(Debug, Clone)]
pub(crate) struct Layout {
    nx: usize,
    nu: usize,
    pub(crate) n: usize,
    x0: usize,
    u0: usize,
    s0: Option<usize>,
    b0: usize,
    /// `[obstacle]` → first binary of steps 1..N, faces consecutive.
    c0: Vec<(usize, usize)>,
    /// `(o_f(j), c_f(j), c_f(j+1))`: the shared-face columns of consecutive steps.
    shared: Vec<(usize, usize, usize)>,
}

impl Layout {
    pub(crate) fn x(&self, j: usize, i: usize) -> usize {
        self.x0 + j * self.nx + i
    }
    pub(crate) fn u(&self, j: usize, i: usize) -> usize {
        self.u0 + j * self.nu + i
    }
    pub(crate) fn b(&self, j: usize) -> usize {
        self.b0 + j
    }
    fn c(&self, o: usize, j: usize, f: usize) -> usize {
        let (start, faces) = self.c0[o];
        start + (j - 1) * faces + f
    }
}

/// Arrivals whose time alone costs more than `cost` (a feasible plan's, e.g. the
/// candidate's) cannot be optimal: their binaries are fixed to 0. The cost is at least
/// `(j + 1)` for arrival `j`.
pub(crate) fn bound_arrival(m: &mut Milp, lay: &Layout, cost: f64) {
    for j in 0..=lay.n {
        if (j + 1) as f64 > cost + 1e-9 {
            m.set_upper(lay.b(j), 0.0);
        }
    }
}

/// The plan a MILP point holds for the vehicle at `lay`.
pub(crate) fn plan_of(d: &VhDesign, lay: &Layout, point: &[f64]) -> VhPlan {
    let arrival = (0..=lay.n)
        .max_by(|&a, &b| point[lay.b(a)].total_cmp(&point[lay.b(b)]))
        .expect("N >= 1");
    let faces = lay
        .c0
        .iter()
        .enumerate()
        .map(|(o, &(_, nf))| {
            (1..=lay.n)
                .map(|j| (0..nf).map(|f| point[lay.c(o, j, f)]).collect())
                .collect()
        })
        .collect();
    let mut cost = (arrival + 1) as f64;
    if let Some(s0) = lay.s0 {
        cost += d.spec.gamma * point[s0..s0 + (lay.n + 1) * lay.nu].iter().sum::<f64>();
    }
    VhPlan {
        arrival,
        u: (0..=lay.n)
            .map(|j| DVector::from_fn(lay.nu, |i, _| point[lay.u(j, i)]))
            .collect(),
        x: (0..=lay.n + 1)
            .map(|j| DVector::from_fn(lay.nx, |i, _| point[lay.x(j, i)]))
            .collect(),
        faces,
        cost,
    }
}

/// Appends one vehicle's part of the MILP `P_VH(x)` of Section 2.6.3 (its columns,
/// dynamics, constraints, target, obstacles and cost) to `m`.
pub(crate) fn add_vehicle(m: &mut Milp, d: &VhDesign, x: &DVector<f64>) -> Result<Layout> {
    let nx = d.spec.system.nx();
    if x.len() != nx {
        return Err(dim_err("state", nx, x.len()));
    }
    let mut lay = Layout::columns(m, d, x);
    lay.dynamics(m, d);
    lay.slacks(m);
    m.equal(
        &(0..=lay.n).map(|j| (lay.b(j), 1.0)).collect::<Vec<_>>(),
        1.0,
    );
    lay.outputs(m, d, x);
    lay.target(m, d, x);
    lay.obstacles(m, d, x);
    Ok(lay)
}

impl Layout {
    /// The vehicle's columns: states x(0..N+1) (x(0) fixed to `x`), inputs in the
    /// input box, ‖u‖₁ slacks when γ > 0, the arrival binaries b(j) (cost j + 1; those
    /// whose target the reachable set cannot meet fixed to 0) and the obstacle face
    /// binaries c_f(j), j = 1..N.
    fn columns(m: &mut Milp, d: &VhDesign, x: &DVector<f64>) -> Layout {
        let sys = &d.spec.system;
        let (nx, nu, n) = (sys.nx(), sys.nu(), d.spec.horizon);
        let inf = f64::INFINITY;
        let x0 = m.num_vars();
        for j in 0..=n + 1 {
            for i in 0..nx {
                if j == 0 {
                    m.var(0.0, x[i], x[i]);
                } else {
                    m.var(0.0, -inf, inf);
                }
            }
        }
        let (lo, hi) = &d.input_box;
        let u0 = m.num_vars();
        for _ in 0..=n {
            for i in 0..nu {
                m.var(0.0, lo[i], hi[i]);
            }
        }
        let gamma = d.spec.gamma;
        let s0 = (gamma > 0.0).then(|| {
            let s0 = m.num_vars();
            for _ in 0..=n {
                for _ in 0..nu {
                    m.var(gamma, 0.0, inf);
                }
            }
            s0
        });
        let b0 = m.num_vars();
        let tp = &d.spec.target.p;
        for j in 0..=n {
            let b = m.binary((j + 1) as f64);
            // an arrival whose target the reachable set cannot meet is impossible
            let unreachable = (0..tp.nrows()).any(|i| {
                let a = tp.row(i).transpose();
                -d.reach_max(x, &(-a), None, j + 1) > d.target_offsets[j + 1][i] + 1e-9
            });
            if unreachable {
                m.set_upper(b, 0.0);
            }
        }
        let mut c0 = Vec::new();
        if let Some(obs) = &d.spec.obstacles {
            for o in &obs.list {
                let start = m.num_vars();
                for _ in 1..=n {
                    for _ in 0..o.p.nrows() {
                        m.binary(0.0);
                    }
                }
                c0.push((start, o.p.nrows()));
            }
        }
        Layout {
            nx,
            nu,
            n,
            x0,
            u0,
            s0,
            b0,
            c0,
            shared: Vec::new(),
        }
    }

    /// The dynamics (2.50a): x(j+1) = A x(j) + B u(j).
    fn dynamics(&self, m: &mut Milp, d: &VhDesign) {
        let sys = &d.spec.system;
        for j in 0..=self.n {
            for r in 0..self.nx {
                let mut t = vec![(self.x(j + 1, r), 1.0)];
                for c in 0..self.nx {
                    t.push((self.x(j, c), -sys.a[(r, c)]));
                }
                for c in 0..self.nu {
                    t.push((self.u(j, c), -sys.b[(r, c)]));
                }
                m.equal(&t, 0.0);
            }
        }
    }

    /// The ‖u‖₁ slacks: s ≥ ±u.
    fn slacks(&self, m: &mut Milp) {
        let Some(s0) = self.s0 else {
            return;
        };
        for j in 0..=self.n {
            for i in 0..self.nu {
                let s = s0 + j * self.nu + i;
                m.ge(&[(s, 1.0), (self.u(j, i), -1.0)], 0.0);
                m.ge(&[(s, 1.0), (self.u(j, i), 1.0)], 0.0);
            }
        }
    }

    /// y(j) ∈ Y(j) (2.50d), relaxed by big-M after the arrival; the input rows also
    /// hard, untightened.
    fn outputs(&self, m: &mut Milp, d: &VhDesign, x: &DVector<f64>) {
        let sys = &d.spec.system;
        let (nx, nu) = (self.nx, self.nu);
        let p = &d.spec.constraints.p;
        let pc = p * &sys.c;
        let pd = p * &sys.d;
        for j in 0..=self.n {
            for i in 0..p.nrows() {
                let a = pc.row(i).transpose();
                let bu = pd.row(i).transpose();
                let mut t: Vec<(usize, f64)> = (0..nx).map(|c| (self.x(j, c), a[c])).collect();
                t.extend((0..nu).map(|c| (self.u(j, c), bu[c])));
                let bound = d.outputs.offsets[j][i];
                if d.input_rows.contains(&i) {
                    m.le(&t, d.spec.constraints.q[i]);
                }
                if j == 0 {
                    m.le(&t, bound);
                } else {
                    let big = big_m(d.reach_max(x, &a, Some(&bu), j), bound);
                    // + M Σ_{n<j} b(n)
                    t.extend((0..j).map(|k| (self.b(k), -big)));
                    m.le(&t, bound);
                }
            }
        }
    }

    /// x(j+1) ∈ Q(j+1) if b(j) = 1 (2.50e).
    fn target(&self, m: &mut Milp, d: &VhDesign, x: &DVector<f64>) {
        let tp = &d.spec.target.p;
        for j in 0..=self.n {
            for i in 0..tp.nrows() {
                let a = tp.row(i).transpose();
                let bound = d.target_offsets[j + 1][i];
                let big = big_m(d.reach_max(x, &a, None, j + 1), bound);
                let mut t: Vec<(usize, f64)> =
                    (0..self.nx).map(|c| (self.x(j + 1, c), a[c])).collect();
                t.push((self.b(j), big));
                m.le(&t, bound + big);
            }
        }
    }

    /// Obstacles at steps 1..N (Section 2.7.2): some face g_fᵀ z(j) ≥ h_f(j), unless after the
    /// arrival; and between samples, a face shared by consecutive steps.
    fn obstacles(&mut self, m: &mut Milp, d: &VhDesign, x: &DVector<f64>) {
        let Some(obs) = &d.spec.obstacles else {
            return;
        };
        let (nx, n) = (self.nx, self.n);
        for (o, poly) in obs.list.iter().enumerate() {
            for j in 1..=n {
                let mut pick = Vec::new();
                for f in 0..poly.p.nrows() {
                    let g = (poly.p.row(f) * &obs.map).transpose();
                    let h = d.obstacle_offsets[o][j][f];
                    // M ≥ h − min gᵀz(j) = h + max (−g)ᵀ z(j)
                    let big = big_m(d.reach_max(x, &(-&g), None, j), -h);
                    let cf = self.c(o, j, f);
                    // gᵀz ≥ h − M(1 − c) − M Σ_{n<j} b(n)
                    let mut t: Vec<(usize, f64)> = (0..nx).map(|c| (self.x(j, c), g[c])).collect();
                    t.push((cf, -big));
                    t.extend((0..j).map(|k| (self.b(k), big)));
                    m.ge(&t, h - big);
                    pick.push((cf, 1.0));
                }
                m.ge(&pick, 1.0);
            }
            // between samples: a face shared by consecutive steps keeps the straight
            // path between them out of the obstacle (a half-space is convex); the
            // face of step 1 must hold already for the current position
            let faces = poly.p.nrows();
            let z0 = &obs.map * x;
            let now: Vec<(usize, f64)> = (0..faces)
                .filter(|&f| (poly.p.row(f) * &z0)[0] >= d.obstacle_offsets[o][0][f] - 1e-9)
                .map(|f| (self.c(o, 1, f), 1.0))
                .collect();
            m.ge(&now, 1.0);
            for j in 1..n {
                let mut any = Vec::with_capacity(faces);
                for f in 0..faces {
                    let sh = m.var(0.0, 0.0, 1.0);
                    let (a, b) = (self.c(o, j, f), self.c(o, j + 1, f));
                    m.le(&[(sh, 1.0), (a, -1.0)], 0.0);
                    m.le(&[(sh, 1.0), (b, -1.0)], 0.0);
                    any.push((sh, 1.0));
                    self.shared.push((sh, a, b));
                }
                m.ge(&any, 1.0);
            }
        }
    }
}

/// Writes the candidate (2.52) from the previous plan into this vehicle's columns of a
/// MILP point: the plan shifted by one step, arrival one sooner, inputs corrected by
/// `K(j) L(j) w` up to the arrival, face choices shifted. False when there is none (the
/// previous plan arrived).
pub(crate) fn candidate_into(
    d: &VhDesign,
    lay: &Layout,
    plan: &VhPlan,
    x_prev: &DVector<f64>,
    x: &DVector<f64>,
    pt: &mut [f64],
) -> bool {
    let sys = &d.spec.system;
    if plan.arrival == 0 {
        return false;
    }
    let w = x - (&sys.a * x_prev + &sys.b * &plan.u[0]);
    let arrival = plan.arrival - 1;
    let n = lay.n;
    let mut xs = x.clone();
    for j in 0..=n {
        let mut u = if j < n {
            plan.u[j + 1].clone()
        } else {
            DVector::zeros(lay.nu)
        };
        if j <= arrival {
            u += &d.policy.gains[j] * &d.transitions[j] * &w;
        }
        for i in 0..lay.nx {
            pt[lay.x(j, i)] = xs[i];
        }
        for i in 0..lay.nu {
            pt[lay.u(j, i)] = u[i];
            if let Some(s0) = lay.s0 {
                pt[s0 + j * lay.nu + i] = u[i].abs();
            }
        }
        xs = &sys.a * &xs + &sys.b * &u;
    }
    for i in 0..lay.nx {
        pt[lay.x(n + 1, i)] = xs[i];
    }
    for j in 0..=n {
        pt[lay.b(j)] = if j == arrival { 1.0 } else { 0.0 };
    }
    for (o, &(_, faces)) in lay.c0.iter().enumerate() {
        for j in 1..=n {
            // step j of the candidate is step j + 1 of the plan (the last one repeats)
            let from = (j + 1).min(n);
            for f in 0..faces {
                pt[lay.c(o, j, f)] = plan.faces[o][from - 1][f];
            }
        }
    }
    for &(sh, a, b) in &lay.shared {
        pt[sh] = pt[a].min(pt[b]);
    }
    true
}
