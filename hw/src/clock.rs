//! The wall clock of the hardware backend: seconds since the process's first reading.
//! Drivers stamp arrivals with [`wall_now`], the control loop reads the same epoch
//! through [`WallClock`].

use spinetwin_core::hal::{Clock, DeviceError};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

fn epoch() -> Instant {
    static EPOCH: OnceLock<Instant> = OnceLock::new();
    *EPOCH.get_or_init(Instant::now)
}

/// Seconds since the process's epoch (monotonic).
pub fn wall_now() -> f64 {
    epoch().elapsed().as_secs_f64()
}

/// The wall clock as the core's [`Clock`]: `sleep_until` sleeps.
#[derive(Clone, Copy, Debug, Default)]
pub struct WallClock;

impl Clock for WallClock {
    fn now(&self) -> f64 {
        wall_now()
    }

    fn sleep_until(&mut self, t: f64) -> Result<(), DeviceError> {
        let dt = t - wall_now();
        if dt > 0.0 {
            std::thread::sleep(Duration::from_secs_f64(dt));
        }
        Ok(())
    }
}

/// The wall clock, stopped by a flag (set by Ctrl-C): once set, `sleep_until` fails, so
/// the control loop aborts and stops the arm.
#[derive(Clone, Debug)]
pub struct StoppableClock {
    /// Set to stop.
    pub stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
}

impl Clock for StoppableClock {
    fn now(&self) -> f64 {
        wall_now()
    }

    fn sleep_until(&mut self, t: f64) -> Result<(), DeviceError> {
        if self.stop.load(std::sync::atomic::Ordering::Relaxed) {
            return Err(DeviceError::Fault {
                device: spinetwin_core::hal::DeviceKind::Clock,
                detail: "stopped by the operator (Ctrl-C)".into(),
            });
        }
        WallClock.sleep_until(t)
    }
}
