//! The robust MPC optimisation P(x, Y, W) of eqs. (2.6)–(2.7) in condensed form.
//!
//! Decision variables are the inputs `U = (u(k|k) … u(k+N|k))` (plus slack variables
//! for one-norm costs); states are eliminated with `x(k+j|k) = Φ_j x + Γ_j U`. The
//! constraint matrix and the Hessian are built once; a new measured state only changes
//! the right-hand side `b = b₀ + B_x x` and the linear cost `q = Q_x x`, which are
//! updated in place (no re-factorisation of the problem structure).

use crate::cost::StageCost;
use crate::design::RobustDesign;
use crate::error::Result;
use crate::linalg::row;
use crate::solver::{solve_lp, Cone, ConicProblem, OfflineResult, Triplets};
use nalgebra::{DMatrix, DVector};

/// A plan over the horizon: inputs `u(k+j|k)`, `j = 0..N`; states `x(k+j|k)`,
/// `j = 0..N+1`; outputs `y(k+j|k)`, `j = 0..N`.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    pub u: Vec<DVector<f64>>,
    pub x: Vec<DVector<f64>>,
    pub y: Vec<DVector<f64>>,
    /// Σ_{j=0}^{N} ℓ(u(k+j|k), x(k+j|k)).
    pub cost: f64,
}

impl Plan {
    /// Completes states, outputs and cost from the initial state and the inputs.
    pub fn from_inputs(
        design: &RobustDesign,
        cost: &StageCost,
        x0: &DVector<f64>,
        u: Vec<DVector<f64>>,
    ) -> Plan {
        let sys = &design.system;
        let mut x = Vec::with_capacity(u.len() + 1);
        let mut y = Vec::with_capacity(u.len());
        let mut total = 0.0;
        x.push(x0.clone());
        for uj in &u {
            let xj = x.last().expect("non-empty");
            y.push(sys.output(xj, uj));
            total += cost.stage(xj, uj);
            let next = sys.step(xj, uj);
            x.push(next);
        }
        Plan {
            u,
            x,
            y,
            cost: total,
        }
    }
}

/// Rows of the problem stored as dense blocks before conversion.
#[derive(Default)]
struct RowBlock {
    g: Vec<DVector<f64>>,
    b0: Vec<f64>,
    bx: Vec<DVector<f64>>,
}

impl RowBlock {
    fn push(&mut self, g: DVector<f64>, b0: f64, bx: DVector<f64>) {
        self.g.push(g);
        self.b0.push(b0);
        self.bx.push(bx);
    }
    fn len(&self) -> usize {
        self.g.len()
    }
    fn append(&mut self, other: RowBlock) {
        self.g.extend(other.g);
        self.b0.extend(other.b0);
        self.bx.extend(other.bx);
    }
}

/// The condensed problem with its state-dependent data maps.
#[derive(Debug, Clone)]
pub struct MpcProblem {
    /// Problem data for `x = 0` (b₀, q = 0).
    pub conic: ConicProblem,
    b0: DVector<f64>,
    bx: DMatrix<f64>,
    qx: DMatrix<f64>,
    /// Constraints that involve no decision variable (e.g. the position part of
    /// `y(k|k) ∈ Y(0)`): `S x ≤ s` must hold for the measured state itself.
    state_rows: DMatrix<f64>,
    state_offsets: DVector<f64>,
    state_cones: Vec<(DMatrix<f64>, f64)>,
    nu: usize,
    horizon: usize,
}

/// A row whose variable part is below this (max-abs) is treated as state-only.
const ZERO_ROW: f64 = 1e-12;

/// Terminal sets with more than this many rows per state are imposed on a lifted
/// terminal-state variable (see `MpcProblem::build`).
const LIFT_TERMINAL_ROWS: usize = 4;

/// Whether the terminal constraint is imposed on a lifted terminal-state variable.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum TerminalLift {
    /// Lift when the terminal set has more than `LIFT_TERMINAL_ROWS · nx` rows.
    #[default]
    Auto,
    Always,
    Never,
}

