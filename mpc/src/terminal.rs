//! Terminal constraint sets `X_F` (eq. 2.13), including the origin and the
//! repeating-trajectory ("passive aperture") set of Proposition 2.1 / eq. (2.46).

use crate::error::{dim_err, EmptyTerminal, MpcError, Result, TerminalCheck};
use crate::linalg::{mat_pow, max_abs, row, row_space_basis};
use crate::policy::NILPOTENT_TOL;
use crate::sets::{ConvexSet, HPolytope, SET_TOL};
use crate::system::LinearSystem;
use crate::tightening::TightenedOutputs;
use nalgebra::{DMatrix, DVector};

/// Relative singular-value cut-off when reducing `(A^{N_R} − I) x = 0` to independent
/// rows (the drift-free condition of Hill's equations has rank 1; the other five
/// singular values are round-off).
pub const PERIODICITY_RANK_TOL: f64 = 1e-8;

/// What the user asks for.
#[derive(Debug, Clone, PartialEq)]
pub enum TerminalSpec {
    /// `X_F = {0}`: nominally invariant under κ = 0; needs a nilpotent policy.
    Origin,
    /// `X_F = R ∼ L(N)W` for a robust control invariant admissible `R` (2.13–2.14). If
    /// `gain` is given, κ(x) = K_f x and (2.14) is verified; otherwise κ is found by a
    /// small LP whenever the candidate solution needs it.
    Polytope {
        /// The invariant admissible set R (2.14), before the `L(N)W` margin; `Nx` columns.
        set: HPolytope,
        /// Terminal gain K_f of κ(x) = K_f x, `Nu × Nx`; `None` for an implicit κ.
        gain: Option<DMatrix<f64>>,
    },
    /// Repeating trajectories with period `N_R` (eq. 2.32 / 2.46); needs `L(N) = 0`.
    PassiveAperture {
        /// N_R: steps per period of the free motion (90 steps, one orbit, in Section 2.5.2).
        period: usize,
    },
    /// Terminal set I of Section 2.5.3 (Remark 2.2): R = C∞, the maximal robust control
    /// invariant set admissible in Y(N) under L(N)W ([`crate::invariant::mrci`]); then
    /// `X_F = R ∼ L(N)W` and κ is implicit. The largest R satisfying (2.14).
    Mrci {
        /// Most recursion steps of the C∞ computation before it fails as not finitely
        /// determined.
        max_iterations: usize,
    },
    /// Terminal set II: R = the maximal robust output admissible set of `u = K_f x` in
    /// Y(N) under L(N)W ([`crate::invariant::mroa`], as Chisci et al.), κ = K_f x. With
    /// `gain: None` the candidate policy's last gain K(N−1) is used (for a constant
    /// policy, its gain).
    Mroa {
        /// Terminal gain K_f, `Nu × Nx`; `None` for the candidate's last gain K(N−1).
        gain: Option<DMatrix<f64>>,
        /// Most recursion steps of the set computation before it fails as not finitely determined.
        max_iterations: usize,
    },
}

/// The terminal law κ used by the candidate solution (2.15b).
#[derive(Debug, Clone, PartialEq)]
pub enum TerminalLaw {
    /// κ(x) = 0 (origin and passive aperture).
    Zero,
    /// κ(x) = K_f x with this `Nu × Nx` gain.
    Linear(DMatrix<f64>),
    /// κ exists by (2.14) but is not known in closed form: solve for it.
    Implicit,
}

/// `X_F = {x : F x ≤ f, E x = e, ‖T_k x‖₂ ≤ r_k}` with its terminal law.
#[derive(Debug, Clone, PartialEq)]
pub struct TerminalSet {
    /// The polytopic part of X_F (`{x : P x ≤ q, E x = f}` in [`HPolytope`]'s notation).
    pub polytope: HPolytope,
    /// Second-order cones `(T_k, r_k)`, each `‖T_k x‖₂ ≤ r_k` (cones of Y(N) carried into X_F).
    pub cones: Vec<(DMatrix<f64>, f64)>,
    /// The terminal law κ used by the candidate solution (2.15b).
    pub law: TerminalLaw,
}

