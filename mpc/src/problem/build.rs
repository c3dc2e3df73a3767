//! Building P(x, Y, W) of (2.6)–(2.7) once, in named phases: lay out the variables,
//! predict the states, write the output rows (2.7b) and the terminal rows (2.7d), prune
//! the redundant ones, add one-norm slacks, assemble the cones, write the cost and keep
//! only the parameters some row reads.

use super::offsets::{OffsetSupport, ThetaMap};
use super::rows::{cone_rows, redundant_row_mask, RowBlock};
use super::{Formulation, MpcProblem, MAX_BUILD_ENTRIES, PRUNE_MAX_ROWS};
use crate::cost::StageCost;
use crate::design::RobustDesign;
use crate::error::{Result, SizeLimit};
use crate::linalg::row;
use crate::solver::{Cone, ConicProblem, Triplets};
use crate::system::LinearSystem;
use nalgebra::{DMatrix, DVector};

/// A row whose variable part is below this (max-abs) is treated as state-only.
const ZERO_ROW: f64 = 1e-12;

/// Terminal sets with more than this many rows per state are imposed on a lifted
/// terminal-state variable ([`Formulation::Auto`]).
const LIFT_TERMINAL_ROWS: usize = 4;

/// The whole build: [`MpcProblem::build_with`] and [`MpcProblem::build_with_offsets`].
pub(super) fn build(
    design: &RobustDesign,
    cost: &StageCost,
    formulation: Formulation,
    with_offsets: bool,
) -> Result<MpcProblem> {
    let sys = &design.system;
    cost.validate(sys.nx(), sys.nu())?;
    let support = OffsetSupport::new(&design.outputs, sys, with_offsets);
    let theta = ThetaMap::new(sys.nx(), design.horizon, &support, with_offsets);
    let layout = Layout::new(design, cost, formulation);
    layout.check_size(design, &support, theta.len())?;
    let pred = Predictions::new(sys, &layout, &theta);
    let mut rows = Candidates::default();
    rows.outputs(design, &layout, &pred, &support, &theta, with_offsets);
    rows.terminal(design, &layout, &pred, &theta);
    let Candidates {
        state_rows,
        state_cones,
        cones,
        zero: terminal_zero,
        ..
    } = rows.take_fixed();
    let mut ineq = rows.prune(&state_rows, layout.nuv, theta.len())?;
    slack_rows(&layout, &pred, &theta, &mut ineq);
    let (p, q0, qx) = cost_terms(cost, &layout, &pred);
    let mut zero = pred.dynamics;
    zero.append(terminal_zero);
    let assembled = Assembled::new(&zero, &ineq, &cones, layout.nv, theta.len());

    let state_m = DMatrix::from_fn(state_rows.len(), theta.len(), |i, c| state_rows[i].0[c]);
    let state_o = DVector::from_iterator(state_rows.len(), state_rows.iter().map(|s| s.1));
    let (used, theta_cols) = theta.used(sys.ny(), |c| {
        assembled.bx.column(c).amax() > 0.0
            || state_m.column(c).amax() > 0.0
            || state_cones.iter().any(|(m, _)| m.column(c).amax() > 0.0)
    });
    let pick = |m: &DMatrix<f64>| DMatrix::from_fn(m.nrows(), used.len(), |i, k| m[(i, used[k])]);
    Ok(MpcProblem {
        conic: ConicProblem {
            p,
            q: q0,
            a: assembled.a,
            b: assembled.b0.as_slice().to_vec(),
            cones: assembled.cones,
        },
        bx_rows: crate::linalg::RowNonzeros::of(&pick(&assembled.bx)),
        bx: pick(&assembled.bx),
        b0: assembled.b0,
        qx,
        state_rows: pick(&state_m),
        state_offsets: state_o,
        state_cones: state_cones.iter().map(|(m, r)| (pick(m), *r)).collect(),
        nu: layout.nu,
        horizon: layout.n,
        formulation: layout.formulation,
        offset_width: if with_offsets { sys.ny() } else { 0 },
        theta_cols,
    })
}

/// Where the decision variables live: the inputs `U` first, then the predicted states
/// the formulation keeps as variables, then the one-norm slacks.
struct Layout {
    nx: usize,
    nu: usize,
    n: usize,
    /// Number of input variables, (N + 1)·nu.
    nuv: usize,
    /// Number of lifted state variables.
    nstate: usize,
    /// All variables.
    nv: usize,
    /// The formulation, `Auto` resolved.
    formulation: Formulation,
    /// First column of x(k+j|k) for the lifted states, j = 0..N+1.
    x_slot: Vec<Option<usize>>,
    /// The non-zero rows of a one-norm cost's Q and R (each gets slacks).
    qrows: Vec<DVector<f64>>,
    rrows: Vec<DVector<f64>>,
}

