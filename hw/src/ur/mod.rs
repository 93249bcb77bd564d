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

mod connect;
mod dashboard;
mod link;
mod upload;

pub use dashboard::Dashboard;
use spinetwin_protocols::ur::dashboard::RemoteControl;
use spinetwin_protocols::ur::secondary::PackageHeader;

use crate::clock::WallClock;
use crate::net::link;
use link::{ReaderFailure, Shared};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use spinetwin_core::hal::{
    Arm, ArmState, DeviceError, DeviceKind, JointState, SpeedCommand, Twist,
};

use spinetwin_protocols::rtde::message::Request;
use spinetwin_protocols::rtde::recipe::{Recipe, Value};

use spinetwin_protocols::ur::status::{self, Status};
use spinetwin_protocols::ur::{Generation, program};
use std::io::Write;
use std::net::{SocketAddr, TcpStream, ToSocketAddrs};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;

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
    /// Dashboard server port (29999).
    pub dashboard_port: u16,
    /// Whether reduced mode (safety mode 2) stops the scan.
    pub stop_on_reduced_mode: bool,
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
            dashboard_port: spinetwin_protocols::ur::dashboard::PORT,
            stop_on_reduced_mode: true,
        }
    }
}

/// What the controller said at connection, and what the driver did about it.
#[derive(Clone, Debug, PartialEq)]
pub struct UrInfo {
    /// Major, minor, bugfix, build.
    pub controller_version: [u32; 4],
    /// The generation the controller version says.
    pub detected_generation: Generation,
    /// The generation used (the rig file's, where it names one).
    pub generation: Generation,
    /// The output rate asked for (Hz).
    pub frequency: f64,
    /// The step time the program gives `speedl` (s): one controller period.
    pub speedl_step_s: f64,
    /// The PolyScope version the dashboard server reported, where it did.
    pub polyscope: Option<String>,
    /// What the dashboard server said of Remote Control.
    pub remote_control: RemoteControl,
    /// The program that was running before, stopped through the dashboard server.
    pub stopped_program: Option<String>,
    /// The session token our program wrote back.
    pub token: i32,
    /// The controller's package on the script interface, read before closing it.
    pub script_reply: PackageHeader,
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
    stop_on_reduced_mode: bool,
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

impl UrArm {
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

impl UrArm {
    /// The newest RTDE state over a healthy link: fresh (within the link timeout) and
    /// finite; whatever the robot's own state (a stopped program, a safety stop).
    fn fresh_status(&self) -> Result<(f64, Status), DeviceError> {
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
        Ok((t_rx, st))
    }
}

impl Arm for UrArm {
    fn state(&mut self) -> Result<ArmState, DeviceError> {
        let (t_rx, st) = self.fresh_status()?;
        if st.program_token != self.info.token {
            let f = format!(
                "another program replaced ours (its token register holds {}, ours is {})",
                st.program_token, self.info.token
            );
            self.latched.get_or_insert(f.clone());
            return Err(DeviceError::Fault {
                device: DeviceKind::Arm,
                detail: f,
            });
        }
        if let Some(f) = st.fault(self.stop_on_reduced_mode) {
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
        Ok(motion_of(t_rx, &st))
    }

    fn stopped_state(&mut self) -> Option<ArmState> {
        // A stopped program or a safety stop leaves the stream running: the arm can be
        // watched while it brakes, as long as the link is healthy and the data fresh.
        let (t_rx, st) = self.fresh_status().ok()?;
        Some(motion_of(t_rx, &st))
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

/// The arm's pose and motion in an RTDE state received at `t_rx`.
fn motion_of(t_rx: f64, st: &Status) -> ArmState {
    let v = st.tcp_speed;
    ArmState {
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
    }
}
