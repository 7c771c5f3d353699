//! Kite studies on top of the co-simulation master: how well a flight followed the desired
//! path ([`metrics`]), pictures of flights and sweeps ([`plot`]), the identification report
//! of Eq. 17 ([`identify`]) and parameter sweeps on all cores ([`sweep`]).

pub mod identify;
pub mod metrics;
pub mod plot;
pub mod sweep;