impl Layout {
    fn new(design: &RobustDesign, cost: &StageCost, formulation: Formulation) -> Self {
        let sys = &design.system;
        let (nx, nu, n) = (sys.nx(), sys.nu(), design.horizon);
        let nuv = (n + 1) * nu;
        let tf = &design.terminal;
        let formulation = match formulation {
            Formulation::Auto
                if tf.polytope.p.nrows() + tf.cones.len() * nx > LIFT_TERMINAL_ROWS * nx =>
            {
                Formulation::LiftedTerminal
            }
            Formulation::Auto => Formulation::Condensed,
            f => f,
        };
        let lifted = |j: usize| match formulation {
            Formulation::Sparse => j >= 1,
            Formulation::LiftedTerminal => j == n + 1,
            _ => false,
        };
        let mut x_slot = vec![None; n + 2];
        let mut next = nuv;
        for (j, slot) in x_slot.iter_mut().enumerate() {
            if lifted(j) {
                *slot = Some(next);
                next += nx;
            }
        }
        let nstate = next - nuv;
        let nonzero_rows = |m: &DMatrix<f64>| -> Vec<DVector<f64>> {
            (0..m.nrows())
                .map(|i| row(m, i))
                .filter(|v| v.amax() > 0.0)
                .collect()
        };
        let (qrows, rrows) = match cost {
            StageCost::OneNorm { q, r } => (nonzero_rows(q), nonzero_rows(r)),
            StageCost::Quadratic { .. } => (Vec::new(), Vec::new()),
        };
        let nslack = n * qrows.len() + (n + 1) * rrows.len();
        Self {
            nx,
            nu,
            n,
            nuv,
            nstate,
            nv: nuv + nstate + nslack,
            formulation,
            x_slot,
            qrows,
            rrows,
        }
    }

    /// Refuses a build whose dense working matrices would pass [`MAX_BUILD_ENTRIES`]:
    /// the rows of every step written over all `nv` variables, twice (the condensed copy
    /// for pruning and the final one) plus their θ-parts, and the state maps of every
    /// step. A single-system `horizon = 10000` used to exhaust the memory instead.
    fn check_size(
        &self,
        design: &RobustDesign,
        support: &OffsetSupport,
        ntheta: usize,
    ) -> Result<()> {
        let out = &design.outputs;
        let tf = &design.terminal.polytope;
        let rows_per_step = support.rows.len()
            + out
                .soc_selectors
                .iter()
                .map(|m| m.nrows() + 1)
                .sum::<usize>();
        let terminal_rows = tf.p.nrows() + tf.e.nrows();
        let n = self.n;
        let (n1, nv, nt) = ((n + 1) as u128, self.nv as u128, ntheta as u128);
        let rows = n1 * rows_per_step as u128 + terminal_rows as u128;
        let entries = rows * (2 * nv + nt) + 2 * (n1 + 1) * self.nx as u128 * nv;
        if entries > MAX_BUILD_ENTRIES {
            return Err(crate::MpcError::TooLarge(SizeLimit::Problem {
                horizon: n,
                variables: nv,
                rows,
                entries,
                limit: MAX_BUILD_ENTRIES,
            }));
        }
        Ok(())
    }

    /// The selector of u(k+j|k) among `width` variables.
    fn sel_u(&self, j: usize, width: usize) -> DMatrix<f64> {
        let nu = self.nu;
        let mut e = DMatrix::<f64>::zeros(nu, width);
        e.view_mut((0, j * nu), (nu, nu)).fill_with_identity();
        e
    }

    /// A row over the inputs, padded to all variables.
    fn pad_u(&self, v: DVector<f64>) -> DVector<f64> {
        let mut out = DVector::zeros(self.nv);
        out.rows_mut(0, self.nuv).copy_from(&v);
        out
    }
}

/// An affine expression `S_x x + S_v v` of the measured state `x` and the variables `v`.
struct Affine {
    sx: DMatrix<f64>,
    sv: DMatrix<f64>,
}

