//! The exploration of the feasible set, region by region.
//!
//! **mp-QP** (strictly convex cost): at a parameter θ the QP is solved by the dual
//! active-set method ([`crate::solver::ActiveSetSolver`]), whose final working set is
//! linearly independent with non-negative multipliers; its critical region follows
//! from the KKT system ([`super::region`]).
//!
//! **mp-LP** (Bemporad, Borrelli & Morari, IEEE TAC 2002, the thesis's Ref. \[59\]). An LP
//! may have many optimizers at a parameter (dual degeneracy) and many optimal bases at
//! one optimizer (primal degeneracy); a law built from bases can then leave gaps or
//! overlaps. Here the law is one optimizer made unique: the point of the optimal face
//! of least weighted norm ([`Ties`]). Two steps at a parameter θ:
//! 1. The LP is solved (interior point: its solution lies in the relative interior of
//!    the optimal face, so the rows active there, `P`, are the rows active on the whole
//!    face). Every dual optimum is supported on `P` (complementary slackness), so
//!    `{z : G z ≤ w + Sθ, G_P z = (w + Sθ)_P}`, where non-empty, is a set of LP optima;
//!    the regions of its least-norm point give an affine optimizer around θ, and with it
//!    the piece `J(θ) = aᵀθ + b` of the optimal cost there.
//! 2. The optimal cost is convex and piecewise affine, so each piece is a lower bound of
//!    it, equal to it on the piece's region. Hence `{z : G z ≤ w + Sθ, f₀ᵀz ≤ aᵀθ + b}`
//!    is the optimal face wherever the piece is the optimal cost and empty elsewhere:
//!    the least-norm point over it is a strictly convex mp-QP with no row named by a
//!    tolerance, and its critical region (the dual active-set method's final working
//!    set, [`super::region`]) is the law's region. Regions of different pieces meet only
//!    where the pieces are equal; regions of one piece are the critical regions of one
//!    strictly convex QP. So together they partition the feasible set, with the exact
//!    optimal cost. (Step 1 alone gives, for a row read as active from a tiny slack, a
//!    sub-face: still optimal, but a different selection, and regions that overlap.)
//!
//! **Covering** (no gaps). Every facet of every region is covered: from the centre of an
//! uncovered piece of the facet a small step outward lands in the neighbouring region
//! (found or computed there), whose trace on the facet is removed from the piece (a
//! set difference into convex pieces); a step that lands outside the feasible set marks
//! the piece as the boundary. A step that jumps over a thin region is shortened until
//! the region reached touches the facet point.

use super::region::{Kkt, Region, ValuePiece};
use crate::error::{ExplicitError, MpcError, Result};
use crate::problem::ParametricProgram;
use crate::solver::{
    solve_lp, ActiveSetSolver, Cone, ConicProblem, ConicSolver, OfflineResult, SolveStatus,
    SolverSettings, Triplets,
};
use nalgebra::{DMatrix, DVector};

/// Settings of the exploration. Lengths are relative to the size of the feasible set
/// (its largest half-width over the state axes).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExploreSettings {
    /// Stop with an error beyond this many regions.
    pub max_regions: usize,
    /// Regions whose inscribed ball is smaller than this (relative) are not kept.
    pub radius_tol: f64,
    /// Facet pieces whose inscribed (d−1)-ball is smaller than this (relative) count as
    /// covered.
    pub facet_tol: f64,
    /// Which optimizer of a tied LP the law applies.
    pub ties: Ties,
    /// First step across a facet (relative); shortened tenfold up to 5 times when it
    /// jumps over a thin region.
    pub step: f64,
}

impl Default for ExploreSettings {
    fn default() -> Self {
        Self {
            max_regions: 20_000,
            radius_tol: 1e-9,
            facet_tol: 1e-6,
            step: 1e-3,
            ties: Ties::Latest,
        }
    }
}

/// Which optimizer the law applies where the LP has several of the same cost (dual
/// degeneracy: a fuel-optimal plan can often fire now or later for the same fuel). The
/// choice is the least weighted norm of the plan, unique and exact in cost either way.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Ties {
    /// Earlier inputs weigh more (weight r^(N−j) on u(k+j|k), r = 4 capped so that the
    /// spread over the horizon is at most 10³): of tied plans, the one that acts latest
    /// ("wait and see"), which fires least often in closed loop.
    #[default]
    Latest,
    /// The plain least Euclidean norm of the whole decision vector.
    LeastNorm,
}

