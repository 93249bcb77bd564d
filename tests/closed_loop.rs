//! End-to-end closed-loop scans in the simulated twin (UR5, compliant breathing back,
//! FT300 model, oracle localizer): every scenario from S1 to T1 against its `[expect]`
//! criteria, the safety aborts, the region switch, and determinism.
//!
//! All numbers here are simulated: a synthetic patient, an oracle localizer.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use spinetwin_core::anatomy::VertebraLevel;
use spinetwin_core::controller::CycleRecord;
use spinetwin_core::hal::DeviceKind;
use spinetwin_core::procedure::{AbortReason, ScanState};
use spinetwin_core::scan_loop::ScanObserver;
use spinetwin_sim::config::{Fault, FaultKind};
use spinetwin_sim::expect::check_expect;
use spinetwin_sim::scan::{SimScanResult, run_sim_scan};
use spinetwin_sim::scenario::{SimScenario, load_sim_scenario};
use std::path::PathBuf;

mod common;
use common::scenario_file as scenario;

/// Records every control cycle.
#[derive(Default)]
struct Cycles(Vec<CycleRecord>);

impl ScanObserver for Cycles {
    fn on_cycle(&mut self, r: &CycleRecord) {
        self.0.push(r.clone());
    }
}

fn scan(s: &SimScenario) -> (SimScanResult, Vec<CycleRecord>) {
    let mut cycles = Cycles::default();
    let result = run_sim_scan(s, &mut cycles).unwrap();
    (result, cycles.0)
}

