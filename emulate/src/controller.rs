//! The emulated UR controller: its registers, modes and the program it runs.
//!
//! The emulator does not interpret URScript. It runs spinetwin's control program (known
//! by its marker line, checked by [`crate::script::check_structure`]) as the program
//! would run: it writes the program's token to its output register, and each controller
//! period increments the heartbeat register, reads the mode and twist registers and
//! commands `speedl` or `stopl` on the simulated arm; `rtde_set_watchdog` stops it when
//! the counter register stops changing. Any other script is counted and plays without
//! being interpreted (it holds the arm). A
//! pendant program may be playing from the start (it holds the arm and writes nothing);
//! a program that arrives replaces whatever runs, as on a controller; another client's
//! program plays the same way.

use spinetwin_core::hal::{SpeedCommand, Twist};
use spinetwin_protocols::rtde::recipe::{Value, VarType};
use spinetwin_protocols::ur::program;
use spinetwin_protocols::ur::status::{
    RUNTIME_PLAYING, RUNTIME_STOPPED, SAFETY_NORMAL, SAFETY_PROTECTIVE_STOP,
    SAFETY_ROBOT_EMERGENCY_STOP,
};
use spinetwin_sim::robot::Ur5;

pub use crate::script::script_interface_accepts;
use crate::script::{Discarded, check_structure, handshake_of};

/// Registers per kind (0-47; 24-47 are the ones external RTDE clients use).
pub const REGISTERS: usize = 48;

/// Stop deceleration of a protective stop (m/s^2).
const PROTECTIVE_DECEL: f64 = 5.0;

/// The program the controller runs.
#[derive(Clone, Debug, PartialEq)]
pub enum Program {
    /// spinetwin's control program, with the token it writes.
    Ours {
        /// The session token.
        token: i32,
    },
    /// Any other program, by name: one started on the pendant, or another client's
    /// script. The emulator does not run URScript: it holds the arm while it plays.
    Other(String),
}

impl Program {
    /// The name the dashboard server gives it.
    pub fn name(&self) -> &str {
        match self {
            Self::Ours { .. } => "spinetwin_control",
            Self::Other(n) => n,
        }
    }
}

/// The controller's state.
#[derive(Debug)]
pub struct Controller {
    /// `input_int_register_N`.
    pub int_in: [i32; REGISTERS],
    /// `input_double_register_N`.
    pub double_in: [f64; REGISTERS],
    /// `output_int_register_N`.
    pub int_out: [i32; REGISTERS],
    /// `robot_mode`.
    pub robot_mode: i32,
    /// `safety_mode`.
    pub safety_mode: i32,
    /// `runtime_state`.
    pub runtime_state: u32,
    /// The program loaded (running when `runtime_state` is PLAYING).
    pub program: Option<Program>,
    /// Whether the robot is in Remote Control (e-Series: programs from the network are
    /// refused otherwise).
    pub remote_control: bool,
    heartbeat: i32,
    watchdog_hz: Option<f64>,
    last_counter: i32,
    counter_changed_at: f64,
    /// Why the program last stopped, for the log.
    pub stop_reason: Option<String>,
    /// Scripts received that were not spinetwin's program.
    pub foreign_scripts: u64,
    /// Scripts the controller discarded (UR's rules, the socket, Local Control, an
    /// invalid program).
    pub rejected_scripts: u64,
    /// Why the last discarded script was.
    pub last_rejection: Option<Discarded>,
    /// Input packages that came before the session's Start (not taken).
    pub ignored_inputs: u64,
    /// Times the RTDE watchdog stopped the program.
    pub watchdog_trips: u64,
}

impl Default for Controller {
    fn default() -> Self {
        Self {
            int_in: [0; REGISTERS],
            double_in: [0.0; REGISTERS],
            int_out: [0; REGISTERS],
            robot_mode: spinetwin_protocols::ur::status::ROBOT_MODE_RUNNING,
            safety_mode: SAFETY_NORMAL,
            runtime_state: RUNTIME_STOPPED,
            program: None,
            remote_control: true,
            heartbeat: 0,
            watchdog_hz: None,
            last_counter: 0,
            counter_changed_at: 0.0,
            stop_reason: None,
            foreign_scripts: 0,
            rejected_scripts: 0,
            last_rejection: None,
            ignored_inputs: 0,
            watchdog_trips: 0,
        }
    }
}

/// The watchdog rate a script asks for: the second argument of `rtde_set_watchdog(`.
fn watchdog_of(script: &str) -> Option<f64> {
    let rest = script.split("rtde_set_watchdog(").nth(1)?;
    rest.split(',').nth(1)?.trim().parse().ok()
}

