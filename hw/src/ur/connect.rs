//! The first connection, in the order UR's documents ask for (each step refuses with a
//! message that says what to do):
//!
//! 1. the dashboard server (29999): its greeting and the PolyScope version;
//! 2. RTDE: the protocol version, the controller version (the generation and its rate,
//!    unless the rig file names one);
//! 3. Remote Control (PolyScope 5.6 and later): refused in Local Control; CB3 and older
//!    e-Series software have no such mode;
//! 4. a running program (a pendant program) is stopped through the dashboard server;
//! 5. the RTDE recipes, then Start, and only then the inputs: the command registers are
//!    cleared (mode stop, zero twist) and confirmed in the outputs, so no program ever
//!    reads a previous session's twist;
//! 6. the program, with a token chosen for this session, to the script interface, whose
//!    state package is read (79 bytes at least) before the socket is closed;
//! 7. the handshake: the program writes the token to an output register and increments
//!    a heartbeat each loop; only a running program with our token and a beating heart
//!    counts as ours.

use super::dashboard::Dashboard;
use super::link::{Shared, exchange, reader_loop};
use super::upload::upload;
use super::{UrArm, UrConfig, UrInfo, codec, err, lost, protocol, resolve, write_inputs};
use crate::clock::WallClock;
use crate::net::link;
use spinetwin_core::hal::{DeviceError, DeviceKind};
use spinetwin_protocols::rtde::message::{Reply, Request};
use spinetwin_protocols::rtde::recipe::Recipe;
use spinetwin_protocols::rtde::wire::Deframer;
use spinetwin_protocols::ur::dashboard::{
    IS_IN_REMOTE_CONTROL, NOT_UNDERSTOOD, POLYSCOPE_VERSION, PROGRAM_STATE, RUNNING, RemoteControl,
    STOP, parse_program_state, parse_remote_control, parse_running, stop_succeeded,
};
use spinetwin_protocols::ur::status::{self, Status};
use spinetwin_protocols::ur::{Generation, program};
use std::net::TcpStream;
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// How long to wait between polls while connecting.
const POLL: Duration = Duration::from_millis(20);

fn rejected(detail: String) -> DeviceError {
    DeviceError::Rejected {
        device: DeviceKind::Arm,
        detail,
    }
}

/// A token for this session: nonzero, and different from one connection to the next.
fn session_token() -> i32 {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| {
            d.subsec_nanos() ^ (d.as_secs() as u32).rotate_left(7)
        });
    let mixed = nanos ^ std::process::id().rotate_left(16);
    // Positive and nonzero (a register never written reads 0).
    ((mixed & 0x7fff_ffff) as i32).max(1)
}

/// Stop a running program through the dashboard server; returns its name.
fn stop_running(
    dash: &mut Dashboard,
    clock: WallClock,
    deadline: f64,
) -> Result<Option<String>, DeviceError> {
    let reply = dash.ask(RUNNING)?;
    let running = parse_running(&reply)
        .ok_or_else(|| protocol(format!("unexpected reply {reply:?} to `{RUNNING}`")))?;
    if !running {
        return Ok(None);
    }
    let name = dash
        .ask(PROGRAM_STATE)
        .ok()
        .and_then(|r| parse_program_state(&r))
        .map_or_else(|| "<unknown>".to_owned(), |(_, n)| n);
    let reply = dash.ask(STOP)?;
    if !stop_succeeded(&reply) {
        return Err(rejected(format!(
            "a program ({name}) is running and the dashboard server did not stop it ({reply:?}); stop it on the pendant"
        )));
    }
    loop {
        let reply = dash.ask(RUNNING)?;
        if parse_running(&reply) == Some(false) {
            return Ok(Some(name));
        }
        if clock.now_s() > deadline {
            return Err(rejected(format!(
                "the running program ({name}) did not stop after `stop`"
            )));
        }
        std::thread::sleep(POLL);
    }
}

impl UrArm {
    fn newest(&self) -> Option<Status> {
        self.shared.lock().ok().and_then(|s| s.status.map(|x| x.1))
    }

