//! The control program the driver sends to the controller's script interface, and the
//! register layout it shares with the driver (and the emulator).
//!
//! The program first writes the session's token (chosen by the driver) to an output
//! register, then loops: it increments a heartbeat output register, and in mode 1 runs
//! `speedl` with the twist (base frame) and accelerations from the double registers for
//! one control period, in mode 0 `stopl` followed by `sync()` (so the loop always
//! consumes robot time). `rtde_set_watchdog` stops the program when the driver's counter
//! register stops changing, so a lost link or a stalled control loop brings the arm to
//! rest. The token and the heartbeat let the driver prove that the program running is
//! the one it sent, and that it is alive.

/// The script interface port (secondary client interface).
pub const SCRIPT_PORT: u16 = 30002;

/// Integer register the driver increments every command (the watchdog's variable).
pub const REG_COUNTER: u32 = 24;
/// Integer register holding the mode: 0 stop, 1 speed.
pub const REG_MODE: u32 = 25;
/// First of the six double registers holding the twist (m/s, rad/s; base frame).
pub const REG_TWIST: u32 = 24;
/// Double register: linear acceleration (m/s^2), also the stop deceleration.
pub const REG_ACCEL: u32 = 30;
/// Double register: angular acceleration (rad/s^2).
pub const REG_ACCEL_ROT: u32 = 31;

/// Output integer register holding the session token once the program runs.
pub const REG_TOKEN_OUT: u32 = 24;
/// Output integer register the program increments every loop.
pub const REG_HEARTBEAT_OUT: u32 = 25;

/// Mode value: bring the arm to rest.
pub const MODE_STOP: i32 = 0;
/// Mode value: follow the twist.
pub const MODE_SPEED: i32 = 1;

/// The line that names the program (the emulator recognises it by this).
pub const MARKER: &str = "# spinetwin control program v1";

/// The token the program of `text` writes to [`REG_TOKEN_OUT`], if it writes one.
pub fn token_of(text: &str) -> Option<i32> {
    let call = format!("write_output_integer_register({REG_TOKEN_OUT},");
    let rest = text.split(&call).nth(1)?;
    rest.split(')').next()?.trim().parse().ok()
}

/// The RTDE input names the driver writes, in recipe order.
pub fn input_names() -> Vec<String> {
    let mut v = vec![
        format!("input_int_register_{REG_COUNTER}"),
        format!("input_int_register_{REG_MODE}"),
    ];
    v.extend((0..6).map(|i| format!("input_double_register_{}", REG_TWIST + i)));
    v.push(format!("input_double_register_{REG_ACCEL}"));
    v.push(format!("input_double_register_{REG_ACCEL_ROT}"));
    v
}

/// The program text: one `def ... end` program (the controller runs it as it arrives).
/// `period_s`: one control period of the controller (0.008 s on
/// CB3, 0.002 s on e-Series); `watchdog_hz`: the least rate of driver commands;
/// `tcp`: the TCP offset from the flange (x, y, z m; rx, ry, rz rotation vector);
/// `token`: the session's token, which the program writes to [`REG_TOKEN_OUT`].
pub fn script(period_s: f64, watchdog_hz: f64, tcp: [f64; 6], token: i32) -> String {
    let twist: Vec<String> = (0..6)
        .map(|i| format!("read_input_float_register({})", REG_TWIST + i))
        .collect();
    format!(
        "def spinetwin_control():
  {MARKER}
  set_tcp(p[{tx:.6}, {ty:.6}, {tz:.6}, {rx:.6}, {ry:.6}, {rz:.6}])
  rtde_set_watchdog(\"input_int_register_{REG_COUNTER}\", {watchdog_hz}, \"stop\")
  write_output_integer_register({REG_TOKEN_OUT}, {token})
  heartbeat = 0
  while (True):
    heartbeat = heartbeat + 1
    write_output_integer_register({REG_HEARTBEAT_OUT}, heartbeat)
    if read_input_integer_register({REG_MODE}) == {MODE_SPEED}:
      speedl([{twist}], read_input_float_register({REG_ACCEL}), {period_s}, read_input_float_register({REG_ACCEL_ROT}))
    else:
      stopl(read_input_float_register({REG_ACCEL}))
      sync()
    end
  end
end
",
        tx = tcp[0],
        ty = tcp[1],
        tz = tcp[2],
        rx = tcp[3],
        ry = tcp[4],
        rz = tcp[5],
        twist = twist.join(", "),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_program_reads_the_registers_the_driver_writes() {
        let s = script(0.002, 10.0, [0.0, 0.0, 0.315, 0.0, 0.0, 0.0], 7071);
        assert!(s.contains(MARKER));
        assert!(s.contains("rtde_set_watchdog(\"input_int_register_24\", 10, \"stop\")"));
        for i in 24..=29 {
            assert!(s.contains(&format!("read_input_float_register({i})")));
        }
        assert!(s.contains("set_tcp(p[0.000000, 0.000000, 0.315000"));
        assert_eq!(input_names().len(), 10);
        // One `def ... end` program: the controller runs the definition itself, so there
        // is no call after `end` (UR's script interface discards such a text).
        assert!(s.starts_with("def spinetwin_control():\n"));
        assert!(s.ends_with("\nend\n"), "{s}");
        assert_eq!(s.matches("\nend\n").count(), 1);
        // The handshake: the token once, the heartbeat every loop; the stop branch
        // yields robot time.
        assert_eq!(token_of(&s), Some(7071));
        assert!(s.contains("write_output_integer_register(25, heartbeat)"));
        let stop = s.split("stopl(").nth(1).unwrap();
        assert!(stop.lines().nth(1).unwrap().trim() == "sync()", "{s}");
        assert_eq!(token_of("def f():\n  sync()\nend"), None);
    }
}
