use super::{DeviceError, Twist};
use nalgebra::Isometry3;

/// Joint positions (rad) and velocities (rad/s) of a 6-axis arm, base to wrist.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct JointState {
    /// Joint angles (rad).
    pub positions: [f64; 6],
    /// Joint velocities (rad/s).
    pub velocities: [f64; 6],
}

/// What the arm reports each control cycle.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ArmState {
    /// Time of the reading on the injected clock (s).
    pub t: f64,
    /// Pose of the TCP (probe face centre) in the robot base frame.
    pub base_from_tcp: Isometry3<f64>,
    /// TCP velocity, expressed in the base frame.
    pub tcp_twist_base: Twist,
    /// Joint state.
    pub joints: JointState,
}

/// A Cartesian velocity command in the TCP frame, like URScript `speedl(xd, a, t)`
/// (which takes the base frame; backends rotate it): the arm ramps toward `twist_tcp`
/// with at most `linear_accel` / `angular_accel`, and ramps down to rest when the
/// command is not renewed within `hold`.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SpeedCommand {
    /// Target TCP velocity, in the TCP frame.
    pub twist_tcp: Twist,
    /// Linear acceleration limit (m/s^2).
    pub linear_accel: f64,
    /// Angular acceleration limit (rad/s^2).
    pub angular_accel: f64,
    /// How long the command stays valid (s).
    pub hold: f64,
}

/// A robot arm that takes Cartesian velocity commands.
pub trait Arm {
    /// The latest state.
    fn state(&mut self) -> Result<ArmState, DeviceError>;
    /// Command a TCP-frame velocity (see [`SpeedCommand`]).
    fn speed_tcp(&mut self, command: &SpeedCommand) -> Result<(), DeviceError>;
    /// Bring the arm to rest with the given deceleration (m/s^2), like URScript `stopl`.
    fn stop(&mut self, decel: f64) -> Result<(), DeviceError>;
    /// The arm's latest pose and motion while [`Arm::state`] refuses because the arm
    /// stopped itself (a protective or emergency stop, its program stopped) over a
    /// healthy link: what the loop watches to see it come to rest after such an abort.
    /// `None` (the default) where the arm cannot be read at all.
    fn stopped_state(&mut self) -> Option<ArmState> {
        None
    }
}