impl MpcProblem {
    /// Builds the condensed problem (terminal lifting chosen automatically).
    pub fn build(design: &RobustDesign, cost: &StageCost) -> Result<Self> {
        Self::build_with(design, cost, TerminalLift::Auto)
    }

    /// Builds the condensed problem with an explicit terminal-lifting choice (both
    /// choices give the same optimum; lifting is faster for large terminal sets).
    pub fn build_with(design: &RobustDesign, cost: &StageCost, lift: TerminalLift) -> Result<Self> {
        let sys = &design.system;
        let (nx, nu, n) = (sys.nx(), sys.nu(), design.horizon);
        cost.validate(nx, nu)?;
        let nuv = (n + 1) * nu;
        // Φ_j, Γ_j for j = 0..N+1
        let mut phi = vec![DMatrix::<f64>::identity(nx, nx)];
        let mut gam = vec![DMatrix::<f64>::zeros(nx, nuv)];
        for j in 0..=n {
            let p = &sys.a * &phi[j];
            let mut g = &sys.a * &gam[j];
            let mut blk = g.view_mut((0, j * nu), (nx, nu));
            blk += &sys.b;
            phi.push(p);
            gam.push(g);
        }
        let sel = |j: usize| {
            let mut e = DMatrix::<f64>::zeros(nu, nuv);
            e.view_mut((0, j * nu), (nu, nu)).fill_with_identity();
            e
        };
        // slack bookkeeping for one-norm costs
        let (qrows, rrows): (Vec<DVector<f64>>, Vec<DVector<f64>>) = match cost {
            StageCost::OneNorm { q, r } => (
                (0..q.nrows())
                    .map(|i| row(q, i))
                    .filter(|v| v.amax() > 0.0)
                    .collect(),
                (0..r.nrows())
                    .map(|i| row(r, i))
                    .filter(|v| v.amax() > 0.0)
                    .collect(),
            ),
            StageCost::Quadratic { .. } => (Vec::new(), Vec::new()),
        };
        let nslack = n * qrows.len() + (n + 1) * rrows.len();
        // A terminal set with many rows (the passive aperture has hundreds) is imposed on
        // a lifted variable z = x(k+N+1|k): each row then touches nx variables instead of
        // the whole input sequence, which keeps the KKT system sparse.
        let tf = &design.terminal;
        let lift = match lift {
            TerminalLift::Auto => {
                tf.polytope.p.nrows() + tf.cones.len() * nx > LIFT_TERMINAL_ROWS * nx
            }
            TerminalLift::Always => true,
            TerminalLift::Never => false,
        };
        let nz = if lift { nx } else { 0 };
        let nv = nuv + nz + nslack;
        let pad = |v: DVector<f64>| {
            let mut out = DVector::zeros(nv);
            out.rows_mut(0, v.len()).copy_from(&v);
            out
        };

        let mut zero = RowBlock::default();
        let mut ineq = RowBlock::default();
        let mut cones: Vec<(RowBlock, usize)> = Vec::new();
        let mut state_rows: Vec<(DVector<f64>, f64)> = Vec::new();
        let mut state_cones: Vec<(DMatrix<f64>, f64)> = Vec::new();

        let out = &design.outputs;
        for j in 0..=n {
            let ymap = &sys.c * &gam[j] + &sys.d * sel(j); // y_j = CΦ_j x + ymap U
            let yx = &sys.c * &phi[j];
            let g = &out.rows * &ymap;
            let h = &out.rows * &yx;
            for i in 0..g.nrows() {
                let gi = row(&g, i);
                if gi.amax() <= ZERO_ROW {
                    state_rows.push((row(&h, i), out.offsets[j][i]));
                } else {
                    ineq.push(pad(gi), out.offsets[j][i], -row(&h, i));
                }
            }
            for (s, &r) in out.soc_selectors.iter().zip(&out.soc_radii[j]) {
                let sg = s * &ymap;
                if sg.amax() <= ZERO_ROW {
                    state_cones.push((s * &yx, r));
                    continue;
                }
                let mut blk = RowBlock::default();
                blk.push(DVector::zeros(nv), r, DVector::zeros(nx));
                let sx = s * &yx;
                for i in 0..sg.nrows() {
                    blk.push(pad(-row(&sg, i)), 0.0, row(&sx, i));
                }
                let size = blk.len();
                cones.push((blk, size));
            }
        }
        // terminal constraint x(k+N+1|k) ∈ X_F (2.7d)
        let (gn, pn) = (&gam[n + 1], &phi[n + 1]);
        let mut lifted_zero = RowBlock::default();
        let mut lifted_ineq = RowBlock::default();
        if lift {
            // z − Γ_{N+1} U = Φ_{N+1} x
            for r in 0..nx {
                let mut g = pad(-row(gn, r));
                g[nuv + r] = 1.0;
                lifted_zero.push(g, 0.0, row(pn, r));
            }
        }
        let on_z = |coeffs: &DVector<f64>| {
            let mut g = DVector::zeros(nv);
            g.rows_mut(nuv, nx).copy_from(coeffs);
            g
        };
        let fg = &tf.polytope.p * gn;
        let fx = &tf.polytope.p * pn;
        for i in (0..fg.nrows()).filter(|_| lift) {
            lifted_ineq.push(
                on_z(&row(&tf.polytope.p, i)),
                tf.polytope.q[i],
                DVector::zeros(nx),
            );
        }
        for i in (0..fg.nrows()).filter(|_| !lift) {
            let gi = row(&fg, i);
            if gi.amax() <= ZERO_ROW {
                state_rows.push((row(&fx, i), tf.polytope.q[i]));
            } else {
                ineq.push(pad(gi), tf.polytope.q[i], -row(&fx, i));
            }
        }
        let eg = &tf.polytope.e * gn;
        let ex = &tf.polytope.e * pn;
        for i in (0..eg.nrows()).filter(|_| lift) {
            lifted_zero.push(
                on_z(&row(&tf.polytope.e, i)),
                tf.polytope.f[i],
                DVector::zeros(nx),
            );
        }
        for i in (0..eg.nrows()).filter(|_| !lift) {
            let gi = row(&eg, i);
            if gi.amax() <= ZERO_ROW {
                state_rows.push((row(&ex, i), tf.polytope.f[i]));
                state_rows.push((-row(&ex, i), -tf.polytope.f[i]));
            } else {
                zero.push(pad(gi), tf.polytope.f[i], -row(&ex, i));
            }
        }
        for (t, r) in &tf.cones {
            let tg = t * gn;
            let tx = t * pn;
            let mut blk = RowBlock::default();
            blk.push(DVector::zeros(nv), *r, DVector::zeros(nx));
            for i in 0..tg.nrows() {
                if lift {
                    blk.push(on_z(&-row(t, i)), 0.0, DVector::zeros(nx));
                } else {
                    blk.push(pad(-row(&tg, i)), 0.0, row(&tx, i));
                }
            }
            let size = blk.len();
            cones.push((blk, size));
        }
        prune_redundant_rows(&mut ineq, &zero, &state_rows, nuv, nx)?;
        zero.append(lifted_zero);
        ineq.append(lifted_ineq);
        // one-norm slacks: ±(row · x_j) − t ≤ 0 for j = 1..N, ±(row · u_j) − t ≤ 0 for j = 0..N
        let mut t_idx = nuv + nz;
        for j in 1..=n {
            for qi in &qrows {
                let gx = (qi.transpose() * &gam[j]).transpose();
                let hx = (qi.transpose() * &phi[j]).transpose();
                for sgn in [1.0, -1.0] {
                    let mut g = pad(&gx * sgn);
                    g[t_idx] = -1.0;
                    ineq.push(g, 0.0, -&hx * sgn);
                }
                t_idx += 1;
            }
        }
        for j in 0..=n {
            for ri in &rrows {
                let gu = (ri.transpose() * sel(j)).transpose();
                for sgn in [1.0, -1.0] {
                    let mut g = pad(&gu * sgn);
                    g[t_idx] = -1.0;
                    ineq.push(g, 0.0, DVector::zeros(nx));
                }
                t_idx += 1;
            }
        }
        debug_assert_eq!(t_idx, nv);

        // assemble: zero cone, non-negative cone, second-order cones
        let m = zero.len() + ineq.len() + cones.iter().map(|c| c.1).sum::<usize>();
        let mut a = Triplets::new(m, nv);
        let mut b0 = DVector::zeros(m);
        let mut bx = DMatrix::zeros(m, nx);
        let mut r = 0;
        let mut put = |blk: &RowBlock, r: &mut usize| {
            for k in 0..blk.len() {
                for (c, &v) in blk.g[k].iter().enumerate() {
                    a.push(*r, c, v);
                }
                b0[*r] = blk.b0[k];
                bx.set_row(*r, &blk.bx[k].transpose());
                *r += 1;
            }
        };
        put(&zero, &mut r);
        put(&ineq, &mut r);
        let mut cone_list = vec![Cone::Zero(zero.len()), Cone::Nonneg(ineq.len())];
        for (blk, size) in &cones {
            put(blk, &mut r);
            cone_list.push(Cone::SecondOrder(*size));
        }

        // cost
        let mut p = Triplets::new(nv, nv);
        let mut q0 = vec![0.0; nv];
        let mut qx = DMatrix::zeros(nv, nx);
        match cost {
            StageCost::Quadratic { q, r } => {
                let mut h = DMatrix::<f64>::zeros(nuv, nuv);
                let mut f = DMatrix::<f64>::zeros(nuv, nx);
                for j in 0..=n {
                    h += gam[j].transpose() * q * &gam[j] + sel(j).transpose() * r * sel(j);
                    f += gam[j].transpose() * q * &phi[j];
                }
                p.add_dense(0, 0, &(h * 2.0));
                qx.view_mut((0, 0), (nuv, nx)).copy_from(&(f * 2.0));
            }
            StageCost::OneNorm { .. } => {
                for v in q0.iter_mut().skip(nuv + nz) {
                    *v = 1.0;
                }
            }
        }
        let conic = ConicProblem {
            p,
            q: q0.clone(),
            a,
            b: b0.as_slice().to_vec(),
            cones: cone_list,
        };
        let state_m = DMatrix::from_fn(state_rows.len(), nx, |i, c| state_rows[i].0[c]);
        let state_o = DVector::from_iterator(state_rows.len(), state_rows.iter().map(|s| s.1));
        Ok(Self {
            conic,
            b0,
            bx,
            qx: qx_with_offset(qx, &q0),
            state_rows: state_m,
            state_offsets: state_o,
            state_cones,
            nu,
            horizon: n,
        })
    }