/// The predicted states x(k+j|k), j = 0..N+1: condensed, `Φ_j x + Γ_j U` (for pruning
/// and for telling state-only rows), and in the chosen formulation (`xs`), with the
/// dynamics (2.7a) of the lifted states as equality rows.
struct Predictions {
    phi: Vec<DMatrix<f64>>,
    gam: Vec<DMatrix<f64>>,
    xs: Vec<Affine>,
    dynamics: RowBlock,
}

impl Predictions {
    fn new(sys: &LinearSystem, layout: &Layout, theta: &ThetaMap) -> Self {
        let (nx, nv, nuv) = (layout.nx, layout.nv, layout.nuv);
        let mut phi = vec![DMatrix::<f64>::identity(nx, nx)];
        let mut gam = vec![DMatrix::<f64>::zeros(nx, nuv)];
        let mut xs = vec![Affine {
            sx: DMatrix::identity(nx, nx),
            sv: DMatrix::zeros(nx, nv),
        }];
        let mut dynamics = RowBlock::default();
        for j in 0..=layout.n {
            phi.push(&sys.a * &phi[j]);
            gam.push(&sys.a * &gam[j] + &sys.b * layout.sel_u(j, nuv));
            let cond = Affine {
                sx: &sys.a * &xs[j].sx,
                sv: &sys.a * &xs[j].sv + &sys.b * layout.sel_u(j, nv),
            };
            match layout.x_slot[j + 1] {
                Some(off) => {
                    // x_{j+1} − (A x_j + B u_j) = 0, split into variable and state parts
                    for r in 0..nx {
                        let mut g = -row(&cond.sv, r);
                        g[off + r] += 1.0;
                        dynamics.push(g, 0.0, theta.row(&row(&cond.sx, r), None));
                    }
                    let mut sv = DMatrix::zeros(nx, nv);
                    sv.view_mut((0, off), (nx, nx)).fill_with_identity();
                    xs.push(Affine {
                        sx: DMatrix::zeros(nx, nx),
                        sv,
                    });
                }
                None => xs.push(cond),
            }
        }
        Self {
            phi,
            gam,
            xs,
            dynamics,
        }
    }
}

/// The candidate rows of the output and terminal constraints, each inequality in its
/// condensed form (for pruning) and its final form side by side.
#[derive(Default)]
struct Candidates {
    cond_rows: RowBlock,
    final_rows: RowBlock,
    /// Rows on a lifted terminal state: kept without pruning.
    unpruned: RowBlock,
    /// Rows and cones on the parameters alone: `S θ ≤ s` must hold for the data itself.
    state_rows: Vec<(DVector<f64>, f64)>,
    state_cones: Vec<(DMatrix<f64>, f64)>,
    cones: Vec<RowBlock>,
    /// The terminal equalities, condensed (for pruning) and final.
    cond_zero: RowBlock,
    zero: RowBlock,
}

impl Candidates {
    /// Output constraints y(k+j|k) (+ ỹ(j)) ∈ Y(j), j = 0..N (2.7b), (4.11e).
    fn outputs(
        &mut self,
        design: &RobustDesign,
        layout: &Layout,
        pred: &Predictions,
        support: &OffsetSupport,
        theta: &ThetaMap,
        with_offsets: bool,
    ) {
        let (sys, out) = (&design.system, &design.outputs);
        let prows = support.polytope_rows(&out.rows);
        for j in 0..=layout.n {
            let yc = &sys.c * &pred.gam[j] + &sys.d * layout.sel_u(j, layout.nuv);
            let ycx = &sys.c * &pred.phi[j];
            let yv = &sys.c * &pred.xs[j].sv + &sys.d * layout.sel_u(j, layout.nv);
            let yx = &sys.c * &pred.xs[j].sx;
            let (gc, hc, gv, hx) = (&*prows * &yc, &*prows * &ycx, &*prows * &yv, &*prows * &yx);
            for (i, &orig) in support.rows.iter().enumerate() {
                let pi = row(&prows, i);
                let qi = out.offsets[j][orig];
                if with_offsets && gc.row(i).amax() <= ZERO_ROW && hc.row(i).amax() <= ZERO_ROW {
                    // the row involves only the other subsystems' data: not this
                    // subproblem's concern (Remark 4.2(a))
                    continue;
                }
                if gc.row(i).amax() <= ZERO_ROW {
                    // P_i (C x + ỹ(j)) ≤ q_i(j) on the data alone
                    self.state_rows
                        .push((theta.row(&row(&hc, i), Some((j, pi))), qi));
                } else {
                    self.cond_rows.push(
                        layout.pad_u(row(&gc, i)),
                        qi,
                        theta.row(&-row(&hc, i), Some((j, -&pi))),
                    );
                    self.final_rows
                        .push(row(&gv, i), qi, theta.row(&-row(&hx, i), Some((j, -pi))));
                }
            }
            for (s, &r) in support
                .cones
                .iter()
                .map(|&c| (&out.soc_selectors[c], &out.soc_radii[j][c]))
            {
                if with_offsets && (s * &yc).amax() <= ZERO_ROW && (s * &ycx).amax() <= ZERO_ROW {
                    continue; // Remark 4.2(a), as above
                }
                if (s * &yc).amax() <= ZERO_ROW {
                    self.state_cones
                        .push((theta.rows(&(s * &ycx), Some((j, s))), r));
                } else {
                    self.cones.push(cone_rows(
                        r,
                        &(s * &yv),
                        &theta.rows(&(s * &yx), Some((j, s))),
                    ));
                }
            }
        }
    }

