//! quadcore: the numerical core of quadid.
//!
//! Pure Rust on nalgebra, no Python types. Every algorithm is usable from Rust alone: inputs
//! are slices and nalgebra matrices, failures are [`Error`] values, never panics.
//!
//! One module per capability, with the same name in the bindings (`quadpy/src/<name>.rs`) and
//! in the Python package (`quadid.<name>`):
//!
//! - [`ident`]: ARX and IV estimation, structure sweeps, simulation and k-step prediction,
//!   fit %, residual tests, PRBS design (`quadid.ident`, re-exported as `qi.arx`, `qi.compare`...).
//! - [`calib`]: accelerometer, gyro and magnetometer calibration, static intervals, barometric
//!   altitude (`qi.calib`).
//! - [`filters`]: complementary filter as flown, Kalman filter, EKF, Mahony, Madgwick (`qi.filters`).
//! - [`vibration`]: spectra, vibration strength, peaks, filter advice, biquads, clipping
//!   (`qi.vibration`).
//! - [`tune`]: closed-loop cascade and state-feedback simulation, response metrics, GA tuning,
//!   and the GA itself ([`tune::ga`]) (`qi.tune`).
//! - [`sim`]: the single-axis identification rig and the discrete PID it shares with [`tune`]
//!   and [`quadsim`] (`qi.sim`).
//! - [`quadsim`]: the 6-DOF simulator of the thesis aircraft, its sensors, flight software and
//!   test benches (`qi.quadsim`).
//! - [`greybox`]: physical coefficients from test-bench data (`qi.greybox`).
//! - [`anfis`]: Takagi-Sugeno networks, hybrid learning, rule bases, input selection (`qi.anfis`).
//! - [`logs`]: flight-log readers (PX4 ULog) with damage reports, and the ULog writer (`qi.logs`).
//! - [`batch`]: ARX fits and structure sweeps over many record sets in parallel, deterministic
//!   for any worker count (`qi.batch`).
//!
//! Shared foundations, with no Python module of their own:
//!
//! - [`error`]: the one error type; each variant maps to one Python exception class.
//! - [`linalg`]: guarded dense linear algebra (finiteness checked, iterations bounded).
//! - [`stats`]: distribution functions used by the residual tests.
//!
//! Where to start reading: [`ident`] (the identification spine: [`ident::Record`],
//! [`ident::arx`](mod@ident::arx), [`ident::sweep`](mod@ident::sweep)), then [`error`] for the failure contract
//! every module follows.
#![forbid(unsafe_code)]
// Validation throughout the core is written `!(x > 0.0)`, not `x <= 0.0`: the negated form is
// also true for NaN, so one comparison refuses both. Rewriting it with `partial_cmp` would hide
// that intent rather than show it.
#![allow(clippy::neg_cmp_op_on_partial_ord)]
// The kernels index several arrays with one sample or lag index, as the equations they state
// do (`y[t] - a[i] y[t - i]`); iterator chains over zipped slices would obscure the formula.
#![allow(clippy::needless_range_loop)]

pub mod anfis;
pub mod batch;
pub mod calib;
pub mod error;
pub mod filters;
pub mod greybox;
pub mod ident;
pub mod linalg;
pub mod logs;
pub mod quadsim;
pub mod sim;
pub mod stats;
pub mod tune;
pub mod vibration;

pub use error::{Error, Result};
