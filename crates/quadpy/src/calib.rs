//! Bindings of `quadcore::calib`.

use numpy::{PyArray2, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use quadcore::calib::{self, AccelModel, AccelOptions, LmOptions, MagOptions, StaticOptions};
use quadcore::Error;

use crate::convert::{arr1, arr2, rows3_view, vec1};
use crate::errors::{guarded, guarded_attached, to_pyerr};

/// Rows of an (N, 3) array, always copied (for callers that keep or reshape them).
pub(crate) fn rows3(py: Python<'_>, a: &PyReadonlyArray2<'_, f64>, what: &str) -> PyResult<Vec<[f64; 3]>> {
    Ok(rows3_view(py, a, what)?.into_owned())
}

pub(crate) fn vec3(py: Python<'_>, a: &PyReadonlyArray1<'_, f64>, what: &str) -> PyResult<[f64; 3]> {
    let v = vec1(a);
    if v.len() != 3 {
        return Err(to_pyerr(py, &Error::shape(what, 3, v.len())));
    }
    Ok([v[0], v[1], v[2]])
}

pub(crate) fn out3<'py>(py: Python<'py>, rows: &[[f64; 3]]) -> Bound<'py, PyArray2<f64>> {
    arr2(py, (rows.len(), 3, rows.iter().flat_map(|r| r.iter().copied()).collect()))
}

fn mat3<'py>(py: Python<'py>, m: &[[f64; 3]; 3]) -> Bound<'py, PyArray2<f64>> {
    out3(py, &m[..])
}

fn lm_opts(max_iter: usize) -> LmOptions {
    LmOptions { max_iter, ..Default::default() }
}

#[pyfunction]
#[pyo3(name = "calib_static_intervals")]
#[pyo3(signature = (acc, gyro=None, window=100, threshold=None, gyro_threshold=None, factor=3.0, init=None, min_len=100))]
#[allow(clippy::too_many_arguments)]
fn static_intervals<'py>(
    py: Python<'py>,
    acc: PyReadonlyArray2<'py, f64>,
    gyro: Option<PyReadonlyArray2<'py, f64>>,
    window: usize,
    threshold: Option<f64>,
    gyro_threshold: Option<f64>,
    factor: f64,
    init: Option<usize>,
    min_len: usize,
) -> PyResult<Bound<'py, PyDict>> {
    let a = rows3(py, &acc, "acc")?;
    let g = gyro.as_ref().map(|g| rows3(py, g, "gyro")).transpose()?;
    let opts = StaticOptions { window, threshold, gyro_threshold, factor, init, min_len };
    let det = guarded(py, || calib::static_intervals(&a, g.as_deref(), &opts))?;
    let d = PyDict::new(py);
    d.set_item("start", det.intervals.iter().map(|i| i.start).collect::<Vec<_>>())?;
    d.set_item("stop", det.intervals.iter().map(|i| i.stop).collect::<Vec<_>>())?;
    d.set_item("mean", out3(py, &det.intervals.iter().map(|i| i.mean).collect::<Vec<_>>()))?;
    d.set_item("std", out3(py, &det.intervals.iter().map(|i| i.std).collect::<Vec<_>>()))?;
    if g.is_some() {
        d.set_item("gyro_mean", out3(py, &det.intervals.iter().map(|i| i.gyro_mean.unwrap_or([0.0; 3])).collect::<Vec<_>>()))?;
        d.set_item("gyro_std", out3(py, &det.intervals.iter().map(|i| i.gyro_std.unwrap_or([0.0; 3])).collect::<Vec<_>>()))?;
    }
    d.set_item("threshold", det.threshold)?;
    d.set_item("gyro_threshold", det.gyro_threshold)?;
    Ok(d)
}

#[pyfunction]
#[pyo3(name = "calib_accelerometer")]
#[pyo3(signature = (means, g=1.0, model="9", saturation=None, max_iter=200))]
fn accelerometer<'py>(
    py: Python<'py>,
    means: PyReadonlyArray2<'py, f64>,
    g: f64,
    model: &str,
    saturation: Option<f64>,
    max_iter: usize,
) -> PyResult<Bound<'py, PyDict>> {
    let m = rows3(py, &means, "means")?;
    let model = match model {
        "9" => AccelModel::Nine,
        "6" => AccelModel::Six,
        other => return Err(to_pyerr(py, &Error::invalid("model", other, "must be \"9\" or \"6\""))),
    };
    let opts = AccelOptions { model, g, saturation, lm: lm_opts(max_iter) };
    let c = guarded(py, || calib::accelerometer(&m, &opts))?;
    let d = PyDict::new(py);
    d.set_item("offset", arr1(py, c.offset.to_vec()))?;
    d.set_item("scale", arr1(py, c.scale.to_vec()))?;
    d.set_item("misalignment", mat3(py, &c.misalignment))?;
    d.set_item("params", arr1(py, c.params.clone()))?;
    d.set_item("param_names", calib::ACCEL_PARAM_NAMES[..c.params.len()].to_vec())?;
    d.set_item("std", c.std.clone().map(|s| arr1(py, s)))?;
    d.set_item("rmse_before", c.rmse_before)?;
    d.set_item("rmse_after", c.rmse_after)?;
    d.set_item("residuals", arr1(py, c.residuals.clone()))?;
    d.set_item("iterations", c.iterations)?;
    d.set_item("termination", c.termination.as_str())?;
    d.set_item("converged", c.termination.converged())?;
    Ok(d)
}

