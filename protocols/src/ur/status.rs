//! What the controller reports: the outputs the driver subscribes to, read into a
//! status, and the robot, safety and program modes with their meanings.

use crate::rtde::recipe::{Recipe, Value};

/// The outputs the driver asks for, in recipe order: the arm's state and modes, the
/// program's handshake registers (token, heartbeat), and the mode and twist input
/// registers read back (to confirm they were cleared before a program reads them).
pub const OUTPUTS: [&str; 18] = [
    "timestamp",
    "actual_q",
    "actual_qd",
    "actual_TCP_pose",
    "actual_TCP_speed",
    "actual_TCP_force",
    "robot_mode",
    "safety_mode",
    "runtime_state",
    "output_int_register_24",
    "output_int_register_25",
    "input_int_register_25",
    "input_double_register_24",
    "input_double_register_25",
    "input_double_register_26",
    "input_double_register_27",
    "input_double_register_28",
    "input_double_register_29",
];

/// `safety_mode` REDUCED.
pub const SAFETY_REDUCED: i32 = 2;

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
    /// The token the running program wrote (0 before any).
    pub program_token: i32,
    /// The running program's heartbeat.
    pub heartbeat: i32,
    /// The mode input register, read back.
    pub mode_input: i32,
    /// The twist input registers, read back.
    pub twist_input: [f64; 6],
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
        let int = |i: usize| match v[i] {
            Value::Int32(x) => Some(x),
            _ => None,
        };
        let double = |i: usize| match v[i] {
            Value::Double(x) => Some(x),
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
            program_token: int(9)?,
            heartbeat: int(10)?,
            mode_input: int(11)?,
            twist_input: [
                double(12)?,
                double(13)?,
                double(14)?,
                double(15)?,
                double(16)?,
                double(17)?,
            ],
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
            .chain(self.twist_input)
            .all(f64::is_finite)
    }

    /// Why the arm cannot move now, if it cannot. Reduced mode (safety mode 2: the
    /// safety system's reduced limits apply) counts as a reason when `stop_on_reduced`.
    pub fn fault(&self, stop_on_reduced: bool) -> Option<String> {
        if self.safety_mode == SAFETY_REDUCED && !stop_on_reduced {
            // Reported by the driver, not a fault for this rig.
        } else if self.safety_mode != SAFETY_NORMAL {
            let why = if self.safety_mode == SAFETY_REDUCED {
                " (the rig stops in reduced mode: `robot.stop_on_reduced_mode`)"
            } else {
                ""
            };
            return Some(format!(
                "safety mode {} ({}){why}",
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reduced_mode_is_a_fault_only_where_the_rig_says_so() {
        let mut s = Status {
            robot_mode: ROBOT_MODE_RUNNING,
            safety_mode: SAFETY_REDUCED,
            ..Status::default()
        };
        let e = s.fault(true).unwrap();
        assert!(
            e.contains("reduced (2)") && e.contains("stop_on_reduced_mode"),
            "{e}"
        );
        assert_eq!(s.fault(false), None);
        s.safety_mode = SAFETY_PROTECTIVE_STOP;
        assert!(s.fault(false).unwrap().contains("protective stop"));
        s.safety_mode = SAFETY_NORMAL;
        assert_eq!(s.fault(true), None);
    }
}
