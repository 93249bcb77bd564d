//! The scan procedure as an explicit state machine.
//!
//! `Idle -> Approach -> Scan -> Retract -> Done`, and from any moving state to
//! `Aborted` on a safety condition. Every transition is logged with its reason.

use crate::anatomy::{VertebraLevel, typical_arc_from_s1};
use crate::config::{Scenario, Workspace};
use crate::hal::DeviceKind;
use nalgebra::Vector3;
use serde::Serialize;
use std::fmt;

/// First contact counts as reached within this much of the first-contact force (N),
/// since the force loop approaches its setpoint asymptotically.
pub const FIRST_CONTACT_TOLERANCE_N: f64 = 0.5;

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
        }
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

/// Limits and thresholds of the procedure, in SI units.
#[derive(Clone, Debug, PartialEq)]
pub struct ProcedureLimits {
    /// First-contact force (N).
    pub first_contact_n: f64,
    /// Touch force (N).
    pub touch_n: f64,
    /// F_crit (N).
    pub f_crit_n: f64,
    /// Contact threshold (N).
    pub contact_threshold_n: f64,
    /// Contact-loss grace (s).
    pub contact_grace_s: f64,
    /// Climb without an accepted detection that aborts (m).
    pub spine_lost: f64,
    /// Force sample timeout (s).
    pub sensor_timeout_s: f64,
    /// Frame timeout (s).
    pub frame_timeout_s: f64,
    /// Maximum approach travel (m).
    pub approach_max: f64,
    /// Retract distance (m).
    pub retract: f64,
    /// Scan top level.
    pub top: VertebraLevel,
    /// Scanned length at which the scan finishes (m): the configured cap, or the typical
    /// S1-to-top arc length for the patient's height.
    pub length: f64,
    /// Duration bound from the start (s).
    pub duration_s: f64,
    /// Workspace box in the init frame (mm).
    pub workspace: Workspace,
}

impl ProcedureLimits {
    /// The limits a scenario configures.
    pub fn from_scenario(s: &Scenario) -> Self {
        let c = &s.scan;
        Self {
            first_contact_n: c.first_contact_n,
            touch_n: c.touch_n,
            f_crit_n: s.limits.f_crit_n,
            contact_threshold_n: c.contact_threshold_n,
            contact_grace_s: c.contact_grace_s,
            spine_lost: c.spine_lost_mm * 1e-3,
            sensor_timeout_s: c.sensor_timeout_s,
            frame_timeout_s: c.frame_timeout_s,
            approach_max: c.approach_max_mm * 1e-3,
            retract: c.retract_mm * 1e-3,
            top: c.top,
            length: c.length_mm.map_or_else(
                || typical_arc_from_s1(c.top, s.patient.height_m),
                |l| l * 1e-3,
            ),
            duration_s: c.duration_limit_s(),
            workspace: c.workspace,
        }
    }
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

