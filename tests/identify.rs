//! Identification tests (being written).
