//! Hardware-in-the-loop timing against the twin's emulators on loopback (simulated rig,
//! synthetic frames, the shipped network): a short scan through the hardware drivers,
//! measuring the control-cycle latency from a frame's arrival (stamped by the
//! OpenIGTLink reader) to the speed command written to the RTDE socket in the cycle
//! that used it, and the sustained RTDE output rate at 500 Hz (e-Series) with the
//! longest gap between packages.
//!
//! `cargo bench --bench hil_latency` (a 60 mm climb, about 25 s; `-- --render-inline`
//! has the emulator render each frame in its own loop, as it did before, for a side by
//! side).
//!
//! `cargo bench --bench hil_latency -- --minutes 10 [--rig-defaults]`: the soak. One scan through the
//! same drivers whose climb is slowed to last that long (300 mm), with a line a minute
//! (packages per second over the minute, resident memory), then the whole run's figures:
//! packages per second, the longest gap, the emulator's watchdog trips (target 0), the
//! frame-to-command latency p50/p99/max, and the process's resident memory at the
//! start, after the first minute and at the end (target: flat). The emulator runs in the
//! same process (its threads), so the memory is the rig's and the loop's together.

use spinetwin_core::hal::{Arm, ArmState, DeviceError, SpeedCommand};
use spinetwin_core::scan_loop::{Devices, FrameRecord, ScanObserver, run_scan};
use spinetwin_emulate::{Emulator, EmulatorConfig};
use spinetwin_hw::clock::WallClock;
use spinetwin_hw::preflight::HwRig;
use spinetwin_hw::rig::RigConfig;
use spinetwin_hw::ur::UrArm;
use std::cell::RefCell;
use std::rc::Rc;

/// Arrival times (at the OpenIGTLink reader) of frames used but not yet answered by a
/// command, and the latencies of those answered (s).
type Pending = Rc<RefCell<(Vec<f64>, Vec<f64>)>>;

struct Timed<'a> {
    arm: &'a mut UrArm,
    pending: Pending,
    clock: WallClock,
    /// Soak only: a line a minute (from the scan's start at `t0`).
    minutes: Option<Minutes>,
}

/// The soak's per-minute lines: packages over the minute and resident memory.
struct Minutes {
    t0: f64,
    next: f64,
    packages: u64,
    total: f64,
    /// Resident memory after each minute (KiB).
    rss_kib: Vec<u64>,
}

impl Timed<'_> {
    fn tick(&mut self, now: f64) {
        let Some(m) = self.minutes.as_mut() else {
            return;
        };
        if now - m.t0 < m.next {
            return;
        }
        let p = self.arm.packages();
        let rss = rss_kib();
        println!(
            "  minute {:>2}/{:.0}: {:.1} RTDE packages/s, resident memory {:.1} MiB",
            m.next / 60.0,
            m.total / 60.0,
            (p - m.packages) as f64 / 60.0,
            rss as f64 / 1024.0
        );
        m.packages = p;
        m.rss_kib.push(rss);
        m.next += 60.0;
    }
}

/// This process's resident memory (KiB), from `/proc/self/status` (0 where there is none).
fn rss_kib() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmRSS:"))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|v| v.parse().ok())
        })
        .unwrap_or(0)
}

impl Arm for Timed<'_> {
    fn state(&mut self) -> Result<ArmState, DeviceError> {
        self.arm.state()
    }
    fn speed_tcp(&mut self, c: &SpeedCommand) -> Result<(), DeviceError> {
        let r = self.arm.speed_tcp(c);
        let now = self.clock.now_s();
        {
            let mut p = self.pending.borrow_mut();
            let arrivals = std::mem::take(&mut p.0);
            p.1.extend(arrivals.iter().map(|a| now - a));
        }
        self.tick(now);
        r
    }
    fn stop(&mut self, decel: f64) -> Result<(), DeviceError> {
        self.arm.stop(decel)
    }
    fn stopped_state(&mut self) -> Option<ArmState> {
        self.arm.stopped_state()
    }
}

