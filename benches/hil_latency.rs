//! Hardware-in-the-loop timing against the twin's emulators on loopback (simulated rig,
//! synthetic frames, the shipped network): a short scan through the hardware drivers,
//! measuring the control-cycle latency from a frame's arrival (stamped by the
//! OpenIGTLink reader) to the speed command written to the RTDE socket in the cycle
//! that used it, and the sustained RTDE output rate at 500 Hz (e-Series) with the
//! longest gap between packages.
//!
//! `cargo bench --bench hil_latency`

use spinetwin_core::hal::{Arm, ArmState, DeviceError, SpeedCommand};
use spinetwin_core::scan_loop::{Devices, FrameRecord, ScanObserver, run_scan};
use spinetwin_emulate::{Emulator, EmulatorConfig};
use spinetwin_hw::clock::WallClock;
use spinetwin_hw::preflight::HwRig;
use spinetwin_hw::rig::RigConfig;
use std::cell::RefCell;
use std::rc::Rc;

/// Arrival times of frames used but not yet answered by a command.
type Pending = Rc<RefCell<(Vec<f64>, Vec<f64>)>>;

struct Timed<'a> {
    arm: &'a mut dyn Arm,
    pending: Pending,
    clock: WallClock,
}

impl Arm for Timed<'_> {
    fn state(&mut self) -> Result<ArmState, DeviceError> {
        self.arm.state()
    }
    fn speed_tcp(&mut self, c: &SpeedCommand) -> Result<(), DeviceError> {
        let r = self.arm.speed_tcp(c);
        let now = self.clock.now_s();
        let mut p = self.pending.borrow_mut();
        let arrivals = std::mem::take(&mut p.0);
        p.1.extend(arrivals.iter().map(|a| now - a));
        r
    }
    fn stop(&mut self, decel: f64) -> Result<(), DeviceError> {
        self.arm.stop(decel)
    }
}

struct Frames(Pending);

impl ScanObserver for Frames {
    fn on_frame(&mut self, f: &FrameRecord<'_>) {
        self.0.borrow_mut().0.push(f.frame.t);
    }
}

fn pct(v: &[f64], q: f64) -> f64 {
    let i = ((v.len() - 1) as f64 * q).round() as usize;
    v[i]
}

fn main() {
    let root = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(root.join("scenarios/mild.toml"))
        .unwrap_or_default()
        .replace("top = \"T1\"", "top = \"T1\"\nlength_mm = 60");
    let mut scenario = match spinetwin_sim::scenario::SimScenario::from_toml_str(&text, "mild.toml")
    {
        Ok(s) => s,
        Err(e) => return eprintln!("{e}"),
    };
    let emu = match Emulator::start(
        &scenario,
        &EmulatorConfig {
            ft_serial: false,
            ..EmulatorConfig::default()
        },
    ) {
        Ok(e) => e,
        Err(e) => return eprintln!("{e}"),
    };
    let p = emu.ports().clone();
    let rig_text = format!(
        "[robot]\nhost = \"127.0.0.1\"\nrtde_port = {}\nscript_port = {}\ndashboard_port = {}\nlink_timeout_s = 0.25\n[force]\nlink = \"urcap\"\nverify_mounting = false\nurcap_port = {}\n[frames]\nsource = \"openigtlink\"\nport = {}\n",
        p.rtde, p.script, p.dashboard, p.urcap, p.igtl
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
    let outcome = {
        let HwRig {
            arm, ft, frames, ..
        } = &mut hw;
        let mut timed = Timed {
            arm,
            pending: Rc::clone(&pending),
            clock,
        };
        run_scan(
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
        )
    };
    let secs = clock.now_s() - t0;
    let rate = (hw.arm.packages() - p0) as f64 / secs;
    let gap = hw.arm.max_gap_s();
    drop(hw);
    let _ = emu.stop();
    let mut lat: Vec<f64> = pending.borrow().1.iter().map(|s| s * 1e3).collect();
    lat.sort_by(f64::total_cmp);
    println!(
        "scan {:?} ({:.1} s wall), {} frames used",
        outcome.final_state,
        secs,
        lat.len()
    );
    if lat.is_empty() {
        return eprintln!("no frame was answered by a command");
    }
    println!(
        "frame arrival -> command on the wire: p50 {:.1} ms, p99 {:.1} ms, max {:.1} ms (30 Hz control loop: up to 33 ms of waiting for the cycle)",
        pct(&lat, 0.5),
        pct(&lat, 0.99),
        lat[lat.len() - 1]
    );
    println!(
        "RTDE outputs: {rate:.1} packages/s sustained (asked 500 Hz), longest gap {:.1} ms",
        gap * 1e3
    );
}