    /// The terminal constraint x(k+N+1|k) ∈ X_F (2.7d).
    fn terminal(
        &mut self,
        design: &RobustDesign,
        layout: &Layout,
        pred: &Predictions,
        theta: &ThetaMap,
    ) {
        let n = layout.n;
        let tf = &design.terminal;
        let xn = &pred.xs[n + 1];
        let (pf, ef) = (&tf.polytope.p, &tf.polytope.e);
        let (fgc, fhc) = (pf * &pred.gam[n + 1], pf * &pred.phi[n + 1]);
        let (fgv, fhx) = (pf * &xn.sv, pf * &xn.sx);
        for i in 0..pf.nrows() {
            let q = tf.polytope.q[i];
            if fgc.row(i).amax() <= ZERO_ROW {
                self.state_rows.push((theta.row(&row(&fhc, i), None), q));
            } else if layout.x_slot[n + 1].is_some() {
                // rows on a lifted terminal state are left out of pruning (each touches
                // only nx variables, and the passive aperture is already pruned in state
                // space; a user polytope keeps any redundant rows, which is safe)
                self.unpruned
                    .push(row(&fgv, i), q, theta.row(&-row(&fhx, i), None));
            } else {
                self.cond_rows.push(
                    layout.pad_u(row(&fgc, i)),
                    q,
                    theta.row(&-row(&fhc, i), None),
                );
                self.final_rows
                    .push(row(&fgv, i), q, theta.row(&-row(&fhx, i), None));
            }
        }
        let (egc, ehc) = (ef * &pred.gam[n + 1], ef * &pred.phi[n + 1]);
        let (egv, ehx) = (ef * &xn.sv, ef * &xn.sx);
        for i in 0..ef.nrows() {
            let f = tf.polytope.f[i];
            if egc.row(i).amax() <= ZERO_ROW {
                self.state_rows.push((theta.row(&row(&ehc, i), None), f));
                self.state_rows.push((theta.row(&-row(&ehc, i), None), -f));
            } else {
                self.cond_zero.push(
                    layout.pad_u(row(&egc, i)),
                    f,
                    theta.row(&-row(&ehc, i), None),
                );
                self.zero
                    .push(row(&egv, i), f, theta.row(&-row(&ehx, i), None));
            }
        }
        for (t, r) in &tf.cones {
            self.cones.push(cone_rows(
                *r,
                &(t * &xn.sv),
                &theta.rows(&(t * &xn.sx), None),
            ));
        }
    }

    /// Moves out the rows that pruning does not touch (state-only rows and cones, cones,
    /// final terminal equalities), leaving the inequalities and their condensed forms.
    fn take_fixed(&mut self) -> Candidates {
        Candidates {
            state_rows: std::mem::take(&mut self.state_rows),
            state_cones: std::mem::take(&mut self.state_cones),
            cones: std::mem::take(&mut self.cones),
            zero: std::mem::take(&mut self.zero),
            ..Candidates::default()
        }
    }

    /// The final inequality rows that are not redundant for every parameter value (one
    /// LP per row: worth it for the small problems here, too slow for large ones, e.g.
    /// big DMPC teams, which keep every row, always safe), then the unpruned rows.
    fn prune(
        self,
        state_rows: &[(DVector<f64>, f64)],
        nuv: usize,
        ntheta: usize,
    ) -> Result<RowBlock> {
        let keep = if self.cond_rows.len() <= PRUNE_MAX_ROWS {
            redundant_row_mask(&self.cond_rows, &self.cond_zero, state_rows, nuv, ntheta)?
        } else {
            vec![true; self.cond_rows.len()]
        };
        let mut ineq = self.final_rows.select(&keep);
        ineq.append(self.unpruned);
        Ok(ineq)
    }
}

