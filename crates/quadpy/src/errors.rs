//! Error mapping and the panic guard.
//!
//! One exhaustive match from `quadcore::Error` to the exception classes defined in
//! `python/quadid/errors.py`; the structured fields travel as attributes of the exception so
//! callers can act on them (`err.index`, `err.rank`, ...).

use std::panic::{catch_unwind, AssertUnwindSafe};

use pyo3::exceptions::PyRuntimeError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use quadcore::Error;

fn class_name(e: &Error) -> &'static str {
    match e {
        Error::NonFinite { .. } => "NonFiniteError",
        Error::Shape { .. } => "ShapeError",
        Error::TooShort { .. } => "TooShortError",
        Error::NotExcited { .. } => "ExcitationError",
        Error::RankDeficient { .. } => "RankDeficientError",
        Error::NoConvergence { .. } => "ConvergenceError",
        Error::Degenerate { .. } => "DegenerateGeometryError",
        Error::Calibration { .. } => "CalibrationError",
        Error::UnstableSimulation { .. } => "UnstableSimulationError",
        Error::InvalidParameter { .. } => "InvalidParameterError",
        Error::ResourceLimit { .. } => "ResourceLimitError",
        Error::LogFormat { .. } => "LogFormatError",
        Error::OutOfRange { .. } => "DataError",
        _ => "QuadidError",
    }
}

fn attrs<'py>(py: Python<'py>, e: &Error) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    match e {
        Error::NonFinite { channel, index, count } => {
            d.set_item("channel", channel)?;
            d.set_item("index", index)?;
            d.set_item("count", count)?;
        }
        Error::Shape { what, expected, got } => {
            d.set_item("what", what)?;
            d.set_item("expected", expected)?;
            d.set_item("got", got)?;
        }
        Error::TooShort { needed, got, reason } => {
            d.set_item("needed", needed)?;
            d.set_item("got", got)?;
            d.set_item("reason", reason)?;
        }
        Error::NotExcited { channel, needed, achieved } => {
            d.set_item("channel", channel)?;
            d.set_item("needed", needed)?;
            d.set_item("achieved", achieved)?;
        }
        Error::RankDeficient { rank, cols, rcond } => {
            d.set_item("rank", rank)?;
            d.set_item("cols", cols)?;
            d.set_item("rcond", rcond)?;
        }
        Error::NoConvergence { what, reason } => {
            d.set_item("what", what)?;
            d.set_item("reason", reason)?;
        }
        Error::Degenerate { reason, coverage } => {
            d.set_item("reason", reason)?;
            d.set_item("coverage", coverage)?;
        }
        Error::Calibration { reason } => d.set_item("reason", reason)?,
        Error::UnstableSimulation { reason, max_pole_radius } => {
            d.set_item("reason", reason)?;
            d.set_item("max_pole_radius", max_pole_radius)?;
        }
        Error::InvalidParameter { name, value, constraint } => {
            d.set_item("name", name)?;
            d.set_item("value", value)?;
            d.set_item("constraint", constraint)?;
        }
        Error::ResourceLimit { what, requested, limit } => {
            d.set_item("what", what)?;
            d.set_item("requested", requested)?;
            d.set_item("limit", limit)?;
        }
        Error::LogFormat { reason, offset } => {
            d.set_item("reason", reason)?;
            d.set_item("offset", offset)?;
        }
        // The fields of the Python-side magnitude check (`quadid.ident._check_magnitude`).
        Error::OutOfRange { what, value, limit } => {
            d.set_item("what", what)?;
            d.set_item("requested", value)?;
            d.set_item("limit", limit)?;
        }
        _ => {}
    }
    Ok(d)
}

fn build(py: Python<'_>, class: &str, msg: String, fields: Option<Bound<'_, PyDict>>) -> PyErr {
    let make = || -> PyResult<PyErr> {
        let cls = py.import("quadid.errors")?.getattr(class)?;
        let inst = cls.call1((msg.clone(),))?;
        if let Some(f) = &fields {
            for (k, v) in f.iter() {
                inst.setattr(k.extract::<String>()?.as_str(), v)?;
            }
        }
        Ok(PyErr::from_value(inst))
    };
    make().unwrap_or_else(|_| PyRuntimeError::new_err(msg))
}

/// The Python exception for a core error.
pub fn to_pyerr(py: Python<'_>, e: &Error) -> PyErr {
    let fields = attrs(py, e).ok();
    build(py, class_name(e), e.to_string(), fields)
}

fn panic_message(payload: &(dyn std::any::Any + Send)) -> String {
    if let Some(s) = payload.downcast_ref::<&str>() {
        s.to_string()
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s.clone()
    } else {
        "unknown panic payload".to_string()
    }
}

/// Runs `f` with the GIL released; a core error becomes its typed exception, a panic becomes
/// `quadid.errors.InternalError` (an `Exception`, unlike pyo3's `PanicException`).
pub fn guarded<T: Send>(py: Python<'_>, f: impl FnOnce() -> quadcore::Result<T> + Send) -> PyResult<T> {
    let r = py.detach(|| catch_unwind(AssertUnwindSafe(f)));
    match r {
        Ok(Ok(v)) => Ok(v),
        Ok(Err(e)) => Err(to_pyerr(py, &e)),
        Err(payload) => Err(build(
            py,
            "InternalError",
            format!("internal error in quadcore (this is a bug, please report it): {}", panic_message(payload.as_ref())),
            None,
        )),
    }
}

/// Like [`guarded`] but keeps the GIL: for kernels that read a caller-owned numpy buffer in
/// place, so that no Python thread can write to it while Rust reads it.
pub fn guarded_attached<T>(py: Python<'_>, f: impl FnOnce() -> quadcore::Result<T>) -> PyResult<T> {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(Ok(v)) => Ok(v),
        Ok(Err(e)) => Err(to_pyerr(py, &e)),
        Err(payload) => Err(build(
            py,
            "InternalError",
            format!("internal error in quadcore (this is a bug, please report it): {}", panic_message(payload.as_ref())),
            None,
        )),
    }
}

/// Test hook: panics inside the guard so the test suite can check the mapping.
#[pyfunction]
fn _trigger_panic(py: Python<'_>) -> PyResult<()> {
    guarded(py, || -> quadcore::Result<()> { panic!("deliberate panic for the binding test") })
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(_trigger_panic, m)?)?;
    Ok(())
}