struct Frames(Pending);

impl ScanObserver for Frames {
    fn on_frame(&mut self, f: &FrameRecord<'_>) {
        // The frame's own time is the sender's stamp (its acquisition); this is its arrival.
        let arrived = f.frame.arrived_t.unwrap_or(f.frame.t);
        self.0.borrow_mut().0.push(arrived);
    }
}

fn pct(v: &[f64], q: f64) -> f64 {
    let i = ((v.len() - 1) as f64 * q).round() as usize;
    v[i]
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let minutes: Option<f64> = args
        .iter()
        .position(|a| a == "--minutes")
        .and_then(|i| args.get(i + 1))
        .and_then(|v| v.parse().ok())
        .filter(|m: &f64| *m > 0.0);
    let defaults = args.iter().any(|a| a == "--rig-defaults");
    let climb = match minutes {
        // The soak: 300 mm at the speed that makes the climb last `m` minutes.
        // The force sensor may go 0.3 s without a sample and the controller's watchdog
        // waits 0.2 s (5 Hz), as in tests/hil_scan.rs: on this shared 2-core machine the
        // hypervisor took half the CPU time during the soak (`top`: 50 % steal), and the
        // emulator's loop and the control loop each stalled for 45-100 ms at times while
        // the emulator still rendered in its loop. With the rig's default 10 Hz watchdog
        // three 10-minute soaks then ended after 15, 38 and 158 s on such a stall (two
        // watchdog trips; one 0.1 s force silence at the default sensor timeout; see the
        // README).
        // `--rig-defaults` soaks at the defaults (10 Hz, 0.1 s) instead.
        Some(m) if defaults => format!(
            "length_mm = 300\nspeed_mm_s = {}\nmax_duration_s = {}",
            300.0 / (m * 60.0),
            m * 60.0 + 120.0
        ),
        Some(m) => format!(
            "length_mm = 300\nspeed_mm_s = {}\nmax_duration_s = {}\nsensor_timeout_s = 0.3",
            300.0 / (m * 60.0),
            m * 60.0 + 120.0
        ),
        None => "length_mm = 60".to_owned(),
    };
    let root = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(root.join("scenarios/mild.toml"))
        .unwrap_or_default()
        .replace("top = \"T1\"", &format!("top = \"T1\"\n{climb}"));
    let mut scenario = match spinetwin_sim::scenario::SimScenario::from_toml_str(&text, "mild.toml")
    {
        Ok(s) => s,
        Err(e) => return eprintln!("{e}"),
    };
    let emu = match Emulator::start(
        &scenario,
        &EmulatorConfig {
            ft_serial: false,
            // `--render-inline`: the emulator renders in its own loop, as it did before.
            render_in_background: !args.iter().any(|a| a == "--render-inline"),
            ..EmulatorConfig::default()
        },
    ) {
        Ok(e) => e,
        Err(e) => return eprintln!("{e}"),
    };
    let p = emu.ports().clone();
    let rig_text = format!(
        "[robot]\nhost = \"127.0.0.1\"\nrtde_port = {}\nscript_port = {}\ndashboard_port = {}\nlink_timeout_s = 0.25\n{}[force]\nlink = \"urcap\"\nverify_mounting = false\nurcap_port = {}\n[frames]\nsource = \"openigtlink\"\nport = {}\n",
        p.rtde,
        p.script,
        p.dashboard,
        if minutes.is_some() && !defaults {
            "watchdog_hz = 5\n"
        } else {
            ""
        },
        p.urcap,
        p.igtl
    );
    let rig = match RigConfig::from_toml_str(&rig_text, "rig.toml") {
        Ok(r) => r,
        Err(e) => return eprintln!("{e}"),
    };
    rig.apply(&mut scenario);
    let model = root.join("assets/models/spinetwin-localizer.onnx");
    let mut localizer = match spinetwin_localizer_onnx::OnnxLocalizer::load(&model) {
        Ok(l) => l,
        Err(e) => return eprintln!("{e}"),
    };
    let mut hw = match HwRig::connect(&rig, WallClock::new()) {
        Ok(h) => h,
        Err(e) => return eprintln!("{e}"),
    };
    let checks = hw.preflight(&rig, 0.5, &mut |_| {});
    if let Some(c) = checks.iter().find(|c| !c.ok) {
        return eprintln!("preflight: {} failed: {}", c.item, c.detail);
    }
    let pending: Pending = Rc::default();
    let mut clock = hw.clock;
    let p0 = hw.arm.packages();
    let t0 = clock.now_s();
    let rss0 = rss_kib();
    if let Some(m) = minutes {
        println!(
            "soak: one scan climbing 300 mm in {m} min through the hardware drivers (emulated rig, synthetic frames)"
        );
    }
    let (outcome, rss_minutes) = {
        let HwRig {
            arm, ft, frames, ..
        } = &mut hw;
        let mut timed = Timed {
            arm,
            pending: Rc::clone(&pending),
            clock,
            minutes: minutes.map(|m| Minutes {
                t0,
                next: 60.0,
                packages: p0,
                total: m * 60.0,
                rss_kib: Vec::new(),
            }),
        };
        let outcome = run_scan(
            Devices {
                arm: &mut timed,
                force: ft,
                frames,
                clock: &mut clock,
                stop: None,
                truth: None,
            },
            &mut localizer,
            &scenario,
            &mut Frames(Rc::clone(&pending)),
        );
        (outcome, timed.minutes.map(|m| m.rss_kib))
    };
    let secs = clock.now_s() - t0;
    let rate = (hw.arm.packages() - p0) as f64 / secs;
    let gap = hw.arm.max_gap_s();
    let rss_end = rss_kib();
    drop(hw);
    let summary = emu.stop();
    let mut lat: Vec<f64> = pending.borrow().1.iter().map(|s| s * 1e3).collect();
    lat.sort_by(f64::total_cmp);
    println!(
        "scan {:?} ({:.1} s wall), {} frames used{}",
        outcome.final_state,
        secs,
        lat.len(),
        outcome
            .abort_reason
            .as_ref()
            .map_or(String::new(), |r| format!(": {r}"))
    );
    if lat.is_empty() {
        return eprintln!("no frame was answered by a command");
    }
    println!(
        "frame arrival -> command on the wire: p50 {:.1} ms, p99 {:.1} ms, max {:.1} ms (30 Hz image laws: up to 33 ms of waiting for their cycle)",
        pct(&lat, 0.5),
        pct(&lat, 0.99),
        lat[lat.len() - 1]
    );
    println!(
        "RTDE outputs: {rate:.1} packages/s sustained (asked 500 Hz), longest gap {:.1} ms",
        gap * 1e3
    );
    match summary {
        Ok(s) => println!(
            "emulator: {} RTDE packages sent, watchdog trips {} (target 0), program stop: {}",
            s.rtde_packages,
            s.watchdog_trips,
            s.program_stop.as_deref().unwrap_or("none")
        ),
        Err(e) => eprintln!("emulator: {e}"),
    }
    if let Some(after_first) = rss_minutes.as_ref().and_then(|v| v.first()) {
        let mib = |k: u64| k as f64 / 1024.0;
        println!(
            "resident memory: {:.1} MiB at the start, {:.1} MiB after the first minute, {:.1} MiB at the end ({:+.1} MiB since the first minute; largest {:.1} MiB)",
            mib(rss0),
            mib(*after_first),
            mib(rss_end),
            mib(rss_end) - mib(*after_first),
            mib(rss_minutes
                .iter()
                .flatten()
                .copied()
                .max()
                .unwrap_or(0)
                .max(rss_end))
        );
    }
}
