//! Bindings of `quadcore::sim`.

use numpy::PyReadonlyArray1;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use quadcore::sim::{run_rig, CascadeGains, Rig};

use crate::convert::{arr1, vec1};
use crate::errors::guarded;

/// Runs the single-axis cascade rig; returns the recorded signals.
#[pyfunction]
#[pyo3(signature = (a, b, ts, c1_kp, c2_kp, c2_ki, c2_kd, reference, excitation, sign=None, u_limit=None, process_noise=0.0, sensor_noise=0.0, seed=0))]
#[allow(clippy::too_many_arguments)]
fn rig_run<'py>(
    py: Python<'py>,
    a: PyReadonlyArray1<'py, f64>,
    b: PyReadonlyArray1<'py, f64>,
    ts: f64,
    c1_kp: f64,
    c2_kp: f64,
    c2_ki: f64,
    c2_kd: f64,
    reference: PyReadonlyArray1<'py, f64>,
    excitation: PyReadonlyArray1<'py, f64>,
    sign: Option<f64>,
    u_limit: Option<f64>,
    process_noise: f64,
    sensor_noise: f64,
    seed: u64,
) -> PyResult<Bound<'py, PyDict>> {
    let rig = Rig {
        a: vec1(&a),
        b: vec1(&b),
        ts,
        gains: CascadeGains { c1_kp, c2_kp, c2_ki, c2_kd },
        sign,
        u_limit,
        process_noise,
        sensor_noise,
        seed,
    };
    let reference = vec1(&reference);
    let excitation = vec1(&excitation);
    let run = guarded(py, || run_rig(&rig, &reference, &excitation))?;
    let d = PyDict::new(py);
    d.set_item("reference", arr1(py, run.reference))?;
    d.set_item("angle", arr1(py, run.angle))?;
    d.set_item("rate", arr1(py, run.rate))?;
    d.set_item("rate_measured", arr1(py, run.rate_measured))?;
    d.set_item("u", arr1(py, run.u))?;
    d.set_item("controller", arr1(py, run.controller))?;
    d.set_item("sign", run.sign)?;
    d.set_item("seed", run.seed)?;
    Ok(d)
}

/// `a[1..]` and `b` of a polynomial model as numpy arrays.
type Polynomials<'py> = (Bound<'py, numpy::PyArray1<f64>>, Bound<'py, numpy::PyArray1<f64>>);

#[pyfunction]
fn thesis_arx10105(py: Python<'_>) -> PyResult<Polynomials<'_>> {
    let (a, b) = quadcore::sim::thesis_arx10105();
    Ok((arr1(py, a), arr1(py, b)))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(rig_run, m)?)?;
    m.add_function(wrap_pyfunction!(thesis_arx10105, m)?)?;
    Ok(())
}
