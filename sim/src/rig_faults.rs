//! Faults of the rig's other devices than the force sensor: the probe's frames stalling
//! and the arm's link going away. Each takes effect at the first event (a frame due, a
//! read of the arm) at or after its `at_s` and lasts `duration_s` from there, at least
//! that one event, as the force sensor's faults do (`ft300.rs`).

use crate::config::{Fault, FaultKind};

/// The configured faults of the frames and the arm, and when each took effect.
#[derive(Clone, Debug, Default)]
pub struct RigFaults {
    faults: Vec<Fault>,
    took_effect: Vec<Option<f64>>,
}

impl RigFaults {
    /// The faults of `all` that act on the frames or the arm (the others are the force
    /// sensor's); their indices in `all` are kept for the log.
    pub fn new(all: &[Fault]) -> Self {
        Self {
            faults: all.to_vec(),
            took_effect: vec![None; all.len()],
        }
    }

    /// Whether a fault of `kind` acts on the event at `t` (and note when it took effect).
    pub fn active(&mut self, kind: FaultKind, t: f64) -> bool {
        debug_assert!(matches!(
            kind,
            FaultKind::FrameStall | FaultKind::ArmLinkLoss
        ));
        for (f, start) in self.faults.iter().zip(self.took_effect.iter_mut()) {
            if f.kind != kind || t < f.at_s - 1e-9 {
                continue;
            }
            let s = *start.get_or_insert(t);
            if t == s || t < s + f.duration_s {
                return true;
            }
        }
        false
    }

    /// When each fault of `all` took effect, where it is one of this module's.
    pub fn took_effect(&self, index: usize) -> Option<Option<f64>> {
        let f = self.faults.get(index)?;
        matches!(f.kind, FaultKind::FrameStall | FaultKind::ArmLinkLoss)
            .then(|| self.took_effect[index])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fault(kind: FaultKind, at_s: f64, duration_s: f64) -> Fault {
        Fault {
            kind,
            at_s,
            duration_s,
            magnitude_n: 0.0,
        }
    }

    #[test]
    fn a_fault_takes_effect_at_the_first_event_after_its_time_and_lasts_its_duration() {
        let mut r = RigFaults::new(&[fault(FaultKind::FrameStall, 1.0, 0.25)]);
        // Frames at 10 fps with rounding: 0.9999999 is not yet 1.0, 1.1 is the first at or after.
        assert!(!r.active(FaultKind::FrameStall, 0.9));
        assert!(!r.active(FaultKind::ArmLinkLoss, 1.1));
        assert!(r.active(FaultKind::FrameStall, 1.1));
        assert!(r.active(FaultKind::FrameStall, 1.3));
        assert!(!r.active(FaultKind::FrameStall, 1.4));
        assert_eq!(r.took_effect(0), Some(Some(1.1)));
    }

    #[test]
    fn a_zero_duration_acts_on_one_event() {
        let mut r = RigFaults::new(&[
            fault(FaultKind::Spike, 0.0, 1.0),
            fault(FaultKind::ArmLinkLoss, 2.0, 0.0),
        ]);
        assert!(r.active(FaultKind::ArmLinkLoss, 2.004));
        assert!(!r.active(FaultKind::ArmLinkLoss, 2.014));
        // The force sensor's faults are not this module's.
        assert_eq!(r.took_effect(0), None);
        assert_eq!(r.took_effect(1), Some(Some(2.004)));
    }
}
