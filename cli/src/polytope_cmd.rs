//! `dmpc polytope OP --json-in FILE`: a polytope calculator on sets given in JSON.
//!
//! A set is `{"P": [[…]], "q": […]}` (optionally `"E"`, `"f"` for equalities), a box
//! `{"box": {"lower": […], "upper": […]}}` or `{"box": [h₁, …]}` (symmetric), or a linear
//! image `{"image": {"map": [[…]], "set": SET}}`. The input object holds the operands
//! the operation needs: `a`, `b` (sets), `map` (matrix), `keep` (coordinates), `point`,
//! and for `mrci`/`mroa` the system `A`, `B`, `C`, `D`, the output set `Y`, the
//! disturbance set `W`, `K` (mroa) and `max_iterations` (default 200).

use crate::sets_report::set_json;
use mpc::invariant::{mrci, mroa};
use mpc::sets::{ConvexSet, HPolytope};
use nalgebra::{DMatrix, DVector};
use serde_json::{json, Value};
use std::path::PathBuf;

#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum Op {
    /// a ∼ b (Pontryagin difference).
    Pdiff,
    /// a ⊕ b (Minkowski sum).
    Minkowski,
    /// map · a.
    Map,
    /// a projected onto the coordinates `keep`.
    Project,
    /// a ∩ b.
    Intersect,
    /// b ⊆ a (or point ∈ a).
    Contains,
    /// a without redundant rows.
    Minimal,
    /// Volume (area in 2-D) of a.
    Volume,
    /// Maximal robust control invariant set of (A, B) in C x + D u ∈ Y under W.
    Mrci,
    /// Maximal robust output admissible set of u = K x in (C + D K) x ∈ Y under W.
    Mroa,
}

#[derive(clap::Args)]
pub struct PolytopeArgs {
    #[arg(value_enum)]
    pub op: Op,
    /// Input JSON file (`-` for standard input).
    #[arg(long)]
    pub json_in: PathBuf,
}

fn matrix(v: &Value, what: &str) -> Result<DMatrix<f64>, String> {
    let rows = v
        .as_array()
        .ok_or(format!("{what}: expected a matrix (list of rows)"))?;
    let rows: Vec<Vec<f64>> = rows
        .iter()
        .map(|r| {
            r.as_array()
                .ok_or(format!("{what}: every row must be a list"))?
                .iter()
                .map(|x| x.as_f64().ok_or(format!("{what}: entries must be numbers")))
                .collect()
        })
        .collect::<Result<_, String>>()?;
    mpc::linalg::from_rows(&rows).ok_or(format!("{what}: empty or ragged matrix"))
}

fn vector(v: &Value, what: &str) -> Result<DVector<f64>, String> {
    let xs: Vec<f64> = v
        .as_array()
        .ok_or(format!("{what}: expected a list of numbers"))?
        .iter()
        .map(|x| x.as_f64().ok_or(format!("{what}: entries must be numbers")))
        .collect::<Result<_, String>>()?;
    Ok(DVector::from_vec(xs))
}

/// Refuses keys of object `v` other than `allowed` (as the TOML scenarios do: a typo
/// must not be ignored).
fn known_keys(v: &Value, allowed: &[&str], what: &str) -> Result<(), String> {
    if let Some(map) = v.as_object() {
        if let Some(k) = map.keys().find(|k| !allowed.contains(&k.as_str())) {
            return Err(format!(
                "{what}: unknown field `{k}` (expected {})",
                allowed.join(", ")
            ));
        }
    }
    Ok(())
}

fn set(v: &Value, what: &str) -> Result<ConvexSet, String> {
    let s = set_unchecked(v, what)?;
    if s.dim() == 0 {
        return Err(format!("{what}: a set needs at least one dimension"));
    }
    s.validate().map_err(|e| format!("{what}: {e}"))?;
    Ok(s)
}

fn set_unchecked(v: &Value, what: &str) -> Result<ConvexSet, String> {
    if let Some(b) = v.get("box") {
        known_keys(v, &["box"], what)?;
        return match b {
            Value::Array(_) => {
                let h = vector(b, &format!("{what}.box"))?;
                if let Some(x) = h.iter().find(|x| !(**x >= 0.0 && x.is_finite())) {
                    return Err(format!(
                        "{what}.box: half-widths must be finite and >= 0, got {x}"
                    ));
                }
                Ok(ConvexSet::symmetric_box(h))
            }
            _ => {
                known_keys(b, &["lower", "upper"], &format!("{what}.box"))?;
                Ok(ConvexSet::Box {
                    lower: vector(&b["lower"], &format!("{what}.box.lower"))?,
                    upper: vector(&b["upper"], &format!("{what}.box.upper"))?,
                })
            }
        };
    }
    if let Some(im) = v.get("image") {
        known_keys(v, &["image"], what)?;
        known_keys(im, &["map", "set"], &format!("{what}.image"))?;
        let m = matrix(&im["map"], &format!("{what}.image.map"))?;
        let s = set(&im["set"], &format!("{what}.image.set"))?;
        return ConvexSet::image(m, s).map_err(|e| format!("{what}: {e}"));
    }
    if v.get("P").is_some() {
        known_keys(v, &["P", "q", "E", "f"], what)?;
        let p = matrix(&v["P"], &format!("{what}.P"))?;
        let q = vector(&v["q"], &format!("{what}.q"))?;
        let poly = match (v.get("E"), v.get("f")) {
            (Some(e), Some(f)) => HPolytope::with_equalities(
                p,
                q,
                matrix(e, &format!("{what}.E"))?,
                vector(f, &format!("{what}.f"))?,
            ),
            _ => HPolytope::new(p, q),
        }
        .map_err(|e| format!("{what}: {e}"))?;
        return Ok(ConvexSet::Polytope(poly));
    }
    Err(format!(
        "{what}: expected {{\"P\", \"q\"}}, {{\"box\": …}} or {{\"image\": …}}"
    ))
}

