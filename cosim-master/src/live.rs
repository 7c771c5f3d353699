//! Watching and steering a run while it happens, without the run ever waiting.
//!
//! A [`LiveFeed`] receives, from the stepping thread, the recorded columns once and then
//! every step's row with its timing, through a bounded channel that the master offers to
//! and never blocks on: a full channel drops the row and counts it. A [`Forcing`] holds
//! inputs that another thread pins to values (a monitor's "neutral"); the master picks a
//! new set up at the start of the next step with a `try_lock`, so a setter that holds the
//! lock at that instant delays it by one step, never the step itself.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, SyncSender, TrySendError};
use std::sync::{Arc, Mutex, MutexGuard};

/// What the master tells a live observer, in order.
#[derive(Debug, Clone, PartialEq)]
pub enum LiveEvent {
    /// The recorded columns (`component.variable`), before the first row.
    Columns(Vec<String>),
    /// A communication point: the values of the columns there.
    Row(LiveRow),
    /// The run ended: how, in words (also kept by [`LiveReceiver::ended`], which a full
    /// channel cannot drop).
    Ended(String),
}

/// One communication point of a running system.
#[derive(Debug, Clone, PartialEq)]
pub struct LiveRow {
    /// Simulated time \[s\].
    pub time: f64,
    /// The columns' values, in [`LiveEvent::Columns`] order.
    pub values: Vec<f64>,
    /// With wall-clock pacing: how late the step that ended here started \[s\].
    pub lateness: Option<f64>,
    /// Steps done so far (a dropped row loses no count).
    pub steps: usize,
    /// With wall-clock pacing: steps so far that overran (still busy after the next was
    /// due).
    pub overruns: usize,
}

/// The master's end of a live feed: offers never block.
#[derive(Debug, Clone)]
pub struct LiveFeed {
    sender: SyncSender<LiveEvent>,
    dropped: Arc<AtomicU64>,
    ended: Arc<Mutex<Option<String>>>,
}

/// The observer's end of a live feed.
#[derive(Debug)]
pub struct LiveReceiver {
    /// The events, in the order the master offered them (less the dropped ones).
    pub events: Receiver<LiveEvent>,
    dropped: Arc<AtomicU64>,
    ended: Arc<Mutex<Option<String>>>,
}

impl LiveReceiver {
    /// How the run ended, once it has (whether or not its event got through).
    pub fn ended(&self) -> Option<String> {
        self.ended.lock().unwrap_or_else(|e| e.into_inner()).clone()
    }

    /// Events the master dropped because the channel was full (the observer too slow).
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }
}

/// A feed that holds up to `capacity` events the observer has not taken yet.
pub fn live_feed(capacity: usize) -> (LiveFeed, LiveReceiver) {
    let (sender, events) = sync_channel(capacity.max(1));
    let dropped = Arc::new(AtomicU64::new(0));
    let ended = Arc::new(Mutex::new(None));
    (
        LiveFeed {
            sender,
            dropped: Arc::clone(&dropped),
            ended: Arc::clone(&ended),
        },
        LiveReceiver {
            events,
            dropped,
            ended,
        },
    )
}

impl LiveFeed {
    /// Says the run ended and how: kept whatever the channel's room (the run is over, so
    /// this one may take a lock), and offered as [`LiveEvent::Ended`].
    pub fn end(&self, outcome: String) {
        *self.ended.lock().unwrap_or_else(|e| e.into_inner()) = Some(outcome.clone());
        self.offer(LiveEvent::Ended(outcome));
    }

    /// Hands `event` over if there is room, else drops it; a vanished observer is no error.
    pub fn offer(&self, event: LiveEvent) {
        match self.sender.try_send(event) {
            Ok(()) | Err(TrySendError::Disconnected(_)) => {}
            Err(TrySendError::Full(_)) => {
                self.dropped.fetch_add(1, Ordering::Relaxed);
            }
        }
    }
}

/// One pinned input: `component.variable` and its value as text (parsed by the
/// variable's type, as `--param` values are).
#[derive(Debug, Clone, PartialEq)]
pub struct Pin {
    pub component: String,
    pub variable: String,
    pub value: String,
}

impl Pin {
    pub fn new(component: &str, variable: &str, value: &str) -> Self {
        Pin {
            component: component.to_string(),
            variable: variable.to_string(),
            value: value.to_string(),
        }
    }
}

