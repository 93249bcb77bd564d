//! The UR5 over RTDE (protocol 2, port 30004) with a control program on the script
//! interface: the core's [`Arm`].
//!
//! `connect` negotiates the protocol, reads the controller version (CB3 streams at
//! 125 Hz, e-Series at 500 Hz), subscribes to the outputs in [`status::OUTPUTS`],
//! claims the input registers of [`program`], sends the control program, starts the
//! stream and waits for the program to run. A reader thread keeps the newest state.
//! Every command increments the watchdog counter; when commands stop, the program stops
//! the arm. A protective stop, an emergency stop or a stopped program is latched: the
//! driver refuses every further motion command (stops are always sent) until a new
//! connection is made, so motion never resumes on its own.

use crate::clock::WallClock;
use crate::net::link;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use spinetwin_core::hal::{
    Arm, ArmState, DeviceError, DeviceKind, JointState, SpeedCommand, Twist,
};
use spinetwin_protocols::rtde::message::{Reply, Request};
use spinetwin_protocols::rtde::recipe::{Recipe, Value};
use spinetwin_protocols::rtde::wire::Deframer;
use spinetwin_protocols::ur::status::{self, Status};
use spinetwin_protocols::ur::{Generation, program};
use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream, ToSocketAddrs};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

/// How to reach and drive the arm.
#[derive(Clone, Debug, PartialEq)]
pub struct UrConfig {
    /// Controller host name or address.
    pub host: String,
    /// RTDE port (30004).
    pub rtde_port: u16,
    /// Script interface port (30002).
    pub script_port: u16,
    /// The generation, or `None` to take it from the controller version.
    pub generation: Option<Generation>,
    /// TCP offset from the flange: x, y, z (m), rotation vector (rad).
    pub tcp: [f64; 6],
    /// The least rate of commands before the program stops the arm (Hz).
    pub watchdog_hz: f64,
    /// How long to wait for the controller when connecting (s).
    pub connect_timeout_s: f64,
    /// How old the newest state may get before the link counts as lost (s).
    pub link_timeout_s: f64,
}

impl Default for UrConfig {
    fn default() -> Self {
        Self {
            host: "127.0.0.1".into(),
            rtde_port: spinetwin_protocols::rtde::PORT,
            script_port: program::SCRIPT_PORT,
            generation: None,
            tcp: [0.0, 0.0, 0.315, 0.0, 0.0, 0.0],
            watchdog_hz: 10.0,
            connect_timeout_s: 3.0,
            link_timeout_s: 0.1,
        }
    }
}

/// What the controller said at connection.
#[derive(Clone, Debug, PartialEq)]
pub struct UrInfo {
    /// Major, minor, bugfix, build.
    pub controller_version: [u32; 4],
    /// The generation used.
    pub generation: Generation,
    /// The output rate asked for (Hz).
    pub frequency: f64,
}

