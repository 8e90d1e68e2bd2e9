//! ga (see the module documentation once filled in).