impl Controller {
    /// A controller with a pendant program named `name` already playing.
    pub fn with_pendant_program(name: &str) -> Self {
        Self {
            program: Some(Program::Other(name.into())),
            runtime_state: RUNTIME_PLAYING,
            ..Self::default()
        }
    }

    /// A script the script interface discarded, and why.
    pub fn discard(&mut self, why: Discarded) {
        self.rejected_scripts += 1;
        self.last_rejection = Some(why);
    }

    /// A script arrived on the script interface at wall time `wall` (s) on a socket the
    /// client read as UR asks. Whatever runs keeps running when it is discarded.
    pub fn script(&mut self, text: &str, wall: f64) {
        if let Err(why) = script_interface_accepts(text) {
            return self.discard(Discarded::Rules(why));
        }
        if !self.remote_control {
            return self.discard(Discarded::LocalControl);
        }
        if !text.contains(program::MARKER) {
            // Another client's program: it replaces whatever runs and plays (holding
            // the arm), as it would on a controller.
            self.foreign_scripts += 1;
            let name = text
                .lines()
                .next()
                .and_then(|l| l.split_whitespace().nth(1))
                .map_or("<script>", |n| n.split('(').next().unwrap_or(n));
            self.program = Some(Program::Other(name.to_owned()));
            self.runtime_state = RUNTIME_PLAYING;
            self.watchdog_hz = None;
            self.stop_reason = None;
            return;
        }
        if let Err(why) = check_structure(text) {
            return self.discard(Discarded::Structure(why));
        }
        if self.safety_mode != SAFETY_NORMAL {
            self.stop_reason =
                Some("program refused: the robot is not in normal safety mode".into());
            return;
        }
        let Some(token) = handshake_of(text) else {
            return self.discard(Discarded::Structure("no token register write".into()));
        };
        self.watchdog_hz = watchdog_of(text);
        self.program = Some(Program::Ours { token });
        self.runtime_state = RUNTIME_PLAYING;
        self.int_out[program::REG_TOKEN_OUT as usize] = token;
        self.heartbeat = 0;
        self.last_counter = self.int_in[program::REG_COUNTER as usize];
        self.counter_changed_at = wall;
        self.stop_reason = None;
    }

    /// The dashboard server's `stop`: stop the running program; `false` if none ran.
    pub fn dashboard_stop(&mut self, arm: &mut Ur5, t: f64) -> bool {
        if self.runtime_state != RUNTIME_PLAYING {
            return false;
        }
        self.stop_program("stopped from the dashboard server", arm, t);
        true
    }

    /// A protective stop (the emulator's fault injection): the arm stops, the program
    /// stops, the safety mode says so until cleared.
    pub fn protective_stop(&mut self, arm: &mut Ur5, t: f64) {
        self.safety_mode = SAFETY_PROTECTIVE_STOP;
        self.stop_program("protective stop", arm, t);
    }

    /// The robot's emergency stop: as a protective stop, with its own safety mode.
    pub fn emergency_stop(&mut self, arm: &mut Ur5, t: f64) {
        self.safety_mode = SAFETY_ROBOT_EMERGENCY_STOP;
        self.stop_program("emergency stop", arm, t);
    }

    /// Clear a protective stop (as an operator would on the pendant); the program stays
    /// stopped until a new one is sent.
    pub fn clear_stop(&mut self) {
        self.safety_mode = SAFETY_NORMAL;
    }

    fn stop_program(&mut self, why: &str, arm: &mut Ur5, t: f64) {
        if self.runtime_state == RUNTIME_PLAYING {
            self.stop_reason = Some(why.into());
        }
        self.runtime_state = RUNTIME_STOPPED;
        arm.stop(PROTECTIVE_DECEL, t);
    }

