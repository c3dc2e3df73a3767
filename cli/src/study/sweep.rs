//! The sweep language of `dmpc study` (`variable=lo:hi:count`) and what setting one
//! variable does to a prediction spec.

use crate::scenario::ScenarioError;
use mpc::performance::PredictionSpec;
use std::path::Path;

/// A swept variable.
#[derive(Debug, Clone, PartialEq)]
pub(super) enum Var {
    Wa,
    Wp,
    Horizon,
    /// Symmetric bound of one output row.
    Bound(usize),
    /// Diagonal entry of the estimation error map M.
    M(usize),
}

#[derive(Debug, Clone)]
pub(super) struct Sweep {
    pub(super) name: String,
    pub(super) var: Var,
    pub(super) values: Vec<f64>,
}

impl Sweep {
    /// What the swept variable is, for an axis: the name a user types and its meaning.
    pub(super) fn axis(&self) -> String {
        let meaning = match self.var {
            Var::Wa => "actual disturbance level W_a".to_string(),
            Var::Wp => "design disturbance level W_p".to_string(),
            Var::Horizon => return "horizon N".into(),
            Var::Bound(i) => format!("bound on output y[{i}]"),
            Var::M(i) => format!("estimation error map M[{i}][{i}]"),
        };
        format!("{}: {meaning}", self.name)
    }
}

pub(super) fn parse_sweep(s: &str, file: &Path) -> Result<Sweep, ScenarioError> {
    let bad = |reason: String| ScenarioError::Field {
        file: file.to_path_buf(),
        field: format!("sweep `{s}`"),
        reason,
    };
    let (name, range) = s
        .split_once('=')
        .ok_or_else(|| bad("expected variable=lo:hi:count".into()))?;
    let var = match name {
        "wa" => Var::Wa,
        "wp" => Var::Wp,
        "horizon" => Var::Horizon,
        _ => match name.split_once('.') {
            Some(("bound", i)) => Var::Bound(
                i.parse()
                    .map_err(|_| bad(format!("bad output row `{i}`")))?,
            ),
            Some(("m", i)) => Var::M(
                i.parse()
                    .map_err(|_| bad(format!("bad state index `{i}`")))?,
            ),
            _ => {
                return Err(bad(format!(
                    "unknown variable `{name}`; expected wa, wp, horizon, bound.<row> or m.<state>"
                )))
            }
        },
    };
    let parts: Vec<&str> = range.split(':').collect();
    let [lo, hi, n] = parts[..] else {
        return Err(bad("expected lo:hi:count".into()));
    };
    let (lo, hi): (f64, f64) = (
        lo.parse()
            .map_err(|_| bad(format!("bad lower value `{lo}`")))?,
        hi.parse()
            .map_err(|_| bad(format!("bad upper value `{hi}`")))?,
    );
    let n: usize = n.parse().map_err(|_| bad(format!("bad count `{n}`")))?;
    if !(lo.is_finite() && hi.is_finite()) || hi < lo || n == 0 || (n == 1 && hi != lo) {
        return Err(bad(
            "need finite lo <= hi and count >= 1 (count 1 only when lo = hi)".into(),
        ));
    }
    let values = (0..n)
        .map(|i| {
            if n == 1 {
                lo
            } else {
                lo + (hi - lo) * i as f64 / (n - 1) as f64
            }
        })
        .collect::<Vec<_>>();
    if var == Var::Horizon && values.iter().any(|v| v.fract() != 0.0 || *v < 1.0) {
        return Err(bad("horizon values must be whole numbers >= 1".into()));
    }
    Ok(Sweep {
        name: name.to_string(),
        var,
        values,
    })
}

/// The spec with one variable set (wa/wp are not part of the spec).
pub(super) fn apply(spec: &mut PredictionSpec, var: &Var, v: f64) -> Result<(), String> {
    match var {
        Var::Wa | Var::Wp => {}
        Var::Horizon => spec.horizon = v as usize,
        Var::Bound(i) => {
            let p = &spec.constraints.p;
            if *i >= p.ncols() {
                return Err(format!("bound.{i}: the output has {} rows", p.ncols()));
            }
            let mut hit = false;
            for r in 0..p.nrows() {
                let only_i = (0..p.ncols()).all(|c| c == *i || p[(r, c)] == 0.0);
                if only_i && p[(r, *i)] != 0.0 {
                    spec.constraints.q[r] = v * p[(r, *i)].abs();
                    hit = true;
                }
            }
            if !hit {
                return Err(format!(
                    "bound.{i}: no constraint row bounds output {i} alone"
                ));
            }
        }
        Var::M(i) => {
            let m = spec
                .estimation
                .as_mut()
                .ok_or("m.<i> needs an estimation error map predict.M".to_string())?;
            if *i >= m.nrows().min(m.ncols()) {
                return Err(format!("m.{i}: M is {}×{}", m.nrows(), m.ncols()));
            }
            m[(*i, *i)] = v;
        }
    }
    Ok(())
}
