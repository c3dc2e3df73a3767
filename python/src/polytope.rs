//! `dmpc.Polytope`: the library's H-polytope `{x : P x ≤ q, E x = f}` and its exact
//! operations (Section 2.5.3's set calculus), and the invariant sets `mrci`/`mroa`.

use crate::arrays::{array1, array2, matrix, vec_rows, vector};
use crate::errors::mpc_error;
use mpc::invariant;
use mpc::sets::{ConvexSet, HPolytope};
use nalgebra::DMatrix;
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;

/// Membership and containment tolerance of `contains` (the CLI's `dmpc polytope
/// contains` uses the same).
pub const CONTAINS_TOL: f64 = 1e-9;

/// A convex polytope `{x : P x <= q, E x = f}` in H-representation.
///
/// `Polytope(P, q)` or `Polytope(P, q, E, f)`; `Polytope.box(upper, lower=None)` for
/// boxes (symmetric when `lower` is omitted). Operators: `a - b` is the Pontryagin
/// difference, `a + b` the Minkowski sum, `a & b` the intersection and `M @ a` the
/// image under a matrix. Operations are exact (LPs and Fourier–Motzkin elimination).
#[pyclass(module = "dmpc", frozen, skip_from_py_object)]
#[derive(Clone)]
pub struct Polytope {
    pub inner: HPolytope,
}

impl Polytope {
    pub fn wrap(inner: HPolytope) -> Self {
        Polytope { inner }
    }
}

fn same_dim(a: &HPolytope, b: &HPolytope, op: &str) -> PyResult<()> {
    if a.dim() != b.dim() {
        return Err(mpc_error(mpc::MpcError::Dimension {
            what: format!("the operands of {op}"),
            expected: format!("dimension {}", a.dim()),
            found: format!("dimension {}", b.dim()),
        }));
    }
    Ok(())
}

#[pymethods]
impl Polytope {
    #[new]
    #[pyo3(signature = (P, q, E = None, f = None))]
    #[allow(non_snake_case)]
    fn py_new(
        P: &Bound<'_, PyAny>,
        q: &Bound<'_, PyAny>,
        E: Option<&Bound<'_, PyAny>>,
        f: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let p = matrix(P, "P", None, None)?;
        let q = vector(q, "q", Some(p.nrows()))?;
        let inner = match (E, f) {
            (None, None) => HPolytope::new(p, q),
            (Some(e), Some(f)) => {
                let e = matrix(e, "E", None, Some(p.ncols()))?;
                let f = vector(f, "f", Some(e.nrows()))?;
                HPolytope::with_equalities(p, q, e, f)
            }
            _ => {
                return Err(PyTypeError::new_err(
                    "Polytope: give both E and f for equalities, or neither",
                ))
            }
        }
        .map_err(mpc_error)?;
        Ok(Polytope { inner })
    }

    /// The box `lower <= x <= upper` (`lower = -upper` when omitted).
    #[staticmethod]
    #[pyo3(name = "box", signature = (upper, lower = None))]
    fn from_box(upper: &Bound<'_, PyAny>, lower: Option<&Bound<'_, PyAny>>) -> PyResult<Self> {
        let hi = vector(upper, "upper", None)?;
        if hi.is_empty() {
            return Err(PyValueError::new_err(
                "Polytope.box: a set needs at least one dimension",
            ));
        }
        let lo = match lower {
            None => {
                if let Some(i) = hi.iter().position(|h| *h < 0.0) {
                    return Err(PyValueError::new_err(format!(
                        "Polytope.box: half-widths must be >= 0, entry {i} is {}",
                        hi[i]
                    )));
                }
                -&hi
            }
            Some(l) => vector(l, "lower", Some(hi.len()))?,
        };
        if let Some(i) = (0..hi.len()).find(|&i| lo[i] > hi[i]) {
            return Err(PyValueError::new_err(format!(
                "Polytope.box: lower[{i}] = {} is above upper[{i}] = {}",
                lo[i], hi[i]
            )));
        }
        let inner = HPolytope::from_box(&lo, &hi).map_err(mpc_error)?;
        Ok(Polytope { inner })
    }

