//! `harness identify` (being written).
