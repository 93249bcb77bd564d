//! The operator's stop: a request from outside the loop (Ctrl-C, a stop button) that the
//! loop reads every cycle and turns into `AbortReason::Operator`. It is not a device
//! fault and not the clock's business.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// Something the loop asks, every cycle, whether the operator wants the scan stopped.
pub trait StopRequest {
    /// Whether a stop was asked for.
    fn requested(&self) -> bool;
}

/// A stop request shared between threads (a signal handler sets it, the loop reads it).
#[derive(Clone, Debug, Default)]
pub struct StopFlag(Arc<AtomicBool>);

impl StopFlag {
    /// A flag nobody has raised.
    pub fn new() -> Self {
        Self::default()
    }

    /// Ask the loop to stop.
    pub fn request(&self) {
        self.0.store(true, Ordering::Relaxed);
    }
}

impl StopRequest for StopFlag {
    fn requested(&self) -> bool {
        self.0.load(Ordering::Relaxed)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_raised_flag_is_seen_by_every_clone() {
        let f = StopFlag::new();
        let seen = f.clone();
        assert!(!seen.requested());
        f.request();
        assert!(seen.requested());
    }
}