    pub fn num_vars(&self) -> usize {
        self.conic.num_vars()
    }
    pub fn num_rows(&self) -> usize {
        self.conic.num_rows()
    }

    /// Writes `b = b₀ + B_x x` into `out`.
    pub fn rhs_into(&self, x: &DVector<f64>, out: &mut [f64]) {
        for (i, o) in out.iter_mut().enumerate() {
            *o = self.b0[i] + self.bx.row(i).dot(&x.transpose());
        }
    }

    /// Writes `q = q₀ + Q_x x` into `out` (`q₀` is in the last column of the stored map).
    pub fn linear_cost_into(&self, x: &DVector<f64>, out: &mut [f64]) {
        let nx = x.len();
        for (i, o) in out.iter_mut().enumerate() {
            let mut s = self.qx[(i, nx)];
            for c in 0..nx {
                s += self.qx[(i, c)] * x[c];
            }
            *o = s;
        }
    }

    /// True when the linear cost depends on the state (quadratic costs).
    pub fn cost_depends_on_state(&self) -> bool {
        let nx = self.qx.ncols() - 1;
        self.qx.columns(0, nx).amax() > 0.0
    }

    /// Largest violation of the constraints that involve only the measured state
    /// (≤ 0 when all hold).
    pub fn state_violation(&self, x: &DVector<f64>) -> f64 {
        let mut v = f64::NEG_INFINITY;
        if self.state_rows.nrows() > 0 {
            let s = &self.state_rows * x - &self.state_offsets;
            v = v.max(s.max());
        }
        for (t, r) in &self.state_cones {
            v = v.max((t * x).norm() - r);
        }
        v
    }

