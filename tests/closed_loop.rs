//! Closed-loop tests (being written).
