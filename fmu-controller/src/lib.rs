//! The controller FMU (`kite_controller`) of the paper's Section III.
//!
//! The foundation issue only reserves this crate's place in the workspace; the controller
//! itself (LMS turn-rate model, prediction, NLGL guidance, steering) is built on
//! `fmi2-cosim` and `kite-core` by the controller issue, which makes this crate a cdylib.
