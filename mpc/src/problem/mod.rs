//! The robust MPC optimisation P(x, Y, W) of eqs. (2.6)–(2.7).
//!
//! Decision variables are the inputs `U = (u(k|k) … u(k+N|k))`, the predicted states
//! that the [`Formulation`] keeps as variables, and slack variables for one-norm costs.
//! By default states are eliminated (condensed: `x(k+j|k) = Φ_j x + Γ_j U`). The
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
    formulation: Formulation,
    /// Length of each output offset `ỹ(j)` when built with offsets, else 0.
    offset_width: usize,
    /// Columns of the full parameter vector θ = (x, ỹ(0..N)) kept in `bx`, `state_rows`,
    /// `state_cones` (all of x, and the ỹ entries some row uses).
    theta_cols: Vec<usize>,
}

/// A row whose variable part is below this (max-abs) is treated as state-only.
const ZERO_ROW: f64 = 1e-12;

/// Redundant-row pruning runs only on problems with at most this many candidate rows.
pub const PRUNE_MAX_ROWS: usize = 400;

/// Terminal sets with more than this many rows per state are imposed on a lifted
/// terminal-state variable (see `MpcProblem::build`).
const LIFT_TERMINAL_ROWS: usize = 4;

/// How predicted states enter the problem. Every choice gives the same optimum; they
/// differ in sparsity and therefore in speed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Formulation {
    /// Condensed, but with the terminal state lifted into a variable when the terminal
    /// set has more than `LIFT_TERMINAL_ROWS · nx` rows (the passive aperture has
    /// hundreds; each then touches nx variables instead of the whole input sequence).
    #[default]
    Auto,
    /// All states eliminated: `x(k+j|k) = Φ_j x + Γ_j U`.
    Condensed,
    /// Condensed, terminal state `x(k+N+1|k)` lifted into a variable.
    LiftedTerminal,
    /// Every predicted state is a variable, linked by the dynamics (2.7a) as equalities.
    Sparse,
}

/// The most dense coefficients a problem build may hold at once (10⁹ f64, 8 GB; the
/// initial centralized problem of 100 masses needs 2.7·10⁸).
pub const MAX_BUILD_ENTRIES: u128 = 1_000_000_000;

/// Refuses a build whose dense working matrices would pass [`MAX_BUILD_ENTRIES`]: the
/// rows of every step written over all `nv` variables, twice (the condensed copy for
/// pruning and the final one) plus their θ-parts, and the state maps of every step. A
/// single-system `horizon = 10000` used to exhaust the memory instead.
fn check_build_size(
    n: usize,
    nx: usize,
    nv: usize,
    ntheta: usize,
    rows_per_step: usize,
    terminal_rows: usize,
) -> Result<()> {
    let (n1, nv, nt) = ((n + 1) as u128, nv as u128, ntheta as u128);
    let rows = n1 * rows_per_step as u128 + terminal_rows as u128;
    let entries = rows * (2 * nv + nt) + 2 * (n1 + 1) * nx as u128 * nv;
    if entries > MAX_BUILD_ENTRIES {
        return Err(crate::MpcError::Design(format!(
            "the MPC problem for horizon N = {n} ({nv} variables, about {rows} constraint rows) needs about {entries} dense coefficients ({:.1} GB) to build, more than the {MAX_BUILD_ENTRIES} allowed: shorten the horizon",
            entries as f64 * 8e-9
        )));
    }
    Ok(())
}

/// Which output constraints a problem with offsets is concerned with (Remark 4.2(a)):
/// the polytope rows and cones that its own outputs act on, and the team output
/// entries `ỹ_i` those read. Building only these keeps a subproblem of a large team
/// (P masses: ~P² rows over ~P outputs) the size of its own share. Without offsets
/// every row and cone is kept and `cols` is empty.
struct OffsetSupport {
    rows: Vec<usize>,
    cones: Vec<usize>,
    cols: Vec<usize>,
}