    /// The inputs of the plan from a solution vector.
    pub fn inputs(&self, sol: &[f64]) -> Vec<DVector<f64>> {
        (0..=self.horizon)
            .map(|j| DVector::from_column_slice(&sol[j * self.nu..(j + 1) * self.nu]))
            .collect()
    }
}

/// Drops inequality rows `g·U ≤ b₀ + b_x·x` that are implied, for every state `x`, by
/// the other rows, the equalities and the state-only rows: one LP per row in the joint
/// space (x, U), maximising the row with itself relaxed. Exact, and done once at build.
fn prune_redundant_rows(
    ineq: &mut RowBlock,
    zero: &RowBlock,
    state_rows: &[(DVector<f64>, f64)],
    nuv: usize,
    nx: usize,
) -> Result<()> {
    let nz = nx + nuv;
    // joint row: [−b_x, g_U] · (x, U) ≤ b₀
    let joint = |g: &DVector<f64>, bx: &DVector<f64>| {
        let mut r = DVector::zeros(nz);
        r.rows_mut(0, nx).copy_from(&(-bx));
        r.rows_mut(nx, nuv).copy_from(&g.rows(0, nuv));
        r
    };
    let e = DMatrix::from_fn(zero.len(), nz, |i, c| joint(&zero.g[i], &zero.bx[i])[c]);
    let f: Vec<f64> = zero.b0.clone();
    let mut keep = vec![true; ineq.len()];
    for i in 0..ineq.len() {
        let rows: Vec<usize> = (0..ineq.len()).filter(|&k| keep[k]).collect();
        let m = rows.len() + state_rows.len();
        let mut g = DMatrix::zeros(m, nz);
        let mut h = vec![0.0; m];
        for (r, &k) in rows.iter().enumerate() {
            g.set_row(r, &joint(&ineq.g[k], &ineq.bx[k]).transpose());
            h[r] = ineq.b0[k] + if k == i { 1.0 + ineq.b0[k].abs() } else { 0.0 };
        }
        for (r, (s, o)) in state_rows.iter().enumerate() {
            g.view_mut((rows.len() + r, 0), (1, nx))
                .copy_from(&s.transpose());
            h[rows.len() + r] = *o;
        }
        let c: Vec<f64> = joint(&ineq.g[i], &ineq.bx[i]).iter().map(|v| -v).collect();
        // Anything but a clean optimum (including a solver failure) keeps the row: keeping
        // a redundant row is always safe.
        if let Ok(OfflineResult::Optimal { objective, .. }) =
            solve_lp(&c, &g, &h, &e, &f, "MPC row redundancy")
        {
            if -objective <= ineq.b0[i] + 1e-9 * (1.0 + ineq.b0[i].abs()) {
                keep[i] = false;
            }
        }
    }
    let mut k = 0;
    ineq.g.retain(|_| (keep[k], k += 1).0);
    let mut k = 0;
    ineq.b0.retain(|_| (keep[k], k += 1).0);
    let mut k = 0;
    ineq.bx.retain(|_| (keep[k], k += 1).0);
    Ok(())
}

fn qx_with_offset(qx: DMatrix<f64>, q0: &[f64]) -> DMatrix<f64> {
    let (r, c) = qx.shape();
    let mut out = DMatrix::zeros(r, c + 1);
    out.view_mut((0, 0), (r, c)).copy_from(&qx);
    for i in 0..r {
        out[(i, c)] = q0[i];
    }
    out
}