    fn safety(&mut self, i: &ProcedureInput) -> Option<AbortReason> {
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
                if i.unseen_length > l.spine_lost {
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
                if i.level >= l.top {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{Patient, Scenario};

    fn scenario() -> Scenario {
        Scenario::new("t", 0, Patient::default())
    }

    fn input(t: f64) -> ProcedureInput {
        ProcedureInput {
            t,
            force_n: Some(15.0),
            force_peak_n: Some(15.0),
            sensor_age_s: 0.01,
            frame_age_s: 0.05,
            non_finite: None,
            position_init: Vector3::zeros(),
            scanned_length: 0.0,
            unseen_length: 0.0,
            level: VertebraLevel::S1,
        }
    }

    /// A procedure already climbing.
    fn scanning() -> Procedure {
        let mut p = Procedure::new(ProcedureLimits::from_scenario(&scenario()));
        p.start(0.0, Vector3::zeros());
        assert_eq!(p.step(&input(0.1)).map(|t| t.to), Some(ScanState::Scan));
        p
    }

    fn aborts(p: &mut Procedure, i: ProcedureInput) -> AbortReason {
        let tr = p.step(&i).cloned();
        assert_eq!(p.state(), ScanState::Aborted, "{tr:?}");
        p.abort_reason().cloned().unwrap()
    }

    #[test]
    fn normal_run_logs_every_transition() {
        let mut p = Procedure::new(ProcedureLimits::from_scenario(&scenario()));
        assert_eq!(p.step(&input(0.0)), None, "idle ignores cycles");
        p.start(0.0, Vector3::zeros());
        let mut i = input(0.1);
        i.force_n = Some(3.0);
        assert_eq!(p.step(&i), None, "still approaching");
        i.force_n = Some(15.2);
        i.position_init.z = 0.02;
        assert_eq!(
            p.step(&i).unwrap().reason,
            TransitionReason::FirstContact { force_n: 15.2 }
        );
        i.t = 50.0;
        i.position_init.y = 0.3;
        i.scanned_length = 0.3;
        i.level = "T2".parse().unwrap();
        assert_eq!(p.step(&i), None);
        i.level = VertebraLevel::T1;
        assert_eq!(
            p.step(&i).unwrap().reason,
            TransitionReason::TopReached {
                level: VertebraLevel::T1
            }
        );
        i.position_init.z = 0.0;
        i.force_n = Some(0.0);
        assert_eq!(p.step(&i), None, "10 mm lifted is short of 30 mm");
        i.position_init.z = -0.011;
        assert_eq!(p.step(&i).unwrap().to, ScanState::Done);
        let states: Vec<_> = p.transitions().iter().map(|t| t.to).collect();
        assert_eq!(
            states,
            [
                ScanState::Approach,
                ScanState::Scan,
                ScanState::Retract,
                ScanState::Done
            ]
        );
        assert_eq!(p.step(&i), None, "done is final");
    }

    #[test]
    fn the_default_length_is_the_typical_arc_to_the_top() {
        let limits = ProcedureLimits::from_scenario(&scenario());
        let expected = typical_arc_from_s1(VertebraLevel::T1, 1.60);
        assert!((limits.length - expected).abs() < 1e-12);
    }

    #[test]
    fn length_cap_finishes() {
        let mut s = scenario();
        s.scan.length_mm = Some(100.0);
        let mut p = Procedure::new(ProcedureLimits::from_scenario(&s));
        p.start(0.0, Vector3::zeros());
        p.step(&input(0.1));
        let mut i = input(1.0);
        i.scanned_length = 0.0999;
        assert_eq!(p.step(&i), None);
        i.scanned_length = 0.1001;
        assert!(matches!(
            p.step(&i).unwrap().reason,
            TransitionReason::LengthReached { .. }
        ));
    }

    #[test]
    fn force_critical_aborts_from_every_moving_state() {
        for state in [ScanState::Approach, ScanState::Scan, ScanState::Retract] {
            let mut p = scanning();
            if state == ScanState::Approach {
                p = Procedure::new(ProcedureLimits::from_scenario(&scenario()));
                p.start(0.0, Vector3::zeros());
            } else if state == ScanState::Retract {
                let mut i = input(1.0);
                i.level = VertebraLevel::T1;
                p.step(&i);
            }
            assert_eq!(p.state(), state);
            let mut i = input(2.0);
            i.force_peak_n = Some(35.0);
            assert_eq!(
                aborts(&mut p, i),
                AbortReason::ForceCritical {
                    force_n: 35.0,
                    limit_n: 35.0
                }
            );
        }
    }

    #[test]
    fn non_finite_and_stale_sensor_abort() {
        let mut p = scanning();
        let mut i = input(1.0);
        i.non_finite = Some(DeviceKind::ForceSensor);
        assert_eq!(
            aborts(&mut p, i),
            AbortReason::NonFinite {
                device: DeviceKind::ForceSensor
            }
        );

        let mut p = scanning();
        let mut i = input(1.0);
        i.sensor_age_s = 0.2;
        assert!(matches!(aborts(&mut p, i), AbortReason::StaleSensor { .. }));

        let mut p = scanning();
        let mut i = input(1.0);
        i.sensor_age_s = f64::INFINITY;
        assert!(
            matches!(aborts(&mut p, i), AbortReason::StaleSensor { .. }),
            "no sample ever"
        );
    }

    #[test]
    fn stale_frames_abort_during_the_scan() {
        let mut p = scanning();
        let mut i = input(1.0);
        i.frame_age_s = 1.9;
        assert_eq!(p.step(&i), None);
        i.frame_age_s = 2.1;
        assert!(matches!(aborts(&mut p, i), AbortReason::StaleFrames { .. }));
    }

    #[test]
    fn contact_lost_aborts_after_grace_only() {
        let mut p = scanning();
        let mut i = input(1.0);
        i.force_n = Some(0.5);
        assert_eq!(p.step(&i), None);
        i.t = 1.4;
        assert_eq!(p.step(&i), None, "within the 0.5 s grace");
        i.force_n = Some(10.0);
        i.t = 1.45;
        assert_eq!(p.step(&i), None, "contact back resets the timer");
        i.force_n = Some(0.5);
        i.t = 1.5;
        assert_eq!(p.step(&i), None);
        i.t = 2.05;
        assert!(
            matches!(aborts(&mut p, i), AbortReason::ContactLost { duration_s, .. } if (duration_s - 0.55).abs() < 1e-9)
        );
    }

    #[test]
    fn climbing_blind_past_the_limit_aborts_with_the_distance() {
        let mut p = scanning();
        let mut i = input(1.0);
        i.unseen_length = 0.059;
        assert_eq!(p.step(&i), None, "a gap the filter bridges");
        i.unseen_length = 0.061;
        let r = aborts(&mut p, i);
        assert!(
            matches!(r, AbortReason::SpineLost { unseen_mm, limit_mm } if (unseen_mm - 61.0).abs() < 1e-9 && limit_mm == 60.0),
            "{r:?}"
        );
        assert!(
            r.to_string()
                .contains("no spinous process accepted over the last 61 mm")
        );
    }

    #[test]
    fn leaving_the_workspace_aborts() {
        let mut p = scanning();
        let mut i = input(1.0);
        i.position_init.x = 0.151;
        assert!(matches!(
            aborts(&mut p, i),
            AbortReason::OutsideWorkspace { .. }
        ));
        let mut p = scanning();
        let mut i = input(1.0);
        i.position_init.y = f64::NAN;
        assert!(
            matches!(aborts(&mut p, i), AbortReason::OutsideWorkspace { .. }),
            "NaN is outside"
        );
    }

    #[test]
    fn approach_without_contact_and_timeout_abort() {
        let mut p = Procedure::new(ProcedureLimits::from_scenario(&scenario()));
        p.start(0.0, Vector3::zeros());
        let mut i = input(1.0);
        i.force_n = Some(0.0);
        i.position_init.z = 0.101;
        assert!(matches!(aborts(&mut p, i), AbortReason::NoContact { .. }));

        let mut p = scanning();
        let limit = ProcedureLimits::from_scenario(&scenario()).duration_s;
        assert!(matches!(
            aborts(&mut p, input(limit + 1.0)),
            AbortReason::Timeout { .. }
        ));
    }

    #[test]
    fn external_abort_and_terminal_states() {
        let mut p = scanning();
        let tr = p
            .abort(1.0, AbortReason::Operator, Vector3::zeros())
            .cloned()
            .unwrap();
        assert_eq!((tr.from, tr.to), (ScanState::Scan, ScanState::Aborted));
        assert_eq!(
            p.abort(2.0, AbortReason::Operator, Vector3::zeros()),
            None,
            "only once"
        );
        assert_eq!(p.step(&input(3.0)), None);
        assert_eq!(p.transitions().len(), 3);
        assert!(tr.reason.to_string().contains("operator"));
    }
}