impl OffsetSupport {
    fn new(
        out: &crate::tightening::TightenedOutputs,
        sys: &crate::system::LinearSystem,
        with_offsets: bool,
    ) -> Self {
        let all_cones = (0..out.soc_selectors.len()).collect();
        if !with_offsets {
            return Self {
                rows: (0..out.rows.nrows()).collect(),
                cones: all_cones,
                cols: Vec::new(),
            };
        }
        let acts = |m: &DMatrix<f64>| {
            let (pc, pd) = (m * &sys.c, m * &sys.d);
            move |i: usize| pc.row(i).amax() > 0.0 || pd.row(i).amax() > 0.0
        };
        let row_acts = acts(&out.rows);
        let rows: Vec<usize> = (0..out.rows.nrows()).filter(|&i| row_acts(i)).collect();
        let cones: Vec<usize> = (0..out.soc_selectors.len())
            .filter(|&c| {
                let s = &out.soc_selectors[c];
                let on = acts(s);
                (0..s.nrows()).any(on)
            })
            .collect();
        let mut read = vec![false; sys.ny()];
        for &i in &rows {
            for (k, v) in out.rows.row(i).iter().enumerate() {
                read[k] |= *v != 0.0;
            }
        }
        for &c in &cones {
            for (k, col) in out.soc_selectors[c].column_iter().enumerate() {
                read[k] |= col.amax() > 0.0;
            }
        }
        Self {
            rows,
            cones,
            cols: (0..sys.ny()).filter(|&k| read[k]).collect(),
        }
    }

    /// The kept rows of the output polytope (all of them, uncopied, without offsets).
    fn polytope_rows<'a>(&self, p: &'a DMatrix<f64>) -> std::borrow::Cow<'a, DMatrix<f64>> {
        if self.rows.len() == p.nrows() {
            std::borrow::Cow::Borrowed(p)
        } else {
            std::borrow::Cow::Owned(p.select_rows(self.rows.iter()))
        }
    }
}

/// An affine expression `S_x x + S_v v` of the measured state `x` and the variables `v`.
struct Affine {
    sx: DMatrix<f64>,
    sv: DMatrix<f64>,
}

impl MpcProblem {
    /// Builds the problem with the automatic formulation.
    pub fn build(design: &RobustDesign, cost: &StageCost) -> Result<Self> {
        Self::build_with(design, cost, Formulation::Auto)
    }

    /// Builds the problem P(x, Y, W) once. Output and (non-lifted) terminal rows that are
    /// redundant for every state are pruned first, in the condensed (x, U) space; the
    /// surviving rows are then written in the chosen formulation.
    pub fn build_with(
        design: &RobustDesign,
        cost: &StageCost,
        formulation: Formulation,
    ) -> Result<Self> {
        Self::build_inner(design, cost, formulation, false)
    }

    /// Builds the problem with *output offsets*: known data `ỹ(j)`, `j = 0..N`, added to
    /// the predicted outputs in every output constraint, `y(k+j|k) + ỹ(j) ∈ Y(j)`. This is
    /// the form of the DMPC subproblem (4.11e), where `ỹ` carries the other subsystems'
    /// plans (4.12). Rows are pruned only if redundant for every state *and* every `ỹ`.
    pub fn build_with_offsets(
        design: &RobustDesign,
        cost: &StageCost,
        formulation: Formulation,
    ) -> Result<Self> {
        Self::build_inner(design, cost, formulation, true)
    }

