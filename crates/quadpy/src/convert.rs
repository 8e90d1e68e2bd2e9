//! numpy <-> Rust conversions. Arrays are copied into owned buffers (any stride is accepted),
//! so no borrow outlives the call and nothing is shared with the detached kernel.

use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;

pub fn vec1(a: &PyReadonlyArray1<'_, f64>) -> Vec<f64> {
    match a.as_slice() {
        Ok(s) => s.to_vec(),
        Err(_) => a.as_array().iter().copied().collect(),
    }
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