#[pyfunction]
#[pyo3(name = "calib_gyro")]
fn gyro<'py>(
    py: Python<'py>,
    rotations: Vec<PyReadonlyArray2<'py, f64>>,
    angles: PyReadonlyArray2<'py, f64>,
    ts: f64,
    bias: PyReadonlyArray1<'py, f64>,
) -> PyResult<Bound<'py, PyDict>> {
    let rots = rotations.iter().enumerate().map(|(i, r)| rows3(py, r, &format!("rotation {i}"))).collect::<PyResult<Vec<_>>>()?;
    let ang = rows3(py, &angles, "angles")?;
    let b = vec3(py, &bias, "bias")?;
    let c = guarded(py, || calib::gyro(&rots, &ang, ts, b))?;
    let d = PyDict::new(py);
    d.set_item("bias", arr1(py, c.bias.to_vec()))?;
    d.set_item("scale", arr1(py, c.scale.to_vec()))?;
    d.set_item("misalignment", mat3(py, &c.misalignment))?;
    d.set_item("matrix", mat3(py, &c.matrix))?;
    d.set_item("integrated", out3(py, &c.integrated))?;
    d.set_item("residuals", arr1(py, c.residuals.clone()))?;
    d.set_item("spread", c.spread)?;
    Ok(d)
}

#[pyfunction]
#[pyo3(name = "calib_magnetometer")]
/// `caller_owned`: `points` is the caller's own buffer, read in place; the GIL is then kept for
/// the call so no Python code can modify it meanwhile (quadid's private copies run detached).
#[pyo3(signature = (points, field_norm=1.0, min_coverage=0.3, max_rel_residual=0.25, max_axis_ratio=20.0, refine=true, max_iter=200, caller_owned=false))]
#[allow(clippy::too_many_arguments)]
fn magnetometer<'py>(
    py: Python<'py>,
    points: PyReadonlyArray2<'py, f64>,
    field_norm: f64,
    min_coverage: f64,
    max_rel_residual: f64,
    max_axis_ratio: f64,
    refine: bool,
    max_iter: usize,
    caller_owned: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let p = rows3_view(py, &points, "points")?;
    let opts = MagOptions { field_norm, min_coverage, max_rel_residual, max_axis_ratio, refine, lm: lm_opts(max_iter) };
    let c = if caller_owned {
        guarded_attached(py, || calib::magnetometer(&p, &opts))?
    } else {
        guarded(py, || calib::magnetometer(&p, &opts))?
    };
    let d = PyDict::new(py);
    d.set_item("offset", arr1(py, c.offset.to_vec()))?;
    d.set_item("matrix", mat3(py, &c.matrix))?;
    d.set_item("field_norm", c.field_norm)?;
    d.set_item("coverage", c.coverage)?;
    d.set_item("residual_rms", c.residual_rms)?;
    d.set_item("norm_spread_before", c.norm_spread_before)?;
    d.set_item("norm_spread_after", c.norm_spread_after)?;
    d.set_item("algebraic_offset", arr1(py, c.algebraic_offset.to_vec()))?;
    d.set_item("algebraic_matrix", mat3(py, &c.algebraic_matrix))?;
    d.set_item("iterations", c.iterations)?;
    d.set_item("termination", c.termination.map(|t| t.as_str()))?;
    d.set_item("converged", c.termination.map(|t| t.converged()).unwrap_or(true))?;
    d.set_item("n_points", c.n_points)?;
    Ok(d)
}

#[pyfunction]
#[pyo3(name = "calib_apply_affine")]
fn apply_affine<'py>(
    py: Python<'py>,
    raw: PyReadonlyArray2<'py, f64>,
    offset: PyReadonlyArray1<'py, f64>,
    matrix: PyReadonlyArray2<'py, f64>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let r = rows3(py, &raw, "raw")?;
    let o = vec3(py, &offset, "offset")?;
    let m = rows3(py, &matrix, "matrix")?;
    if m.len() != 3 {
        return Err(to_pyerr(py, &Error::shape("matrix", "(3, 3)", format!("({}, 3)", m.len()))));
    }
    let mm = [m[0], m[1], m[2]];
    let out = guarded(py, || calib::apply_affine(&r, &o, &mm))?;
    Ok(out3(py, &out))
}

#[pyfunction]
#[pyo3(name = "calib_barometric_altitude")]
#[pyo3(signature = (p, p0, temperature=None, h0=0.0))]
fn barometric_altitude<'py>(
    py: Python<'py>,
    p: PyReadonlyArray1<'py, f64>,
    p0: f64,
    temperature: Option<f64>,
    h0: f64,
) -> PyResult<Bound<'py, numpy::PyArray1<f64>>> {
    let v = vec1(&p);
    let h = guarded(py, || calib::barometric_altitude(&v, p0, temperature, h0))?;
    Ok(arr1(py, h))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(static_intervals, m)?)?;
    m.add_function(wrap_pyfunction!(accelerometer, m)?)?;
    m.add_function(wrap_pyfunction!(gyro, m)?)?;
    m.add_function(wrap_pyfunction!(magnetometer, m)?)?;
    m.add_function(wrap_pyfunction!(apply_affine, m)?)?;
    m.add_function(wrap_pyfunction!(barometric_altitude, m)?)?;
    Ok(())
}
