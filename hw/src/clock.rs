//! The wall clock of the hardware backend, as a handle: seconds since the handle's
//! epoch, the same epoch for every copy. The drivers stamp arrivals with the handle they
//! are given and the control loop reads the same one, so stamps and the loop agree
//! without a process-wide clock.

use spinetwin_core::hal::{Clock, DeviceError};
use std::time::{Duration, Instant};

/// A handle on the wall clock; copies share its epoch.
#[derive(Clone, Copy, Debug)]
pub struct WallClock {
    epoch: Instant,
}

impl WallClock {
    /// A clock whose epoch is now.
    pub fn new() -> Self {
        Self {
            epoch: Instant::now(),
        }
    }

    /// Seconds since the epoch (monotonic).
    pub fn now_s(&self) -> f64 {
        self.epoch.elapsed().as_secs_f64()
    }

    /// How long ago the Unix time `unix_s` (s since 1970, as a sender such as PLUS
    /// stamps its frames) was, by this computer's system clock (negative: in the future).
    pub fn age_of_unix(unix_s: f64) -> f64 {
        let now = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0.0, |d| d.as_secs_f64());
        now - unix_s
    }
}

impl Default for WallClock {
    fn default() -> Self {
        Self::new()
    }
}

/// As the core's [`Clock`]: `sleep_until` sleeps.
impl Clock for WallClock {
    fn now(&self) -> f64 {
        self.now_s()
    }

    fn sleep_until(&mut self, t: f64) -> Result<(), DeviceError> {
        let dt = t - self.now_s();
        if dt > 0.0 {
            std::thread::sleep(Duration::from_secs_f64(dt));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn copies_share_the_epoch_and_time_moves_on() {
        let a = WallClock::new();
        let b = a;
        let (ta, tb) = (a.now_s(), b.now_s());
        assert!(tb >= ta && tb - ta < 1.0);
        std::thread::sleep(Duration::from_millis(5));
        assert!(b.now_s() >= ta + 0.004);
        // A new handle has its own, later epoch.
        assert!(WallClock::new().now_s() < b.now_s());
    }
}