    /// One controller period of the program, at simulated time `t`. The watchdog runs
    /// on the wall clock (`wall`, s), as the inputs arrive by it: a simulation that
    /// falls behind and catches up does not starve it.
    pub fn period(&mut self, arm: &mut Ur5, t: f64, period_s: f64, wall: f64) {
        if self.runtime_state != RUNTIME_PLAYING {
            return;
        }
        if !matches!(self.program, Some(Program::Ours { .. })) {
            // Another program: it holds the arm and writes no register of ours.
            arm.stop(1.0, t);
            return;
        }
        self.heartbeat = self.heartbeat.wrapping_add(1);
        self.int_out[program::REG_HEARTBEAT_OUT as usize] = self.heartbeat;
        let counter = self.int_in[program::REG_COUNTER as usize];
        if counter != self.last_counter {
            self.last_counter = counter;
            self.counter_changed_at = wall;
        }
        if let Some(hz) = self.watchdog_hz {
            if wall - self.counter_changed_at > 1.0 / hz {
                self.watchdog_trips += 1;
                self.stop_program("RTDE watchdog: the inputs stopped changing", arm, t);
                return;
            }
        }
        let accel = self.double_in[program::REG_ACCEL as usize];
        if self.int_in[program::REG_MODE as usize] == program::MODE_SPEED {
            let r = program::REG_TWIST as usize;
            let v = &self.double_in[r..r + 6];
            let tcp_from_base = arm.tcp_pose().rotation.inverse();
            let lin = tcp_from_base * nalgebra::Vector3::new(v[0], v[1], v[2]);
            let ang = tcp_from_base * nalgebra::Vector3::new(v[3], v[4], v[5]);
            let cmd = SpeedCommand {
                twist_tcp: Twist {
                    linear: lin,
                    angular: ang,
                },
                linear_accel: accel,
                angular_accel: self.double_in[program::REG_ACCEL_ROT as usize],
                hold: 3.0 * period_s,
            };
            if cmd.twist_tcp.is_finite() && accel.is_finite() && accel > 0.0 {
                arm.command(&cmd, t);
            } else {
                self.stop_program("speedl with a non-finite or zero argument", arm, t);
            }
        } else {
            let decel = if accel.is_finite() && accel > 0.0 {
                accel
            } else {
                1.0
            };
            arm.stop(decel, t);
        }
    }

    /// Write an input variable; `false` if the name is not an input.
    pub fn write_input(&mut self, name: &str, v: Value) -> bool {
        if let Some(i) = register(name, "input_int_register_") {
            if let Value::Int32(x) = v {
                self.int_in[i] = x;
                return true;
            }
        }
        if let Some(i) = register(name, "input_double_register_") {
            if let Value::Double(x) = v {
                self.double_in[i] = x;
                return true;
            }
        }
        false
    }
}

fn register(name: &str, prefix: &str) -> Option<usize> {
    let i: usize = name.strip_prefix(prefix)?.parse().ok()?;
    (i < REGISTERS).then_some(i)
}

/// The type of an input variable the emulator accepts.
pub fn input_type(name: &str) -> Option<VarType> {
    if register(name, "input_int_register_").is_some() {
        Some(VarType::Int32)
    } else if register(name, "input_double_register_").is_some() {
        Some(VarType::Double)
    } else {
        None
    }
}

/// What the arm, the contact and the registers look like this instant, for the outputs.
#[derive(Clone, Copy, Debug)]
pub struct Snapshot {
    /// The arm's state and modes.
    pub status: spinetwin_protocols::ur::status::Status,
    /// `input_int_register_N` (read back as outputs).
    pub int_in: [i32; REGISTERS],
    /// `input_double_register_N` (read back as outputs).
    pub double_in: [f64; REGISTERS],
    /// `output_int_register_N`.
    pub int_out: [i32; REGISTERS],
}

impl Default for Snapshot {
    fn default() -> Self {
        Self {
            status: Default::default(),
            int_in: [0; REGISTERS],
            double_in: [0.0; REGISTERS],
            int_out: [0; REGISTERS],
        }
    }
}

