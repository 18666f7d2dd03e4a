//! The rig-wide emergency-stop latch: tripped by the e-stop, checked on each device thread
//! before anything starts to move or light up, released only by an explicit reset.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

/// What `estopped` refusals say.
pub const LATCHED_MESSAGE: &str = "emergency stop is latched; POST /api/v1/estop/reset to release";

/// Latched flag plus a count of e-stops, so an operation can tell that one happened during it
/// even when it was reset since.
#[derive(Debug, Default)]
pub struct EstopLatch {
    latched: AtomicBool,
    trips: AtomicU64,
}

impl EstopLatch {
    pub fn new() -> Self {
        Self::default()
    }

    /// Latch; returns the new trip count.
    pub fn trip(&self) -> u64 {
        self.latched.store(true, Ordering::SeqCst);
        self.trips.fetch_add(1, Ordering::SeqCst) + 1
    }

    /// Release; true when it was latched.
    pub fn reset(&self) -> bool {
        self.latched.swap(false, Ordering::SeqCst)
    }

    pub fn is_latched(&self) -> bool {
        self.latched.load(Ordering::SeqCst)
    }

    /// How many e-stops there have been.
    pub fn trips(&self) -> u64 {
        self.trips.load(Ordering::SeqCst)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_latch_holds_until_reset_and_counts_trips() {
        let latch = EstopLatch::new();
        assert!(!latch.is_latched());
        assert!(!latch.reset(), "nothing to release");
        assert_eq!(latch.trip(), 1);
        assert_eq!(latch.trip(), 2);
        assert!(latch.is_latched());
        assert!(latch.reset());
        assert!(!latch.is_latched());
        assert_eq!(latch.trips(), 2, "the count survives the reset");
    }
}