impl Ties {
    /// The diagonal weights over the program's decision vector.
    pub fn weights(self, p: &ParametricProgram) -> DVector<f64> {
        let mut w = DVector::from_element(p.num_vars(), 1.0);
        if self == Ties::Latest {
            // ratio 4 per step, but at most 10³ over the horizon: the QP's conditioning
            // (a 4^15 spread made its rows numerically dependent at N = 15)
            let last = p.steps.saturating_sub(1) as f64;
            let ratio = if last > 0.0 {
                4f64.min(1e3f64.powf(1.0 / last))
            } else {
                1.0
            };
            for i in 0..(p.nu * p.steps).min(p.num_vars()) {
                let j = i / p.nu.max(1);
                w[i] = ratio.powi((p.steps - 1 - j) as i32);
            }
        }
        w
    }
}

/// What the program gives at one parameter.
pub(crate) enum AtPoint {
    /// No feasible z.
    Infeasible,
    /// The region found there has no interior.
    Thin,
    /// A region containing the point.
    Region(Box<Region>),
}

/// The bounding box of the feasible set and a feasible point inside it.
pub(crate) struct FeasibleBox {
    pub lower: DVector<f64>,
    pub upper: DVector<f64>,
    pub inner: DVector<f64>,
}

impl FeasibleBox {
    /// The largest half-width (at least a tiny positive number).
    pub fn scale(&self) -> f64 {
        (0..self.lower.len())
            .map(|i| 0.5 * (self.upper[i] - self.lower[i]))
            .fold(f64::MIN_POSITIVE, f64::max)
    }
}

/// The box of the feasible parameter set `{θ : ∃z feasible}`, by 2d LPs over (θ, z).
pub(crate) fn feasible_box(p: &ParametricProgram) -> Result<FeasibleBox> {
    let d = p.dim();
    let n = p.num_vars();
    let mi = p.g.nrows();
    let m0 = p.theta_rows.nrows();
    let mut g = DMatrix::zeros(mi + m0, d + n);
    g.view_mut((0, 0), (mi, d)).copy_from(&(-&p.s));
    g.view_mut((0, d), (mi, n)).copy_from(&p.g);
    g.view_mut((mi, 0), (m0, d)).copy_from(&p.theta_rows);
    let h: Vec<f64> = p.w.iter().chain(p.theta_offsets.iter()).copied().collect();
    let mut e = DMatrix::zeros(p.e.nrows(), d + n);
    e.view_mut((0, 0), (p.e.nrows(), d))
        .copy_from(&(-&p.e_theta));
    e.view_mut((0, d), (p.e.nrows(), n)).copy_from(&p.e);
    let mut lower = DVector::zeros(d);
    let mut upper = DVector::zeros(d);
    let mut inner = DVector::zeros(d);
    for axis in 0..d {
        for sign in [1.0, -1.0] {
            let mut c = vec![0.0; d + n];
            c[axis] = -sign;
            match solve_lp(
                &c,
                &g,
                &h,
                &e,
                p.e0.as_slice(),
                "explicit MPC: feasible set box",
            )? {
                OfflineResult::Optimal { x, .. } => {
                    if sign > 0.0 {
                        upper[axis] = x[axis];
                    } else {
                        lower[axis] = x[axis];
                    }
                    for i in 0..d {
                        inner[i] += x[i] / (2 * d) as f64;
                    }
                }
                OfflineResult::Infeasible => {
                    return Err(MpcError::Explicit(ExplicitError::NoFeasibleState))
                }
                OfflineResult::Unbounded => {
                    return Err(MpcError::Explicit(ExplicitError::Unbounded { axis }))
                }
            }
        }
    }
    Ok(FeasibleBox {
        lower,
        upper,
        inner,
    })
}

