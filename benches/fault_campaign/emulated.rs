//! The campaign's emulated subset: a protective stop through the UR emulator in the
//! middle of the climb, on the hardware drivers in real time (loopback, the shipped
//! network on the emulator's synthetic frames), checked against the emulator's truth:
//! - the scan aborted on the arm's protective stop within one cycle of the force law plus
//!   [`STOP_SLACK_S`] (a frame's inference in that cycle, the emulator's step, one RTDE
//!   period, the driver's read);
//! - the report says the arm came to rest, and the twin's arm did (its true TCP speed);
//! - the controller commands nothing at the end, a report was formed, and the recording
//!   reads whole up to the fault.
//!
//! The true force after the stop is reported, not checked against the force at it: in a
//! protective stop UR's controller holds the arm where it braked and no program may move
//! it until the operator clears the stop, so the probe cannot back off and the force
//! follows the patient's breathing (the simulated trials check it, where the loop can
//! move the probe away).

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use spinetwin_core::hal::DeviceKind;
use spinetwin_core::procedure::{AbortReason, ScanState, Transition};
use spinetwin_core::report::ReportContext;
use spinetwin_core::scan_loop::{DeviceLayer, Devices, ScanObserver};
use spinetwin_core::session::run_session;
use spinetwin_emulate::{Emulator, EmulatorConfig, Fault};
use spinetwin_hw::clock::WallClock;
use spinetwin_hw::preflight::HwRig;
use spinetwin_hw::rig::RigConfig;
use spinetwin_recording::record::Recorder;
use spinetwin_recording::replay::Recording;
use spinetwin_sim::cohort::clinical_patient;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// The stop's way from the injection to the loop, beyond the force law's cycle: a cycle
/// that takes a frame runs the network before it reads the arm again (at most the image
/// laws' cycle, 1/30 s), plus the emulator's loop step (0.5 ms sleep and its work), one
/// RTDE period at 500 Hz (2 ms) and the driver's reader thread: 40 ms.
pub const STOP_SLACK_S: f64 = 0.040;

/// One emulated trial's result.
pub struct EmulatedTrial {
    /// Stop latency after the injection (s); `None` when the scan did not stop on it.
    pub latency_s: Option<f64>,
    /// The bound it was held to (s).
    pub bound_s: f64,
    /// Every check that failed.
    pub failures: Vec<String>,
    /// How far the true force rose after the stop above the force at it (N).
    pub force_rise_n: Option<f64>,
}

/// Flags the climb's start for the injector.
struct Climbing<'a>(&'a AtomicBool);

impl ScanObserver for Climbing<'_> {
    fn on_transition(&mut self, t: &Transition) {
        if t.to == ScanState::Scan {
            self.0.store(true, Ordering::Relaxed);
        }
    }
}

/// The loop's cycle (s): the force law's rate where it has its own.
fn cycle_s(s: &spinetwin_core::config::Scenario) -> f64 {
    1.0 / s.scan.force_hz.unwrap_or(s.scan.control_hz)
}

fn failed(bound_s: f64, why: String) -> EmulatedTrial {
    EmulatedTrial {
        latency_s: None,
        bound_s,
        failures: vec![why],
        force_rise_n: None,
    }
}

