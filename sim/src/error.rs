//! Errors of the simulation backend.

/// Building or running the simulation failed.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// The robot description could not be loaded.
    #[error("cannot load the robot description: {detail}")]
    Urdf {
        /// What went wrong.
        detail: String,
    },
    /// The robot description lacks a link or joint the simulation needs.
    #[error("robot description has no {what}")]
    MissingPart {
        /// The missing part.
        what: String,
    },
    /// No joint configuration reaches the requested start pose.
    #[error(
        "start pose unreachable: position error {position_error_mm:.2} mm, orientation error {angle_error_deg:.2} deg after inverse kinematics"
    )]
    Unreachable {
        /// Remaining position error (mm).
        position_error_mm: f64,
        /// Remaining orientation error (deg).
        angle_error_deg: f64,
    },
}