/// Indices (into `rows`) of a maximal linearly independent subset, kept in order,
/// after the rows `base` (which are taken as independent): modified Gram–Schmidt with
/// a relative tolerance.
fn independent(base: &[DVector<f64>], rows: &[DVector<f64>]) -> Vec<bool> {
    let mut basis: Vec<DVector<f64>> = Vec::new();
    let push = |v: &DVector<f64>, basis: &mut Vec<DVector<f64>>| -> bool {
        let mut r = v.clone();
        for b in basis.iter() {
            let c = b.dot(&r);
            r -= b * c;
        }
        let nrm = r.norm();
        if nrm > 1e-9 * v.norm().max(f64::MIN_POSITIVE) {
            basis.push(r / nrm);
            true
        } else {
            false
        }
    };
    for b in base {
        push(b, &mut basis);
    }
    rows.iter().map(|r| push(r, &mut basis)).collect()
}

/// Thresholds tried, in order, for "active at the LP optimum" (slack over row norm):
/// the interior-point solution separates the rows active on the optimal face (slack at
/// the solver's tolerance, ~1e-10) from the others (slack of the order of the distance
/// to the region's boundary) unless the parameter is nearly degenerate; then a
/// threshold that promotes a row the face does not hold makes the least-norm problem
/// infeasible or suboptimal, which is detected, and the next one is tried.
pub const ACTIVE_TOLS: [f64; 3] = [1e-8, 1e-10, 1e-6];

/// The program at one parameter: its region, or why there is none.
pub(crate) fn region_at(
    p: &ParametricProgram,
    theta: &DVector<f64>,
    radius_tol: f64,
    ties: &DVector<f64>,
) -> Result<AtPoint> {
    if !p.theta_rows_hold(theta) {
        return Ok(AtPoint::Infeasible);
    }
    if !p.is_lp() {
        let kkt = Kkt {
            prog: p,
            ties: None,
            promoted: Vec::new(),
            value: None,
        };
        return match working_region(&kkt, theta, radius_tol)? {
            Some(Ok(region)) => Ok(AtPoint::Region(Box::new(region))),
            Some(Err(())) => Ok(AtPoint::Thin),
            None => Ok(AtPoint::Infeasible),
        };
    }
    let ineq_rhs = p.ineq_rhs(theta);
    // A breakdown (near the boundary of the feasible set, where the LP is barely
    // feasible) gives no region here; the exploration tries another point.
    let Ok(res) = solve_lp(
        p.f0.as_slice(),
        &p.g,
        ineq_rhs.as_slice(),
        &p.e,
        p.eq_rhs(theta).as_slice(),
        "explicit MPC: the LP at a parameter",
    ) else {
        return Ok(AtPoint::Thin);
    };
    let (z, lp_objective) = match res {
        OfflineResult::Optimal { x, objective } => (DVector::from_vec(x), objective),
        OfflineResult::Infeasible => return Ok(AtPoint::Infeasible),
        OfflineResult::Unbounded => {
            return Err(MpcError::Explicit(ExplicitError::Cost(
                "the LP is unbounded below at a feasible state".into(),
            )))
        }
    };
    let slack = &ineq_rhs - &p.g * &z;
    let base: Vec<DVector<f64>> = (0..p.e.nrows()).map(|i| p.e.row(i).transpose()).collect();
    for tol in ACTIVE_TOLS {
        let active: Vec<usize> = (0..p.g.nrows())
            .filter(|&i| slack[i] <= tol * p.g.row(i).norm().max(f64::MIN_POSITIVE))
            .collect();
        let rows: Vec<DVector<f64>> = active.iter().map(|&i| p.g.row(i).transpose()).collect();
        let keep = independent(&base, &rows);
        let face = Kkt {
            prog: p,
            ties: Some(ties.clone()),
            promoted: active
                .iter()
                .zip(&keep)
                .filter(|(_, k)| **k)
                .map(|(i, _)| *i)
                .collect(),
            value: None,
        };
        let Some(Ok(region)) = working_region(&face, theta, radius_tol)? else {
            continue;
        };
        // its optimizer is an LP optimum on a full-dimensional set (else the face was
        // misread), so its cost is a piece of the optimal cost
        let j = p.objective(theta, &region.optimizer(theta));
        if (j - lp_objective).abs() > 1e-7 * (1.0 + lp_objective.abs()) {
            continue;
        }
        // The promoted rows may hold a sub-face (a row with a tiny slack at θ read as
        // active): its least-norm point is optimal but not the face's. The canonical
        // selection bounds the cost by the piece instead of naming rows.
        let piece = ValuePiece {
            a: region.z_theta.transpose() * &p.f0,
            b: p.f0.dot(&region.z0),
        };
        let canonical = Kkt {
            prog: p,
            ties: Some(ties.clone()),
            promoted: Vec::new(),
            value: Some(piece),
        };
        match working_region(&canonical, theta, radius_tol)? {
            Some(Ok(region)) => return Ok(AtPoint::Region(Box::new(region))),
            Some(Err(())) => return Ok(AtPoint::Thin),
            None => continue,
        }
    }
    Ok(AtPoint::Thin)
}

