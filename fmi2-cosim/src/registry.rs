//! The addresses of the live instances and FMU states of this library.
//!
//! A master passes back pointers that this library handed out; checking them against
//! these sets before any dereference turns a stale, foreign or made-up pointer into an
//! `fmi2Error` instead of undefined behaviour. Each FMU library has its own sets.

use std::collections::{BTreeMap, BTreeSet};
use std::sync::{Mutex, MutexGuard};

static INSTANCES: Mutex<BTreeSet<usize>> = Mutex::new(BTreeSet::new());
/// FMU state address to the address of the instance that made it.
static STATES: Mutex<BTreeMap<usize, usize>> = Mutex::new(BTreeMap::new());

fn lock<T>(m: &'static Mutex<T>) -> MutexGuard<'static, T> {
    // A panic while holding the lock cannot leave these sets inconsistent.
    m.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
}

pub(crate) fn add_instance(address: usize) {
    lock(&INSTANCES).insert(address);
}

pub(crate) fn is_instance(address: usize) -> bool {
    lock(&INSTANCES).contains(&address)
}

/// Forgets an instance and returns the states it still owns (the caller frees them).
pub(crate) fn remove_instance(address: usize) -> Vec<usize> {
    lock(&INSTANCES).remove(&address);
    let mut states = lock(&STATES);
    let owned: Vec<usize> = states
        .iter()
        .filter(|(_, owner)| **owner == address)
        .map(|(state, _)| *state)
        .collect();
    for state in &owned {
        states.remove(state);
    }
    owned
}

pub(crate) fn add_state(address: usize, owner: usize) {
    lock(&STATES).insert(address, owner);
}

pub(crate) fn is_state(address: usize) -> bool {
    lock(&STATES).contains_key(&address)
}

pub(crate) fn remove_state(address: usize) {
    lock(&STATES).remove(&address);
}