    fn build_inner(
        design: &RobustDesign,
        cost: &StageCost,
        formulation: Formulation,
        with_offsets: bool,
    ) -> Result<Self> {
        let sys = &design.system;
        let (nx, nu, n) = (sys.nx(), sys.nu(), design.horizon);
        cost.validate(nx, nu)?;
        let nuv = (n + 1) * nu;
        let ny = sys.ny();
        let out = &design.outputs;
        let support = OffsetSupport::new(out, sys, with_offsets);
        let nyc = support.cols.len();
        // parameters θ = (x, ỹ(0), …, ỹ(N)), each ỹ(j) cut to the entries this problem
        // reads (`support.cols`); without offsets θ = x
        let ntheta = nx + (n + 1) * nyc;
        // θ-coefficients from an x-part and, for outputs of step j, a ỹ(j)-part (a row
        // or selector over the full team output; only `support.cols` can be non-zero)
        let th = |xpart: &DVector<f64>, ypart: Option<(usize, DVector<f64>)>| {
            let mut t = DVector::zeros(ntheta);
            t.rows_mut(0, nx).copy_from(xpart);
            if let (true, Some((j, c))) = (with_offsets, ypart) {
                for (k, &col) in support.cols.iter().enumerate() {
                    t[nx + j * nyc + k] = c[col];
                }
            }
            t
        };
        let th_mat = |xpart: &DMatrix<f64>, ypart: Option<(usize, &DMatrix<f64>)>| {
            let mut t = DMatrix::zeros(xpart.nrows(), ntheta);
            t.view_mut((0, 0), (xpart.nrows(), nx)).copy_from(xpart);
            if let (true, Some((j, c))) = (with_offsets, ypart) {
                for (k, &col) in support.cols.iter().enumerate() {
                    t.column_mut(nx + j * nyc + k).copy_from(&c.column(col));
                }
            }
            t
        };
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
        // which predicted states x_1..x_{N+1} are variables, and where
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
        let nv = nuv + nstate + nslack;
        check_build_size(
            n,
            nx,
            nv,
            ntheta,
            support.rows.len()
                + out
                    .soc_selectors
                    .iter()
                    .map(|m| m.nrows() + 1)
                    .sum::<usize>(),
            tf.polytope.p.nrows() + tf.polytope.e.nrows(),
        )?;

        // condensed maps (for pruning and state-only detection) and the expressions of
        // the states in the chosen formulation, with the dynamics links of lifted states
        let sel_u = |j: usize, width: usize| {
            let mut e = DMatrix::<f64>::zeros(nu, width);
            e.view_mut((0, j * nu), (nu, nu)).fill_with_identity();
            e
        };
        let mut phi = vec![DMatrix::<f64>::identity(nx, nx)];
        let mut gam = vec![DMatrix::<f64>::zeros(nx, nuv)];
        let mut xs = vec![Affine {
            sx: DMatrix::identity(nx, nx),
            sv: DMatrix::zeros(nx, nv),
        }];
        let mut zero = RowBlock::default();
        for j in 0..=n {
            phi.push(&sys.a * &phi[j]);
            gam.push(&sys.a * &gam[j] + &sys.b * sel_u(j, nuv));
            let cond = Affine {
                sx: &sys.a * &xs[j].sx,
                sv: &sys.a * &xs[j].sv + &sys.b * sel_u(j, nv),
            };
            match x_slot[j + 1] {
                Some(off) => {
                    // x_{j+1} − (A x_j + B u_j) = 0, split into variable and state parts
                    for r in 0..nx {
                        let mut g = -row(&cond.sv, r);
                        g[off + r] += 1.0;
                        zero.push(g, 0.0, th(&row(&cond.sx, r), None));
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
        let pad_u = |v: DVector<f64>| {
            let mut out = DVector::zeros(nv);
            out.rows_mut(0, nuv).copy_from(&v);
            out
        };

        // candidate inequality rows: condensed form (pruning) and final form, side by side
        let mut cond_rows = RowBlock::default();
        let mut final_rows = RowBlock::default();
        let mut unpruned = RowBlock::default();
        let mut state_rows: Vec<(DVector<f64>, f64)> = Vec::new();
        let mut state_cones: Vec<(DMatrix<f64>, f64)> = Vec::new();
        let mut cones: Vec<RowBlock> = Vec::new();
        let mut cond_zero = RowBlock::default();
        let prows = support.polytope_rows(&out.rows);
        for j in 0..=n {
            let yc = &sys.c * &gam[j] + &sys.d * sel_u(j, nuv);
            let ycx = &sys.c * &phi[j];
            let yv = &sys.c * &xs[j].sv + &sys.d * sel_u(j, nv);
            let yx = &sys.c * &xs[j].sx;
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
                    state_rows.push((th(&row(&hc, i), Some((j, pi))), qi));
                } else {
                    cond_rows.push(pad_u(row(&gc, i)), qi, th(&-row(&hc, i), Some((j, -&pi))));
                    final_rows.push(row(&gv, i), qi, th(&-row(&hx, i), Some((j, -pi))));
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
                    state_cones.push((th_mat(&(s * &ycx), Some((j, s))), r));
                } else {
                    cones.push(cone_rows(r, &(s * &yv), &th_mat(&(s * &yx), Some((j, s)))));
                }
            }
        }
        // terminal constraint x(k+N+1|k) ∈ X_F (2.7d)
        let xn = &xs[n + 1];
        let (pf, ef) = (&tf.polytope.p, &tf.polytope.e);
        let (fgc, fhc) = (pf * &gam[n + 1], pf * &phi[n + 1]);
        let (fgv, fhx) = (pf * &xn.sv, pf * &xn.sx);
        for i in 0..pf.nrows() {
            if fgc.row(i).amax() <= ZERO_ROW {
                state_rows.push((th(&row(&fhc, i), None), tf.polytope.q[i]));
            } else if x_slot[n + 1].is_some() {
                // rows on a lifted terminal state are left out of pruning (each touches
                // only nx variables, and the passive aperture is already pruned in state
                // space; a user polytope keeps any redundant rows, which is safe)
                unpruned.push(row(&fgv, i), tf.polytope.q[i], th(&-row(&fhx, i), None));
            } else {
                cond_rows.push(
                    pad_u(row(&fgc, i)),
                    tf.polytope.q[i],
                    th(&-row(&fhc, i), None),
                );
                final_rows.push(row(&fgv, i), tf.polytope.q[i], th(&-row(&fhx, i), None));
            }
        }
        let (egc, ehc) = (ef * &gam[n + 1], ef * &phi[n + 1]);
        let (egv, ehx) = (ef * &xn.sv, ef * &xn.sx);
        for i in 0..ef.nrows() {
            if egc.row(i).amax() <= ZERO_ROW {
                state_rows.push((th(&row(&ehc, i), None), tf.polytope.f[i]));
                state_rows.push((th(&-row(&ehc, i), None), -tf.polytope.f[i]));
            } else {
                cond_zero.push(
                    pad_u(row(&egc, i)),
                    tf.polytope.f[i],
                    th(&-row(&ehc, i), None),
                );
                zero.push(row(&egv, i), tf.polytope.f[i], th(&-row(&ehx, i), None));
            }
        }
        for (t, r) in &tf.cones {
            cones.push(cone_rows(*r, &(t * &xn.sv), &th_mat(&(t * &xn.sx), None)));
        }
        // one LP per row over all rows: worth it for the small problems here, too slow
        // for large ones (e.g. big DMPC teams), which keep every row (always safe)
        let keep = if cond_rows.len() <= PRUNE_MAX_ROWS {
            redundant_row_mask(&cond_rows, &cond_zero, &state_rows, nuv, ntheta)?
        } else {
            vec![true; cond_rows.len()]
        };
        let mut ineq = RowBlock::default();
        for (k, kept) in keep.iter().enumerate() {
            if *kept {
                ineq.push(
                    final_rows.g[k].clone(),
                    final_rows.b0[k],
                    final_rows.bx[k].clone(),
                );
            }
        }
        ineq.append(unpruned);

        // one-norm slacks: ±(row · x_j) − t ≤ 0 for j = 1..N, ±(row · u_j) − t ≤ 0 for j = 0..N
        let mut t_idx = nuv + nstate;
        for x in xs.iter().take(n + 1).skip(1) {
            for qi in &qrows {
                let gv = (qi.transpose() * &x.sv).transpose();
                let hx = (qi.transpose() * &x.sx).transpose();
                for sgn in [1.0, -1.0] {
                    let mut g = &gv * sgn;
                    g[t_idx] = -1.0;
                    ineq.push(g, 0.0, th(&(-&hx * sgn), None));
                }
                t_idx += 1;
            }
        }
        for j in 0..=n {
            for ri in &rrows {
                let gu = (ri.transpose() * sel_u(j, nv)).transpose();
                for sgn in [1.0, -1.0] {
                    let mut g = &gu * sgn;
                    g[t_idx] = -1.0;
                    ineq.push(g, 0.0, DVector::zeros(ntheta));
                }
                t_idx += 1;
            }
        }
        debug_assert_eq!(t_idx, nv);

        // assemble: zero cone, non-negative cone, second-order cones
        let m = zero.len() + ineq.len() + cones.iter().map(RowBlock::len).sum::<usize>();
        let mut a = Triplets::new(m, nv);
        let mut b0 = DVector::zeros(m);
        let mut bx = DMatrix::zeros(m, ntheta);
        let mut r = 0;
        let mut cone_list = vec![Cone::Zero(zero.len()), Cone::Nonneg(ineq.len())];
        cone_list.extend(cones.iter().map(|c| Cone::SecondOrder(c.len())));
        for blk in std::iter::once(&zero)
            .chain(std::iter::once(&ineq))
            .chain(cones.iter())
        {
            for k in 0..blk.len() {
                for (c, &v) in blk.g[k].iter().enumerate() {
                    a.push(r, c, v);
                }
                b0[r] = blk.b0[k];
                bx.set_row(r, &blk.bx[k].transpose());
                r += 1;
            }
        }

        // cost
        let mut p = Triplets::new(nv, nv);
        let mut q0 = vec![0.0; nv];
        let mut qx = DMatrix::zeros(nv, nx + 1);
        match cost {
            StageCost::Quadratic { q, r } => {
                let mut h = DMatrix::<f64>::zeros(nv, nv);
                let mut f = DMatrix::<f64>::zeros(nv, nx);
                for (j, x) in xs.iter().take(n + 1).enumerate() {
                    let e = sel_u(j, nv);
                    h += x.sv.transpose() * q * &x.sv + e.transpose() * r * &e;
                    f += x.sv.transpose() * q * &x.sx;
                }
                p.add_dense(0, 0, &(h * 2.0));
                qx.view_mut((0, 0), (nv, nx)).copy_from(&(f * 2.0));
            }
            StageCost::OneNorm { .. } => {
                for v in q0.iter_mut().skip(nuv + nstate) {
                    *v = 1.0;
                }
                for (i, v) in q0.iter().enumerate() {
                    qx[(i, nx)] = *v;
                }
            }
        }
        let conic = ConicProblem {
            p,
            q: q0,
            a,
            b: b0.as_slice().to_vec(),
            cones: cone_list,
        };
        let state_m = DMatrix::from_fn(state_rows.len(), ntheta, |i, c| state_rows[i].0[c]);
        let state_o = DVector::from_iterator(state_rows.len(), state_rows.iter().map(|s| s.1));
        // keep the state columns and only the offset columns some row uses (a DMPC
        // subproblem's ỹ spans the whole team output, most of it irrelevant to it)
        let used: Vec<usize> = (0..ntheta)
            .filter(|&c| {
                c < nx
                    || bx.column(c).amax() > 0.0
                    || state_m.column(c).amax() > 0.0
                    || state_cones.iter().any(|(m, _)| m.column(c).amax() > 0.0)
            })
            .collect();
        let pick =
            |m: &DMatrix<f64>| DMatrix::from_fn(m.nrows(), used.len(), |i, k| m[(i, used[k])]);
        // indices into the full θ = (x, ỹ(0..N)) that callers pass
        let theta_cols = used
            .iter()
            .map(|&c| match c.checked_sub(nx) {
                None => c,
                Some(t) => nx + (t / nyc) * ny + support.cols[t % nyc],
            })
            .collect();
        let bx = pick(&bx);
        let state_m = pick(&state_m);
        let state_cones = state_cones.iter().map(|(m, r)| (pick(m), *r)).collect();
        Ok(Self {
            conic,
            b0,
            bx,
            qx,
            state_rows: state_m,
            state_offsets: state_o,
            state_cones,
            nu,
            horizon: n,
            formulation,
            offset_width: if with_offsets { ny } else { 0 },
            theta_cols,
        })
    }

    /// The formulation actually used (`Auto` resolved).
    pub fn formulation(&self) -> Formulation {
        self.formulation
    }

    pub fn num_vars(&self) -> usize {
        self.conic.num_vars()
    }
    pub fn num_rows(&self) -> usize {
        self.conic.num_rows()
    }

    /// Writes `b = b₀ + B_x x` into `out`.
    pub fn rhs_into(&self, x: &DVector<f64>, out: &mut [f64]) {
        let nx = x.len();
        for (i, o) in out.iter_mut().enumerate() {
            let mut v = self.b0[i];
            for c in 0..nx {
                v += self.bx[(i, c)] * x[c];
            }
            *o = v;
        }
    }

    /// True when built by [`MpcProblem::build_with_offsets`].
    pub fn has_output_offsets(&self) -> bool {
        self.offset_width > 0
    }

    /// Team output rows `i` whose offset ỹ(j)_i enters some constraint row or cone of
    /// this subproblem, for any j (ascending; empty without offsets). `nx` is the
    /// subsystem's state dimension. These are the rows it must receive (Remark 4.2).
    pub fn offset_rows(&self, nx: usize) -> Vec<usize> {
        let ny = self.offset_width;
        if ny == 0 {
            return Vec::new();
        }
        let mut rows: Vec<usize> = self
            .theta_cols
            .iter()
            .filter(|&&c| c >= nx)
            .map(|&c| (c - nx) % ny)
            .collect();
        rows.sort_unstable();
        rows.dedup();
        rows
    }

    /// The parameter vector θ = (x, ỹ(0), …, ỹ(N)), checking sizes.
    fn theta(&self, x: &DVector<f64>, offsets: &[DVector<f64>]) -> Result<DVector<f64>> {
        let ny = self.offset_width;
        if ny == 0 {
            return Err(crate::MpcError::Design(
                "this problem was built without output offsets (use build_with_offsets)".into(),
            ));
        }
        if offsets.len() != self.horizon + 1 || offsets.iter().any(|o| o.len() != ny) {
            return Err(crate::error::dim_err(
                "output offsets ỹ(0..N)",
                format!("{} vectors of length {ny}", self.horizon + 1),
                format!("{} vectors", offsets.len()),
            ));
        }
        let nx = x.len();
        Ok(DVector::from_iterator(
            self.theta_cols.len(),
            self.theta_cols.iter().map(|&c| {
                if c < nx {
                    x[c]
                } else {
                    offsets[(c - nx) / ny][(c - nx) % ny]
                }
            }),
        ))
    }

    /// Writes `b = b₀ + B_θ (x, ỹ)` into `out` for a problem built with output offsets:
    /// the constraints become `y(k+j|k) + ỹ(j) ∈ Y(j)` (4.11e).
    pub fn rhs_with_offsets_into(
        &self,
        x: &DVector<f64>,
        offsets: &[DVector<f64>],
        out: &mut [f64],
    ) -> Result<()> {
        let t = self.theta(x, offsets)?;
        for (i, o) in out.iter_mut().enumerate() {
            *o = self.b0[i] + self.bx.row(i).dot(&t.transpose());
        }
        Ok(())
    }

    /// [`MpcProblem::state_violation`] with output offsets.
    pub fn state_violation_with_offsets(
        &self,
        x: &DVector<f64>,
        offsets: &[DVector<f64>],
    ) -> Result<f64> {
        let t = self.theta(x, offsets)?;
        Ok(self.state_violation_theta(&t))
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
        if self.bx.ncols() == x.len() {
            return self.state_violation_theta(x);
        }
        let mut t = DVector::zeros(self.bx.ncols());
        t.rows_mut(0, x.len()).copy_from(x);
        self.state_violation_theta(&t)
    }

    fn state_violation_theta(&self, t: &DVector<f64>) -> f64 {
        let mut v = f64::NEG_INFINITY;
        if self.state_rows.nrows() > 0 {
            let s = &self.state_rows * t - &self.state_offsets;
            v = v.max(s.max());
        }
        for (m, r) in &self.state_cones {
            v = v.max((m * t).norm() - r);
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

/// Rows of a second-order cone `‖S_v v + S_x x‖₂ ≤ r` in clarabel's form
/// `s = b − A v ∈ SOC` with `s = (r, S_v v + S_x x)`.
fn cone_rows(radius: f64, sv: &DMatrix<f64>, sx: &DMatrix<f64>) -> RowBlock {
    let mut blk = RowBlock::default();
    blk.push(
        DVector::zeros(sv.ncols()),
        radius,
        DVector::zeros(sx.ncols()),
    );
    for i in 0..sv.nrows() {
        blk.push(-row(sv, i), 0.0, row(sx, i));
    }
    blk
}

/// Which inequality rows `g·U ≤ b₀ + b_x·x` to keep: a row is dropped when it is
/// implied, for every state `x`, by the other kept rows, the equalities and the
/// state-only rows — one LP per row in the joint space (x, U), maximising the row with
/// itself relaxed. Exact (keeping a redundant row is always safe, so a failed LP keeps
/// it), and done once at build.
fn redundant_row_mask(
    ineq: &RowBlock,
    zero: &RowBlock,
    state_rows: &[(DVector<f64>, f64)],
    nuv: usize,
    nx: usize,
) -> Result<Vec<bool>> {
    // only parameter columns that some row uses (a DMPC subproblem's ỹ has many unused)
    let used: Vec<usize> = (0..nx)
        .filter(|&c| {
            ineq.bx.iter().chain(zero.bx.iter()).any(|b| b[c] != 0.0)
                || state_rows.iter().any(|(s, _)| s[c] != 0.0)
        })
        .collect();
    let np = used.len();
    let nz = np + nuv;
    // joint row: [−b_x, g_U] · (θ, U) ≤ b₀
    let joint = |g: &DVector<f64>, bx: &DVector<f64>| {
        let mut r = DVector::zeros(nz);
        for (k, &c) in used.iter().enumerate() {
            r[k] = -bx[c];
        }
        r.rows_mut(np, nuv).copy_from(&g.rows(0, nuv));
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
            for (k, &c) in used.iter().enumerate() {
                g[(rows.len() + r, k)] = s[c];
            }
            h[rows.len() + r] = *o;
        }
        let c: Vec<f64> = joint(&ineq.g[i], &ineq.bx[i]).iter().map(|v| -v).collect();
        if let Ok(OfflineResult::Optimal { objective, .. }) =
            solve_lp(&c, &g, &h, &e, &f, "MPC row redundancy")
        {
            if -objective <= ineq.b0[i] + 1e-9 * (1.0 + ineq.b0[i].abs()) {
                keep[i] = false;
            }
        }
    }
    Ok(keep)
}
