//! The emulated UR controller: its registers, modes and the one program it runs.
//!
//! The emulator does not interpret URScript. It runs spinetwin's control program (known
//! by its marker line) as the program would run: each controller period it reads the
//! mode and twist registers and commands `speedl` or `stopl` on the simulated arm, and
//! `rtde_set_watchdog` stops it when the counter register stops changing. Any other
//! script is reported and not run.

use spinetwin_core::hal::{SpeedCommand, Twist};
use spinetwin_protocols::rtde::recipe::{Value, VarType};
use spinetwin_protocols::ur::program;
use spinetwin_protocols::ur::status::{
    RUNTIME_PLAYING, RUNTIME_STOPPED, SAFETY_NORMAL, SAFETY_PROTECTIVE_STOP,
    SAFETY_ROBOT_EMERGENCY_STOP,
};
use spinetwin_sim::robot::Ur5;

/// Registers per kind (0-47; 24-47 are the ones external RTDE clients use).
pub const REGISTERS: usize = 48;

/// Stop deceleration of a protective stop (m/s^2).
const PROTECTIVE_DECEL: f64 = 5.0;

/// The controller's state.
#[derive(Debug)]
pub struct Controller {
    /// `input_int_register_N`.
    pub int_in: [i32; REGISTERS],
    /// `input_double_register_N`.
    pub double_in: [f64; REGISTERS],
    /// `robot_mode`.
    pub robot_mode: i32,
    /// `safety_mode`.
    pub safety_mode: i32,
    /// `runtime_state`.
    pub runtime_state: u32,
    watchdog_hz: Option<f64>,
    last_counter: i32,
    counter_changed_at: f64,
    /// Why the program last stopped, for the log.
    pub stop_reason: Option<String>,
    /// Scripts received that were not spinetwin's program.
    pub foreign_scripts: u64,
    /// Scripts the script interface discarded (they break UR's program rules), and why
    /// the last one was.
    pub rejected_scripts: u64,
    /// Why the last discarded script was.
    pub last_rejection: Option<String>,
}

impl Default for Controller {
    fn default() -> Self {
        Self {
            int_in: [0; REGISTERS],
            double_in: [0.0; REGISTERS],
            robot_mode: spinetwin_protocols::ur::status::ROBOT_MODE_RUNNING,
            safety_mode: SAFETY_NORMAL,
            runtime_state: RUNTIME_STOPPED,
            watchdog_hz: None,
            last_counter: 0,
            counter_changed_at: 0.0,
            stop_reason: None,
            foreign_scripts: 0,
            rejected_scripts: 0,
            last_rejection: None,
        }
    }
}

/// Whether UR's script interface takes `text` as a program, by the rules of UR's script
/// manual (not by what our driver sends): the first line starts in column 1 with `def `
/// or `sec `, every line after it but the last is indented (blank lines aside), and the
/// last line is `end`. A text that breaks them is discarded, and whatever program was
/// running keeps running.
pub fn script_interface_accepts(text: &str) -> Result<(), String> {
    let lines: Vec<&str> = text.trim_end_matches(['\n', '\r']).lines().collect();
    let (Some(first), Some(last)) = (lines.first(), lines.last()) else {
        return Err("an empty script".into());
    };
    if !(first.starts_with("def ") || first.starts_with("sec ")) {
        return Err(format!(
            "the first line does not start with `def` or `sec`: {first:?}"
        ));
    }
    if last.trim_end() != "end" || lines.len() < 2 {
        return Err(format!("the last line is not `end`: {last:?}"));
    }
    for (i, l) in lines[1..lines.len() - 1].iter().enumerate() {
        if !l.trim().is_empty() && !l.starts_with([' ', '\t']) {
            return Err(format!("line {} is not indented: {l:?}", i + 2));
        }
    }
    Ok(())
}

/// The watchdog rate a script asks for: the second argument of `rtde_set_watchdog(`.
fn watchdog_of(script: &str) -> Option<f64> {
    let rest = script.split("rtde_set_watchdog(").nth(1)?;
    rest.split(',').nth(1)?.trim().parse().ok()
}

impl Controller {
    /// A script arrived on the script interface at wall time `wall` (s).
    pub fn script(&mut self, text: &str, wall: f64) {
        if let Err(why) = script_interface_accepts(text) {
            self.rejected_scripts += 1;
            self.last_rejection = Some(why);
            return;
        }
        if !text.contains(program::MARKER) {
            self.foreign_scripts += 1;
            return;
        }
        if self.safety_mode != SAFETY_NORMAL {
            self.stop_reason =
                Some("program refused: the robot is not in normal safety mode".into());
            return;
        }
        self.watchdog_hz = watchdog_of(text);
        self.runtime_state = RUNTIME_PLAYING;
        self.last_counter = self.int_in[program::REG_COUNTER as usize];
        self.counter_changed_at = wall;
        self.stop_reason = None;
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
        let counter = self.int_in[program::REG_COUNTER as usize];
        if counter != self.last_counter {
            self.last_counter = counter;
            self.counter_changed_at = wall;
        }
        if let Some(hz) = self.watchdog_hz {
            if wall - self.counter_changed_at > 1.0 / hz {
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

/// What the arm and the contact look like this instant, for the outputs: the status
/// the driver reads.
pub type Snapshot = spinetwin_protocols::ur::status::Status;

/// The type and value of an output variable; `None` for a name the emulator does not
/// know (the reply says `NOT_FOUND`). Besides what spinetwin reads, the names a UR
/// client library's receive interface asks an e-Series controller for are answered,
/// with zeros where the twin has nothing to say (currents, voltages, temperatures).
pub fn output(name: &str, s: &Snapshot) -> Option<Value> {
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
        n if register(n, "output_int_register_").is_some() => Value::Int32(0),
        n if register(n, "output_double_register_").is_some() => Value::Double(0.0),
        _ => return None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_script_interface_takes_one_def_end_program_and_discards_the_rest() {
        let ours = program::script(0.002, 10.0, [0.0, 0.0, 0.315, 0.0, 0.0, 0.0]);
        assert_eq!(script_interface_accepts(&ours), Ok(()));
        let mut c = Controller::default();
        c.script(&ours, 0.0);
        assert_eq!((c.runtime_state, c.rejected_scripts), (RUNTIME_PLAYING, 0));
        // What the driver once sent: the program, then a call after `end`. UR discards
        // it; the emulator now does too, and nothing runs.
        let old = format!("{ours}spinetwin_control()\n");
        let e = script_interface_accepts(&old).unwrap_err();
        assert!(e.contains("last line is not `end`"), "{e}");
        let mut c = Controller::default();
        c.script(&old, 0.0);
        assert_eq!((c.runtime_state, c.rejected_scripts), (RUNTIME_STOPPED, 1));
        // The other rules: column 1 `def`/`sec`, indented body.
        for (bad, says) in [
            ("  def f():\n  x = 1\nend\n", "first line"),
            ("def f():\nx = 1\nend\n", "line 2 is not indented"),
            ("def f():\n  x = 1\n", "last line"),
            ("", "empty"),
        ] {
            let e = script_interface_accepts(bad).unwrap_err();
            assert!(e.contains(says), "{bad:?}: {e}");
        }
        assert_eq!(
            script_interface_accepts("sec s():\n  x = 1\n\n  y = 2\nend"),
            Ok(())
        );
    }

    #[test]
    fn the_watchdog_rate_is_read_from_the_program() {
        let s = program::script(0.002, 12.5, [0.0; 6]);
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
