//! The safety checks: every abort the procedure takes on its own (F_crit among them),
//! run before the normal transitions each cycle.

use super::{Procedure, ProcedureInput, ScanState};
use crate::hal::DeviceKind;
use serde::Serialize;
use std::fmt;

/// Why a scan was aborted.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum AbortReason {
    /// A force sample reached F_crit.
    ForceCritical {
        /// The sample (N).
        force_n: f64,
        /// F_crit (N).
        limit_n: f64,
    },
    /// A device delivered a non-finite value.
    NonFinite {
        /// The device.
        device: DeviceKind,
    },
    /// The newest force sample is too old (or none ever came).
    StaleSensor {
        /// Its age (s).
        age_s: f64,
        /// The limit (s).
        limit_s: f64,
    },
    /// No ultrasound frame for too long.
    StaleFrames {
        /// Time since the last frame (s).
        age_s: f64,
        /// The limit (s).
        limit_s: f64,
    },
    /// The climb went too far without an accepted detection of the spinous process.
    SpineLost {
        /// Climb since the last accepted detection (mm).
        unseen_mm: f64,
        /// The limit (mm).
        limit_mm: f64,
    },
    /// Contact force below threshold for too long during the climb.
    ContactLost {
        /// How long (s).
        duration_s: f64,
        /// The grace period (s).
        grace_s: f64,
    },
    /// The TCP left the workspace box.
    OutsideWorkspace {
        /// The TCP position in the init frame (mm).
        position_mm: [f64; 3],
    },
    /// The approach travelled its maximum without reaching first contact.
    NoContact {
        /// Travel (mm).
        travel_mm: f64,
    },
    /// The scan ran past its duration bound.
    Timeout {
        /// The bound (s).
        limit_s: f64,
    },
    /// A device reported an error.
    Device {
        /// The device.
        device: DeviceKind,
        /// Its message.
        detail: String,
    },
    /// The operator stopped the scan.
    Operator,
    /// The force sensor could not be zeroed out of contact.
    NotZeroed {
        /// Why.
        detail: String,
    },
}

impl fmt::Display for AbortReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::ForceCritical { force_n, limit_n } => {
                write!(f, "force {force_n:.1} N reached F_crit {limit_n:.1} N")
            }
            Self::NonFinite { device } => write!(f, "non-finite value from the {device}"),
            Self::StaleSensor { age_s, limit_s } => {
                write!(
                    f,
                    "force sensor silent for {age_s:.3} s (limit {limit_s:.3} s)"
                )
            }
            Self::StaleFrames { age_s, limit_s } => {
                write!(
                    f,
                    "no ultrasound frame for {age_s:.2} s (limit {limit_s:.2} s)"
                )
            }
            Self::SpineLost {
                unseen_mm,
                limit_mm,
            } => write!(
                f,
                "no spinous process accepted over the last {unseen_mm:.0} mm of climb (limit {limit_mm:.0} mm)"
            ),
            Self::ContactLost {
                duration_s,
                grace_s,
            } => {
                write!(
                    f,
                    "contact lost for {duration_s:.2} s (grace {grace_s:.2} s)"
                )
            }
            Self::OutsideWorkspace { position_mm: p } => {
                write!(
                    f,
                    "TCP left the workspace at ({:.0}, {:.0}, {:.0}) mm in the init frame",
                    p[0], p[1], p[2]
                )
            }
            Self::NoContact { travel_mm } => {
                write!(f, "no contact after {travel_mm:.0} mm of approach")
            }
            Self::Timeout { limit_s } => {
                write!(f, "scan exceeded its {limit_s:.0} s duration bound")
            }
            Self::Device { device, detail } => write!(f, "{device} error: {detail}"),
            Self::Operator => write!(f, "stopped by the operator"),
            Self::NotZeroed { detail } => write!(f, "force sensor not zeroed: {detail}"),
        }
    }
}

impl Procedure {
    /// The first safety condition `i` breaks, if any.
    pub(super) fn safety(&mut self, i: &ProcedureInput) -> Option<AbortReason> {
        let l = &self.limits;
        if let Some(device) = i.non_finite {
            return Some(AbortReason::NonFinite { device });
        }
        if let Some(f) = i.force_peak_n.filter(|f| *f >= l.f_crit_n) {
            return Some(AbortReason::ForceCritical {
                force_n: f,
                limit_n: l.f_crit_n,
            });
        }
        let sensor_fresh = i.sensor_age_s <= l.sensor_timeout_s;
        if !sensor_fresh {
            return Some(AbortReason::StaleSensor {
                age_s: i.sensor_age_s,
                limit_s: l.sensor_timeout_s,
            });
        }
        let p = i.position_init * 1e3;
        let w = &l.workspace;
        let inside = |v: f64, r: [f64; 2]| v >= r[0] && v <= r[1];
        if !(inside(p.x, w.x_mm) && inside(p.y, w.y_mm) && inside(p.z, w.z_mm)) {
            return Some(AbortReason::OutsideWorkspace {
                position_mm: [p.x, p.y, p.z],
            });
        }
        if i.t - self.started_at > l.duration_s {
            return Some(AbortReason::Timeout {
                limit_s: l.duration_s,
            });
        }
        match self.state {
            ScanState::Approach => {
                let travel = i.position_init.z - self.entered_at.z;
                (travel > l.approach_max).then_some(AbortReason::NoContact {
                    travel_mm: travel * 1e3,
                })
            }
            ScanState::Scan => {
                let frames_fresh = i.frame_age_s <= l.frame_timeout_s;
                if !frames_fresh {
                    return Some(AbortReason::StaleFrames {
                        age_s: i.frame_age_s,
                        limit_s: l.frame_timeout_s,
                    });
                }
                // Past most of the expected length the spine may simply have ended:
                // the normal transitions finish the scan there.
                let near_top = i.scanned_length >= l.spine_end_fraction * l.length;
                if i.unseen_length > l.spine_lost && !near_top {
                    return Some(AbortReason::SpineLost {
                        unseen_mm: i.unseen_length * 1e3,
                        limit_mm: l.spine_lost * 1e3,
                    });
                }
                let in_contact = i.force_n.is_some_and(|f| f >= l.contact_threshold_n);
                if in_contact {
                    self.contact_lost_since = None;
                    return None;
                }
                let since = *self.contact_lost_since.get_or_insert(i.t);
                let duration_s = i.t - since;
                (duration_s > l.contact_grace_s).then_some(AbortReason::ContactLost {
                    duration_s,
                    grace_s: l.contact_grace_s,
                })
            }
            _ => None,
        }
    }
}
