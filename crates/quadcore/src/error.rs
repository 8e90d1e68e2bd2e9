//! One error type for the whole core. Each variant maps to one Python exception class in the
//! binding layer (see `quadpy/src/errors.rs`), so the variants carry the numbers a user needs
//! to act on the failure (which channel, which index, what was needed).
//!
//! Owns: the error enum and the constructors and checks (`check_finite`, `check_positive`) every
//! module uses. Leaves to others: the mapping to Python exception classes (`quadpy/src/errors.rs`).

use std::fmt;

/// Result alias used across quadcore.
pub type Result<T> = std::result::Result<T, Error>;

/// Every failure quadcore can report.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// NaN or +-Inf in an input channel or option; checked before any linear algebra.
    #[error("{channel} contains {count} non-finite value(s) (NaN or Inf); the first is at index {index}")]
    NonFinite { channel: String, index: usize, count: usize },

    /// Lengths or shapes that do not agree.
    #[error("shape mismatch for {what}: expected {expected}, got {got}")]
    Shape { what: String, expected: String, got: String },

    /// Not enough samples for the requested structure.
    #[error("too few samples: {reason}: need at least {needed}, got {got}")]
    TooShort { needed: usize, got: usize, reason: String },

    /// The input does not excite the number of B coefficients asked for.
    #[error("{channel} is not persistently exciting enough: excitation order {achieved}, the structure needs {needed}")]
    NotExcited { channel: String, needed: usize, achieved: usize },

    /// The regressor (or the instrument matrix) has lower numerical rank than columns.
    #[error("regressor is rank deficient: numerical rank {rank} of {cols} columns (relative threshold {rcond:.3e}); reduce the orders or check for collinear or constant channels")]
    RankDeficient { rank: usize, cols: usize, rcond: f64 },

    /// An iterative method stopped without meeting its tolerance.
    #[error("{what} did not converge: {reason}")]
    NoConvergence { what: String, reason: String },

    /// A point cloud or geometry that cannot determine the fit.
    #[error("degenerate geometry: {reason} (coverage {coverage:.3})")]
    Degenerate { reason: String, coverage: f64 },

    /// A calibration that cannot be carried out with the given data.
    #[error("calibration failed: {reason}")]
    Calibration { reason: String },

    /// A simulation of an unstable model or loop diverged.
    #[error("simulation diverged: {reason} (largest pole radius {max_pole_radius:.6})")]
    UnstableSimulation { reason: String, max_pole_radius: f64 },

    /// An option outside its domain.
    #[error("invalid parameter {name} = {value}: {constraint}")]
    InvalidParameter { name: String, value: String, constraint: String },

    /// A request whose memory or size would exceed a guard.
    #[error("resource limit: {what} would need {requested}, the limit is {limit}")]
    ResourceLimit { what: String, requested: usize, limit: usize },

    /// A log file that cannot be decoded.
    #[error("log format error at byte {offset}: {reason}")]
    LogFormat { reason: String, offset: u64 },

    /// Finite data whose magnitude would overflow the sums a kernel forms (a change of unit
    /// fixes it).
    #[error("{what}: values up to {value:.3e} exceed {limit:e} in magnitude; rescale the data (a change of unit)")]
    OutOfRange { what: String, value: f64, limit: f64 },
}

impl Error {
    /// Shorthand for [`Error::InvalidParameter`].
    pub fn invalid(name: &str, value: impl fmt::Display, constraint: &str) -> Self {
        Error::InvalidParameter { name: name.to_string(), value: value.to_string(), constraint: constraint.to_string() }
    }

    /// Shorthand for [`Error::Shape`].
    pub fn shape(what: &str, expected: impl fmt::Display, got: impl fmt::Display) -> Self {
        Error::Shape { what: what.to_string(), expected: expected.to_string(), got: got.to_string() }
    }

    /// Stable name of the variant, used by the bindings to pick the exception class.
    pub fn kind(&self) -> &'static str {
        match self {
            Error::NonFinite { .. } => "NonFinite",
            Error::Shape { .. } => "Shape",
            Error::TooShort { .. } => "TooShort",
            Error::NotExcited { .. } => "NotExcited",
            Error::RankDeficient { .. } => "RankDeficient",
            Error::NoConvergence { .. } => "NoConvergence",
            Error::Degenerate { .. } => "Degenerate",
            Error::Calibration { .. } => "Calibration",
            Error::UnstableSimulation { .. } => "UnstableSimulation",
            Error::InvalidParameter { .. } => "InvalidParameter",
            Error::ResourceLimit { .. } => "ResourceLimit",
            Error::LogFormat { .. } => "LogFormat",
            Error::OutOfRange { .. } => "OutOfRange",
        }
    }
}

/// Fails with [`Error::NonFinite`] if `x` holds NaN or Inf.
pub fn check_finite(channel: &str, x: &[f64]) -> Result<()> {
    let mut first = None;
    let mut count = 0usize;
    for (i, v) in x.iter().enumerate() {
        if !v.is_finite() {
            count += 1;
            if first.is_none() {
                first = Some(i);
            }
        }
    }
    match first {
        None => Ok(()),
        Some(index) => Err(Error::NonFinite { channel: channel.to_string(), index, count }),
    }
}

/// Fails unless `x` is finite and strictly positive (NaN fails, unlike `x <= 0.0`).
/// A finite, strictly positive parameter. Subnormal values (below `f64::MIN_POSITIVE`, about
/// 2.2e-308) are refused too: their reciprocals overflow to inf, and no physical parameter
/// (a sample time, a rate, a mass) is that small.
pub fn check_positive(name: &str, x: f64) -> Result<()> {
    if x.is_finite() && x >= f64::MIN_POSITIVE {
        Ok(())
    } else {
        Err(Error::invalid(name, x, "must be finite and > 0 (a normal float, >= 2.2e-308)"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn error_is_send_sync() {
        fn assert_send_sync<T: Send + Sync + 'static>() {}
        assert_send_sync::<Error>();
    }

    #[test]
    fn finite_check_reports_first_index_and_count() {
        let e = check_finite("y", &[1.0, f64::NAN, 2.0, f64::INFINITY]).unwrap_err();
        assert_eq!(e, Error::NonFinite { channel: "y".into(), index: 1, count: 2 });
        assert!(check_finite("y", &[1.0, 2.0]).is_ok());
    }

    #[test]
    fn positive_check_rejects_nan() {
        assert!(check_positive("ts", f64::NAN).is_err());
        assert!(check_positive("ts", 0.0).is_err());
        assert!(check_positive("ts", -1.0).is_err());
        assert!(check_positive("ts", 0.004).is_ok());
    }
}