    /// Inequality rows P.
    #[getter(P)]
    fn p<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        array2(py, &self.inner.p)
    }

    /// Inequality offsets q.
    #[getter]
    fn q<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        array1(py, &self.inner.q)
    }

    /// Equality rows E (shape (0, n) when there are none).
    #[getter(E)]
    fn e<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        array2(py, &self.inner.e)
    }

    /// Equality offsets f.
    #[getter]
    fn f<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        array1(py, &self.inner.f)
    }

    /// Dimension n of the space.
    #[getter]
    fn dim(&self) -> usize {
        self.inner.dim()
    }

    /// Pontryagin difference `self ∼ other = {x : x + w ∈ self for all w ∈ other}`
    /// (eq. 2.10), without redundant rows.
    fn pdiff(&self, py: Python<'_>, other: &Polytope) -> PyResult<Polytope> {
        same_dim(&self.inner, &other.inner, "pdiff")?;
        let (a, b) = (&self.inner, ConvexSet::Polytope(other.inner.clone()));
        py.detach(|| a.pontryagin_difference(&b)?.remove_redundant())
            .map(Polytope::wrap)
            .map_err(mpc_error)
    }

    /// Minkowski sum `self ⊕ other` (by projection of the lifted set).
    fn minkowski(&self, py: Python<'_>, other: &Polytope) -> PyResult<Polytope> {
        same_dim(&self.inner, &other.inner, "minkowski")?;
        let (a, b) = (&self.inner, &other.inner);
        py.detach(|| a.minkowski_sum(b))
            .map(Polytope::wrap)
            .map_err(mpc_error)
    }

    /// Intersection `self ∩ other`, without redundant rows.
    fn intersect(&self, other: &Polytope) -> PyResult<Polytope> {
        same_dim(&self.inner, &other.inner, "intersect")?;
        self.inner
            .intersect(&other.inner)
            .and_then(|s| s.remove_redundant())
            .map(Polytope::wrap)
            .map_err(mpc_error)
    }

    /// The image `{M x : x ∈ self}` under a matrix with `dim` columns.
    #[allow(non_snake_case)]
    fn image(&self, py: Python<'_>, M: &Bound<'_, PyAny>) -> PyResult<Polytope> {
        let m = matrix(M, "M", None, Some(self.inner.dim()))?;
        let a = &self.inner;
        py.detach(|| a.image(&m))
            .map(Polytope::wrap)
            .map_err(mpc_error)
    }

    /// The projection onto the coordinates `keep` (Fourier–Motzkin elimination of the
    /// others, Section 2.5.3).
    fn project(&self, py: Python<'_>, keep: Vec<usize>) -> PyResult<Polytope> {
        let a = &self.inner;
        py.detach(|| a.project(&keep))
            .map(Polytope::wrap)
            .map_err(mpc_error)
    }

    /// The same set without redundant rows.
    fn minimal(&self) -> PyResult<Polytope> {
        self.inner
            .remove_redundant()
            .map(Polytope::wrap)
            .map_err(mpc_error)
    }

    /// Whether a point (a vector of `dim` entries) or a whole polytope lies in the set,
    /// to `tol`.
    #[pyo3(signature = (other, tol = CONTAINS_TOL))]
    fn contains(&self, other: &Bound<'_, PyAny>, tol: f64) -> PyResult<bool> {
        if let Ok(p) = other.cast::<Polytope>() {
            let p = p.get();
            same_dim(&self.inner, &p.inner, "contains")?;
            return self
                .inner
                .contains_polytope(&p.inner, tol)
                .map_err(mpc_error);
        }
        let x = vector(other, "point", Some(self.inner.dim()))?;
        Ok(self.inner.contains(&x, tol))
    }

    /// Volume (length in 1-D, area in 2-D), exact; see the library for the dimension
    /// limit.
    fn volume(&self, py: Python<'_>) -> PyResult<f64> {
        let a = &self.inner;
        py.detach(|| a.volume()).map_err(mpc_error)
    }

    /// The vertices as the rows of an array (counter-clockwise in 2-D); shape (0, n)
    /// for an empty set.
    fn vertices<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let a = &self.inner;
        let v = py.detach(|| a.vertices()).map_err(mpc_error)?;
        vec_rows(py, &v, self.inner.dim())
    }

    /// Whether the set is empty (one LP).
    fn is_empty(&self) -> PyResult<bool> {
        self.inner.is_empty().map_err(mpc_error)
    }

    /// Whether the set is bounded.
    fn is_bounded(&self) -> PyResult<bool> {
        self.inner.is_bounded().map_err(mpc_error)
    }

    /// The Chebyshev centre and radius `(c, r)` of the largest inscribed ball, or
    /// `None` for an empty set.
    fn chebyshev_center<'py>(&self, py: Python<'py>) -> PyResult<Option<(Bound<'py, PyAny>, f64)>> {
        match self.inner.chebyshev_center().map_err(mpc_error)? {
            Some((c, r)) => Ok(Some((array1(py, &c)?, r))),
            None => Ok(None),
        }
    }

    /// The support function `max {c·x : x ∈ self}`.
    fn support(&self, c: &Bound<'_, PyAny>) -> PyResult<f64> {
        let c = vector(c, "c", Some(self.inner.dim()))?;
        self.inner.support(&c).map_err(mpc_error)
    }

    fn __sub__(&self, py: Python<'_>, other: &Polytope) -> PyResult<Polytope> {
        self.pdiff(py, other)
    }

    fn __add__(&self, py: Python<'_>, other: &Polytope) -> PyResult<Polytope> {
        self.minkowski(py, other)
    }

    fn __and__(&self, other: &Polytope) -> PyResult<Polytope> {
        self.intersect(other)
    }

    #[allow(non_snake_case)]
    fn __rmatmul__(&self, py: Python<'_>, M: &Bound<'_, PyAny>) -> PyResult<Polytope> {
        self.image(py, M)
    }

    fn __contains__(&self, x: &Bound<'_, PyAny>) -> PyResult<bool> {
        self.contains(x, CONTAINS_TOL)
    }

    /// None, so that NumPy defers `M @ polytope` to `Polytope.__rmatmul__`.
    #[classattr]
    fn __array_ufunc__(py: Python<'_>) -> Py<PyAny> {
        py.None()
    }

    fn __repr__(&self) -> String {
        format!(
            "Polytope(dim={}, inequalities={}, equalities={})",
            self.inner.dim(),
            self.inner.num_inequalities(),
            self.inner.e.nrows()
        )
    }
}

