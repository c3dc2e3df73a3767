//! NumPy arrays in and out, through NumPy's own Python API (no rust-numpy: its ndarray
//! dependency changes the features of crates `mpc` builds on, so the wheel would compile
//! nalgebra, clarabel, `mpc` and `dmpc-scenario` a second time; see ARCHITECTURE.md).
//!
//! In: anything `numpy.ascontiguousarray(x, dtype=float64)` accepts (arrays of any
//! dtype and layout, lists, tuples), read as its bytes and checked for shape and finite
//! entries, with `ValueError`s in the library's words naming the argument.
//! Out: new, writable, C-contiguous float64 arrays (`numpy.frombuffer` over a
//! `bytearray` the values are copied into).

use crate::errors::mpc_error;
use nalgebra::{DMatrix, DVector};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyByteArray, PyBytes, PyDict, PyTuple};

const F64: usize = std::mem::size_of::<f64>();

/// An argument as `(shape, values in C order)`.
fn read(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<(Vec<usize>, Vec<f64>)> {
    let py = obj.py();
    let np = py.import("numpy")?;
    let kw = PyDict::new(py);
    kw.set_item("dtype", np.getattr("float64")?)?;
    let arr = np
        .call_method("ascontiguousarray", (obj,), Some(&kw))
        .map_err(|e| PyValueError::new_err(format!("{what}: not an array of numbers ({e})")))?;
    let shape: Vec<usize> = arr.getattr("shape")?.extract()?;
    let bytes = arr.call_method0("tobytes")?;
    let bytes = bytes.cast::<PyBytes>()?.as_bytes();
    let values = bytes
        .chunks_exact(F64)
        .map(|c| f64::from_ne_bytes(c.try_into().expect("8 bytes")))
        .collect();
    Ok((shape, values))
}

fn shape_text(shape: &[usize]) -> String {
    match shape {
        [n] => format!("({n},)"),
        _ => format!(
            "({})",
            shape
                .iter()
                .map(|d| d.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
}

fn check_finite(values: &[f64], what: &str) -> PyResult<()> {
    match values.iter().position(|v| !v.is_finite()) {
        Some(i) => Err(PyValueError::new_err(format!(
            "{what}: entries must be finite numbers, entry {i} is {}",
            values[i]
        ))),
        None => Ok(()),
    }
}

/// The library's dimension error for `what`.
fn dimension(what: &str, expected: String, found: &[usize]) -> PyErr {
    mpc_error(mpc::MpcError::Dimension {
        what: what.into(),
        expected,
        found: format!("shape {}", shape_text(found)),
    })
}

/// A vector argument (1-D, or a row or column); `len` checks its length.
pub fn vector(obj: &Bound<'_, PyAny>, what: &str, len: Option<usize>) -> PyResult<DVector<f64>> {
    let (shape, data) = read(obj, what)?;
    let ok = match shape.as_slice() {
        [_] => true,
        [r, c] => *r == 1 || *c == 1,
        _ => false,
    };
    if !ok || len.is_some_and(|l| l != data.len()) {
        let expected = match len {
            Some(l) => format!("a vector of {l} entries"),
            None => "a vector".into(),
        };
        return Err(dimension(what, expected, &shape));
    }
    check_finite(&data, what)?;
    Ok(DVector::from_vec(data))
}

/// A matrix argument; `rows`/`cols` check its shape. A 1-D array is one row.
pub fn matrix(
    obj: &Bound<'_, PyAny>,
    what: &str,
    rows: Option<usize>,
    cols: Option<usize>,
) -> PyResult<DMatrix<f64>> {
    let (shape, data) = read(obj, what)?;
    let (r, c) = match shape.as_slice() {
        [r, c] => (*r, *c),
        [c] => (1, *c),
        _ => return Err(dimension(what, "a matrix (2-D array)".into(), &shape)),
    };
    if rows.is_some_and(|x| x != r) || cols.is_some_and(|x| x != c) || r == 0 || c == 0 {
        let d = |x: Option<usize>| x.map_or("any".to_string(), |v| v.to_string());
        return Err(dimension(
            what,
            format!("a non-empty matrix of shape ({}, {})", d(rows), d(cols)),
            &shape,
        ));
    }
    check_finite(&data, what)?;
    Ok(DMatrix::from_row_slice(r, c, &data))
}

/// A new float64 array of `shape` holding `values` in C order.
fn new_array<'py>(
    py: Python<'py>,
    shape: &[usize],
    values: impl Iterator<Item = f64>,
) -> PyResult<Bound<'py, PyAny>> {
    let mut bytes: Vec<u8> = Vec::with_capacity(shape.iter().product::<usize>() * F64);
    for v in values {
        bytes.extend_from_slice(&v.to_ne_bytes());
    }
    let np = py.import("numpy")?;
    let buffer = PyByteArray::new(py, &bytes);
    let flat = np.call_method1("frombuffer", (buffer, np.getattr("float64")?))?;
    flat.call_method1("reshape", (PyTuple::new(py, shape)?,))
}

/// A vector as a new 1-D array.
pub fn array1<'py>(py: Python<'py>, v: &DVector<f64>) -> PyResult<Bound<'py, PyAny>> {
    new_array(py, &[v.len()], v.iter().copied())
}

/// A matrix as a new C-contiguous 2-D array.
pub fn array2<'py>(py: Python<'py>, m: &DMatrix<f64>) -> PyResult<Bound<'py, PyAny>> {
    let (r, c) = m.shape();
    new_array(
        py,
        &[r, c],
        (0..r).flat_map(|i| (0..c).map(move |j| m[(i, j)])),
    )
}

/// Rows of one length (vectors or slices) as a new 2-D array; `width` columns when
/// there are no rows.
pub fn rows<'py, R: AsRef<[f64]>>(
    py: Python<'py>,
    rows: &[R],
    width: usize,
) -> PyResult<Bound<'py, PyAny>> {
    let w = rows.first().map_or(width, |r| r.as_ref().len());
    new_array(
        py,
        &[rows.len(), w],
        rows.iter().flat_map(|r| r.as_ref().iter().copied()),
    )
}

/// Vectors as the rows of a new 2-D array.
pub fn vec_rows<'py>(
    py: Python<'py>,
    vs: &[DVector<f64>],
    width: usize,
) -> PyResult<Bound<'py, PyAny>> {
    let slices: Vec<&[f64]> = vs.iter().map(|v| v.as_slice()).collect();
    rows(py, &slices, width)
}