/// Why the RTDE reader thread stopped.
#[derive(Debug, thiserror::Error)]
enum ReaderFailure {
    /// The byte stream is not RTDE framing.
    #[error("RTDE framing")]
    Framing(#[source] spinetwin_protocols::rtde::wire::FrameError),
    /// A package could not be decoded.
    #[error("RTDE package")]
    Package(#[source] spinetwin_protocols::rtde::message::MessageError),
    /// A data package does not fit the output recipe.
    #[error("RTDE data package does not match the output recipe")]
    RecipeMismatch,
    /// The controller closed the connection.
    #[error("the controller closed the RTDE connection")]
    Closed,
    /// Reading the socket failed.
    #[error("RTDE read")]
    Read(#[source] std::io::Error),
}

#[derive(Debug, Default)]
struct Shared {
    status: Option<(f64, Status)>,
    link_error: Option<Arc<ReaderFailure>>,
    packages: u64,
    max_gap_s: f64,
    texts: Vec<String>,
}

/// The connected arm.
pub struct UrArm {
    stream: TcpStream,
    input: Recipe,
    shared: Arc<Mutex<Shared>>,
    quit: Arc<AtomicBool>,
    reader: Option<JoinHandle<()>>,
    counter: i32,
    latched: Option<String>,
    link_timeout_s: f64,
    clock: WallClock,
    /// What the controller said at connection.
    pub info: UrInfo,
}

fn err(detail: impl Into<String>) -> DeviceError {
    DeviceError::Disconnected {
        device: DeviceKind::Arm,
        detail: detail.into(),
    }
}

fn protocol(detail: impl Into<String>) -> DeviceError {
    DeviceError::Protocol {
        device: DeviceKind::Arm,
        detail: detail.into(),
    }
}

/// A codec error on the arm's link, with what was being encoded or decoded.
fn codec<E: std::error::Error + Send + Sync + 'static>(
    what: &'static str,
) -> impl FnOnce(E) -> DeviceError {
    move |e| DeviceError::Codec {
        device: DeviceKind::Arm,
        what: what.into(),
        source: Box::new(e),
    }
}

fn lost(e: Arc<ReaderFailure>) -> DeviceError {
    DeviceError::Lost {
        device: DeviceKind::Arm,
        source: e,
    }
}

fn resolve(host: &str, port: u16) -> Result<SocketAddr, DeviceError> {
    (host, port)
        .to_socket_addrs()
        .map_err(link(DeviceKind::Arm, format!("resolving {host}:{port}")))?
        .next()
        .ok_or_else(|| err(format!("{host}:{port} resolves to no address")))
}

/// Send a request and wait for the reply of the same type (text messages are kept).
fn exchange(
    stream: &mut TcpStream,
    deframer: &mut Deframer,
    request: &Request,
    texts: &mut Vec<String>,
) -> Result<Reply, DeviceError> {
    let bytes = request.encode().map_err(codec("RTDE request"))?;
    stream
        .write_all(&bytes)
        .map_err(link(DeviceKind::Arm, "RTDE write"))?;
    let want = bytes[2];
    let mut buf = [0u8; 4096];
    loop {
        while let Some(p) = deframer.next_package().map_err(codec("RTDE framing"))? {
            match Reply::decode(&p).map_err(codec("RTDE reply"))? {
                Reply::Text(t) => texts.push(t.message),
                r if p.kind == want => return Ok(r),
                _ => {} // data from an earlier start: ignored during setup
            }
        }
        let n = stream.read(&mut buf).map_err(link(
            DeviceKind::Arm,
            format!("RTDE: no reply to `{}`", char::from(want)),
        ))?;
        if n == 0 {
            return Err(err("RTDE: the controller closed the connection"));
        }
        deframer.push(&buf[..n]);
    }
}

fn reader_loop(
    mut stream: TcpStream,
    mut deframer: Deframer,
    recipe: Recipe,
    shared: Arc<Mutex<Shared>>,
    quit: Arc<AtomicBool>,
    clock: WallClock,
) {
    let mut buf = vec![0u8; 16384];
    let fail = |why: ReaderFailure| {
        if let Ok(mut s) = shared.lock() {
            s.link_error.get_or_insert(Arc::new(why));
        }
    };
    while !quit.load(Ordering::Relaxed) {
        loop {
            let p = match deframer.next_package() {
                Ok(Some(p)) => p,
                Ok(None) => break,
                Err(e) => return fail(ReaderFailure::Framing(e)),
            };
            let t = clock.now_s();
            match Reply::decode(&p) {
                Ok(Reply::Data { recipe: id, values }) if id == recipe.id => {
                    let status = recipe
                        .decode(&values)
                        .ok()
                        .and_then(|v| Status::from_values(&recipe, &v));
                    match status {
                        Some(st) => {
                            if let Ok(mut s) = shared.lock() {
                                if let Some((prev, _)) = s.status {
                                    s.max_gap_s = s.max_gap_s.max(t - prev);
                                }
                                s.status = Some((t, st));
                                s.packages += 1;
                            }
                        }
                        None => {
                            return fail(ReaderFailure::RecipeMismatch);
                        }
                    }
                }
                Ok(Reply::Text(m)) => {
                    if let Ok(mut s) = shared.lock() {
                        s.texts.push(m.message);
                    }
                }
                Ok(_) => {}
                Err(e) => return fail(ReaderFailure::Package(e)),
            }
        }
        match stream.read(&mut buf) {
            Ok(0) => return fail(ReaderFailure::Closed),
            Ok(n) => deframer.push(&buf[..n]),
            Err(e) if crate::net::is_retry(&e) => {}
            Err(e) => return fail(ReaderFailure::Read(e)),
        }
    }
}

impl UrArm {
    /// Connect, set up, send the control program and wait until it runs.
    pub fn connect(cfg: &UrConfig, clock: WallClock) -> Result<Self, DeviceError> {
        let timeout = Duration::from_secs_f64(cfg.connect_timeout_s.max(0.01));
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
        let generation = cfg.generation.unwrap_or(Generation::from_major(version[0]));
        let frequency = generation.frequency();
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
        let mut arm_stream = stream
            .try_clone()
            .map_err(link(DeviceKind::Arm, "RTDE socket"))?;
        // Inputs at rest before the program starts reading them.
        write_inputs(
            &mut arm_stream,
            &input,
            0,
            program::MODE_STOP,
            [0.0; 6],
            0.5,
            1.0,
        )?;
        let script_addr = resolve(&cfg.host, cfg.script_port)?;
        let mut script = TcpStream::connect_timeout(&script_addr, timeout).map_err(link(
            DeviceKind::Arm,
            format!("script interface {script_addr}"),
        ))?;
        let text = program::script(1.0 / frequency, cfg.watchdog_hz, cfg.tcp);
        script
            .write_all(text.as_bytes())
            .and_then(|()| script.flush())
            .map_err(link(DeviceKind::Arm, "sending the control program"))?;
        drop(script);
        match ask(&mut stream, Request::Start)? {
            Reply::Start(true) => {}
            _ => return Err(protocol("the controller refused to start the RTDE stream")),
        }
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
        let mut arm = Self {
            stream: arm_stream,
            input,
            shared,
            quit,
            reader: Some(reader),
            counter: 0,
            latched: None,
            link_timeout_s: cfg.link_timeout_s,
            clock,
            info: UrInfo {
                controller_version: version,
                generation,
                frequency,
            },
        };
        // Wait for the program to run (keeping the watchdog fed meanwhile).
        let deadline = clock.now_s() + cfg.connect_timeout_s;
        loop {
            arm.stop(0.5)?;
            let st = arm.shared.lock().ok().and_then(|s| s.status.map(|x| x.1));
            if let Some(st) = st {
                if let Some(f) = st.fault() {
                    return Err(DeviceError::Fault {
                        device: DeviceKind::Arm,
                        detail: f,
                    });
                }
                if st.runtime_state == status::RUNTIME_PLAYING {
                    return Ok(arm);
                }
            }
            if let Some(e) = arm.link_error() {
                return Err(lost(e));
            }
            if clock.now_s() > deadline {
                return Err(err(format!(
                    "the control program did not start within {} s",
                    cfg.connect_timeout_s
                )));
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    fn link_error(&self) -> Option<Arc<ReaderFailure>> {
        self.shared.lock().ok().and_then(|s| s.link_error.clone())
    }

    /// Data packages received so far.
    pub fn packages(&self) -> u64 {
        self.shared.lock().map_or(0, |s| s.packages)
    }

    /// The longest time between two data packages so far (s, arrival clock).
    pub fn max_gap_s(&self) -> f64 {
        self.shared.lock().map_or(0.0, |s| s.max_gap_s)
    }

    /// Text messages the controller sent.
    pub fn messages(&self) -> Vec<String> {
        self.shared
            .lock()
            .map_or_else(|_| Vec::new(), |s| s.texts.clone())
    }

    /// The newest status and when it arrived (wall clock), if any.
    pub fn status(&self) -> Option<(f64, Status)> {
        self.shared.lock().ok().and_then(|s| s.status)
    }

    fn send(
        &mut self,
        mode: i32,
        twist: [f64; 6],
        accel: f64,
        accel_rot: f64,
    ) -> Result<(), DeviceError> {
        self.counter = self.counter.wrapping_add(1);
        write_inputs(
            &mut self.stream,
            &self.input,
            self.counter,
            mode,
            twist,
            accel,
            accel_rot,
        )
    }
}

fn write_inputs(
    stream: &mut TcpStream,
    input: &Recipe,
    counter: i32,
    mode: i32,
    twist: [f64; 6],
    accel: f64,
    accel_rot: f64,
) -> Result<(), DeviceError> {
    let mut v = vec![Value::Int32(counter), Value::Int32(mode)];
    v.extend(twist.iter().map(|x| Value::Double(*x)));
    v.push(Value::Double(accel));
    v.push(Value::Double(accel_rot));
    let values = input.encode(&v).map_err(codec("RTDE inputs"))?;
    let bytes = Request::Data {
        recipe: input.id,
        values,
    }
    .encode()
    .map_err(codec("RTDE data package"))?;
    stream
        .write_all(&bytes)
        .map_err(link(DeviceKind::Arm, "RTDE write"))
}

/// `base_from_tcp` from a UR pose (position, rotation vector).
pub fn pose_from_ur(p: &[f64; 6]) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(p[0], p[1], p[2]),
        UnitQuaternion::from_scaled_axis(Vector3::new(p[3], p[4], p[5])),
    )
}

impl Arm for UrArm {
    fn state(&mut self) -> Result<ArmState, DeviceError> {
        if let Some(e) = self.link_error() {
            return Err(lost(e));
        }
        let Some((t_rx, st)) = self.status() else {
            return Err(err("no RTDE data yet"));
        };
        let age = self.clock.now_s() - t_rx;
        if age > self.link_timeout_s {
            return Err(err(format!(
                "no RTDE data for {age:.3} s (limit {} s)",
                self.link_timeout_s
            )));
        }
        if !st.is_finite() {
            return Err(protocol("RTDE state holds non-finite values"));
        }
        if let Some(f) = st.fault() {
            self.latched.get_or_insert(f.clone());
            return Err(DeviceError::Fault {
                device: DeviceKind::Arm,
                detail: f,
            });
        }
        if st.runtime_state != status::RUNTIME_PLAYING {
            let f = format!(
                "the control program is not running (runtime state {})",
                status::runtime_state_name(st.runtime_state)
            );
            self.latched.get_or_insert(f.clone());
            return Err(DeviceError::Fault {
                device: DeviceKind::Arm,
                detail: f,
            });
        }
        let v = st.tcp_speed;
        Ok(ArmState {
            t: t_rx,
            base_from_tcp: pose_from_ur(&st.tcp_pose),
            tcp_twist_base: Twist {
                linear: Vector3::new(v[0], v[1], v[2]),
                angular: Vector3::new(v[3], v[4], v[5]),
            },
            joints: JointState {
                positions: st.q,
                velocities: st.qd,
            },
        })
    }

    fn speed_tcp(&mut self, c: &SpeedCommand) -> Result<(), DeviceError> {
        if let Some(why) = &self.latched {
            let detail = format!("motion refused after {why}; reconnect to go on");
            self.stop(1.0)?;
            return Err(DeviceError::Fault {
                device: DeviceKind::Arm,
                detail,
            });
        }
        // The bounds of a command are checked once, at the loop's command boundary
        // (`spinetwin_core::hal::LimitedArm`); the latch above is the controller's own
        // report (protective or emergency stop, program stopped).
        let Some((_, st)) = self.status() else {
            return Err(err("no RTDE state to rotate the command by"));
        };
        let r = pose_from_ur(&st.tcp_pose).rotation;
        let (l, a) = (r * c.twist_tcp.linear, r * c.twist_tcp.angular);
        self.send(
            program::MODE_SPEED,
            [l.x, l.y, l.z, a.x, a.y, a.z],
            c.linear_accel,
            c.angular_accel,
        )
    }

    fn stop(&mut self, decel: f64) -> Result<(), DeviceError> {
        let decel = if decel.is_finite() && decel > 0.0 {
            decel
        } else {
            1.0
        };
        self.send(program::MODE_STOP, [0.0; 6], decel, decel * 4.0)
    }
}

impl Drop for UrArm {
    fn drop(&mut self) {
        let _ = self.stop(1.0);
        self.quit.store(true, Ordering::Relaxed);
        let _ = self.stream.shutdown(std::net::Shutdown::Both);
        if let Some(h) = self.reader.take() {
            let _ = h.join();
        }
    }
}
