//! The dashboard server (port 29999) as UR documents it: a greeting, then one reply a
//! line to each command. It answers the commands a driver uses to find and stop the
//! running program and to check Remote Control; anything else is not understood.

use super::controller::Controller;
use super::net::Conn;
use spinetwin_protocols::ur::Generation;
use spinetwin_protocols::ur::dashboard::{
    GREETING, IS_IN_REMOTE_CONTROL, NOT_UNDERSTOOD, POLYSCOPE_VERSION, PROGRAM_STATE, ProgramState,
    QUIT, RUNNING, STOP,
};
use spinetwin_protocols::ur::status::RUNTIME_PLAYING;
use spinetwin_sim::robot::Ur5;

/// Longest command line kept (bytes); a longer one closes the connection.
const MAX_LINE: usize = 4096;

/// One dashboard client.
#[derive(Debug)]
pub struct Client {
    /// The connection.
    pub conn: Conn,
    line: Vec<u8>,
}

impl Client {
    /// A client that just connected: greet it.
    pub fn new(mut conn: Conn) -> Self {
        conn.send(format!("{GREETING}\n").as_bytes());
        Self {
            conn,
            line: Vec::new(),
        }
    }

    /// Answer every complete command line; each command is also appended to `log`.
    pub fn serve(
        &mut self,
        ctl: &mut Controller,
        arm: &mut Ur5,
        t: f64,
        generation: Generation,
        log: &mut Vec<String>,
    ) {
        self.conn.read_available(&mut self.line);
        while let Some(end) = self.line.iter().position(|b| *b == b'\n') {
            let raw: Vec<u8> = self.line.drain(..=end).collect();
            let cmd = String::from_utf8_lossy(&raw).trim().to_owned();
            log.push(cmd.clone());
            let reply = answer(&cmd, ctl, arm, t, generation);
            self.conn.send(format!("{reply}\n").as_bytes());
            if cmd == QUIT {
                self.conn.flush();
                self.conn.close();
                return;
            }
        }
        if self.line.len() > MAX_LINE {
            self.conn.close();
        }
    }
}

fn answer(cmd: &str, ctl: &mut Controller, arm: &mut Ur5, t: f64, g: Generation) -> String {
    let playing = ctl.runtime_state == RUNTIME_PLAYING;
    let name = ctl
        .program
        .as_ref()
        .map_or_else(|| "<unnamed>".to_owned(), |p| p.name().to_owned());
    match cmd {
        RUNNING => format!("Program running: {playing}"),
        PROGRAM_STATE => {
            let state = if playing {
                ProgramState::Playing
            } else {
                ProgramState::Stopped
            };
            format!("{} {name}", state.word())
        }
        // In Local Control the server refuses what would change the robot.
        STOP if g == Generation::ESeries && !ctl.remote_control => {
            "Failed to execute: stop (the robot is in Local Control)".into()
        }
        STOP => {
            if ctl.dashboard_stop(arm, t) {
                "Stopped".into()
            } else {
                "Failed to execute: stop".into()
            }
        }
        IS_IN_REMOTE_CONTROL if g == Generation::ESeries => ctl.remote_control.to_string(),
        POLYSCOPE_VERSION => match g {
            Generation::ESeries => "URSoftware 5.11.6.108 (emulated)".into(),
            Generation::Cb3 => "URSoftware 3.15.8.106339 (emulated)".into(),
        },
        QUIT => "Disconnected".into(),
        "get serial number" => "20205500001".into(),
        "get robot model" => "UR5".into(),
        "robotmode" => "Robotmode: RUNNING".into(),
        "safetymode" => format!("Safetymode: {}", safety_word(ctl.safety_mode)),
        "safetystatus" => format!("Safetystatus: {}", safety_word(ctl.safety_mode)),
        "get loaded program" => match &ctl.program {
            Some(p) => format!("Loaded program: {}", p.name()),
            None => "No program loaded".into(),
        },
        "close popup" => "closing popup".into(),
        c if c.starts_with("popup ") => "showing popup".into(),
        _ => format!("{NOT_UNDERSTOOD}: '{cmd}'"),
    }
}

fn safety_word(mode: i32) -> &'static str {
    match mode {
        1 => "NORMAL",
        2 => "REDUCED",
        3 => "PROTECTIVE_STOP",
        7 => "ROBOT_EMERGENCY_STOP",
        _ => "FAULT",
    }
}
