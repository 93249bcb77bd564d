//! # spinetwin-emulate
//!
//! The twin behind real protocols, on loopback: a UR controller (RTDE and the script
//! interface) whose arm is the Rapier UR5, an FT300 (the URCap's text socket, and the
//! Modbus RTU stream on a pseudo-terminal) fed by the simulated contact, and an
//! OpenIGTLink server sending the rendered frames. The simulation runs in real time on
//! its own thread, so the hardware backend can drive it as it would drive the rig.

mod controller;
mod dashboard;
mod error;
mod ft300;
mod net;
mod rtde;
mod script;
mod sonoptek;

use controller::{Controller, Snapshot};
pub use error::EmulateError;
use net::{Conn, accept_all, listen};
pub use script::{check_structure, script_interface_accepts};
use serialport::SerialPort;
use spinetwin_core::hal::Mounting;
use spinetwin_protocols::ft300::stream::encode_frame;
use spinetwin_protocols::ft300::urcap::format_tuple;
use spinetwin_protocols::igtl::header::Header;
use spinetwin_protocols::igtl::image;
use spinetwin_protocols::ur::{Generation, program, secondary};
use spinetwin_sim::rig::SimRig;
use spinetwin_sim::scenario::SimScenario;
use std::io::Write;
use std::net::{IpAddr, Ipv4Addr, TcpListener};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

pub use rtde::output_type;

/// Which ports to serve (0: any free port) and how.
#[derive(Clone, Debug)]
pub struct EmulatorConfig {
    /// Address to bind (loopback).
    pub host: IpAddr,
    /// RTDE (30004 on a controller).
    pub rtde_port: u16,
    /// Script interface (30002).
    pub script_port: u16,
    /// More script interfaces (a controller takes programs on 30001 and 30003 too).
    pub more_script_ports: Vec<u16>,
    /// Dashboard server (29999).
    pub dashboard_port: u16,
    /// FT300 URCap text socket (63351).
    pub urcap_port: u16,
    /// OpenIGTLink (18944).
    pub igtl_port: u16,
    /// Sonoptek-style WebSocket frames (4100).
    pub sonoptek_port: u16,
    /// Also serve the FT300 Modbus stream on a pseudo-terminal.
    pub ft_serial: bool,
    /// The controller generation (sets the RTDE rate and version).
    pub generation: Generation,
    /// Where the FT300 sits relative to the TCP.
    pub mounting: Mounting,
    /// Render B-mode frames (off: blank frames, for tests that need no images).
    pub render: bool,
    /// Render each frame on a thread of its own, so the emulator's loop (the RTDE stream,
    /// the force samples) never waits for a frame; off renders in the loop, as before
    /// (for side-by-side timing).
    pub render_in_background: bool,
    /// Whether the robot is in Remote Control (e-Series; off: programs from the network
    /// are refused, as PolyScope 5.6 and later do). CB3 has no such mode.
    pub remote_control: bool,
    /// A program started on the pendant that is already playing, by name.
    pub pendant_program: Option<String>,
}

impl Default for EmulatorConfig {
    fn default() -> Self {
        Self {
            host: IpAddr::V4(Ipv4Addr::LOCALHOST),
            rtde_port: 0,
            script_port: 0,
            more_script_ports: Vec::new(),
            dashboard_port: 0,
            urcap_port: 0,
            igtl_port: 0,
            sonoptek_port: 0,
            ft_serial: true,
            generation: Generation::ESeries,
            mounting: Mounting::on_axis(
                spinetwin_sim::robot::TCP_OFFSET - spinetwin_sim::ft300::SENSOR_ORIGIN_FROM_FLANGE,
            ),
            render: true,
            render_in_background: true,
            remote_control: true,
            pendant_program: None,
        }
    }
}

/// Where the emulators listen.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Ports {
    /// RTDE.
    pub rtde: u16,
    /// Script interface.
    pub script: u16,
    /// Dashboard server.
    pub dashboard: u16,
    /// FT300 URCap socket.
    pub urcap: u16,
    /// OpenIGTLink.
    pub igtl: u16,
    /// Sonoptek-style WebSocket.
    pub sonoptek: u16,
    /// The pseudo-terminal carrying the FT300 Modbus stream, if any.
    pub ft_serial: Option<String>,
}

