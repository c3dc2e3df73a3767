//! The builders every scenario kind shares: cost, system, constraints, disturbance,
//! policy, terminal set and the continuous-time model, each from its table, each error
//! naming its field.

use crate::context::*;
use crate::error::ScenarioError;
use crate::schema::*;
use mpc::cost::StageCost;
use mpc::policy::PolicySpec;
use mpc::sets::{ConvexSet, HPolytope};
use mpc::system::{
    discretize_impulsive, discretize_zoh, double_integrator, hill_impulsive, LinearSystem,
};
use mpc::terminal::TerminalSpec;
use mpc::tightening::{OutputConstraints, SocConstraint};
use nalgebra::{DMatrix, DVector};

/// The stage cost of `[cost]` for `nx` states and `nu` inputs.
pub fn build_cost(
    cx: &Ctx,
    c: &CostFile,
    nx: usize,
    nu: usize,
) -> Result<StageCost, ScenarioError> {
    let cost = match c.kind.as_str() {
        "quadratic" => StageCost::Quadratic {
            q: cx.weight("cost.Q", &c.q, nx, true)?,
            r: cx.weight("cost.R", &c.r, nu, true)?,
        },
        "one-norm" => StageCost::OneNorm {
            q: cx.weight("cost.Q", &c.q, nx, false)?,
            r: cx.weight("cost.R", &c.r, nu, false)?,
        },
        other => {
            return Err(cx.err(
                "cost.kind",
                format!("unknown cost `{other}`; expected \"quadratic\" or \"one-norm\""),
            ))
        }
    };
    cost.validate(nx, nu).map_err(|e| cx.model("cost", e))?;
    Ok(cost)
}

/// The discrete-time system of `[system]`.
pub fn build_system(cx: &Ctx, s: &SystemSpec) -> Result<LinearSystem, ScenarioError> {
    let given = [
        ("A", s.a.is_some()),
        ("B", s.b.is_some()),
        ("Ac", s.ac.is_some()),
        ("Bc", s.bc.is_some()),
        ("dt", s.dt.is_some()),
        ("orbit_period", s.orbit_period.is_some()),
        ("input", s.input.is_some()),
    ];
    let impulsive = s.input.as_deref() == Some("impulsive");
    let allowed: &[&str] = match s.model.as_str() {
        "discrete" => &["A", "B"],
        "double-integrator" => &["dt"],
        "hill" | "hill-in-plane" => &["orbit_period", "dt"],
        "continuous" if impulsive => &["Ac", "dt", "input"],
        "continuous" => &["Ac", "Bc", "dt", "input"],
        _ => &["A", "B", "Ac", "Bc", "dt", "orbit_period", "input"],
    };
    cx.only("system", &format!("model \"{}\"", s.model), &given, allowed)?;
    let (a, b) = match s.model.as_str() {
        "discrete" => (
            cx.full("system.A", cx.need("system.A", &s.a, "model \"discrete\" needs A and B")?)?,
            cx.full("system.B", cx.need("system.B", &s.b, "model \"discrete\" needs A and B")?)?,
        ),
        "double-integrator" => {
            let dt = *cx.need("system.dt", &s.dt, "model \"double-integrator\" needs dt")?;
            if !(dt.is_finite() && dt > 0.0) {
                return Err(cx.err("system.dt", "must be finite and > 0"));
            }
            double_integrator(dt)
        }
        "hill" | "hill-in-plane" => {
            let period = *cx.need("system.orbit_period", &s.orbit_period, "model \"hill\" needs orbit_period and dt")?;
            let dt = *cx.need("system.dt", &s.dt, "model \"hill\" needs orbit_period and dt")?;
            if s.model == "hill" {
                hill_impulsive(period, dt)
            } else {
                mpc::system::hill_in_plane_impulsive(period, dt)
            }
            .map_err(|e| cx.model("system", e))?
        }
        "continuous" => {
            let ac = cx.full("system.Ac", cx.need("system.Ac", &s.ac, "model \"continuous\" needs Ac, Bc and dt")?)?;
            let dt = *cx.need("system.dt", &s.dt, "model \"continuous\" needs dt")?;
            match s.input.as_deref().unwrap_or("zoh") {
                "zoh" => {
                    let bc = cx.full("system.Bc", cx.need("system.Bc", &s.bc, "model \"continuous\" with zoh input needs Bc")?)?;
                    discretize_zoh(&ac, &bc, dt).map_err(|e| cx.model("system", e))?
                }
                "impulsive" => discretize_impulsive(&ac, dt).map_err(|e| cx.model("system", e))?,
                other => return Err(cx.err("system.input", format!("unknown input `{other}`; expected \"zoh\" or \"impulsive\""))),
            }
        }
        other => return Err(cx.err("system.model", format!("unknown model `{other}`; expected \"discrete\", \"double-integrator\", \"hill\", \"hill-in-plane\" or \"continuous\""))),
    };
    let c = cx.full("system.C", &s.c)?;
    let d = cx.full("system.D", &s.d)?;
    LinearSystem::new(a, b, c, d).map_err(|e| cx.model("system", e))
}

