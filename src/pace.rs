//! `--realtime`: a simulated or replayed scan held to the wall clock, so that a person
//! can watch it live (in Rerun or 3D Slicer). An observer that sleeps at each control
//! cycle until the wall has caught up with the scan's own clock; it never speeds the
//! scan up, and the scan's clock stays the injected one.

use spinetwin_core::controller::CycleRecord;
use spinetwin_core::scan_loop::ScanObserver;
use std::time::{Duration, Instant};

/// Holds the scan's clock to the wall.
#[derive(Debug, Default)]
pub struct Pacer {
    origin: Option<(f64, Instant)>,
    /// Total time slept (s).
    pub slept_s: f64,
}

impl Pacer {
    /// A pacer that starts at the first cycle it sees.
    pub fn new() -> Self {
        Self::default()
    }

    /// Wait until the wall has run `t - t0` since the first cycle.
    pub fn wait_for(&mut self, t: f64) {
        let now = Instant::now();
        let Some((t0, w0)) = self.origin else {
            self.origin = Some((t, now));
            return;
        };
        let ahead = t - t0;
        if !(ahead.is_finite() && ahead > 0.0) {
            return;
        }
        let due = w0 + Duration::from_secs_f64(ahead);
        if due > now {
            let d = due - now;
            std::thread::sleep(d);
            self.slept_s += d.as_secs_f64();
        }
    }
}

impl ScanObserver for Pacer {
    fn on_cycle(&mut self, c: &CycleRecord) {
        self.wait_for(c.t);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_wall_keeps_up_with_the_scan_clock_and_never_runs_ahead_of_it() {
        let mut p = Pacer::new();
        let start = Instant::now();
        p.wait_for(10.0);
        for k in 1..=6 {
            p.wait_for(10.0 + 0.05 * f64::from(k));
        }
        let wall = start.elapsed().as_secs_f64();
        assert!(wall >= 0.3, "{wall} s for 0.3 s of scan");
        assert!(p.slept_s > 0.0);
        // A clock that goes back or a NaN is not waited for.
        let before = Instant::now();
        p.wait_for(f64::NAN);
        p.wait_for(5.0);
        assert!(before.elapsed().as_secs_f64() < 0.2);
    }
}
