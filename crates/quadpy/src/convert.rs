//! numpy <-> Rust conversions. Any stride is accepted: C-ordered buffers are borrowed in
//! place (`slice1`, `flat2`), anything else is copied. Borrowing while detached is sound for the
//! arrays quadid's Python layer hands over: they are its own private copies (`as_float_array`,
//! `IdData`), so no other code holds a reference through which it could write during the call,
//! and rust-numpy's borrow flag is held for the whole call.

use std::borrow::Cow;

use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::prelude::*;

pub fn vec1(a: &PyReadonlyArray1<'_, f64>) -> Vec<f64> {
    match a.as_slice() {
        Ok(s) => s.to_vec(),
        Err(_) => a.as_array().iter().copied().collect(),
    }
}

/// A 1-D array: borrowed when contiguous, copied otherwise.
pub fn slice1<'a>(a: &'a PyReadonlyArray1<'_, f64>) -> Cow<'a, [f64]> {
    match a.as_slice() {
        Ok(s) => Cow::Borrowed(s),
        Err(_) => Cow::Owned(a.as_array().iter().copied().collect()),
    }
}

/// A 2-D array as one row-major buffer with its `(rows, cols)`: borrowed when C-ordered (as_slice
/// also accepts Fortran order, whose rows are not contiguous, hence the explicit check), copied
/// in row-major order otherwise.
pub fn flat2<'a>(a: &'a PyReadonlyArray2<'_, f64>) -> (Cow<'a, [f64]>, usize, usize) {
    let (r, c) = a.as_array().dim();
    match a.as_slice() {
        Ok(s) if a.is_c_contiguous() => (Cow::Borrowed(s), r, c),
        _ => (Cow::Owned(a.as_array().iter().copied().collect()), r, c),
    }
}

/// An (N, 3) array as rows: borrowed when C-ordered, copied otherwise (see [`flat2`]); any other
/// column count is a `ShapeError` naming `what`.
pub fn rows3_view<'a>(py: Python<'_>, a: &'a PyReadonlyArray2<'_, f64>, what: &str) -> PyResult<Cow<'a, [[f64; 3]]>> {
    let (r, c) = a.as_array().dim();
    if c != 3 {
        return Err(crate::errors::to_pyerr(py, &quadcore::Error::shape(what, "(N, 3)", format!("({r}, {c})"))));
    }
    Ok(match flat2(a).0 {
        Cow::Borrowed(s) => Cow::Borrowed(s.as_chunks::<3>().0),
        Cow::Owned(v) => Cow::Owned(v.as_chunks::<3>().0.to_vec()),
    })
}

/// Rows of a 2-D array, each copied (for channel-major inputs: one row per channel).
pub fn rows2(a: &PyReadonlyArray2<'_, f64>) -> Vec<Vec<f64>> {
    let v = a.as_array();
    v.rows().into_iter().map(|r| r.as_slice().map(|s| s.to_vec()).unwrap_or_else(|| r.iter().copied().collect())).collect()
}

pub fn arr1<'py>(py: Python<'py>, v: Vec<f64>) -> Bound<'py, PyArray1<f64>> {
    v.into_pyarray(py)
}

/// A row-major `(rows, cols, data)` triple as a 2-D array.
pub fn arr2<'py>(py: Python<'py>, m: (usize, usize, Vec<f64>)) -> Bound<'py, PyArray2<f64>> {
    let (r, c, d) = m;
    let a = Array2::from_shape_fn((r, c), |(i, j)| d[i * c + j]);
    a.into_pyarray(py)
}

pub fn arr2_rows<'py>(py: Python<'py>, rows: &[Vec<f64>]) -> Bound<'py, PyArray2<f64>> {
    let r = rows.len();
    let c = rows.first().map(|x| x.len()).unwrap_or(0);
    let a = Array2::from_shape_fn((r, c), |(i, j)| rows[i][j]);
    a.into_pyarray(py)
}