/// The output constraints of `[constraints]` for `ny` outputs.
pub fn build_constraints(
    cx: &Ctx,
    c: &ConstraintSpec,
    ny: usize,
) -> Result<OutputConstraints, ScenarioError> {
    let given = [
        c.bound.is_some(),
        c.lower.is_some() || c.upper.is_some(),
        c.p.is_some() || c.q.is_some(),
    ];
    if given.iter().filter(|&&g| g).count() != 1 {
        return Err(cx.err(
            "constraints",
            "give exactly one of: bound (symmetric box), lower+upper (box), P+q (polytope)",
        ));
    }
    let len = |f: &str, v: &[f64]| {
        if v.len() != ny {
            Err(cx.err(
                f,
                format!("has {} entries, C has {ny} rows (outputs)", v.len()),
            ))
        } else {
            Ok(())
        }
    };
    let poly = if let Some(b) = &c.bound {
        len("constraints.bound", b)?;
        if let Some(i) = b.iter().position(|v| !(v.is_finite() && *v > 0.0)) {
            return Err(cx.err(
                "constraints.bound",
                format!("entry {i} must be finite and > 0"),
            ));
        }
        HPolytope::symmetric_box(&DVector::from_vec(b.clone()))
    } else if c.lower.is_some() || c.upper.is_some() {
        let lo = cx.need(
            "constraints.lower",
            &c.lower,
            "a box needs both lower and upper",
        )?;
        let hi = cx.need(
            "constraints.upper",
            &c.upper,
            "a box needs both lower and upper",
        )?;
        len("constraints.lower", lo)?;
        len("constraints.upper", hi)?;
        if let Some(i) =
            (0..ny).find(|&i| !(lo[i].is_finite() && hi[i].is_finite() && lo[i] < hi[i]))
        {
            return Err(cx.err(
                "constraints",
                format!(
                    "output {i}: need finite lower < upper, got [{}, {}]",
                    lo[i], hi[i]
                ),
            ));
        }
        HPolytope::from_box(
            &DVector::from_vec(lo.clone()),
            &DVector::from_vec(hi.clone()),
        )
    } else {
        Ok(cx.polytope(
            "constraints",
            &c.p,
            &c.q,
            ny,
            "the number of outputs (rows of C) is",
        )?)
    }
    .map_err(|e| cx.model("constraints", e))?;
    let mut socs = Vec::new();
    for (k, cone) in c.cone.iter().enumerate() {
        let field = format!("constraints.cone[{k}]");
        if cone.rows.is_empty() || cone.rows.iter().any(|&r| r >= ny) {
            return Err(cx.err(
                &field,
                format!(
                    "rows {:?} must be non-empty output indices below {ny}",
                    cone.rows
                ),
            ));
        }
        let mut sel = DMatrix::zeros(cone.rows.len(), ny);
        for (i, &r) in cone.rows.iter().enumerate() {
            sel[(i, r)] = 1.0;
        }
        socs.push(SocConstraint {
            selector: sel,
            radius: cone.radius,
        });
    }
    let oc = OutputConstraints {
        polytope: poly,
        socs,
    };
    oc.validate(ny).map_err(|e| cx.model("constraints", e))?;
    Ok(oc)
}