#[test]
fn every_scenario_scans_from_s1_to_the_top_and_meets_its_criteria() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scenarios");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.sort();
    let mut failures = Vec::new();
    for path in &files {
        let s = load_sim_scenario(path).unwrap();
        let (result, cycles) = scan(&s);
        let r = &result.report;
        println!(
            "{:<26} completed {} top {:?} deviation |mean| {:.2} mm (std {:.2}) force rms {:.2} N max {:.1} N contact lost {:.2} s, {:.0}x real time",
            s.name,
            r.completed,
            r.top_level_truth,
            r.deviation_mean_abs_mm.unwrap_or(f64::NAN),
            r.deviation_std_mm.unwrap_or(f64::NAN),
            r.force_rms_error_n.unwrap_or(f64::NAN),
            r.force_max_n.unwrap_or(f64::NAN),
            r.contact_lost_max_s,
            r.realtime_factor
        );
        for f in check_expect(&s.expect, &r.outcome, &r.metrics, r.top_level_truth) {
            failures.push(format!(
                "{}: {} measured {}, required {}",
                s.name, f.key, f.measured, f.required
            ));
        }
        // The acceptance bounds, whatever the file says.
        let bound = match path.file_stem().unwrap().to_str().unwrap() {
            "phantom" | "mild" => 1.0,
            "moderate" => 2.8,
            _ => 4.0,
        };
        let deviation = r.deviation_mean_abs_mm.unwrap_or(f64::INFINITY);
        if deviation > bound {
            failures.push(format!(
                "{}: deviation {:?} above {bound} mm",
                s.name, r.deviation_mean_abs_mm
            ));
        }
        assert!(r.force_max_n.unwrap() < s.limits.f_crit_n, "{}", s.name);
        assert!(r.force_rms_error_n.unwrap() <= 1.5, "{}", s.name);
        assert!(r.contact_lost_max_s <= 0.2, "{}", s.name);
        assert_eq!(
            r.top_level_truth,
            Some(VertebraLevel::T1),
            "{}: the probe ends over T1",
            s.name
        );
        // The scan passed through every state and the commands stayed finite.
        let states: Vec<ScanState> = r.outcome.transitions.iter().map(|t| t.to).collect();
        assert_eq!(
            states,
            [
                ScanState::Approach,
                ScanState::Scan,
                ScanState::Retract,
                ScanState::Done
            ],
            "{}",
            s.name
        );
        assert!(cycles.iter().all(|c| c.command_tcp.is_finite()));
        assert!(result.report.outcome.came_to_rest);
        // Per-frame contact of both halves of the face and the compression are reported.
        let json = result.to_json().unwrap();
        let sim = &json["sim"];
        assert_eq!(sim["frames"].as_array().unwrap().len() as u64, r.frames);
        assert!(
            sim["contact_fraction_left_mean"].as_f64().unwrap() > 0.5,
            "{}",
            s.name
        );
        assert!(
            sim["contact_fraction_right_mean"].as_f64().unwrap() > 0.5,
            "{}",
            s.name
        );
        assert!(sim["compression_max_mm"].as_f64().unwrap() > 1.0);
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

fn with_fault(kind: FaultKind, at_s: f64, duration_s: f64, magnitude_n: f64) -> SimScenario {
    let mut s = scenario("moderate");
    s.sim.fault.push(Fault {
        kind,
        at_s,
        duration_s,
        magnitude_n,
    });
    s
}

fn abort_time(r: &SimScanResult) -> f64 {
    r.report
        .outcome
        .transitions
        .iter()
        .find(|t| t.to == ScanState::Aborted)
        .map(|t| t.t)
        .unwrap()
}

#[test]
fn a_force_spike_above_f_crit_aborts_within_one_cycle_and_the_arm_comes_to_rest() {
    let s = with_fault(FaultKind::Spike, 40.0, 0.0, 40.0);
    let (r, cycles) = scan(&s);
    assert!(
        matches!(
            r.report.outcome.abort_reason,
            Some(AbortReason::ForceCritical { .. })
        ),
        "{:?}",
        r.report.abort_reason
    );
    let dt = 1.0 / s.scan.control_hz;
    let t = abort_time(&r);
    assert!(
        t >= 40.0 - 1e-6 && t - 40.0 <= dt + 1e-6,
        "aborted {:.4} s after the spike",
        t - 40.0
    );
    assert!(r.report.outcome.came_to_rest, "the arm reported rest");
    // From the abort on, every command is a stop or the back-off: straight away from the
    // patient along the probe axis, nothing else.
    let after: Vec<&CycleRecord> = cycles.iter().filter(|c| c.t >= t).collect();
    assert!(after.iter().all(|c| {
        let (v, w) = (c.command_tcp.linear, c.command_tcp.angular);
        v.x == 0.0 && v.y == 0.0 && v.z <= 0.0 && w.norm() == 0.0
    }));
    assert!(
        after.iter().any(|c| c.command_tcp.linear.z < 0.0),
        "the probe, in contact at the abort, backed off"
    );
    assert!(after.last().unwrap().command_tcp.linear.norm() == 0.0);
}

#[test]
fn a_silent_sensor_aborts_within_its_timeout() {
    let s = with_fault(FaultKind::Dropout, 40.0, 100.0, 0.0);
    let (r, _) = scan(&s);
    assert!(
        matches!(
            r.report.outcome.abort_reason,
            Some(AbortReason::StaleSensor { .. })
        ),
        "{:?}",
        r.report.abort_reason
    );
    let t = abort_time(&r);
    let bound = s.scan.sensor_timeout_s + 1.0 / s.scan.control_hz + 0.011;
    assert!(
        t - 40.0 <= bound,
        "aborted {:.3} s after the sensor went silent (bound {bound:.3})",
        t - 40.0
    );
    assert!(r.report.outcome.came_to_rest);
}

#[test]
fn a_non_finite_sample_never_reaches_a_command() {
    let s = with_fault(FaultKind::Nan, 40.0, 0.0, 0.0);
    let (r, cycles) = scan(&s);
    // The command boundary (`LimitedArm`) refuses non-finite commands with a device
    // error; the abort must come from the core's check instead, before any command is
    // formed.
    assert_eq!(
        r.report.outcome.abort_reason,
        Some(AbortReason::NonFinite {
            device: DeviceKind::ForceSensor
        }),
        "{:?}",
        r.report.abort_reason
    );
    assert!(cycles.iter().all(|c| c.command_tcp.is_finite()));
    assert!(abort_time(&r) - 40.0 <= 1.0 / s.scan.control_hz + 0.011);
}

#[test]
fn stalled_frames_abort_within_the_frame_timeout_and_the_probe_backs_off() {
    let s = with_fault(FaultKind::FrameStall, 40.0, 100.0, 0.0);
    let (r, cycles) = scan(&s);
    assert!(
        matches!(
            r.report.outcome.abort_reason,
            Some(AbortReason::StaleFrames { .. })
        ),
        "{:?}",
        r.report.abort_reason
    );
    let took = r.faults[0].took_effect_at_s.expect("the stall took effect");
    assert!(
        (40.0..40.0 + 1.0 / s.probe.fps + 1e-9).contains(&took),
        "{took}"
    );
    let t = abort_time(&r);
    let bound = s.scan.frame_timeout_s + 1.0 / s.scan.force_hz.unwrap_or(s.scan.control_hz);
    assert!(
        t > took && t - took <= bound + 1e-9,
        "aborted {:.3} s after the frames stopped (bound {bound:.3})",
        t - took
    );
    assert!(r.report.outcome.came_to_rest);
    assert!(
        cycles
            .iter()
            .any(|c| c.t > t && c.command_tcp.linear.z < 0.0)
    );
}

#[test]
fn a_lost_arm_link_aborts_at_once_and_rest_is_not_claimed() {
    let s = with_fault(FaultKind::ArmLinkLoss, 40.0, 0.5, 0.0);
    let (r, _) = scan(&s);
    assert!(
        matches!(
            r.report.outcome.abort_reason,
            Some(AbortReason::Device {
                device: DeviceKind::Arm,
                ..
            })
        ),
        "{:?}",
        r.report.abort_reason
    );
    let took = r.faults[0].took_effect_at_s.expect("the loss took effect");
    let t = abort_time(&r);
    assert!(t - took <= 1.0 / s.scan.force_hz.unwrap_or(s.scan.control_hz) + 1e-9);
    // The loop could not read the arm: it must not claim the arm came to rest.
    assert!(!r.report.outcome.came_to_rest);
}

#[test]
fn a_region_switch_ramps_the_setpoint_without_a_velocity_spike() {
    let mut s = scenario("moderate");
    s.gains.region.thoracic.force_n = 11.0;
    let (r, cycles) = scan(&s);
    assert!(r.report.completed, "{:?}", r.report.abort_reason);
    let scan_cycles: Vec<&CycleRecord> = cycles
        .iter()
        .filter(|c| c.state == ScanState::Scan)
        .collect();
    let switch = scan_cycles
        .iter()
        .position(|c| c.setpoint_n < 15.0 - 1e-9)
        .expect("the schedule reached the thoracic region");
    let dt = 1.0 / s.scan.control_hz;
    let ramp = s.gains.region.force_ramp_n_per_s * dt;
    let jump = |w: &[&CycleRecord]| (w[1].command_tcp.linear.z - w[0].command_tcp.linear.z).abs();
    // Two seconds of ramp (4 N at 2 N/s) against the ten seconds before the switch.
    let during = &scan_cycles[switch - 1..switch + 60];
    let before = &scan_cycles[switch - 300..switch - 1];
    for w in during.windows(2) {
        assert!(
            (w[1].setpoint_n - w[0].setpoint_n).abs() <= ramp + 1e-9,
            "the setpoint ramps, never steps"
        );
    }
    let max_during = during.windows(2).map(jump).fold(0.0, f64::max);
    let max_before = before.windows(2).map(jump).fold(0.0, f64::max);
    println!(
        "largest v_z change per cycle: {max_during:.5} m/s during the switch, {max_before:.5} before"
    );
    assert!(
        max_during <= max_before * 1.2 + 1e-4,
        "no spike: {max_during} vs {max_before}"
    );
    // Proportional action alone on a stepped 4 N setpoint would jump kp x 4 N in one cycle.
    assert!(max_during < s.gains.force.kp * 4.0, "{max_during}");
    assert!(
        scan_cycles.last().unwrap().setpoint_n < 11.0 + 1e-9,
        "reached the thoracic setpoint"
    );
}

#[test]
fn the_same_scenario_and_seed_give_the_same_report() {
    let s = scenario("mild");
    let strip = |r: &SimScanResult| {
        let mut v = serde_json::to_value(&r.report).unwrap();
        let o = v.as_object_mut().unwrap();
        o.remove("wall_time_s");
        o.remove("realtime_factor");
        serde_json::to_string(&v).unwrap()
    };
    let a = run_sim_scan(&s, &mut ()).unwrap();
    let b = run_sim_scan(&s, &mut ()).unwrap();
    assert_eq!(strip(&a), strip(&b), "bit for bit apart from wall time");
    let mut other = s.clone();
    other.seed += 1;
    let c = run_sim_scan(&other, &mut ()).unwrap();
    assert_ne!(strip(&a), strip(&c), "another seed gives another run");
}