/// Faults (and an operator's hand) to inject, as a test or a user asks.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Fault {
    /// Close every RTDE connection now (the link drops).
    DropRtde,
    /// The FT300 sends nothing.
    SilenceFt,
    /// The FT300's frames and tuples arrive corrupted.
    CorruptFt,
    /// No more ultrasound frames.
    StallFrames,
    /// A protective stop.
    ProtectiveStop,
    /// The robot's emergency stop pressed.
    EmergencyStop,
    /// An operator's hand pushes the probe tip with this force (N, TCP frame) from now
    /// on; `[0, 0, 0]` lets go. The sensor reads it; the arm holds its pose.
    Push([f64; 3]),
    /// Undo the silence, corruption and stall; clear a protective stop.
    Clear,
}

#[derive(Clone, Copy, Debug, Default)]
struct FaultState {
    drop_rtde: bool,
    silence_ft: bool,
    corrupt_ft: bool,
    stall_frames: bool,
    protective_stop: bool,
    emergency_stop: bool,
    clear_stop: bool,
    push: [f64; 3],
}

/// What the emulator did, returned when it stops.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Summary {
    /// Simulated (= real) seconds run.
    pub seconds: f64,
    /// RTDE data packages sent.
    pub rtde_packages: u64,
    /// Force samples sent.
    pub ft_samples: u64,
    /// Frames sent.
    pub frames: u64,
    /// Why the control program last stopped, if it did.
    pub program_stop: Option<String>,
    /// Scripts that were not spinetwin's program (played without being interpreted).
    pub foreign_scripts: u64,
    /// Scripts the controller discarded (UR's program rules, a socket closed before 79
    /// bytes were read, Local Control, an invalid program).
    pub rejected_scripts: u64,
    /// Why the last discarded script was.
    pub last_rejection: Option<String>,
    /// RTDE input packages sent before Start (not taken).
    pub ignored_inputs: u64,
    /// Times the RTDE watchdog stopped the program (the inputs stopped changing).
    pub watchdog_trips: u64,
    /// The dashboard commands received, in order.
    pub dashboard_commands: Vec<String>,
    /// The program loaded when the emulator stopped, by name.
    pub program: Option<String>,
    /// The TCP speed the controller commanded when the emulator stopped (m/s).
    pub final_command_speed_m_s: f64,
    /// The twin's truth about the last protective or emergency stop injected, if any.
    pub stop_truth: Option<StopTruth>,
}

/// What the twin knows of an injected protective or emergency stop: the true contact
/// force at it and after it, and when the arm came to rest.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StopTruth {
    /// When the stop took effect (s, emulator time from its start).
    pub at_s: f64,
    /// The true contact force at the stop (N).
    pub force_at_stop_n: f64,
    /// The largest true contact force after the stop (N).
    pub max_force_after_n: f64,
    /// How long after the stop the TCP's true speed first fell under 0.1 mm/s (s).
    pub rest_after_s: Option<f64>,
}

impl StopTruth {
    fn new(at_s: f64, force_n: f64) -> Self {
        Self {
            at_s,
            force_at_stop_n: force_n,
            max_force_after_n: force_n,
            rest_after_s: None,
        }
    }

    /// One physics step after the stop at time `t`.
    fn step(&mut self, t: f64, force_n: f64, tcp_speed_m_s: f64) {
        self.max_force_after_n = self.max_force_after_n.max(force_n);
        if self.rest_after_s.is_none() && tcp_speed_m_s < 1e-4 {
            self.rest_after_s = Some(t - self.at_s);
        }
    }
}

/// The running emulator.
pub struct Emulator {
    ports: Ports,
    faults: Arc<Mutex<FaultState>>,
    quit: Arc<AtomicBool>,
    handle: Option<JoinHandle<Result<Summary, EmulateError>>>,
}

struct Listeners {
    rtde: TcpListener,
    script: TcpListener,
    more_scripts: Vec<TcpListener>,
    dashboard: TcpListener,
    urcap: TcpListener,
    igtl: TcpListener,
    sonoptek: TcpListener,
}