/// The type and value of an output variable; `None` for a name the emulator does not
/// know (the reply says `NOT_FOUND`). Besides what spinetwin reads, the names a UR
/// client library's receive interface asks an e-Series controller for are answered,
/// with zeros where the twin has nothing to say (currents, voltages, temperatures).
pub fn output(name: &str, snap: &Snapshot) -> Option<Value> {
    let s = &snap.status;
    let z6 = Value::Vector6d([0.0; 6]);
    Some(match name {
        "timestamp" => Value::Double(s.timestamp),
        "actual_q" | "target_q" => Value::Vector6d(s.q),
        "actual_qd" | "target_qd" => Value::Vector6d(s.qd),
        "target_qdd"
        | "target_current"
        | "target_moment"
        | "actual_current"
        | "joint_control_output"
        | "actual_joint_voltage"
        | "payload_inertia" => z6,
        "joint_temperatures" => Value::Vector6d([30.0; 6]),
        "actual_TCP_pose" | "target_TCP_pose" => Value::Vector6d(s.tcp_pose),
        "actual_TCP_speed" | "target_TCP_speed" => Value::Vector6d(s.tcp_speed),
        "actual_TCP_force" | "ft_raw_wrench" => Value::Vector6d(s.tcp_force),
        "actual_digital_input_bits" | "actual_digital_output_bits" => Value::Uint64(0),
        "actual_execution_time" => Value::Double(0.1),
        "robot_mode" => Value::Int32(s.robot_mode),
        "joint_mode" => Value::Vector6Int32([253; 6]), // JOINT_RUNNING_MODE
        "safety_mode" | "safety_status" => Value::Int32(s.safety_mode),
        "actual_tool_accelerometer" => Value::Vector3d([0.0, 0.0, 9.81]),
        "payload_cog" => Value::Vector3d([0.0, 0.0, 0.1]),
        "speed_scaling" | "target_speed_fraction" => Value::Double(1.0),
        "actual_momentum"
        | "standard_analog_input0"
        | "standard_analog_input1"
        | "standard_analog_output0"
        | "standard_analog_output1"
        | "actual_robot_current" => Value::Double(0.0),
        "actual_main_voltage" | "actual_robot_voltage" => Value::Double(48.0),
        "payload" => Value::Double(1.0),
        "runtime_state" => Value::Uint32(s.runtime_state),
        "robot_status_bits" => Value::Uint32(0b1011), // power on, program running, ...
        "safety_status_bits" => Value::Uint32(u32::from(s.safety_mode == SAFETY_NORMAL)),
        n if register(n, "output_int_register_").is_some() => {
            Value::Int32(register(n, "output_int_register_").map_or(0, |i| snap.int_out[i]))
        }
        n if register(n, "output_double_register_").is_some() => Value::Double(0.0),
        n if register(n, "input_int_register_").is_some() => {
            Value::Int32(register(n, "input_int_register_").map_or(0, |i| snap.int_in[i]))
        }
        n if register(n, "input_double_register_").is_some() => {
            Value::Double(register(n, "input_double_register_").map_or(0.0, |i| snap.double_in[i]))
        }
        _ => return None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_program_runs_only_when_the_controller_would_take_it() {
        let ours = program::script(0.002, 10.0, [0.0, 0.0, 0.315, 0.0, 0.0, 0.0], 99);
        let mut c = Controller::default();
        c.script(&ours, 0.0);
        assert_eq!((c.runtime_state, c.rejected_scripts), (RUNTIME_PLAYING, 0));
        assert_eq!(c.program, Some(Program::Ours { token: 99 }));
        assert_eq!(c.int_out[program::REG_TOKEN_OUT as usize], 99);
        // What the driver once sent: a call after `end`. Discarded, nothing runs.
        let mut c = Controller::default();
        c.script(&format!("{ours}spinetwin_control()\n"), 0.0);
        assert_eq!((c.runtime_state, c.rejected_scripts), (RUNTIME_STOPPED, 1));
        // In Local Control the pendant program keeps playing.
        let mut c = Controller::with_pendant_program("pendant.urp");
        c.remote_control = false;
        c.script(&ours, 0.0);
        assert_eq!(c.last_rejection, Some(Discarded::LocalControl));
        assert_eq!(c.program, Some(Program::Other("pendant.urp".into())));
        assert_eq!(c.runtime_state, RUNTIME_PLAYING);
        // In Remote Control a valid program replaces it.
        c.remote_control = true;
        c.script(&ours, 0.0);
        assert_eq!(c.program, Some(Program::Ours { token: 99 }));
        // A foreign program is counted and plays (it holds the arm); ours is gone.
        c.script("def other():\n  movej([0,0,0,0,0,0])\nend\n", 0.0);
        assert_eq!((c.foreign_scripts, c.runtime_state), (1, RUNTIME_PLAYING));
        assert_eq!(c.program, Some(Program::Other("other".into())));
    }

    #[test]
    fn the_watchdog_rate_is_read_from_the_program() {
        let s = program::script(0.002, 12.5, [0.0; 6], 1);
        assert_eq!(watchdog_of(&s), Some(12.5));
        assert_eq!(watchdog_of("movej(q)"), None);
    }

    #[test]
    fn inputs_and_outputs_are_typed() {
        assert_eq!(input_type("input_int_register_24"), Some(VarType::Int32));
        assert_eq!(
            input_type("input_double_register_47"),
            Some(VarType::Double)
        );
        assert_eq!(input_type("input_double_register_48"), None);
        let mut c = Controller::default();
        assert!(c.write_input("input_int_register_25", Value::Int32(1)));
        assert!(!c.write_input("input_int_register_25", Value::Double(1.0)));
        assert_eq!(c.int_in[25], 1);
    }
}