impl TerminalSet {
    /// Largest constraint violation at `x` (≤ 0 inside).
    pub fn violation(&self, x: &DVector<f64>) -> f64 {
        let mut v = self.polytope.violation(x);
        for (t, r) in &self.cones {
            v = v.max((t * x).norm() - r);
        }
        v
    }
}

/// Builds `X_F` from the specification. `l_n` is `L(N)`; `robust = false` (nominal MPC)
/// skips the `L(N) W` margin; `outputs` are the sets `Y(0..N)`, of which `Y(N)` is used.
pub fn terminal_set(
    spec: &TerminalSpec,
    sys: &LinearSystem,
    l_n: &DMatrix<f64>,
    w: &ConvexSet,
    outputs: &TightenedOutputs,
    robust: bool,
) -> Result<TerminalSet> {
    let (a, b, c) = (&sys.a, &sys.b, &sys.c);
    let nx = a.nrows();
    let last = outputs.len() - 1;
    // L(N) W must vanish to NILPOTENT_TOL (relative to W's size, not just L(N)'s entries):
    // the candidate then misses a nominally invariant X_F by at most that much.
    let (lo, hi) = ConvexSet::image(l_n.clone(), w.clone())?.bounding_box()?;
    let lw_extent = lo.amax().max(hi.amax());
    let nilpotent = lw_extent <= NILPOTENT_TOL;
    let need_nilpotent = |what: &'static str| -> Result<()> {
        if robust && !nilpotent {
            return Err(MpcError::NotNilpotent {
                terminal: what,
                max_l: max_abs(l_n),
                max_lw: lw_extent,
            });
        }
        Ok(())
    };
    match spec {
        TerminalSpec::Origin => {
            need_nilpotent("origin")?;
            // κ = 0 keeps x = 0 and gives output 0, which must lie in Y(N) (2.14b).
            let v = outputs.violation(last, &DVector::zeros(outputs.rows.ncols()));
            if v > SET_TOL {
                return Err(MpcError::TerminalInadmissible(
                    TerminalCheck::OriginViolates { violation: v },
                ));
            }
            let polytope = HPolytope::with_equalities(
                DMatrix::zeros(0, nx),
                DVector::zeros(0),
                DMatrix::identity(nx, nx),
                DVector::zeros(nx),
            )?;
            Ok(TerminalSet {
                polytope,
                cones: Vec::new(),
                law: TerminalLaw::Zero,
            })
        }
        TerminalSpec::PassiveAperture { period } => {
            need_nilpotent("passive-aperture")?;
            if *period == 0 {
                return Err(MpcError::MustBeAtLeastOne {
                    what: "passive-aperture period N_R",
                });
            }
            passive_aperture(a, c, outputs, *period)
        }
        TerminalSpec::Mrci { max_iterations } => {
            let (yn, lw) = last_sets(outputs, l_n, w, robust)?;
            let r = crate::invariant::mrci(a, b, c, &sys.d, &yn, &lw, *max_iterations)?;
            terminal_set(
                &TerminalSpec::Polytope {
                    set: r.set,
                    gain: None,
                },
                sys,
                l_n,
                w,
                outputs,
                robust,
            )
        }
        TerminalSpec::Mroa {
            gain,
            max_iterations,
        } => {
            let k = gain.as_ref().ok_or_else(|| {
                MpcError::Design("terminal set II (mroa) needs a gain K_f".into())
            })?;
            if k.shape() != (b.ncols(), nx) {
                return Err(dim_err(
                    "terminal gain K_f",
                    format!("{}x{nx}", b.ncols()),
                    format!("{}x{}", k.nrows(), k.ncols()),
                ));
            }
            let (yn, lw) = last_sets(outputs, l_n, w, robust)?;
            let r = crate::invariant::mroa(a, b, c, &sys.d, k, &yn, &lw, *max_iterations)?;
            terminal_set(
                &TerminalSpec::Polytope {
                    set: r.set,
                    gain: Some(k.clone()),
                },
                sys,
                l_n,
                w,
                outputs,
                robust,
            )
        }
        TerminalSpec::Polytope { set, gain } => {
            if set.dim() != nx {
                return Err(dim_err(
                    "terminal polytope R dimension (= states)",
                    nx,
                    set.dim(),
                ));
            }
            let lw = ConvexSet::image(l_n.clone(), w.clone())?;
            let xf = if robust {
                set.pontryagin_difference(&lw)?
            } else {
                set.clone()
            };
            if xf.is_empty()? {
                return Err(MpcError::TerminalSetEmpty(EmptyTerminal::TooSmall));
            }
            let law = match gain {
                None => TerminalLaw::Implicit,
                Some(k) => {
                    if k.shape() != (b.ncols(), nx) {
                        return Err(dim_err(
                            "terminal gain K_f",
                            format!("{}x{nx}", b.ncols()),
                            format!("{}x{}", k.nrows(), k.ncols()),
                        ));
                    }
                    verify_invariance(set, k, sys, &lw, outputs, robust)?;
                    TerminalLaw::Linear(k.clone())
                }
            };
            Ok(TerminalSet {
                polytope: xf,
                cones: Vec::new(),
                law,
            })
        }
    }
}

