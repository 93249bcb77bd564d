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

/// A clock that tests move from outside through a [`MockClockHandle`] (as a test holds
/// a hand on time while the code under test holds the clock): `now` is what the handle
/// last set; `sleep_until` moves time forward to its target, as a simulated clock does.
#[derive(Clone, Debug, Default)]
pub struct MockClock {
    now: std::rc::Rc<std::cell::Cell<f64>>,
}

/// The test's side of a [`MockClock`].
#[derive(Clone, Debug)]
pub struct MockClockHandle {
    now: std::rc::Rc<std::cell::Cell<f64>>,
}

impl MockClock {
    /// A clock at 0 s and the handle that moves it.
    pub fn mock() -> (Self, MockClockHandle) {
        let clock = Self::default();
        let handle = MockClockHandle {
            now: std::rc::Rc::clone(&clock.now),
        };
        (clock, handle)
    }
}

impl MockClockHandle {
    /// Set the time (s); it may go backwards (a test of a clock fault).
    pub fn set(&self, t: f64) {
        self.now.set(t);
    }

    /// Move the time forward by `dt` (s).
    pub fn advance(&self, dt: f64) {
        self.now.set(self.now.get() + dt);
    }

    /// The time the clock reads.
    pub fn now(&self) -> f64 {
        self.now.get()
    }
}

impl Clock for MockClock {
    fn now(&self) -> f64 {
        self.now.get()
    }
    fn sleep_until(&mut self, t: f64) -> Result<(), DeviceError> {
        if t > self.now.get() {
            self.now.set(t);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_handle_moves_the_clock_and_sleeping_moves_it_forward_only() {
        let (mut clock, hand) = MockClock::mock();
        assert_eq!(clock.now(), 0.0);
        hand.advance(1.5);
        assert_eq!(clock.now(), 1.5);
        clock.sleep_until(2.0).unwrap();
        assert_eq!((clock.now(), hand.now()), (2.0, 2.0));
        clock.sleep_until(1.0).unwrap();
        assert_eq!(clock.now(), 2.0, "sleeping never goes back");
        hand.set(0.5);
        assert_eq!(clock.now(), 0.5, "the test may");
    }
}
