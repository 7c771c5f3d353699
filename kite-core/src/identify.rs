//! Delay and gain identification from logs, Eq. 17 (being written).