/// Repeating-trajectory terminal set (Prop. 2.1, eq. 2.32):
/// `{x : A^{N_R} x = x, C A^j x ∈ Y(N), j = 0..N_R−1}` under κ = 0 (so `D κ = 0`).
/// The periodicity equality is reduced to independent rows and the inequality rows are
/// pruned by LP redundancy removal, so the MPC problem stays small and well posed.
pub fn passive_aperture(
    a: &DMatrix<f64>,
    c: &DMatrix<f64>,
    outputs: &TightenedOutputs,
    period: usize,
) -> Result<TerminalSet> {
    let nx = a.nrows();
    let last = outputs.len() - 1;
    let periodicity = mat_pow(a, period) - DMatrix::identity(nx, nx);
    // Singular values are either round-off (≈1e-16 relative, dropped) or genuine; one in
    // between means N_R is nearly but not exactly a period, and dropping it would loosen
    // A^{N_R} x = x, so refuse rather than guess.
    let sv = crate::linalg::singular_values(&periodicity);
    let smax = sv.max();
    if let Some(s) = sv
        .iter()
        .find(|&&s| s > 1e-12 * smax && s <= PERIODICITY_RANK_TOL * smax)
    {
        return Err(MpcError::TerminalInadmissible(
            TerminalCheck::AperturePeriod {
                period,
                singular_value: *s,
                relative: s / smax,
            },
        ));
    }
    let e = row_space_basis(&periodicity, PERIODICITY_RANK_TOL);
    let p: &DMatrix<f64> = &outputs.rows;
    let q = &outputs.offsets[last];
    let mut rows: Vec<(DVector<f64>, f64)> = Vec::new();
    let mut cones = Vec::new();
    let mut aj = DMatrix::<f64>::identity(nx, nx);
    for _ in 0..period {
        let ca = c * &aj;
        let pc = p * &ca;
        for i in 0..pc.nrows() {
            let r = row(&pc, i);
            let nrm = r.norm();
            if nrm <= SET_TOL {
                if q[i] < -SET_TOL {
                    return Err(MpcError::TerminalSetEmpty(EmptyTerminal::ApertureRow {
                        row: i,
                    }));
                }
                continue;
            }
            if !rows
                .iter()
                .any(|(s, f)| (s - &r).amax() <= 1e-12 * nrm && (f - q[i]).abs() <= 1e-12)
            {
                rows.push((r, q[i]));
            }
        }
        for (s, &rad) in outputs.soc_selectors.iter().zip(&outputs.soc_radii[last]) {
            cones.push((s * &ca, rad));
        }
        aj = a * aj;
    }
    let pm = DMatrix::from_fn(rows.len(), nx, |i, j| rows[i].0[j]);
    let qv = DVector::from_iterator(rows.len(), rows.iter().map(|r| r.1));
    let poly = HPolytope::with_equalities(pm, qv, e.clone(), DVector::zeros(e.nrows()))?;
    if poly.is_empty()? {
        return Err(MpcError::TerminalSetEmpty(EmptyTerminal::Aperture));
    }
    let poly = poly.remove_redundant()?;
    Ok(TerminalSet {
        polytope: poly,
        cones,
        law: TerminalLaw::Zero,
    })
}