impl Emulator {
    /// Bind the ports and start the twin of `scenario` in real time.
    pub fn start(scenario: &SimScenario, cfg: &EmulatorConfig) -> Result<Self, EmulateError> {
        let io = |what: &str, source: std::io::Error| EmulateError::Io {
            what: format!("binding the {what}"),
            source,
        };
        let (rtde, rtde_port) = listen(cfg.host, cfg.rtde_port).map_err(|e| io("RTDE port", e))?;
        let (script, script_port) =
            listen(cfg.host, cfg.script_port).map_err(|e| io("script port", e))?;
        let more_scripts = cfg
            .more_script_ports
            .iter()
            .map(|p| listen(cfg.host, *p).map(|l| l.0))
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| io("script ports", e))?;
        let (dashboard, dashboard_port) =
            listen(cfg.host, cfg.dashboard_port).map_err(|e| io("dashboard port", e))?;
        let (urcap, urcap_port) =
            listen(cfg.host, cfg.urcap_port).map_err(|e| io("URCap port", e))?;
        let (igtl, igtl_port) =
            listen(cfg.host, cfg.igtl_port).map_err(|e| io("OpenIGTLink port", e))?;
        let (sonoptek_listener, sonoptek_port) =
            listen(cfg.host, cfg.sonoptek_port).map_err(|e| io("Sonoptek port", e))?;
        let (pty, ft_serial) = if cfg.ft_serial {
            let (mut master, slave) =
                serialport::TTYPort::pair().map_err(|source| EmulateError::Serial {
                    what: "creating the FT300 pseudo-terminal".into(),
                    source,
                })?;
            // The loop polls the line: reads return at once.
            master
                .set_timeout(Duration::ZERO)
                .map_err(|source| EmulateError::Serial {
                    what: "setting up the FT300 pseudo-terminal".into(),
                    source,
                })?;
            let name = slave.name();
            (Some((master, slave)), name)
        } else {
            (None, None)
        };
        let ports = Ports {
            rtde: rtde_port,
            script: script_port,
            dashboard: dashboard_port,
            urcap: urcap_port,
            igtl: igtl_port,
            sonoptek: sonoptek_port,
            ft_serial,
        };
        let mut scenario = scenario.clone();
        scenario.sim.render = cfg.render;
        // The driver's own inference and the real sockets supply those delays here; the
        // twin keeps only the probe's frame delay.
        scenario.sim.latency.inference_ms = 0.0;
        scenario.sim.latency.command_ms = 0.0;
        let faults = Arc::new(Mutex::new(FaultState::default()));
        let quit = Arc::new(AtomicBool::new(false));
        let (ready_tx, ready_rx) = std::sync::mpsc::sync_channel::<Result<(), EmulateError>>(1);
        let handle = {
            let (faults, quit, cfg) = (Arc::clone(&faults), Arc::clone(&quit), cfg.clone());
            let listeners = Listeners {
                rtde,
                script,
                more_scripts,
                dashboard,
                urcap,
                igtl,
                sonoptek: sonoptek_listener,
            };
            std::thread::Builder::new()
                .name("twin-emulator".into())
                .spawn(move || {
                    let background = cfg.render_in_background;
                    let rig = match SimRig::new(&scenario) {
                        Ok(mut r) => {
                            // In real time: a frame's render must not stall the
                            // controller's 500 Hz stream.
                            r.render_in_background(background);
                            let _ = ready_tx.send(Ok(()));
                            r
                        }
                        Err(e) => {
                            let _ = ready_tx.send(Err(EmulateError::from(e)));
                            return Ok(Summary::default());
                        }
                    };
                    // Render on one thread: the other cores are for the clients (on
                    // this computer, the control loop and its network).
                    match rayon::ThreadPoolBuilder::new().num_threads(1).build() {
                        Ok(pool) => pool.install(|| run(rig, listeners, pty, &cfg, &faults, &quit)),
                        Err(_) => run(rig, listeners, pty, &cfg, &faults, &quit),
                    }
                })
                .map_err(|e| io("starting the emulator thread", e))?
        };
        match ready_rx.recv() {
            Ok(Ok(())) => {}
            Ok(Err(e)) => return Err(e),
            Err(_) => {
                return Err(EmulateError::Thread {
                    detail: "the emulator thread stopped while building the twin".into(),
                });
            }
        }
        Ok(Self {
            ports,
            faults,
            quit,
            handle: Some(handle),
        })
    }

    /// Where it listens.
    pub fn ports(&self) -> &Ports {
        &self.ports
    }

    /// Inject a fault.
    pub fn inject(&self, f: Fault) {
        if let Ok(mut s) = self.faults.lock() {
            match f {
                Fault::DropRtde => s.drop_rtde = true,
                Fault::SilenceFt => s.silence_ft = true,
                Fault::CorruptFt => s.corrupt_ft = true,
                Fault::StallFrames => s.stall_frames = true,
                Fault::ProtectiveStop => s.protective_stop = true,
                Fault::EmergencyStop => s.emergency_stop = true,
                Fault::Push(f) => s.push = f,
                Fault::Clear => {
                    *s = FaultState {
                        clear_stop: true,
                        ..FaultState::default()
                    }
                }
            }
        }
    }

    /// Stop and say what it did.
    pub fn stop(mut self) -> Result<Summary, EmulateError> {
        self.quit.store(true, Ordering::Relaxed);
        match self.handle.take().map(JoinHandle::join) {
            Some(Ok(r)) => r,
            Some(Err(_)) => Err(EmulateError::Thread {
                detail: "the emulator thread panicked".into(),
            }),
            None => Ok(Summary::default()),
        }
    }
}