/// The disturbance set W of `[disturbance]` for the system `sys`.
pub fn build_disturbance(
    cx: &Ctx,
    d: &DisturbanceSpec,
    sys: &LinearSystem,
) -> Result<ConvexSet, ScenarioError> {
    let given = [
        ("E", d.e.is_some()),
        ("bound", d.bound.is_some()),
        ("radius", d.radius.is_some()),
        ("P", d.p.is_some()),
        ("q", d.q.is_some()),
    ];
    let allowed: &[&str] = match d.kind.as_str() {
        "box-image" => &["E", "bound"],
        "box" => &["bound"],
        "ball" => &["radius"],
        "polytope" => &["P", "q"],
        _ => &["E", "bound", "radius", "P", "q"],
    };
    cx.only(
        "disturbance",
        &format!("kind \"{}\"", d.kind),
        &given,
        allowed,
    )?;
    let nx = sys.nx();
    let positive = |f: &str, v: &[f64]| match v.iter().position(|x| !(x.is_finite() && *x >= 0.0)) {
        Some(i) => Err(cx.err(f, format!("entry {i} must be finite and >= 0"))),
        None => Ok(()),
    };
    let set = match d.kind.as_str() {
        "box-image" => {
            let e = match &d.e {
                Some(m) => cx.full("disturbance.E", m)?,
                None => sys.b.clone(),
            };
            if e.nrows() != nx {
                return Err(cx.err(
                    "disturbance.E",
                    format!("has {} rows, the system has {nx} states", e.nrows()),
                ));
            }
            let b = cx.need(
                "disturbance.bound",
                &d.bound,
                "W = {E z : |z_i| <= bound_i} needs bound",
            )?;
            if b.len() != e.ncols() {
                return Err(cx.err(
                    "disturbance.bound",
                    format!("has {} entries, E has {} columns", b.len(), e.ncols()),
                ));
            }
            positive("disturbance.bound", b)?;
            ConvexSet::image(e, ConvexSet::symmetric_box(DVector::from_vec(b.clone())))
                .map_err(|x| cx.model("disturbance", x))?
        }
        "box" => {
            let b = cx.need(
                "disturbance.bound",
                &d.bound,
                "a box needs bound (half-widths per state)",
            )?;
            if b.len() != nx {
                return Err(cx.err(
                    "disturbance.bound",
                    format!("has {} entries, the system has {nx} states", b.len()),
                ));
            }
            positive("disturbance.bound", b)?;
            ConvexSet::symmetric_box(DVector::from_vec(b.clone()))
        }
        "ball" => {
            let r = *cx.need("disturbance.radius", &d.radius, "a ball needs radius")?;
            if !(r.is_finite() && r >= 0.0) {
                return Err(cx.err("disturbance.radius", "must be finite and >= 0"));
            }
            ConvexSet::Ball {
                center: DVector::zeros(nx),
                radius: r,
            }
        }
        "polytope" => {
            let poly = cx.polytope("disturbance", &d.p, &d.q, nx, "the number of states is")?;
            // must be bounded and non-empty
            let set = ConvexSet::Polytope(poly);
            set.bounding_box()
                .map_err(|e| cx.err("disturbance", format!("W must be a bounded polytope: {e}")))?;
            set
        }
        other => {
            return Err(cx.err(
                "disturbance.kind",
                format!(
                "unknown set `{other}`; expected \"box-image\", \"box\", \"ball\" or \"polytope\""
            ),
            ))
        }
    };
    Ok(set)
}

/// The candidate policy of `[policy]` for `nx` states and `nu` inputs.
pub fn build_policy(
    cx: &Ctx,
    p: &PolicyFile,
    nx: usize,
    nu: usize,
) -> Result<PolicySpec, ScenarioError> {
    let given = [
        ("Q", p.q.is_some()),
        ("R", p.r.is_some()),
        ("steps", p.steps.is_some()),
        ("act_at", p.act_at.is_some()),
        ("K", p.k.is_some()),
    ];
    let allowed: &[&str] = match p.kind.as_str() {
        "nilpotent" => &[],
        "lqr" => &["Q", "R"],
        "finite-horizon-lqr" => &["steps", "Q", "R"],
        "nilpotent-steps" => &["steps", "act_at"],
        "gains" => &["K"],
        _ => &["Q", "R", "steps", "act_at", "K"],
    };
    cx.only("policy", &format!("kind \"{}\"", p.kind), &given, allowed)?;
    Ok(match p.kind.as_str() {
        "nilpotent" => PolicySpec::Nilpotent,
        "lqr" => PolicySpec::Lqr {
            q: cx.weight("policy.Q", cx.need("policy.Q", &p.q, "lqr needs Q and R")?, nx, true)?,
            r: cx.weight("policy.R", cx.need("policy.R", &p.r, "lqr needs Q and R")?, nu, true)?,
        },
        "finite-horizon-lqr" => PolicySpec::FiniteHorizonLqr {
            steps: *cx.need("policy.steps", &p.steps, "finite-horizon-lqr needs steps (M)")?,
            q: cx.weight("policy.Q", cx.need("policy.Q", &p.q, "finite-horizon-lqr needs Q and R")?, nx, true)?,
            r: cx.weight("policy.R", cx.need("policy.R", &p.r, "finite-horizon-lqr needs Q and R")?, nu, true)?,
        },
        "nilpotent-steps" => PolicySpec::NilpotentSteps {
            steps: *cx.need("policy.steps", &p.steps, "nilpotent-steps needs steps (M)")?,
            act_at: cx.need("policy.act_at", &p.act_at, "nilpotent-steps needs act_at (the control steps J)")?.clone(),
        },
        "gains" => {
            let ks = cx.need("policy.K", &p.k, "gains needs K (a list of gain matrices)")?;
            let mut out = Vec::new();
            for (j, k) in ks.iter().enumerate() {
                let m = cx.rows(&format!("policy.K[{j}]"), k)?;
                if m.shape() != (nu, nx) {
                    return Err(cx.err(&format!("policy.K[{j}]"), format!("has shape {}x{}, expected {nu}x{nx}", m.nrows(), m.ncols())));
                }
                out.push(m);
            }
            PolicySpec::Gains(out)
        }
        other => return Err(cx.err("policy.kind", format!("unknown policy `{other}`; expected \"nilpotent\", \"lqr\", \"finite-horizon-lqr\", \"nilpotent-steps\" or \"gains\""))),
    })
}