/// `Y(N)` as a polytope (cones are not supported by the invariant-set recursions) and
/// the set `L(N) W` (a point at the origin for nominal designs).
fn last_sets(
    outputs: &TightenedOutputs,
    l_n: &DMatrix<f64>,
    w: &ConvexSet,
    robust: bool,
) -> Result<(HPolytope, ConvexSet)> {
    if !outputs.soc_selectors.is_empty() {
        return Err(MpcError::Design(
            "terminal sets mrci/mroa need polytopic output constraints (no cones)".into(),
        ));
    }
    let last = outputs.len() - 1;
    let yn = HPolytope::new((**outputs.rows).clone(), outputs.offsets[last].clone())?;
    let lw = if robust {
        ConvexSet::image(l_n.clone(), w.clone())?
    } else {
        ConvexSet::Point(DVector::zeros(l_n.nrows()))
    };
    Ok((yn, lw))
}

/// Checks (2.14) for κ(x) = K_f x on `R`: `(A + B K_f) R ⊕ L(N) W ⊆ R` and
/// `(C + D K_f) R ⊆ Y(N)`, row by row with support functions.
fn verify_invariance(
    r: &HPolytope,
    k: &DMatrix<f64>,
    sys: &LinearSystem,
    lw: &ConvexSet,
    outputs: &TightenedOutputs,
    robust: bool,
) -> Result<()> {
    let rs = ConvexSet::Polytope(r.clone());
    let acl = &sys.a + &sys.b * k;
    for i in 0..r.p.nrows() {
        let pi = row(&r.p, i);
        let mut h = rs.support(&(acl.transpose() * &pi))?;
        if robust {
            h += lw.support(&pi)?;
        }
        if h > r.q[i] + 1e-7 * (1.0 + r.q[i].abs()) {
            return Err(MpcError::TerminalInadmissible(
                TerminalCheck::NotInvariant {
                    row: i,
                    reach: h,
                    bound: r.q[i],
                },
            ));
        }
    }
    // equalities E x = f of R must hold for every successor: E (A_cl R ⊕ L(N) W) = {f}
    for i in 0..r.e.nrows() {
        let ei = row(&r.e, i);
        let dir = acl.transpose() * &ei;
        let mut hi = rs.support(&dir)?;
        let mut lo = -rs.support(&(-&dir))?;
        if robust {
            hi += lw.support(&ei)?;
            lo -= lw.support(&(-&ei))?;
        }
        let tol = 1e-7 * (1.0 + r.f[i].abs());
        if hi > r.f[i] + tol || lo < r.f[i] - tol {
            return Err(MpcError::TerminalInadmissible(
                TerminalCheck::NotInvariantEquality {
                    row: i,
                    lo,
                    hi,
                    value: r.f[i],
                },
            ));
        }
    }
    let last = outputs.len() - 1;
    let ccl = &sys.c + &sys.d * k;
    // cones of Y(N): max over R of ‖S (C + D K_f) x‖₂, over R's vertices in 2-D and by
    // the bounding-box norm bound otherwise (conservative: may reject a valid R)
    for (c_idx, (s, &rad)) in outputs
        .soc_selectors
        .iter()
        .zip(&outputs.soc_radii[last])
        .enumerate()
    {
        let h = rs.max_norm_of_image(&(s * &ccl))?;
        if h > rad + 1e-7 {
            return Err(MpcError::TerminalInadmissible(TerminalCheck::Cone {
                cone: c_idx,
                reach: h,
                radius: rad,
            }));
        }
    }
    for i in 0..outputs.rows.nrows() {
        let h = rs.support(&(ccl.transpose() * row(&outputs.rows, i)))?;
        if h > outputs.offsets[last][i] + 1e-7 {
            return Err(MpcError::TerminalInadmissible(TerminalCheck::OutputRow {
                row: i,
                reach: h,
                bound: outputs.offsets[last][i],
            }));
        }
    }
    Ok(())
}