impl Drop for Emulator {
    fn drop(&mut self) {
        self.quit.store(true, Ordering::Relaxed);
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

fn ur_pose(p: &nalgebra::Isometry3<f64>) -> [f64; 6] {
    let t = p.translation.vector;
    let r = p.rotation.scaled_axis();
    [t.x, t.y, t.z, r.x, r.y, r.z]
}

fn snapshot(rig: &SimRig, ctl: &Controller) -> Snapshot {
    let js = rig.arm.joint_state();
    let tw = rig.arm.tcp_twist_base();
    let c = rig.contact();
    // The controller's estimate of the load on the tool: the environment's push.
    let f = c.force_on_probe_base;
    let m = c.torque_on_probe_base;
    let status = spinetwin_protocols::ur::status::Status {
        timestamp: rig.time(),
        q: js.positions,
        qd: js.velocities,
        tcp_pose: ur_pose(&rig.arm.tcp_pose()),
        tcp_speed: [
            tw.linear.x,
            tw.linear.y,
            tw.linear.z,
            tw.angular.x,
            tw.angular.y,
            tw.angular.z,
        ],
        tcp_force: [f.x, f.y, f.z, m.x, m.y, m.z],
        robot_mode: ctl.robot_mode,
        safety_mode: ctl.safety_mode,
        runtime_state: ctl.runtime_state,
        program_token: ctl.int_out[program::REG_TOKEN_OUT as usize],
        heartbeat: ctl.int_out[program::REG_HEARTBEAT_OUT as usize],
        mode_input: ctl.int_in[program::REG_MODE as usize],
        twist_input: std::array::from_fn(|i| ctl.double_in[program::REG_TWIST as usize + i]),
    };
    Snapshot {
        status,
        int_in: ctl.int_in,
        double_in: ctl.double_in,
        int_out: ctl.int_out,
    }
}

/// How long after a program is complete (or its client closed the socket) the emulator
/// waits for a reset (its state package arriving at a socket already closed, or closed
/// unread) before it takes the program (s).
const SCRIPT_CLOSE_GRACE_S: f64 = 0.02;

/// A client of the script interface: the text so far, and since when it has been
/// ready to take (complete, or its socket closed).
struct ScriptClient {
    conn: Conn,
    text: Vec<u8>,
    ready_at: Option<f64>,
}

impl ScriptClient {
    /// A client that just connected: the controller sends it its state at once, as
    /// the primary/secondary interfaces do.
    fn new(mut conn: Conn, rig: &SimRig, ctl: &Controller) -> Self {
        let state = secondary::RobotState {
            timestamp_us: (rig.time() * 1e6) as u64,
            program_running: ctl.runtime_state == spinetwin_protocols::ur::status::RUNTIME_PLAYING,
            robot_mode: u8::try_from(ctl.robot_mode).unwrap_or(0),
            tcp_pose: ur_pose(&rig.arm.tcp_pose()),
            tcp_offset: [0.0; 6],
        };
        conn.send(&secondary::robot_state_message(&state));
        Self {
            conn,
            text: Vec::new(),
            ready_at: None,
        }
    }
}

/// The emulator's loop: real-time physics, protocol service, fault injection.
fn run(
    mut rig: SimRig,
    l: Listeners,
    pty: Option<(serialport::TTYPort, serialport::TTYPort)>,
    cfg: &EmulatorConfig,
    faults: &Mutex<FaultState>,
    quit: &AtomicBool,
) -> Result<Summary, EmulateError> {
    let version = match cfg.generation {
        Generation::Cb3 => [3, 15, 8, 0],
        Generation::ESeries => [5, 11, 6, 0],
    };
    let hz = cfg.generation.frequency();
    let period = 1.0 / hz;
    let mut ctl = match &cfg.pendant_program {
        Some(name) => Controller::with_pendant_program(name),
        None => Controller::default(),
    };
    // CB3 has no Remote Control mode: it takes programs from the network.
    ctl.remote_control = cfg.remote_control || cfg.generation == Generation::Cb3;
    let mut sessions: Vec<rtde::Session> = Vec::new();
    let mut scripts: Vec<ScriptClient> = Vec::new();
    let mut dashboards: Vec<dashboard::Client> = Vec::new();
    let mut urcap: Vec<Conn> = Vec::new();
    let mut igtl: Vec<Conn> = Vec::new();
    let mut sono: Vec<sonoptek::Client> = Vec::new();
    let mut frame_index = 0u32;
    // The pty master: the emulator's end of the serial line. The slave end stays open
    // here so the line exists while no driver holds it.
    let (mut serial, _slave) = match pty {
        Some((m, s)) => (Some(m), Some(s)),
        None => (None, None),
    };
    let mut sensor = ft300::SerialSensor::powered_up();
    let mut summary = Summary::default();
    let t_rig0 = rig.time();
    let wall0 = Instant::now();
    let unix0 = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64());
    let mut next_period = t_rig0;
    let mut wrenches = Vec::new();
    let mut frames = Vec::new();
    let mut new_conns = Vec::new();
    while !quit.load(Ordering::Relaxed) {
        // Connections.
        new_conns.clear();
        accept_all(&l.rtde, &mut new_conns);
        sessions.extend(new_conns.drain(..).map(rtde::Session::new));
        accept_all(&l.script, &mut new_conns);
        for m in &l.more_scripts {
            accept_all(m, &mut new_conns);
        }
        scripts.extend(
            new_conns
                .drain(..)
                .map(|c| ScriptClient::new(c, &rig, &ctl)),
        );
        accept_all(&l.dashboard, &mut new_conns);
        dashboards.extend(new_conns.drain(..).map(dashboard::Client::new));
        accept_all(&l.urcap, &mut urcap);
        accept_all(&l.igtl, &mut igtl);
        while let Ok((s, _)) = l.sonoptek.accept() {
            sono.extend(sonoptek::accept(s));
        }
        // This iteration's faults: the one-shot events are consumed, the silence,
        // corruption and stall stay until cleared.
        let f = faults
            .lock()
            .map(|mut g| {
                let now = *g;
                g.drop_rtde = false;
                g.protective_stop = false;
                g.emergency_stop = false;
                g.clear_stop = false;
                now
            })
            .unwrap_or_default();
        let t = rig.time();
        if f.drop_rtde {
            for s in &mut sessions {
                s.conn.close();
            }
        }
        if f.protective_stop {
            ctl.protective_stop(&mut rig.arm, t);
        }
        if f.emergency_stop {
            ctl.emergency_stop(&mut rig.arm, t);
        }
        if f.protective_stop || f.emergency_stop {
            summary.stop_truth = Some(StopTruth::new(t - t_rig0, rig.true_force_n()));
        }
        if f.clear_stop {
            ctl.clear_stop();
        }
        // Requests.
        for i in 0..sessions.len() {
            let (before, rest) = sessions.split_at_mut(i);
            let Some((me, after)) = rest.split_first_mut() else {
                continue;
            };
            let others = |n: &str| before.iter().chain(after.iter()).any(|s| s.holds(n));
            me.serve(&mut ctl, t, hz, version, &others);
        }
        sessions.retain(|s| s.conn.open);
        for d in &mut dashboards {
            d.serve(
                &mut ctl,
                &mut rig.arm,
                t,
                cfg.generation,
                &mut summary.dashboard_commands,
            );
        }
        dashboards.retain(|d| d.conn.open);
        // A program is taken once it is complete (`end` as its last line) or its
        // client closed the socket in order, and no reset came within the grace time.
        // A reset means the client closed the socket with the controller's state
        // package unread, and UR's controller may then discard the program: the
        // emulator always does. A client that keeps the socket open (and sends more
        // programs on it later) is served as long as it stays.
        let wall = wall0.elapsed().as_secs_f64();
        scripts.retain_mut(|c| {
            let before = c.text.len();
            c.conn.read_available(&mut c.text);
            if c.text.len() != before {
                c.ready_at = None;
            }
            if c.conn.peer_reset() {
                if !c.text.is_empty() {
                    ctl.discard(script::Discarded::Unread);
                }
                return false;
            }
            let complete = script::is_complete(&String::from_utf8_lossy(&c.text));
            if (complete || !c.conn.open) && !c.text.is_empty() {
                let ready_at = *c.ready_at.get_or_insert(wall);
                if wall - ready_at >= SCRIPT_CLOSE_GRACE_S {
                    ctl.script(&String::from_utf8_lossy(&c.text), wall);
                    c.text.clear();
                    c.ready_at = None;
                }
            }
            c.conn.open || !c.text.is_empty()
        });
        if let Some(m) = serial.as_mut() {
            sensor.serve(m);
        }
        // Physics up to the wall clock.
        let target = t_rig0 + wall0.elapsed().as_secs_f64();
        while rig.time() < target {
            let t = rig.time();
            if t + 1e-9 >= next_period {
                ctl.period(&mut rig.arm, t, period, wall0.elapsed().as_secs_f64());
                next_period += period;
                let snap = snapshot(&rig, &ctl);
                for s in &mut sessions {
                    s.publish(&snap, t);
                }
                summary.rtde_packages += sessions.len() as u64;
            }
            rig.step();
            if let Some(st) = summary.stop_truth.as_mut() {
                let speed = rig.arm.tcp_twist_base().linear.norm();
                st.step(rig.time() - t_rig0, rig.true_force_n(), speed);
            }
        }
        // Force samples.
        wrenches.clear();
        rig.drain_wrenches(&mut wrenches);
        let (silent, corrupt, stalled) = (f.silence_ft, f.corrupt_ft, f.stall_frames);
        if !silent {
            for w in &wrenches {
                // The hand pushes the tool; the tool pushes the hand back.
                let mut load = w.wrench_tcp;
                load.force -= nalgebra::Vector3::from(f.push);
                let r = cfg.mounting.reading(&load);
                let mut text = format_tuple(&r).into_bytes();
                let mut frame = encode_frame(&r);
                if corrupt {
                    text[2] = b'#';
                    frame[7] ^= 0x5A;
                }
                for c in &mut urcap {
                    c.send(&text);
                }
                if sensor.streaming {
                    if let Some(m) = serial.as_mut() {
                        let _ = m.write_all(&frame);
                    }
                }
                summary.ft_samples += 1;
            }
        }
        urcap.retain(|c| c.open);
        // Frames.
        frames.clear();
        rig.drain_frames(&mut frames);
        if !stalled {
            for fr in &frames {
                let (Ok(w), Ok(h)) = (u16::try_from(fr.width()), u16::try_from(fr.height())) else {
                    continue;
                };
                let body = image::encode(w, h, [0.125, 0.125], fr.pixels());
                // Stamped as PLUS stamps: the acquisition's Unix time, 32.32 fixed point.
                let secs = (unix0 + (fr.t - t_rig0)).max(0.0);
                let stamp =
                    ((secs.trunc() as u64) << 32) | ((secs.fract() * 4_294_967_296.0) as u64);
                let msg = Header::message(1, "IMAGE", "Probe", stamp, &body);
                for c in &mut igtl {
                    c.send(&msg);
                }
                if !sono.is_empty() {
                    let m = Arc::new(sonoptek::message(frame_index, fr.t, w, h, fr.pixels()));
                    for c in &mut sono {
                        c.send(&m);
                    }
                }
                frame_index = frame_index.wrapping_add(1);
                summary.frames += 1;
            }
        }
        igtl.retain(|c| c.open);
        sono.retain(|c| c.open);
        for s in &mut sessions {
            s.conn.flush();
        }
        std::thread::sleep(Duration::from_micros(500));
    }
    summary.seconds = rig.time() - t_rig0;
    summary.program_stop = ctl.stop_reason.clone();
    summary.foreign_scripts = ctl.foreign_scripts;
    summary.rejected_scripts = ctl.rejected_scripts;
    summary.last_rejection = ctl.last_rejection.as_ref().map(ToString::to_string);
    summary.ignored_inputs = ctl.ignored_inputs;
    summary.watchdog_trips = ctl.watchdog_trips;
    summary.program = ctl.program.as_ref().map(|p| p.name().to_owned());
    summary.final_command_speed_m_s = rig.arm.commanded_twist().linear.norm();
    Ok(summary)
}