/// The checked matrices of a system `(A, B, C, D)`.
fn system(
    a: &Bound<'_, PyAny>,
    b: &Bound<'_, PyAny>,
    c: &Bound<'_, PyAny>,
    d: &Bound<'_, PyAny>,
) -> PyResult<[DMatrix<f64>; 4]> {
    let a = matrix(a, "A", None, None)?;
    let nx = a.nrows();
    if a.ncols() != nx {
        return Err(mpc_error(mpc::MpcError::Dimension {
            what: "A".into(),
            expected: "a square matrix".into(),
            found: format!("shape ({nx}, {})", a.ncols()),
        }));
    }
    let b = matrix(b, "B", Some(nx), None)?;
    let c = matrix(c, "C", None, Some(nx))?;
    let d = matrix(d, "D", Some(c.nrows()), Some(b.ncols()))?;
    Ok([a, b, c, d])
}

/// Maximal robust control invariant set C∞ of `x+ = A x + B u + w`, `C x + D u ∈ Y`,
/// `w ∈ W` (Remark 2.2). Returns `(set, iterations)`.
#[pyfunction]
#[pyo3(signature = (A, B, C, D, Y, W, max_iterations = 200))]
#[allow(non_snake_case, clippy::too_many_arguments)]
pub fn mrci(
    py: Python<'_>,
    A: &Bound<'_, PyAny>,
    B: &Bound<'_, PyAny>,
    C: &Bound<'_, PyAny>,
    D: &Bound<'_, PyAny>,
    Y: &Polytope,
    W: &Polytope,
    max_iterations: usize,
) -> PyResult<(Polytope, usize)> {
    let [a, b, c, d] = system(A, B, C, D)?;
    let (y, w) = (&Y.inner, ConvexSet::Polytope(W.inner.clone()));
    let r = py
        .detach(|| invariant::mrci(&a, &b, &c, &d, y, &w, max_iterations))
        .map_err(mpc_error)?;
    Ok((Polytope::wrap(r.set), r.iterations))
}

/// Maximal robust output admissible set of `u = K x`: `(C + D K) x ∈ Y` for every
/// disturbance sequence in W (Section 2.5.3). Returns `(set, iterations)`.
#[pyfunction]
#[pyo3(signature = (A, B, C, D, K, Y, W, max_iterations = 200))]
#[allow(non_snake_case, clippy::too_many_arguments)]
pub fn mroa(
    py: Python<'_>,
    A: &Bound<'_, PyAny>,
    B: &Bound<'_, PyAny>,
    C: &Bound<'_, PyAny>,
    D: &Bound<'_, PyAny>,
    K: &Bound<'_, PyAny>,
    Y: &Polytope,
    W: &Polytope,
    max_iterations: usize,
) -> PyResult<(Polytope, usize)> {
    let [a, b, c, d] = system(A, B, C, D)?;
    let k = matrix(K, "K", Some(b.ncols()), Some(a.nrows()))?;
    let (y, w) = (&Y.inner, ConvexSet::Polytope(W.inner.clone()));
    let r = py
        .detach(|| invariant::mroa(&a, &b, &c, &d, &k, y, &w, max_iterations))
        .map_err(mpc_error)?;
    Ok((Polytope::wrap(r.set), r.iterations))
}
