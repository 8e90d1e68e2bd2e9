//! Bindings of `quadcore::greybox`.

use numpy::PyReadonlyArray1;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use quadcore::greybox::{self as gb, RigSigmas};

use crate::convert::{arr1, arr2, vec1};
use crate::errors::guarded;

#[pyfunction]
fn greybox_origin_fit<'py>(py: Python<'py>, x: PyReadonlyArray1<'py, f64>, y: PyReadonlyArray1<'py, f64>) -> PyResult<Bound<'py, PyDict>> {
    let (x, y) = (vec1(&x), vec1(&y));
    let f = guarded(py, || gb::through_origin(&x, &y))?;
    let d = PyDict::new(py);
    d.set_item("coef", f.coef)?;
    d.set_item("std", f.std)?;
    d.set_item("residuals", arr1(py, f.residuals))?;
    d.set_item("rss", f.rss)?;
    d.set_item("r2", f.r2)?;
    d.set_item("n", f.n)?;
    Ok(d)
}

#[pyfunction]
fn greybox_affine<'py>(py: Python<'py>, x: PyReadonlyArray1<'py, f64>, y: PyReadonlyArray1<'py, f64>) -> PyResult<Bound<'py, PyDict>> {
    let (x, y) = (vec1(&x), vec1(&y));
    let f = guarded(py, || gb::affine(&x, &y))?;
    let d = PyDict::new(py);
    d.set_item("intercept", f.intercept)?;
    d.set_item("slope", f.slope)?;
    d.set_item("intercept_std", f.intercept_std)?;
    d.set_item("slope_std", f.slope_std)?;
    d.set_item("cov", arr2(py, (2, 2, vec![f.cov[0][0], f.cov[0][1], f.cov[1][0], f.cov[1][1]])))?;
    d.set_item("x_zero", f.x_zero)?;
    d.set_item("x_zero_std", f.x_zero_std)?;
    d.set_item("residuals", arr1(py, f.residuals))?;
    d.set_item("n", f.n)?;
    Ok(d)
}

#[pyfunction]
#[pyo3(signature = (t, y, t_step=None, tail=0.2))]
fn greybox_step<'py>(
    py: Python<'py>,
    t: PyReadonlyArray1<'py, f64>,
    y: PyReadonlyArray1<'py, f64>,
    t_step: Option<f64>,
    tail: f64,
) -> PyResult<Bound<'py, PyDict>> {
    let (t, y) = (vec1(&t), vec1(&y));
    let f = guarded(py, || gb::step_time_constant(&t, &y, t_step, tail))?;
    let d = PyDict::new(py);
    d.set_item("tau", f.tau)?;
    d.set_item("tau_std", f.tau_std)?;
    d.set_item("delay", f.delay)?;
    d.set_item("y0", f.y0)?;
    d.set_item("y1", f.y1)?;
    d.set_item("t_step", f.t_step)?;
    d.set_item("residual_rms", f.residual_rms)?;
    d.set_item("n_used", f.n_used)?;
    Ok(d)
}

#[pyfunction]
fn greybox_period<'py>(py: Python<'py>, x: PyReadonlyArray1<'py, f64>, fs: f64) -> PyResult<Bound<'py, PyDict>> {
    let x = vec1(&x);
    let p = guarded(py, || gb::estimate_period(&x, fs))?;
    let d = PyDict::new(py);
    d.set_item("period", p.period)?;
    d.set_item("period_std", p.period_std)?;
    d.set_item("period_undamped", p.period_undamped)?;
    d.set_item("n_crossings", p.n_crossings)?;
    d.set_item("n_rejected", p.n_rejected)?;
    d.set_item("damping_ratio", p.damping_ratio)?;
    d.set_item("peaks", arr1(py, p.peaks))?;
    d.set_item("crossings", arr1(py, p.crossings))?;
    d.set_item("hysteresis", p.hysteresis)?;
    Ok(d)
}

fn sig(s: [f64; 5]) -> RigSigmas {
    RigSigmas { mass: s[0], b: s[1], length: s[2], period: s[3], g: s[4] }
}

#[pyfunction]
fn greybox_bifilar<'py>(
    py: Python<'py>,
    mass: f64,
    b: f64,
    length: f64,
    periods: Vec<f64>,
    g: f64,
    sigmas: [f64; 5],
) -> PyResult<Bound<'py, PyDict>> {
    let r = guarded(py, || gb::bifilar_inertia(mass, b, length, &periods, g, &sig(sigmas)))?;
    let d = PyDict::new(py);
    d.set_item("inertia", r.inertia)?;
    d.set_item("std", r.std)?;
    d.set_item("period_mean", r.period_mean)?;
    d.set_item("period_std", r.period_std)?;
    d.set_item("n_periods", r.n_periods)?;
    d.set_item("contributions", r.contributions.to_vec())?;
    Ok(d)
}

#[pyfunction]
fn greybox_pendulum_g<'py>(py: Python<'py>, length: f64, periods: Vec<f64>, sigmas: [f64; 5]) -> PyResult<Bound<'py, PyDict>> {
    let r = guarded(py, || gb::pendulum_g(length, &periods, &sig(sigmas)))?;
    let d = PyDict::new(py);
    d.set_item("g", r.g)?;
    d.set_item("std", r.std)?;
    d.set_item("period_mean", r.period_mean)?;
    d.set_item("period_std", r.period_std)?;
    d.set_item("n_periods", r.n_periods)?;
    Ok(d)
}

#[pyfunction]
fn greybox_hover_ss<'py>(
    py: Python<'py>,
    mass: f64,
    inertia: [f64; 3],
    g: f64,
    mass_std: f64,
    inertia_std: [f64; 3],
) -> PyResult<Bound<'py, PyDict>> {
    let (a, b, bs) = guarded(py, || gb::hover_state_space(mass, inertia, g, mass_std, inertia_std))?;
    let d = PyDict::new(py);
    d.set_item("A", arr2(py, (12, 12, a)))?;
    d.set_item("B", arr2(py, (12, 4, b)))?;
    d.set_item("B_std", arr2(py, (12, 4, bs)))?;
    Ok(d)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(greybox_origin_fit, m)?)?;
    m.add_function(wrap_pyfunction!(greybox_affine, m)?)?;
    m.add_function(wrap_pyfunction!(greybox_step, m)?)?;
    m.add_function(wrap_pyfunction!(greybox_period, m)?)?;
    m.add_function(wrap_pyfunction!(greybox_bifilar, m)?)?;
    m.add_function(wrap_pyfunction!(greybox_pendulum_g, m)?)?;
    m.add_function(wrap_pyfunction!(greybox_hover_ss, m)?)?;
    Ok(())
}
