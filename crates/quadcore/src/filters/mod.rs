//! Attitude filters.