fn poly(v: &Value, what: &str) -> Result<HPolytope, String> {
    if v.is_null() {
        return Err(format!("`{what}` is missing"));
    }
    set(v, what)?
        .to_polytope()
        .map_err(|e| format!("{what}: {e}"))
}

pub fn run(a: &PolytopeArgs) -> Result<(), String> {
    let text = if a.json_in.as_os_str() == "-" {
        let mut s = String::new();
        std::io::Read::read_to_string(&mut std::io::stdin(), &mut s)
            .map_err(|e| format!("stdin: {e}"))?;
        s
    } else {
        std::fs::read_to_string(&a.json_in)
            .map_err(|e| format!("{}: cannot read: {e}", a.json_in.display()))?
    };
    let input: Value =
        serde_json::from_str(&text).map_err(|e| format!("{}: {e}", a.json_in.display()))?;
    let out = eval(a.op, &input).map_err(|e| format!("{}: {e}", a.json_in.display()))?;
    println!("{}", serde_json::to_string_pretty(&out).expect("json"));
    Ok(())
}

/// The top-level fields of the input (one file may serve several operations, so a
/// field of another operation is not an error; a name that no operation reads is).
const FIELDS: &[&str] = &[
    "a",
    "b",
    "map",
    "keep",
    "point",
    "A",
    "B",
    "C",
    "D",
    "K",
    "Y",
    "W",
    "max_iterations",
];

fn eval(op: Op, v: &Value) -> Result<Value, String> {
    if !v.is_object() {
        return Err("expected a JSON object".into());
    }
    known_keys(v, FIELDS, "input")?;
    let m = |e: mpc::MpcError| e.to_string();
    Ok(match op {
        Op::Pdiff => {
            let b = set(&v["b"], "b")?;
            set_json(
                &poly(&v["a"], "a")?
                    .pontryagin_difference(&b)
                    .map_err(m)?
                    .remove_redundant()
                    .map_err(m)?,
            )
        }
        Op::Minkowski => set_json(
            &poly(&v["a"], "a")?
                .minkowski_sum(&poly(&v["b"], "b")?)
                .map_err(m)?,
        ),
        Op::Map => set_json(
            &poly(&v["a"], "a")?
                .image(&matrix(&v["map"], "map")?)
                .map_err(m)?,
        ),
        Op::Project => {
            let keep: Vec<usize> = v["keep"]
                .as_array()
                .ok_or("`keep`: expected a list of coordinates")?
                .iter()
                .map(|k| {
                    k.as_u64()
                        .map(|k| k as usize)
                        .ok_or("`keep`: coordinates are whole numbers")
                })
                .collect::<Result<_, _>>()?;
            set_json(&poly(&v["a"], "a")?.project(&keep).map_err(m)?)
        }
        Op::Intersect => set_json(
            &poly(&v["a"], "a")?
                .intersect(&poly(&v["b"], "b")?)
                .map_err(m)?
                .remove_redundant()
                .map_err(m)?,
        ),
        Op::Contains => {
            let a = poly(&v["a"], "a")?;
            if let Some(p) = v.get("point") {
                let x = vector(p, "point")?;
                if x.len() != a.dim() {
                    return Err(format!(
                        "point: {} coordinates for a set of dimension {}",
                        x.len(),
                        a.dim()
                    ));
                }
                json!({"value": a.contains(&x, 1e-9)})
            } else {
                json!({"value": a.contains_polytope(&poly(&v["b"], "b")?, 1e-9).map_err(m)?})
            }
        }
        Op::Minimal => set_json(&poly(&v["a"], "a")?.remove_redundant().map_err(m)?),
        Op::Volume => json!({"value": poly(&v["a"], "a")?.volume().map_err(m)?}),
        Op::Mrci | Op::Mroa => {
            let (a, b) = (matrix(&v["A"], "A")?, matrix(&v["B"], "B")?);
            let (c, d) = (matrix(&v["C"], "C")?, matrix(&v["D"], "D")?);
            let y = poly(&v["Y"], "Y")?;
            let w = set(&v["W"], "W")?;
            let cap = v["max_iterations"].as_u64().unwrap_or(200) as usize;
            let r = match op {
                Op::Mrci => mrci(&a, &b, &c, &d, &y, &w, cap),
                _ => mroa(&a, &b, &c, &d, &matrix(&v["K"], "K")?, &y, &w, cap),
            }
            .map_err(m)?;
            let mut out = set_json(&r.set);
            out["iterations"] = json!(r.iterations);
            out
        }
    })
}
