//! Attitude estimation and filtering (THESIS ch. 3.3, 5.6): the complementary filter as flown
//! with first-order pre-filters, a linear Kalman filter with user matrices, and quaternion
//! attitude estimators (EKF, Mahony, Madgwick).
//!
//! Owns: per-sample estimators of attitude and their streaming state. Leaves to others: sensor
//! calibration ([`crate::calib`]), spectra and vibration figures ([`crate::vibration`]).
//!
//! Every filter is a streaming object with `step`; the array functions step the same object
//! over all samples, so both give identical numbers. Quaternions are `[w, x, y, z]`
//! (see [`quat`] for frames).

pub mod attitude;
pub mod complementary;
pub mod kalman;
pub mod quat;

pub use attitude::{check_intervals, check_unit_quaternion, run, run_dt, AttitudeFilter, Ekf, EkfOptions, Madgwick, Mahony};
pub use complementary::{
    acc_angles, complementary, complementary_dt, complementary_into, Complementary, ComplementaryOptions, HighPass, LowPass,
};
pub use kalman::KalmanFilter;
