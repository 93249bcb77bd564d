//! The scan procedure as an explicit state machine.
//!
//! `Idle -> Approach -> Scan -> Retract -> Done`, and from any moving state to
//! `Aborted` on a safety condition. Every transition is logged with its reason. The
//! states and transitions are in [`state`], the safety checks and abort reasons in
//! [`safety`], the limits in [`limits`].

mod limits;
mod safety;
mod state;
#[cfg(test)]
mod tests;

pub use limits::{FIRST_CONTACT_TOLERANCE_N, ProcedureLimits};
pub use safety::AbortReason;
pub use state::{ScanState, Transition, TransitionReason};

/// Share of the typical S1-to-top length the climb must have covered before the
/// perception's count to the top may end it. The count is right at the top on about two
/// scans in three and off by one on most others (README, "The control loop"), so it does
/// not end a climb before the length prior does; it names the levels.
pub const TOP_COUNT_MIN_FRACTION: f64 = 1.0;

use crate::anatomy::VertebraLevel;
use crate::hal::DeviceKind;
use nalgebra::Vector3;

/// What the procedure looks at each control cycle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ProcedureInput {
    /// Time (s).
    pub t: f64,
    /// Filtered contact force (N), if any sample has arrived.
    pub force_n: Option<f64>,
    /// Largest raw contact force among this cycle's samples (N).
    pub force_peak_n: Option<f64>,
    /// Age of the newest force sample (s); infinite if none came.
    pub sensor_age_s: f64,
    /// Time since the newest frame (s); infinite if none came.
    pub frame_age_s: f64,
    /// A device delivered a non-finite value this cycle.
    pub non_finite: Option<DeviceKind>,
    /// TCP position in the init frame (m).
    pub position_init: Vector3<f64>,
    /// Length climbed along the probe's +y since the scan phase began (m).
    pub scanned_length: f64,
    /// Length climbed since the last accepted detection, or since the scan phase began
    /// when there was none (m).
    pub unseen_length: f64,
    /// The counted vertebral level.
    pub level: VertebraLevel,
}

/// The procedure's state and its log.
#[derive(Clone, Debug)]
pub struct Procedure {
    limits: ProcedureLimits,
    state: ScanState,
    started_at: f64,
    entered_at: Vector3<f64>,
    contact_lost_since: Option<f64>,
    transitions: Vec<Transition>,
}

impl Procedure {
    /// The limits in force.
    pub fn limits(&self) -> &ProcedureLimits {
        &self.limits
    }

    /// An idle procedure.
    pub fn new(limits: ProcedureLimits) -> Self {
        Self {
            limits,
            state: ScanState::Idle,
            started_at: 0.0,
            entered_at: Vector3::zeros(),
            contact_lost_since: None,
            transitions: Vec::new(),
        }
    }

    /// The current state.
    pub fn state(&self) -> ScanState {
        self.state
    }

    /// Every transition so far.
    pub fn transitions(&self) -> &[Transition] {
        &self.transitions
    }

    /// The abort reason, if aborted.
    pub fn abort_reason(&self) -> Option<&AbortReason> {
        match self.transitions.last() {
            Some(Transition {
                to: ScanState::Aborted,
                reason: TransitionReason::Abort(r),
                ..
            }) => Some(r),
            _ => None,
        }
    }

    fn go(
        &mut self,
        t: f64,
        to: ScanState,
        reason: TransitionReason,
        position: Vector3<f64>,
    ) -> Option<&Transition> {
        let from = self.state;
        self.state = to;
        self.entered_at = position;
        self.contact_lost_since = None;
        self.transitions.push(Transition {
            t,
            from,
            to,
            reason,
        });
        self.transitions.last()
    }

    /// Start the approach.
    pub fn start(&mut self, t: f64, position_init: Vector3<f64>) -> Option<&Transition> {
        if self.state != ScanState::Idle {
            return None;
        }
        self.started_at = t;
        self.go(
            t,
            ScanState::Approach,
            TransitionReason::Started,
            position_init,
        )
    }

    /// Abort from any non-terminal state (device errors, operator stop).
    pub fn abort(
        &mut self,
        t: f64,
        reason: AbortReason,
        position_init: Vector3<f64>,
    ) -> Option<&Transition> {
        if self.state.is_terminal() {
            return None;
        }
        self.go(
            t,
            ScanState::Aborted,
            TransitionReason::Abort(reason),
            position_init,
        )
    }

    /// One control cycle: check the safety conditions, then the normal transitions.
    /// Returns the transition taken, if any.
    pub fn step(&mut self, i: &ProcedureInput) -> Option<&Transition> {
        if matches!(self.state, ScanState::Idle) || self.state.is_terminal() {
            return None;
        }
        if let Some(reason) = self.safety(i) {
            return self.go(
                i.t,
                ScanState::Aborted,
                TransitionReason::Abort(reason),
                i.position_init,
            );
        }
        let l = &self.limits;
        let force = i.force_n.unwrap_or(0.0);
        match self.state {
            ScanState::Approach if force >= l.first_contact_n - FIRST_CONTACT_TOLERANCE_N => self
                .go(
                    i.t,
                    ScanState::Scan,
                    TransitionReason::FirstContact { force_n: force },
                    i.position_init,
                ),
            ScanState::Scan => {
                let length = i.scanned_length;
                // A count to the top ends the climb only with the length prior: one extra
                // count (a misread depth drop) must not stop the scan a level short.
                if i.level >= l.top && length >= TOP_COUNT_MIN_FRACTION * l.length {
                    self.go(
                        i.t,
                        ScanState::Retract,
                        TransitionReason::TopReached { level: i.level },
                        i.position_init,
                    )
                } else if length >= l.length {
                    let reason = TransitionReason::LengthReached {
                        length_mm: length * 1e3,
                    };
                    self.go(i.t, ScanState::Retract, reason, i.position_init)
                } else if i.unseen_length > l.spine_lost {
                    // Safety let it through: near the top, the spine ended.
                    let reason = TransitionReason::SpineEnded {
                        length_mm: length * 1e3,
                        unseen_mm: i.unseen_length * 1e3,
                    };
                    self.go(i.t, ScanState::Retract, reason, i.position_init)
                } else {
                    None
                }
            }
            ScanState::Retract => {
                let lifted = self.entered_at.z - i.position_init.z;
                (lifted >= l.retract && force < l.touch_n)
                    .then(|| {
                        self.go(
                            i.t,
                            ScanState::Done,
                            TransitionReason::Retracted,
                            i.position_init,
                        )
                    })
                    .flatten()
            }
            _ => None,
        }
    }
}
