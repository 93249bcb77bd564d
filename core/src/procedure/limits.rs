//! The procedure's limits and thresholds, from a scenario.

use crate::anatomy::{VertebraLevel, typical_arc_from_s1};
use crate::config::{Scenario, Workspace};

/// First contact counts as reached within this much of the first-contact force (N),
/// since the force loop approaches its setpoint asymptotically.
pub const FIRST_CONTACT_TOLERANCE_N: f64 = 0.5;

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
    /// Past this fraction of `length`, climbing `spine_lost` without an accepted
    /// detection finishes the scan instead (the spine ended).
    pub spine_end_fraction: f64,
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
            spine_end_fraction: c.spine_end_fraction,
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