/// The QP of `kkt` at θ (rows: equalities, promoted rows, the other inequality rows)
/// solved by the dual active-set method, and the region of its final working set:
/// `None` when the QP is infeasible, `Some(Err(()))` when the region has no interior.
fn working_region(
    kkt: &Kkt<'_>,
    theta: &DVector<f64>,
    radius_tol: f64,
) -> Result<Option<std::result::Result<Region, ()>>> {
    let p = kkt.prog;
    let n = p.num_vars();
    let eq_rhs = p.eq_rhs(theta);
    let rest: Vec<usize> = {
        let mut held = vec![false; kkt.num_rows()];
        for &i in &kkt.promoted {
            held[i] = true;
        }
        (0..kkt.num_rows()).filter(|&i| !held[i]).collect()
    };
    let ne = p.e.nrows() + kkt.promoted.len();
    let mut a = Triplets::new(ne + rest.len(), n);
    let mut b = Vec::with_capacity(ne + rest.len());
    let rows = (0..p.e.nrows())
        .map(|i| (p.e.row(i).transpose(), eq_rhs[i]))
        .chain(kkt.promoted.iter().chain(&rest).map(|&i| {
            let (g, w, s) = kkt.row(i);
            let rhs = w + s.dot(theta);
            (g, rhs)
        }));
    for (r, (row, rhs)) in rows.enumerate() {
        for c in 0..n {
            if row[c] != 0.0 {
                a.push(r, c, row[c]);
            }
        }
        b.push(rhs);
    }
    let mut hess = Triplets::new(n, n);
    let q = if let Some(w) = &kkt.ties {
        for i in 0..n {
            hess.push(i, i, w[i]);
        }
        vec![0.0; n]
    } else {
        hess.add_dense(0, 0, &p.h);
        p.linear_cost(theta).as_slice().to_vec()
    };
    let problem = ConicProblem {
        p: hess,
        q,
        a,
        b,
        cones: vec![Cone::Zero(ne), Cone::Nonneg(rest.len())],
    };
    let settings = SolverSettings {
        active_set_max_iter: 100_000,
        ..SolverSettings::offline()
    };
    let mut solver = ActiveSetSolver::new(&problem, &settings).map_err(|e| match e {
        MpcError::Solver { status, .. } => MpcError::Explicit(ExplicitError::Cost(status)),
        other => other,
    })?;
    let sol = solver.solve();
    match sol.status {
        SolveStatus::Solved | SolveStatus::AlmostSolved => {}
        SolveStatus::Infeasible => return Ok(None),
        other => {
            return Err(MpcError::Solver {
                context: "explicit MPC: the QP of a critical region".into(),
                status: format!("{other:?} at {:?}", theta.as_slice()),
            })
        }
    }
    let active: Vec<usize> = solver
        .working_set()
        .iter()
        .filter(|&&r| r >= ne)
        .map(|&r| rest[r - ne])
        .collect();
    Ok(Some(kkt.region(&active, theta, radius_tol)?.ok_or(())))
}

/// Steps tried across a facet, each a tenth of the one before.
const STEPS: usize = 6;

/// The exploration state.
pub(crate) struct Explorer<'a> {
    prog: &'a ParametricProgram,
    settings: ExploreSettings,
    scale: f64,
    pub regions: Vec<Region>,
    queue: std::collections::VecDeque<usize>,
    /// Weights of the tie-breaking norm (mp-LP).
    ties: DVector<f64>,
}

impl<'a> Explorer<'a> {
    pub fn new(prog: &'a ParametricProgram, settings: ExploreSettings, scale: f64) -> Self {
        Self {
            prog,
            settings,
            scale,
            regions: Vec::new(),
            queue: Default::default(),
            ties: settings.ties.weights(prog),
        }
    }

