//! Sensor calibration.
