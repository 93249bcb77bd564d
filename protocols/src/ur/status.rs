//! What the controller reports: the outputs the driver subscribes to, read into a
//! status, and the robot, safety and program modes with their meanings.

use crate::rtde::recipe::{Recipe, Value};

/// The outputs the driver asks for, in recipe order.
pub const OUTPUTS: [&str; 9] = [
    "timestamp",
    "actual_q",
    "actual_qd",
    "actual_TCP_pose",
    "actual_TCP_speed",
    "actual_TCP_force",
    "robot_mode",
    "safety_mode",
    "runtime_state",
];

/// `robot_mode` RUNNING.
pub const ROBOT_MODE_RUNNING: i32 = 7;
/// `safety_mode` NORMAL.
pub const SAFETY_NORMAL: i32 = 1;
/// `safety_mode` PROTECTIVE_STOP.
pub const SAFETY_PROTECTIVE_STOP: i32 = 3;
/// `safety_mode` ROBOT_EMERGENCY_STOP.
pub const SAFETY_ROBOT_EMERGENCY_STOP: i32 = 7;
/// `runtime_state` PLAYING (a program runs).
pub const RUNTIME_PLAYING: u32 = 2;
/// `runtime_state` STOPPED.
pub const RUNTIME_STOPPED: u32 = 1;

/// The name of a `robot_mode` value.
pub fn robot_mode_name(m: i32) -> &'static str {
    match m {
        -1 => "no controller",
        0 => "disconnected",
        1 => "confirm safety",
        2 => "booting",
        3 => "power off",
        4 => "power on",
        5 => "idle",
        6 => "backdrive",
        7 => "running",
        8 => "updating firmware",
        _ => "unknown",
    }
}

/// The name of a `safety_mode` value.
pub fn safety_mode_name(m: i32) -> &'static str {
    match m {
        1 => "normal",
        2 => "reduced",
        3 => "protective stop",
        4 => "recovery",
        5 => "safeguard stop",
        6 => "system emergency stop",
        7 => "robot emergency stop",
        8 => "violation",
        9 => "fault",
        10 => "validate joint id",
        11 => "undefined safety mode",
        12 => "automatic mode safeguard stop",
        13 => "system three-position enabling stop",
        _ => "unknown",
    }
}

/// The name of a `runtime_state` value.
pub fn runtime_state_name(s: u32) -> &'static str {
    match s {
        0 => "stopping",
        1 => "stopped",
        2 => "playing",
        3 => "pausing",
        4 => "paused",
        5 => "resuming",
        _ => "unknown",
    }
}

/// One data package read (and, in the emulator, what it sends).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Status {
    /// Controller time (s since its start).
    pub timestamp: f64,
    /// Joint angles (rad).
    pub q: [f64; 6],
    /// Joint speeds (rad/s).
    pub qd: [f64; 6],
    /// TCP pose: x, y, z (m) and rotation vector (rad), base frame.
    pub tcp_pose: [f64; 6],
    /// TCP speed: linear (m/s) and angular (rad/s), base frame.
    pub tcp_speed: [f64; 6],
    /// Generalised force at the TCP the controller estimates (N, N m).
    pub tcp_force: [f64; 6],
    /// `robot_mode`.
    pub robot_mode: i32,
    /// `safety_mode`.
    pub safety_mode: i32,
    /// `runtime_state`.
    pub runtime_state: u32,
}

impl Status {
    /// Read the values of a package laid out by the driver's output recipe (names in
    /// [`OUTPUTS`] order); `None` if a value has another type.
    pub fn from_values(recipe: &Recipe, v: &[Value]) -> Option<Self> {
        if recipe.names.len() != OUTPUTS.len() || v.len() != OUTPUTS.len() {
            return None;
        }
        let d6 = |i: usize| match v[i] {
            Value::Vector6d(x) => Some(x),
            _ => None,
        };
        Some(Self {
            timestamp: match v[0] {
                Value::Double(x) => x,
                _ => return None,
            },
            q: d6(1)?,
            qd: d6(2)?,
            tcp_pose: d6(3)?,
            tcp_speed: d6(4)?,
            tcp_force: d6(5)?,
            robot_mode: match v[6] {
                Value::Int32(x) => x,
                _ => return None,
            },
            safety_mode: match v[7] {
                Value::Int32(x) => x,
                _ => return None,
            },
            runtime_state: match v[8] {
                Value::Uint32(x) => x,
                _ => return None,
            },
        })
    }

    /// Everything finite.
    pub fn is_finite(&self) -> bool {
        std::iter::once(self.timestamp)
            .chain(self.q)
            .chain(self.qd)
            .chain(self.tcp_pose)
            .chain(self.tcp_speed)
            .chain(self.tcp_force)
            .all(f64::is_finite)
    }

    /// Why the arm cannot move now, if it cannot.
    pub fn fault(&self) -> Option<String> {
        if self.safety_mode != SAFETY_NORMAL {
            return Some(format!(
                "safety mode {} ({})",
                safety_mode_name(self.safety_mode),
                self.safety_mode
            ));
        }
        if self.robot_mode != ROBOT_MODE_RUNNING {
            return Some(format!(
                "robot mode {} ({})",
                robot_mode_name(self.robot_mode),
                self.robot_mode
            ));
        }
        None
    }
}
