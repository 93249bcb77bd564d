use super::DeviceError;

/// The source of time for the control loop.
///
/// The simulation drives it (sleeping steps the physics, so a scan runs deterministically
/// and faster than real time); the hardware backend reads the wall clock.
pub trait Clock {
    /// Seconds since the clock's epoch.
    fn now(&self) -> f64;
    /// Block (or, in simulation, advance the world) until `now() >= t`.
    fn sleep_until(&mut self, t: f64) -> Result<(), DeviceError>;
}

/// A clock that only moves when told: for unit tests and offline replay.
#[derive(Clone, Debug, Default)]
pub struct ManualClock {
    now: f64,
}

impl ManualClock {
    /// A clock at `t` seconds.
    pub fn at(t: f64) -> Self {
        Self { now: t }
    }
}

impl Clock for ManualClock {
    fn now(&self) -> f64 {
        self.now
    }
    fn sleep_until(&mut self, t: f64) -> Result<(), DeviceError> {
        self.now = self.now.max(t);
        Ok(())
    }
}