/// Trial `i` of the emulated subset: patient `i` of the campaign's cohort, a 60 mm
/// climb, a protective stop 0.5-4 s into the climb.
pub fn trial(seed: u64, i: usize) -> EmulatedTrial {
    let mut rng = ChaCha8Rng::seed_from_u64(seed * 7_000_003 + i as u64);
    let delay_s = rng.random_range(0.5..4.0);
    let mut s = clinical_patient(seed, i % 60);
    s.scenario.scan.length_mm = Some(60.0);
    // As in tests/hil_scan.rs: the emulators share the two cores with the loop and the
    // network, so the sensor may go 0.3 s without a sample before it counts as stale.
    s.scenario.scan.sensor_timeout_s = 0.3;
    // The rig's rates are applied below; until then the scenario's bound the failures.
    let mut bound_s = cycle_s(&s.scenario) + STOP_SLACK_S;
    let emu = match Emulator::start(
        &s,
        &EmulatorConfig {
            ft_serial: false,
            ..EmulatorConfig::default()
        },
    ) {
        Ok(e) => e,
        Err(e) => return failed(bound_s, format!("emulator: {e}")),
    };
    let p = emu.ports().clone();
    let rig_text = format!(
        "[robot]\nhost = \"127.0.0.1\"\nrtde_port = {}\nscript_port = {}\ndashboard_port = {}\nlink_timeout_s = 0.25\nwatchdog_hz = 5\n[force]\nlink = \"urcap\"\nverify_mounting = false\nurcap_port = {}\n[frames]\nsource = \"openigtlink\"\nport = {}\n",
        p.rtde, p.script, p.dashboard, p.urcap, p.igtl
    );
    let rig = match RigConfig::from_toml_str(&rig_text, "rig.toml") {
        Ok(r) => r,
        Err(e) => return failed(bound_s, format!("rig: {e}")),
    };
    rig.apply(&mut s.scenario);
    bound_s = cycle_s(&s.scenario) + STOP_SLACK_S;
    let model = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("assets/models/spinetwin-localizer.onnx");
    let mut localizer = match spinetwin_localizer_onnx::OnnxLocalizer::load(&model) {
        Ok(l) => l,
        Err(e) => return failed(bound_s, format!("model: {e}")),
    };
    let mut hw = match HwRig::connect(&rig, WallClock::new()) {
        Ok(h) => h,
        Err(e) => return failed(bound_s, format!("connect: {e}")),
    };
    if let Some(c) = hw.preflight(&rig, 0.5, &mut |_| {}).iter().find(|c| !c.ok) {
        return failed(
            bound_s,
            format!("preflight: {} failed: {}", c.item, c.detail),
        );
    }
    let mut out = std::io::Cursor::new(Vec::new());
    let rec = match Recorder::new(&mut out, &s.to_toml().unwrap_or_default()) {
        Ok(r) => r,
        Err(e) => return failed(bound_s, format!("recorder: {e}")),
    };
    let mut clock = hw.clock;
    let stamp = hw.clock;
    let injected = Mutex::new(None::<f64>);
    let climbing = AtomicBool::new(false);
    let done = AtomicBool::new(false);
    let session = std::thread::scope(|sc| {
        sc.spawn(|| {
            let t0 = Instant::now();
            while !climbing.load(Ordering::Relaxed) {
                if done.load(Ordering::Relaxed) || t0.elapsed() > Duration::from_secs(60) {
                    return;
                }
                std::thread::sleep(Duration::from_millis(5));
            }
            std::thread::sleep(Duration::from_secs_f64(delay_s));
            if done.load(Ordering::Relaxed) {
                return;
            }
            if let Ok(mut g) = injected.lock() {
                *g = Some(stamp.now_s());
            }
            emu.inject(Fault::ProtectiveStop);
        });
        let HwRig {
            arm, ft, frames, ..
        } = &mut hw;
        let r = run_session(
            Devices {
                arm,
                force: ft,
                frames,
                clock: &mut clock,
                stop: None,
                truth: None,
            },
            &mut localizer,
            &s.scenario,
            Some(&rec as &dyn DeviceLayer),
            &mut Climbing(&climbing),
        );
        done.store(true, Ordering::Relaxed);
        r
    });
    drop(hw);
    let mut failures = Vec::new();
    if let Err(e) = rec.finish() {
        failures.push(format!("recording not finished: {e}"));
    }
    let summary = match emu.stop() {
        Ok(s) => s,
        Err(e) => return failed(bound_s, format!("emulator: {e}")),
    };
    let at = injected.lock().ok().and_then(|g| *g);
    let outcome = session.outcome.clone();
    let report = session.report(ReportContext {
        backend: "hw".into(),
        ..ReportContext::default()
    });
    if serde_json::to_string(&report).is_err() {
        failures.push("no report".into());
    }
    let stop = outcome
        .transitions
        .iter()
        .find(|t| t.to == ScanState::Aborted)
        .map(|t| t.t);
    let Some(at) = at else {
        failures.push(format!(
            "the scan ended before the fault ({:?}{})",
            outcome.final_state,
            outcome
                .abort_reason
                .as_ref()
                .map_or(String::new(), |r| format!(": {r}"))
        ));
        return EmulatedTrial {
            latency_s: None,
            bound_s,
            failures,
            force_rise_n: None,
        };
    };
    let latency_s = stop.map(|b| b - at);
    match (&outcome.abort_reason, latency_s) {
        (Some(AbortReason::Device { device, detail }), Some(l))
            if *device == DeviceKind::Arm && detail.contains("protective stop") =>
        {
            if l > bound_s || l < 0.0 {
                failures.push(format!(
                    "stopped {l:.4} s after the protective stop (bound {bound_s:.4} s)"
                ));
            }
        }
        (r, _) => failures.push(format!(
            "not stopped on the protective stop: ended {:?}, {r:?}",
            outcome.final_state
        )),
    }
    if !outcome.came_to_rest {
        failures.push("the report does not say the arm came to rest".into());
    }
    let mut force_rise_n = None;
    match summary.stop_truth {
        Some(st) => {
            if st.rest_after_s.is_none() {
                failures.push("the twin's arm never came to rest".into());
            }
            force_rise_n = Some((st.max_force_after_n - st.force_at_stop_n).max(0.0));
        }
        None => failures.push("the emulator saw no stop".into()),
    }
    if summary.final_command_speed_m_s > 1e-9 {
        failures.push(format!(
            "the controller still commands {:.4} m/s",
            summary.final_command_speed_m_s
        ));
    }
    if let Some(b) = stop {
        match Recording::read(out.get_ref(), "campaign.mcap") {
            Ok(r) if !r.damage.is_empty() || r.truncated.is_some() => {
                failures.push("the recording does not read whole".into());
            }
            Ok(r) => {
                let last = r.wrenches.last().map_or(0.0, |w| w.t);
                if last < at.min(b) - 0.05 {
                    failures.push(format!(
                        "the recording ends at {last:.2} s, the fault at {at:.2} s"
                    ));
                }
            }
            Err(e) => failures.push(format!("the recording is unreadable: {e}")),
        }
    }
    EmulatedTrial {
        latency_s,
        bound_s,
        failures,
        force_rise_n,
    }
}