/// The terminal set of `[terminal]` for `nx` states and `nu` inputs.
pub fn build_terminal(
    cx: &Ctx,
    t: &TerminalFile,
    nx: usize,
    nu: usize,
) -> Result<TerminalSpec, ScenarioError> {
    let given = [
        ("period", t.period.is_some()),
        ("P", t.p.is_some()),
        ("q", t.q.is_some()),
        ("K", t.k.is_some()),
        ("max_iterations", t.max_iterations.is_some()),
    ];
    let allowed: &[&str] = match t.kind.as_str() {
        "origin" => &[],
        "passive-aperture" => &["period"],
        "polytope" => &["P", "q", "K"],
        "mrci" => &["max_iterations"],
        "mroa" => &["K", "max_iterations"],
        _ => &["period", "P", "q", "K", "max_iterations"],
    };
    let max_iterations = t.max_iterations.unwrap_or(200);
    if max_iterations == 0 {
        return Err(cx.err("terminal.max_iterations", "must be >= 1"));
    }
    let gain = |cx: &Ctx| -> Result<Option<DMatrix<f64>>, ScenarioError> {
        match &t.k {
            Some(k) => {
                let m = cx.rows("terminal.K", k)?;
                if m.shape() != (nu, nx) {
                    return Err(cx.err(
                        "terminal.K",
                        format!("has shape {}x{}, expected {nu}x{nx}", m.nrows(), m.ncols()),
                    ));
                }
                Ok(Some(m))
            }
            None => Ok(None),
        }
    };
    cx.only("terminal", &format!("kind \"{}\"", t.kind), &given, allowed)?;
    Ok(match t.kind.as_str() {
        "origin" => TerminalSpec::Origin,
        "passive-aperture" => TerminalSpec::PassiveAperture { period: *cx.need("terminal.period", &t.period, "passive-aperture needs period (N_R steps)")? },
        "polytope" => {
            let set = cx.polytope("terminal", &t.p, &t.q, nx, "the number of states is")?;
            TerminalSpec::Polytope { set, gain: gain(cx)? }
        }
        "mrci" => TerminalSpec::Mrci { max_iterations },
        "mroa" => TerminalSpec::Mroa { gain: gain(cx)?, max_iterations },
        other => return Err(cx.err("terminal.kind", format!("unknown terminal set `{other}`; expected \"origin\", \"passive-aperture\", \"polytope\", \"mrci\" or \"mroa\""))),
    })
}

/// `ẋ = [[0, 1], [0, 0]] x + [0, 1]ᵀ u`, whose ZOH sampling at dt is [`mpc::system::double_integrator`].
pub(crate) fn double_integrator_continuous() -> (DMatrix<f64>, DMatrix<f64>) {
    (
        DMatrix::from_row_slice(2, 2, &[0.0, 1.0, 0.0, 0.0]),
        DMatrix::from_row_slice(2, 1, &[0.0, 1.0]),
    )
}

/// The continuous-time model a `[system]` states (`double-integrator`, or `continuous`
/// with a ZOH input), for late commands and delays; `None` when it states none.
pub fn continuous_model(
    cx: &Ctx,
    s: &SystemSpec,
) -> Result<Option<mpc::system::ContinuousModel>, ScenarioError> {
    Ok(match (s.model.as_str(), s.input.as_deref()) {
        ("double-integrator", _) => {
            let (ac, bc) = double_integrator_continuous();
            s.dt.map(|dt| mpc::system::ContinuousModel { ac, bc, dt })
        }
        ("continuous", None | Some("zoh")) => match (&s.ac, &s.bc, s.dt) {
            (Some(a), Some(b), Some(dt)) => Some(mpc::system::ContinuousModel {
                ac: cx.full("system.Ac", a)?,
                bc: cx.full("system.Bc", b)?,
                dt,
            }),
            _ => None,
        },
        _ => None,
    })
}