    fn radius_tol(&self) -> f64 {
        self.settings.radius_tol * self.scale
    }

    /// The region containing `theta`: a known one, or a new one computed there.
    fn reach(&mut self, theta: &DVector<f64>) -> Result<Option<usize>> {
        // Points within the solvers' accuracy of a region count as in it; a region
        // computed at a point it does not contain (a point just outside the feasible
        // set, which the LP still accepts within its tolerance) is not kept.
        let tol = 1e-9 * self.scale;
        if let Some(i) = self.regions.iter().position(|r| r.contains(theta, tol)) {
            return Ok(Some(i));
        }
        match region_at(self.prog, theta, self.radius_tol(), &self.ties)? {
            AtPoint::Infeasible => Ok(None),
            AtPoint::Thin => Ok(None),
            AtPoint::Region(r) if !r.contains(theta, tol) => Ok(None),
            AtPoint::Region(r) => {
                if self.regions.len() >= self.settings.max_regions {
                    return Err(MpcError::Explicit(ExplicitError::TooManyRegions {
                        limit: self.settings.max_regions,
                    }));
                }
                self.regions.push(*r);
                let idx = self.regions.len() - 1;
                self.queue.push_back(idx);
                Ok(Some(idx))
            }
        }
    }

    /// Explores from `start` (a feasible parameter) until every facet is covered.
    pub fn run(&mut self, start: &DVector<f64>) -> Result<()> {
        let mut first = None;
        // The centre of a symmetric problem is where most regions meet: start at a
        // generic point near it (quasi-random offsets of 2 % of the size).
        for k in 0..20 {
            let mut t = start.clone();
            for i in 0..t.len() {
                let s = (((i + 1) * (k + 1)) as f64 * 0.618_033_988_75).fract() - 0.5;
                t[i] += 0.04 * s * self.scale;
            }
            if let Some(i) = self.reach(&t)? {
                first = Some(i);
                break;
            }
        }
        if first.is_none() {
            return Err(MpcError::Explicit(ExplicitError::NoRegion {
                point: start.iter().copied().collect(),
            }));
        }
        while let Some(ri) = self.queue.pop_front() {
            for f in 0..self.regions[ri].h.nrows() {
                self.cover_facet(ri, f)?;
            }
        }
        Ok(())
    }

    /// Covers facet `f` of region `ri` with neighbours (or finds it on the boundary).
    fn cover_facet(&mut self, ri: usize, f: usize) -> Result<()> {
        let region = &self.regions[ri];
        let normal = region.h.row(f).transpose();
        let offset = region.k[f];
        let base: Vec<(DVector<f64>, f64)> = (0..region.h.nrows())
            .filter(|&i| i != f)
            .map(|i| (region.h.row(i).transpose(), region.k[i]))
            .collect();
        let mut pieces = vec![base];
        let mut guard = 0usize;
        while let Some(piece) = pieces.pop() {
            guard += 1;
            if guard > 100_000 {
                return Err(MpcError::Explicit(ExplicitError::Gap {
                    point: vec![],
                    reason: "a facet split into too many pieces".into(),
                }));
            }
            let Some((c, r)) = facet_center(&piece, &normal, offset)? else {
                continue;
            };
            if r <= self.settings.facet_tol * self.scale {
                continue;
            }
            // Facet points: the centre first, then points halfway to the inscribed
            // ball's rim (a centre where many regions meet can be degenerate).
            let mut points = vec![c.clone()];
            for t in tangents(&normal) {
                points.push(&c + &t * (0.5 * r));
                points.push(&c - &t * (0.5 * r));
            }
            // A step that lands outside the feasible set may only have crossed a
            // nearby boundary (shorter steps then find the neighbour): the piece is
            // the boundary when no step finds a region and some step left the set.
            let mut found = None;
            let mut left_the_set = false;
            'points: for point in &points {
                let mut step = self.settings.step * self.scale;
                for k in 0..STEPS {
                    let t = point + &normal * step;
                    // Neighbours' facets come from different KKT systems and can meet
                    // with a gap of order 1e-10 of the scale (seen on a Spheres design of
                    // scale 0.06: the region across lay 1e-10 beyond the facet point). At
                    // the shortest step the region reached is the neighbour when its
                    // boundary lies within that step of the point.
                    let touch = if k + 1 == STEPS {
                        step.max(1e-9 * self.scale)
                    } else {
                        1e-9 * self.scale
                    };
                    match self.reach(&t)? {
                        Some(i) if self.regions[i].contains(point, touch) => {
                            found = Some(i);
                            break 'points;
                        }
                        Some(_) => {}
                        None => {
                            left_the_set |= !crate::explicit::feasible_at(self.prog, &t)?;
                        }
                    }
                    step *= 0.1;
                }
            }
            if found.is_none() && left_the_set {
                continue;
            }
            let Some(ni) = found else {
                return Err(MpcError::Explicit(ExplicitError::Gap {
                    point: c.iter().copied().collect(),
                    reason: "no region next to this facet point touches it".into(),
                }));
            };
            let other = &self.regions[ni];
            pieces.extend(difference(&piece, other, &normal));
        }
        Ok(())
    }
}

