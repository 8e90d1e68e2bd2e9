//! quadid._core: thin pyo3 bindings of quadcore.
//!
//! Convert, call, convert back: inputs are copied into owned buffers while the interpreter is
//! attached, the kernel runs detached (GIL released) under a panic guard, errors become the
//! typed exceptions of `quadid.errors`. No numerics live here.
#![forbid(unsafe_code)]

use pyo3::prelude::*;

mod anfis;
mod batch;
mod calib;
mod convert;
mod errors;
mod filters;
mod greybox;
mod ident;
mod logs;
mod quadsim;
mod sim;
mod tune;
mod vibration;

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    ident::register(m)?;
    sim::register(m)?;
    calib::register(m)?;
    filters::register(m)?;
    vibration::register(m)?;
    tune::register(m)?;
    greybox::register(m)?;
    quadsim::register(m)?;
    logs::register(m)?;
    batch::register(m)?;
    anfis::register(m)?;
    errors::register(m)?;
    Ok(())
}