/// What the master did with a set of pins.
#[derive(Debug, Clone, PartialEq)]
pub enum Applied {
    /// In force from the step that starts at `time` on.
    From { time: f64 },
    /// Refused (an unknown component, not an input, a value of the wrong type): nothing
    /// of the set was applied and the pins before it stay.
    Refused(String),
}

#[derive(Debug, Default)]
struct PinState {
    pins: Vec<Pin>,
    /// The generation of every set and what became of it, newest last (a few kept).
    applied: Vec<(u64, Applied)>,
}

/// Inputs pinned to values from another thread, replacing what connections and signals
/// give them, until the next set. An input that nothing else sets keeps its last pinned
/// value after it is released.
#[derive(Debug, Default)]
pub struct Forcing {
    generation: AtomicU64,
    state: Mutex<PinState>,
}

impl Forcing {
    /// No input pinned.
    pub fn new() -> Arc<Self> {
        Arc::new(Forcing::default())
    }

    fn state(&self) -> MutexGuard<'_, PinState> {
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Replaces the pins (an empty list releases them all) from the next step on; returns
    /// the set's generation, for [`Forcing::applied`].
    pub fn set(&self, pins: Vec<Pin>) -> u64 {
        let mut state = self.state();
        state.pins = pins;
        // Inside the lock: the master never sees a generation whose pins are not there.
        self.generation.fetch_add(1, Ordering::AcqRel) + 1
    }

    /// What the master did with the set of `generation`; `None` while it has not taken it
    /// up yet (or it was replaced before it was).
    pub fn applied(&self, generation: u64) -> Option<Applied> {
        self.state()
            .applied
            .iter()
            .rev()
            .find(|(g, _)| *g == generation)
            .map(|(_, a)| a.clone())
    }

    /// The newest generation set.
    pub(crate) fn generation(&self) -> u64 {
        self.generation.load(Ordering::Acquire)
    }

    /// The pins of the newest generation, without waiting: `None` if another thread holds
    /// the lock just now.
    pub(crate) fn try_take(&self) -> Option<(u64, Vec<Pin>)> {
        let state = self.state.try_lock().ok()?;
        Some((self.generation(), state.pins.clone()))
    }

    /// Records what became of `generation`, without waiting (a report that cannot be
    /// written now is written at the next step's try).
    pub(crate) fn try_report(&self, generation: u64, applied: Applied) -> bool {
        let Ok(mut state) = self.state.try_lock() else {
            return false;
        };
        const KEPT: usize = 16;
        if state.applied.len() >= KEPT {
            state.applied.remove(0);
        }
        state.applied.push((generation, applied));
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_full_feed_drops_and_counts_and_a_vanished_observer_is_no_error() {
        let (feed, receiver) = live_feed(2);
        for k in 0..5 {
            feed.offer(LiveEvent::Ended(k.to_string()));
        }
        assert_eq!(receiver.dropped(), 3);
        let got: Vec<LiveEvent> = receiver.events.try_iter().collect();
        assert_eq!(
            got,
            vec![LiveEvent::Ended("0".into()), LiveEvent::Ended("1".into())]
        );
        feed.end("done".into());
        assert_eq!(receiver.ended().as_deref(), Some("done"));
        drop(receiver);
        feed.offer(LiveEvent::Ended("after".into()));
    }

    #[test]
    fn a_set_is_taken_with_its_generation_and_its_fate_is_kept() {
        let forcing = Forcing::new();
        assert_eq!(forcing.generation(), 0);
        let g = forcing.set(vec![Pin::new("kite", "u", "0")]);
        assert_eq!(g, 1);
        assert_eq!(forcing.applied(g), None);
        let (taken, pins) = forcing.try_take().unwrap();
        assert_eq!((taken, pins.len()), (1, 1));
        assert!(forcing.try_report(g, Applied::From { time: 2.5 }));
        assert_eq!(forcing.applied(g), Some(Applied::From { time: 2.5 }));
        // Held by a setter: the master does not wait.
        let held = forcing.state();
        assert!(forcing.try_take().is_none());
        assert!(!forcing.try_report(g, Applied::From { time: 3.0 }));
        drop(held);
    }
}
