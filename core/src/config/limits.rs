use super::Workspace;
use crate::hal::{ArmLimits, WorkspaceBox};
use serde::{Deserialize, Serialize};

/// Safety limits of a scan (`[limits]`): what aborts it and what no command may ask
/// for (the loop's `LimitedArm` enforces the latter on every backend), kept apart from the gains, so a
/// gains file (`--gains`, `spinetwin tune`) can never carry or loosen a limit. A rig
/// file's `[limits]` tighten these further for a real rig.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Limits {
    /// Critical force F_crit (N): any raw force sample at or above it aborts the scan
    /// within one control cycle (the procedure's check).
    pub f_crit_n: f64,
    /// Largest TCP linear speed a command may ask for (mm/s).
    pub max_tcp_speed_mm_s: f64,
    /// Largest TCP angular speed a command may ask for (deg/s).
    pub max_tcp_rotation_deg_s: f64,
    /// Largest linear acceleration a command may ask for (mm/s^2).
    pub max_linear_accel_mm_s2: f64,
    /// Largest angular acceleration a command may ask for (deg/s^2).
    pub max_angular_accel_deg_s2: f64,
    /// Longest a speed command may stay valid (s): how soon a stalled loop stops the arm.
    pub max_hold_s: f64,
}

impl Default for Limits {
    fn default() -> Self {
        Self {
            f_crit_n: 35.0,
            max_tcp_speed_mm_s: 50.0,
            max_tcp_rotation_deg_s: 30.0,
            max_linear_accel_mm_s2: 500.0,
            max_angular_accel_deg_s2: 180.0,
            max_hold_s: 0.5,
        }
    }
}

impl Limits {
    /// The command-boundary bounds, in SI units, with the scan's workspace box (mm, init
    /// frame).
    pub fn arm(&self, workspace: &Workspace) -> ArmLimits {
        let m = |r: [f64; 2]| [r[0] * 1e-3, r[1] * 1e-3];
        ArmLimits {
            workspace: Some(WorkspaceBox {
                x: m(workspace.x_mm),
                y: m(workspace.y_mm),
                z: m(workspace.z_mm),
            }),
            max_linear_m_s: self.max_tcp_speed_mm_s * 1e-3,
            max_angular_rad_s: self.max_tcp_rotation_deg_s.to_radians(),
            max_linear_accel: self.max_linear_accel_mm_s2 * 1e-3,
            max_angular_accel: self.max_angular_accel_deg_s2.to_radians(),
            max_hold_s: self.max_hold_s,
        }
    }
}
