//! Where the procedure is and how it got there: the states and the logged transitions.

use super::AbortReason;
use crate::anatomy::VertebraLevel;
use serde::Serialize;
use std::fmt;

/// Where the procedure is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ScanState {
    /// Not started.
    Idle,
    /// Moving along the probe axis toward the skin until the first-contact force.
    Approach,
    /// Climbing the spine under force, image and moment control.
    Scan,
    /// Lifting the probe off the skin.
    Retract,
    /// Finished normally.
    Done,
    /// Stopped for safety.
    Aborted,
}

impl ScanState {
    /// Whether the procedure has ended (normally or not).
    pub fn is_terminal(self) -> bool {
        matches!(self, Self::Done | Self::Aborted)
    }
}

impl fmt::Display for ScanState {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Idle => "idle",
            Self::Approach => "approach",
            Self::Scan => "scan",
            Self::Retract => "retract",
            Self::Done => "done",
            Self::Aborted => "aborted",
        })
    }
}

/// Why a transition happened.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum TransitionReason {
    /// The procedure was started.
    Started,
    /// The contact force reached first contact.
    FirstContact {
        /// The force (N).
        force_n: f64,
    },
    /// The counted level reached the configured top.
    TopReached {
        /// The level.
        level: VertebraLevel,
    },
    /// The scanned length reached the configured cap.
    LengthReached {
        /// Scanned length (mm).
        length_mm: f64,
    },
    /// No spinous process was accepted over the spine-lost distance, after most of the
    /// expected length was climbed: the spine ended above the top level (a curved spine
    /// is shorter along the climb than the typical arc the length comes from).
    SpineEnded {
        /// Scanned length (mm).
        length_mm: f64,
        /// Of it, climbed without an accepted detection (mm).
        unseen_mm: f64,
    },
    /// The probe is off the skin and far enough away.
    Retracted,
    /// A safety condition.
    Abort(AbortReason),
}

impl fmt::Display for TransitionReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Started => write!(f, "started"),
            Self::FirstContact { force_n } => write!(f, "first contact at {force_n:.1} N"),
            Self::TopReached { level } => write!(f, "reached {level}"),
            Self::LengthReached { length_mm } => write!(f, "scanned {length_mm:.0} mm"),
            Self::SpineEnded {
                length_mm,
                unseen_mm,
            } => write!(
                f,
                "spine ended: no spinous process over the last {unseen_mm:.0} mm, after {length_mm:.0} mm"
            ),
            Self::Retracted => write!(f, "retracted"),
            Self::Abort(r) => write!(f, "abort: {r}"),
        }
    }
}

/// One logged transition.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Transition {
    /// When (s).
    pub t: f64,
    /// From.
    pub from: ScanState,
    /// To.
    pub to: ScanState,
    /// Why.
    pub reason: TransitionReason,
}
