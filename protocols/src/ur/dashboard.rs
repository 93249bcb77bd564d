//! The controller's dashboard server (port 29999): one text command a line, one reply
//! a line, after a greeting. The commands the driver uses and how their replies read
//! (UR's dashboard server documentation, CB3 3.x and e-Series 5.x).

/// The dashboard server's port.
pub const PORT: u16 = 29999;

/// The greeting's start.
pub const GREETING: &str = "Connected: Universal Robots Dashboard Server";

/// Ask whether a program runs: `Program running: true|false`.
pub const RUNNING: &str = "running";
/// Ask the program state: `PLAYING|PAUSED|STOPPED <name>`.
pub const PROGRAM_STATE: &str = "programState";
/// Stop the running program: `Stopped` or `Failed to execute: stop`.
pub const STOP: &str = "stop";
/// Ask whether the robot is in Remote Control (PolyScope 5.6 and later): `true|false`.
pub const IS_IN_REMOTE_CONTROL: &str = "is in remote control";
/// Ask the PolyScope version: `URSoftware 5.11.6.108 (...)`.
pub const POLYSCOPE_VERSION: &str = "PolyscopeVersion";
/// Close the connection: `Disconnected`.
pub const QUIT: &str = "quit";

/// The start of a reply to a command the server does not know (an older PolyScope).
pub const NOT_UNDERSTOOD: &str = "could not understand";

/// Where a program is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ProgramState {
    /// Running.
    Playing,
    /// Paused.
    Paused,
    /// Not running.
    Stopped,
}

impl ProgramState {
    /// The reply's word.
    pub fn word(self) -> &'static str {
        match self {
            Self::Playing => "PLAYING",
            Self::Paused => "PAUSED",
            Self::Stopped => "STOPPED",
        }
    }
}

/// A `programState` reply: the state and the loaded program's name.
pub fn parse_program_state(reply: &str) -> Option<(ProgramState, String)> {
    let reply = reply.trim();
    let (word, name) = reply.split_once(' ').unwrap_or((reply, ""));
    let state = match word {
        "PLAYING" => ProgramState::Playing,
        "PAUSED" => ProgramState::Paused,
        "STOPPED" => ProgramState::Stopped,
        _ => return None,
    };
    Some((state, name.trim().to_owned()))
}

/// A `running` reply.
pub fn parse_running(reply: &str) -> Option<bool> {
    match reply.trim().strip_prefix("Program running:")?.trim() {
        "true" | "True" => Some(true),
        "false" | "False" => Some(false),
        _ => None,
    }
}

/// What an `is in remote control` reply says.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RemoteControl {
    /// Remote Control: programs from the network are taken.
    On,
    /// Local Control: the controller refuses programs from the network.
    Off,
    /// The server does not know the command (CB3, PolyScope before 5.6): there is no
    /// such mode.
    NoSuchMode,
}

/// An `is in remote control` reply.
pub fn parse_remote_control(reply: &str) -> Option<RemoteControl> {
    let r = reply.trim();
    if r.starts_with(NOT_UNDERSTOOD) {
        return Some(RemoteControl::NoSuchMode);
    }
    match r {
        "true" => Some(RemoteControl::On),
        "false" => Some(RemoteControl::Off),
        _ => None,
    }
}

/// Whether a `stop` reply says the program was stopped.
pub fn stop_succeeded(reply: &str) -> bool {
    reply.trim() == "Stopped"
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn replies_read_as_the_documentation_writes_them() {
        assert_eq!(
            parse_program_state("PLAYING pendant.urp\n"),
            Some((ProgramState::Playing, "pendant.urp".into()))
        );
        assert_eq!(
            parse_program_state("STOPPED <unnamed>"),
            Some((ProgramState::Stopped, "<unnamed>".into()))
        );
        assert_eq!(parse_program_state("hello"), None);
        assert_eq!(parse_running("Program running: true\n"), Some(true));
        assert_eq!(parse_running("Program running: false"), Some(false));
        assert_eq!(parse_running("true"), None);
        assert_eq!(parse_remote_control("true"), Some(RemoteControl::On));
        assert_eq!(parse_remote_control("false\n"), Some(RemoteControl::Off));
        assert_eq!(
            parse_remote_control("could not understand: 'is in remote control'"),
            Some(RemoteControl::NoSuchMode)
        );
        assert!(stop_succeeded("Stopped\n"));
        assert!(!stop_succeeded("Failed to execute: stop"));
    }
}
