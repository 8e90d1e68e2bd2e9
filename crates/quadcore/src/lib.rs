//! quadcore: the numerical core of quadid.
//!
//! Pure Rust on nalgebra, no Python types. Every algorithm is usable from Rust alone: inputs
//! are slices and nalgebra matrices, failures are [`Error`] values, never panics.
//!
//! Modules follow the capabilities of the product, with the same names at every layer:
//! [`ident`] (ARX, IV, order sweeps, validation, PRBS), [`sim`] (closed-loop simulation),
//! [`linalg`] (guarded least squares), [`stats`] (distribution functions used by the tests of
//! the residual analysis).
#![forbid(unsafe_code)]

pub mod calib;
pub mod error;
pub mod filters;
pub mod ga;
pub mod greybox;
pub mod ident;
pub mod linalg;
pub mod sim;
pub mod stats;
pub mod vibration;

pub use error::{Error, Result};