/// One-norm slacks: ±(row · x_j) − t ≤ 0 for j = 1..N, ±(row · u_j) − t ≤ 0 for
/// j = 0..N.
fn slack_rows(layout: &Layout, pred: &Predictions, theta: &ThetaMap, ineq: &mut RowBlock) {
    let mut t_idx = layout.nuv + layout.nstate;
    for x in pred.xs.iter().take(layout.n + 1).skip(1) {
        for qi in &layout.qrows {
            let gv = (qi.transpose() * &x.sv).transpose();
            let hx = (qi.transpose() * &x.sx).transpose();
            for sgn in [1.0, -1.0] {
                let mut g = &gv * sgn;
                g[t_idx] = -1.0;
                ineq.push(g, 0.0, theta.row(&(-&hx * sgn), None));
            }
            t_idx += 1;
        }
    }
    for j in 0..=layout.n {
        for ri in &layout.rrows {
            let gu = (ri.transpose() * layout.sel_u(j, layout.nv)).transpose();
            for sgn in [1.0, -1.0] {
                let mut g = &gu * sgn;
                g[t_idx] = -1.0;
                ineq.push(g, 0.0, DVector::zeros(theta.len()));
            }
            t_idx += 1;
        }
    }
    debug_assert_eq!(t_idx, layout.nv);
}

/// The constraint data in the solver's form: the zero cone, the non-negative cone and
/// the second-order cones, in that order, with the right-hand side's maps.
struct Assembled {
    a: Triplets,
    b0: DVector<f64>,
    bx: DMatrix<f64>,
    cones: Vec<Cone>,
}

impl Assembled {
    fn new(zero: &RowBlock, ineq: &RowBlock, cones: &[RowBlock], nv: usize, ntheta: usize) -> Self {
        let m = zero.len() + ineq.len() + cones.iter().map(RowBlock::len).sum::<usize>();
        let mut a = Triplets::new(m, nv);
        let mut b0 = DVector::zeros(m);
        let mut bx = DMatrix::zeros(m, ntheta);
        let mut r = 0;
        let mut cone_list = vec![Cone::Zero(zero.len()), Cone::Nonneg(ineq.len())];
        cone_list.extend(cones.iter().map(|c| Cone::SecondOrder(c.len())));
        for blk in [zero, ineq].into_iter().chain(cones.iter()) {
            for k in 0..blk.len() {
                for (c, &v) in blk.g[k].iter().enumerate() {
                    a.push(r, c, v);
                }
                b0[r] = blk.b0[k];
                bx.set_row(r, &blk.bx[k].transpose());
                r += 1;
            }
        }
        Self {
            a,
            b0,
            bx,
            cones: cone_list,
        }
    }
}

/// The cost (2.6): the Hessian P, the constant linear term q₀ and the map `Q_x`
/// (`q = q₀ + Q_x x`, with q₀ stored as the map's last column).
fn cost_terms(
    cost: &StageCost,
    layout: &Layout,
    pred: &Predictions,
) -> (Triplets, Vec<f64>, DMatrix<f64>) {
    let (nv, nx) = (layout.nv, layout.nx);
    let mut p = Triplets::new(nv, nv);
    let mut q0 = vec![0.0; nv];
    let mut qx = DMatrix::zeros(nv, nx + 1);
    match cost {
        StageCost::Quadratic { q, r } => {
            let mut h = DMatrix::<f64>::zeros(nv, nv);
            let mut f = DMatrix::<f64>::zeros(nv, nx);
            for (j, x) in pred.xs.iter().take(layout.n + 1).enumerate() {
                let e = layout.sel_u(j, nv);
                h += x.sv.transpose() * q * &x.sv + e.transpose() * r * &e;
                f += x.sv.transpose() * q * &x.sx;
            }
            p.add_dense(0, 0, &(h * 2.0));
            qx.view_mut((0, 0), (nv, nx)).copy_from(&(f * 2.0));
        }
        StageCost::OneNorm { .. } => {
            for v in q0.iter_mut().skip(layout.nuv + layout.nstate) {
                *v = 1.0;
            }
            for (i, v) in q0.iter().enumerate() {
                qx[(i, nx)] = *v;
            }
        }
    }
    (p, q0, qx)
}
