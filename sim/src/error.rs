//! Errors of the simulation backend.

/// Building or running the simulation failed.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// The robot description could not be parsed.
    #[error("cannot load the robot description")]
    Urdf {
        /// The parser's error.
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// The robot description has a joint the simulation cannot use.
    #[error("robot description: {detail}")]
    UnusableJoint {
        /// What is wrong.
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
