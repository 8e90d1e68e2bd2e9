//! quadid._core: thin pyo3 bindings of quadcore.
//!
//! Convert, call, convert back: inputs are copied into owned buffers while the interpreter is
//! attached, the kernel runs detached (GIL released) under a panic guard, errors become the
//! typed exceptions of `quadid.errors`. No numerics live here.
#![forbid(unsafe_code)]

use pyo3::prelude::*;

// The kernels and the log readers make many small, short-lived allocations (field names,
// record offsets, per-thread scratch); mimalloc serves them several times faster than the
// system allocator, and every buffer handed to numpy is freed through the same allocator.
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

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