/// An orthonormal basis of the hyperplane orthogonal to the unit vector `normal`.
fn tangents(normal: &DVector<f64>) -> Vec<DVector<f64>> {
    let d = normal.len();
    let mut basis: Vec<DVector<f64>> = vec![normal.clone()];
    for k in 0..d {
        let mut v = DVector::zeros(d);
        v[k] = 1.0;
        for b in &basis {
            let c = b.dot(&v);
            v -= b * c;
        }
        let nrm = v.norm();
        if nrm > 1e-6 {
            basis.push(v / nrm);
        }
        if basis.len() == d {
            break;
        }
    }
    basis.remove(0);
    basis
}

/// `piece \ region` on the facet hyperplane, as convex pieces (rows of the region parallel
/// to the facet are constant on it and skipped).
fn difference(
    piece: &[(DVector<f64>, f64)],
    region: &Region,
    normal: &DVector<f64>,
) -> Vec<Vec<(DVector<f64>, f64)>> {
    let mut out = Vec::new();
    let mut prefix: Vec<(DVector<f64>, f64)> = Vec::new();
    for j in 0..region.h.nrows() {
        let hj = region.h.row(j).transpose();
        if hj.dot(normal).abs() > 1.0 - 1e-9 {
            continue;
        }
        let mut q = piece.to_vec();
        q.extend(prefix.iter().cloned());
        q.push((-&hj, -region.k[j]));
        out.push(q);
        prefix.push((hj, region.k[j]));
    }
    out
}

/// Chebyshev centre and radius of `{θ : rows, nᵀθ = offset}` within the hyperplane
/// (rows measured by their component in it); `None` when empty.
fn facet_center(
    rows: &[(DVector<f64>, f64)],
    normal: &DVector<f64>,
    offset: f64,
) -> Result<Option<(DVector<f64>, f64)>> {
    let d = normal.len();
    let m = rows.len();
    let mut g = DMatrix::zeros(m + 1, d + 1);
    let mut h = Vec::with_capacity(m + 1);
    for (i, (a, b)) in rows.iter().enumerate() {
        let in_plane = a - normal * a.dot(normal);
        for c in 0..d {
            g[(i, c)] = a[c];
        }
        g[(i, d)] = in_plane.norm();
        h.push(*b);
    }
    g[(m, d)] = -1.0;
    h.push(0.0);
    let mut e = DMatrix::zeros(1, d + 1);
    for c in 0..d {
        e[(0, c)] = normal[c];
    }
    let mut cost = vec![0.0; d + 1];
    cost[d] = -1.0;
    // A breakdown here is a piece with (numerically) no room: nothing to cover.
    match solve_lp(&cost, &g, &h, &e, &[offset], "explicit MPC: facet centre") {
        Ok(OfflineResult::Optimal { x, .. }) => {
            Ok(Some((DVector::from_column_slice(&x[..d]), x[d])))
        }
        Ok(OfflineResult::Infeasible) | Err(MpcError::Solver { .. }) => Ok(None),
        Ok(OfflineResult::Unbounded) => {
            Err(MpcError::Explicit(ExplicitError::Unbounded { axis: 0 }))
        }
        Err(e) => Err(e),
    }
}
