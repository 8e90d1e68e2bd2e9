//! vibration (see the module documentation once filled in).