    /// Wait until `done` holds for the newest state, feeding the inputs meanwhile
    /// (`feed`); `Err(last)` with the last state seen at the deadline.
    fn wait_for(
        &mut self,
        deadline: f64,
        mut feed: impl FnMut(&mut Self) -> Result<(), DeviceError>,
        mut done: impl FnMut(&Status) -> bool,
    ) -> Result<Result<Status, Option<Status>>, DeviceError> {
        loop {
            feed(self)?;
            let st = self.newest();
            if let Some(st) = st {
                if let Some(f) = st.fault(self.stop_on_reduced_mode) {
                    return Err(DeviceError::Fault {
                        device: DeviceKind::Arm,
                        detail: f,
                    });
                }
                if done(&st) {
                    return Ok(Ok(st));
                }
            }
            if let Some(e) = self.link_error() {
                return Err(lost(e));
            }
            if self.clock.now_s() > deadline {
                return Ok(Err(st));
            }
            std::thread::sleep(POLL);
        }
    }

    /// Connect as the module documentation says and wait until our program runs.
    pub fn connect(cfg: &UrConfig, clock: WallClock) -> Result<Self, DeviceError> {
        let timeout = Duration::from_secs_f64(cfg.connect_timeout_s.max(0.01));
        let deadline = |c: &WallClock| c.now_s() + cfg.connect_timeout_s;
        // 1. The dashboard server.
        let mut dash = Dashboard::connect(&cfg.host, cfg.dashboard_port, timeout)?;
        let polyscope = dash
            .ask(POLYSCOPE_VERSION)
            .ok()
            .filter(|r| !r.starts_with(NOT_UNDERSTOOD));
        // 2. RTDE: versions.
        let addr = resolve(&cfg.host, cfg.rtde_port)?;
        let mut stream = TcpStream::connect_timeout(&addr, timeout)
            .map_err(link(DeviceKind::Arm, format!("RTDE connect to {addr}")))?;
        stream
            .set_read_timeout(Some(timeout))
            .and_then(|()| stream.set_nodelay(true))
            .map_err(link(DeviceKind::Arm, "RTDE socket"))?;
        let mut deframer = Deframer::new();
        let mut texts = Vec::new();
        let mut ask = |s: &mut TcpStream, r: Request| exchange(s, &mut deframer, &r, &mut texts);
        match ask(
            &mut stream,
            Request::ProtocolVersion(spinetwin_protocols::rtde::PROTOCOL_VERSION),
        )? {
            Reply::ProtocolVersion(true) => {}
            _ => return Err(protocol("the controller refuses RTDE protocol version 2")),
        }
        let version = match ask(&mut stream, Request::ControllerVersion)? {
            Reply::ControllerVersion(v) => v,
            r => {
                return Err(protocol(format!(
                    "unexpected reply {r:?} to the version request"
                )));
            }
        };
        let detected_generation = Generation::from_major(version[0]);
        let generation = cfg.generation.unwrap_or(detected_generation);
        let frequency = generation.frequency();
        // 3. Remote Control.
        let reply = dash.ask(IS_IN_REMOTE_CONTROL)?;
        let remote_control = parse_remote_control(&reply).ok_or_else(|| {
            protocol(format!(
                "unexpected reply {reply:?} to `{IS_IN_REMOTE_CONTROL}`"
            ))
        })?;
        if remote_control == RemoteControl::Off {
            return Err(rejected(
                "the robot is in Local Control and refuses programs from the network: enable Remote Control on the pendant (Settings > System > Remote Control) and switch the pendant to Remote".into(),
            ));
        }
        // 4. A running program is stopped.
        let stopped_program = stop_running(&mut dash, clock, deadline(&clock))?;
        // 5. Recipes, Start, then the inputs cleared and confirmed.
        let names: Vec<String> = status::OUTPUTS.iter().map(|s| (*s).to_owned()).collect();
        let output = match ask(
            &mut stream,
            Request::SetupOutputs {
                frequency,
                names: names.clone(),
            },
        )? {
            Reply::OutputRecipe { recipe, types } => {
                Recipe::from_reply(recipe, &names, &types).map_err(codec("RTDE output recipe"))?
            }
            r => return Err(protocol(format!("unexpected reply {r:?} to setup outputs"))),
        };
        let in_names = program::input_names();
        let input = match ask(
            &mut stream,
            Request::SetupInputs {
                names: in_names.clone(),
            },
        )? {
            Reply::InputRecipe { recipe, types } => {
                Recipe::from_reply(recipe, &in_names, &types).map_err(codec("RTDE input recipe"))?
            }
            r => return Err(protocol(format!("unexpected reply {r:?} to setup inputs"))),
        };
        match ask(&mut stream, Request::Start)? {
            Reply::Start(true) => {}
            _ => return Err(protocol("the controller refused to start the RTDE stream")),
        }
        let arm_stream = stream
            .try_clone()
            .map_err(link(DeviceKind::Arm, "RTDE socket"))?;
        stream
            .set_read_timeout(Some(Duration::from_millis(50)))
            .map_err(link(DeviceKind::Arm, "RTDE socket"))?;
        let shared = Arc::new(Mutex::new(Shared {
            texts,
            ..Shared::default()
        }));
        let quit = Arc::new(AtomicBool::new(false));
        let reader = {
            let (shared, quit) = (Arc::clone(&shared), Arc::clone(&quit));
            std::thread::Builder::new()
                .name("rtde-reader".into())
                .spawn(move || reader_loop(stream, deframer, output, shared, quit, clock))
                .map_err(link(DeviceKind::Arm, "starting the RTDE reader"))?
        };
        let token = session_token();
        let script_addr = resolve(&cfg.host, cfg.script_port)?;
        let mut arm = Self {
            stream: arm_stream,
            input,
            shared,
            quit,
            reader: Some(reader),
            counter: 0,
            latched: None,
            link_timeout_s: cfg.link_timeout_s,
            stop_on_reduced_mode: cfg.stop_on_reduced_mode,
            clock,
            info: UrInfo {
                controller_version: version,
                detected_generation,
                generation,
                frequency,
                speedl_step_s: generation.step_time_s(),
                polyscope,
                remote_control,
                stopped_program,
                token,
                script_reply: spinetwin_protocols::ur::secondary::PackageHeader {
                    length: 0,
                    kind: 0,
                },
            },
        };
        let cleared = arm.wait_for(
            deadline(&clock),
            |a| {
                write_inputs(
                    &mut a.stream,
                    &a.input,
                    0,
                    program::MODE_STOP,
                    [0.0; 6],
                    0.5,
                    1.0,
                )
            },
            |st| st.mode_input == program::MODE_STOP && st.twist_input == [0.0; 6],
        )?;
        if let Err(last) = cleared {
            return Err(protocol(format!(
                "the command registers did not read back cleared within {} s (last: mode {:?}, twist {:?})",
                cfg.connect_timeout_s,
                last.map(|s| s.mode_input),
                last.map(|s| s.twist_input)
            )));
        }
        // 6. The program.
        let text = program::script(generation.step_time_s(), cfg.watchdog_hz, cfg.tcp, token);
        arm.info.script_reply = upload(script_addr, &text, timeout)?;
        // 7. The handshake: our token, and the heart beating (two changes seen).
        let mut beats: Vec<i32> = Vec::new();
        let ours = arm.wait_for(
            deadline(&clock),
            |a| spinetwin_core::hal::Arm::stop(a, 0.5),
            |st| {
                if st.program_token == token && st.runtime_state == status::RUNTIME_PLAYING {
                    if beats.last() != Some(&st.heartbeat) {
                        beats.push(st.heartbeat);
                    }
                }
                beats.len() >= 3
            },
        )?;
        match ours {
            Ok(_) => Ok(arm),
            Err(last) => {
                let state = dash.ask(PROGRAM_STATE).unwrap_or_default();
                let playing = last.is_some_and(|s| s.runtime_state == status::RUNTIME_PLAYING);
                let seen = last.map_or(0, |s| s.program_token);
                Err(err(if playing && seen != token {
                    format!(
                        "a program is playing, but not ours: its token register holds {seen}, ours is {token} (dashboard: {state:?}); the controller discarded our program"
                    )
                } else if seen == token {
                    format!(
                        "our program started but its heartbeat did not advance within {} s",
                        cfg.connect_timeout_s
                    )
                } else {
                    format!(
                        "our program did not start within {} s (dashboard: {state:?}); the controller may have discarded it",
                        cfg.connect_timeout_s
                    )
                }))
            }
        }
    }
}
