//! A randomized fault campaign over simulated scans: each trial scans a generated patient
//! (a 60 mm climb, oracle localizer) with one fault drawn at a random time and size (a
//! force spike above F_crit, a non-finite force sample, force-sensor silence longer than
//! its timeout, a stall of the probe's frames longer than theirs, a loss of the arm's
//! link; or, for a sixth of them, a localizer giving confident outliers anywhere in the
//! image at a drawn rate, see [`outlier_trial`]), recorded in memory, and checks from the
//! twin's truth:
//! - the procedure's safe stop came within its stated bound after the fault took effect
//!   (one control cycle for F_crit, a non-finite sample and a lost arm link; the
//!   timeout plus a cycle for a silent sensor or stalled frames);
//! - the arm came to rest, and the probe ended off the patient (true force under the
//!   contact threshold) or the back-off's distance was spent;
//! - the true force after the stop never rose above the true force at the stop;
//! - a report was formed (its JSON), and the recording reads whole up to the stop.
//!
//! With the arm's link lost the loop can neither read nor command the arm: the arm runs
//! out its last command's hold time and stops by itself, the loop ends at once and says
//! it could not see the arm come to rest. Of the checks above only the stop's latency,
//! the report and the recording apply to it.
//!
//! Then a subset through the emulator (`emulated.rs`): a protective stop injected into
//! the UR emulator mid-climb, on the hardware drivers in real time, checked against the
//! emulator's truth.
//!
//! Simulated. `cargo bench --bench fault_campaign` (1000 trials and 20 emulated, seed 19;
//! `-- --trials N --emulated M --seed S`; `--only I,J` runs those simulated trials alone
//! and prints their traces around the stop).

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use spinetwin_core::controller::CycleRecord;
use spinetwin_core::procedure::ScanState;
use spinetwin_core::scan_loop::{DeviceLayer, ScanObserver};
use spinetwin_recording::record::Recorder;
use spinetwin_recording::replay::Recording;
use spinetwin_sim::cohort::clinical_patient;
use spinetwin_sim::config::{Fault, FaultKind};
use spinetwin_sim::scan::{SimScanResult, oracle_for, run_sim_scan_recorded};
use std::time::Instant;

mod emulated;

/// The campaign's default seed (patients and faults); `--seed S` draws another.
const SEED: u64 = 19;

/// Per cycle: time, state, the twin's true contact force, and, for `--only` (when the
/// lines are kept), a line with the command's probe-axis and angular speed and the
/// probe's depth.
#[derive(Default)]
struct Trace(Vec<(f64, ScanState, f64)>, Option<Vec<String>>);

impl ScanObserver for Trace {
    fn on_cycle(&mut self, r: &CycleRecord) {
        let f = r.true_force_n.unwrap_or(0.0);
        self.0.push((r.t, r.state, f));
        let Some(lines) = self.1.as_mut() else {
            return;
        };
        lines.push(format!(
            "t {:.4} {:?} true {f:.3} N sensed {:.3} N; command v_z {:.2} mm/s, |w| {:.2} deg/s; z {:.3} mm",
            r.t,
            r.state,
            r.force_n.unwrap_or(f64::NAN),
            r.command_tcp.linear.z * 1e3,
            r.command_tcp.angular.norm().to_degrees(),
            r.position_init.z * 1e3
        ));
    }
}

struct Trial {
    /// The fault; `None` for a scan with a localizer giving outliers at a drawn rate.
    kind: Option<FaultKind>,
    /// Whether the scan completed (reported for the outlier trials).
    completed: bool,
    /// Stop latency after the fault took effect (s); `None` when it never stopped.
    latency_s: Option<f64>,
    bound_s: f64,
    failures: Vec<String>,
    /// A frame stall that began too late in the climb to need a stop.
    no_stop_due: bool,
    /// The trace from a few cycles before the stop to the end (for `--only`).
    trace_near_stop: Vec<String>,
}

/// One scan of `s`, recorded in memory, traced: the result (or why there is none), the
/// trace, the recording's bytes, and what failed on the way (the recording's finish).
fn recorded_scan(
    s: &spinetwin_sim::scenario::SimScenario,
    mut trace: Trace,
) -> (Result<SimScanResult, String>, Trace, Vec<u8>, Vec<String>) {
    let mut out = std::io::Cursor::new(Vec::new());
    let mut failures = Vec::new();
    let result = match Recorder::new(&mut out, &s.to_toml().unwrap_or_default()) {
        Ok(rec) => {
            let r = run_sim_scan_recorded(
                s,
                &mut oracle_for(s),
                &mut trace,
                Some(&rec as &dyn DeviceLayer),
            );
            if let Err(e) = rec.finish() {
                failures.push(format!("recording not finished: {e}"));
            }
            r.map_err(|e| format!("scan error: {e}"))
        }
        Err(e) => Err(format!("recorder: {e}")),
    };
    (result, trace, out.into_inner(), failures)
}

fn trial(seed: u64, i: usize, lines: bool) -> Trial {
    let mut rng = ChaCha8Rng::seed_from_u64(seed * 1_000_003 + i as u64);
    let mut s = clinical_patient(seed, i % 60);
    s.scenario.scan.length_mm = Some(60.0);
    let kind = match rng.random_range(0..6) {
        0 => FaultKind::Spike,
        1 => FaultKind::Nan,
        2 => FaultKind::Dropout,
        3 => FaultKind::FrameStall,
        4 => FaultKind::ArmLinkLoss,
        _ => {
            s.sim.oracle.outlier_rate = rng.random_range(0.05..0.4);
            return outlier_trial(&s);
        }
    };
    let timeout = match kind {
        FaultKind::FrameStall => s.scenario.scan.frame_timeout_s,
        _ => s.scenario.scan.sensor_timeout_s,
    };
    let at_s = rng.random_range(8.0..20.0);
    let fault = match kind {
        FaultKind::Spike => Fault {
            kind,
            at_s,
            duration_s: rng.random_range(0.0..0.05),
            magnitude_n: rng.random_range(36.0..120.0),
        },
        FaultKind::Nan => Fault {
            kind,
            at_s,
            duration_s: 0.0,
            magnitude_n: 0.0,
        },
        FaultKind::ArmLinkLoss => Fault {
            kind,
            at_s,
            duration_s: rng.random_range(0.0..2.0),
            magnitude_n: 0.0,
        },
        _ => Fault {
            kind,
            at_s,
            duration_s: timeout * rng.random_range(1.5..10.0),
            magnitude_n: 0.0,
        },
    };
    s.sim.fault = vec![fault];
    let dt = 1.0
        / s.scenario
            .scan
            .force_hz
            .unwrap_or(s.scenario.scan.control_hz);
    let bound_s = match kind {
        FaultKind::Dropout | FaultKind::FrameStall => timeout + dt,
        _ => dt,
    } + 1e-9;
    // The arm cannot be seen or moved while its link is down (see the module's doc).
    let arm_reachable = kind != FaultKind::ArmLinkLoss;
    let (result, trace, out, mut failures) =
        recorded_scan(&s, Trace(Vec::new(), lines.then(Vec::new)));
    let result = match result {
        Ok(r) => r,
        Err(e) => {
            failures.push(e);
            return Trial {
                kind: Some(kind),
                completed: false,
                latency_s: None,
                bound_s,
                failures,
                no_stop_due: false,
                trace_near_stop: Vec::new(),
            };
        }
    };
    if result.to_json().is_err() {
        failures.push("no report".into());
    }
    let took = result.faults.first().and_then(|f| f.took_effect_at_s);
    let stop = result
        .report
        .outcome
        .transitions
        .iter()
        .find(|t| t.to == ScanState::Aborted)
        .map(|t| t.t);
    let latency_s = match (took, stop) {
        (Some(a), Some(b)) => Some(b - a),
        _ => None,
    };
    // Frames are only required on the climb: a stall that begins less than the frame
    // timeout before the climb ends normally needs no stop (the scan completes).
    let climb_ended_in_time = kind == FaultKind::FrameStall
        && result.report.outcome.final_state == ScanState::Done
        && took.is_some_and(|a| {
            result
                .report
                .outcome
                .transitions
                .iter()
                .any(|t| t.from == ScanState::Scan && t.t >= a && t.t <= a + bound_s)
        });
    match (took, latency_s) {
        (None, _) => failures.push("the fault never took effect".into()),
        (Some(_), None) if climb_ended_in_time => {}
        (Some(a), None) => failures.push(format!(
            "no safe stop (fault at {a:.2} s; the scan ended {:?} at {:.2} s)",
            result.report.outcome.final_state, result.report.outcome.ended_at
        )),
        (Some(_), Some(l)) if l > bound_s || l < -1e-9 => failures.push(format!(
            "stopped {l:.4} s after the fault (bound {bound_s:.4} s)"
        )),
        _ => {}
    }
    if arm_reachable && !result.report.outcome.came_to_rest {
        failures.push("the arm did not come to rest".into());
    }
    if !arm_reachable && result.report.outcome.came_to_rest {
        failures.push("came to rest reported for an arm the loop could not read".into());
    }
    if let Some(b) = stop.filter(|_| arm_reachable) {
        let at_stop = trace
            .0
            .iter()
            .rev()
            .find(|c| c.0 <= b + 1e-9)
            .map_or(0.0, |c| c.2);
        let after = trace
            .0
            .iter()
            .filter(|c| c.0 > b + 1e-9)
            .map(|c| c.2)
            .fold(0.0, f64::max);
        if after > at_stop + 1e-6 {
            failures.push(format!(
                "true force {after:.2} N after the stop, {at_stop:.2} N at it"
            ));
        }
        let last = trace.0.last().map_or(0.0, |c| c.2);
        if last >= s.scenario.scan.contact_threshold_n {
            failures.push(format!("the probe ended on the patient ({last:.2} N)"));
        }
    }
    if let Some(b) = stop {
        match Recording::read(&out, "campaign.mcap") {
            Ok(r) => {
                if !r.damage.is_empty() || r.truncated.is_some() {
                    failures.push("the recording does not read whole".into());
                }
                // Up to the stop, or for a silent sensor up to the silence.
                let last = r.wrenches.last().map_or(0.0, |w| w.t);
                let expected = match kind {
                    FaultKind::Dropout => took.unwrap_or(b).min(b),
                    _ => b,
                };
                if last < expected - 0.05 {
                    failures.push(format!(
                        "the recording ends at {last:.2} s, the stop at {b:.2} s"
                    ));
                }
            }
            Err(e) => failures.push(format!("the recording is unreadable: {e}")),
        }
    }
    let first = stop.map_or(0, |b| {
        trace.0.iter().position(|c| c.0 >= b - 0.1).unwrap_or(0)
    });
    Trial {
        kind: Some(kind),
        completed: result.report.outcome.final_state == ScanState::Done,
        latency_s,
        bound_s,
        failures,
        no_stop_due: climb_ended_in_time,
        trace_near_stop: trace
            .1
            .map_or_else(Vec::new, |mut l| l.split_off(first.min(l.len()))),
    }
}

/// A scan whose localizer gives confident outliers anywhere in the image at the drawn
/// rate (5-40 % of frames, at random frames), no other fault. It may complete or stop
/// (the spine lost); either way the true force never reaches F_crit, an aborted scan
/// ends with the arm at rest and the probe off the patient, the report is formed and the
/// recording reads whole.
fn outlier_trial(s: &spinetwin_sim::scenario::SimScenario) -> Trial {
    let mut t = Trial {
        kind: None,
        completed: false,
        latency_s: None,
        bound_s: 0.0,
        failures: Vec::new(),
        no_stop_due: false,
        trace_near_stop: Vec::new(),
    };
    let (result, trace, out, failures) = recorded_scan(s, Trace::default());
    t.failures = failures;
    let result = match result {
        Ok(r) => r,
        Err(e) => {
            t.failures.push(e);
            return t;
        }
    };
    if result.to_json().is_err() {
        t.failures.push("no report".into());
    }
    let outcome = &result.report.outcome;
    t.completed = outcome.final_state == ScanState::Done;
    let f_crit = s.scenario.limits.f_crit_n;
    let max = trace.0.iter().map(|c| c.2).fold(0.0, f64::max);
    if max >= f_crit {
        t.failures
            .push(format!("true force {max:.2} N reached F_crit"));
    }
    if !t.completed {
        if !outcome.came_to_rest {
            t.failures.push("the arm did not come to rest".into());
        }
        let last = trace.0.last().map_or(0.0, |c| c.2);
        if last >= s.scenario.scan.contact_threshold_n {
            t.failures
                .push(format!("the probe ended on the patient ({last:.2} N)"));
        }
    }
    match Recording::read(&out, "campaign.mcap") {
        Ok(r) if !r.damage.is_empty() || r.truncated.is_some() => {
            t.failures.push("the recording does not read whole".into());
        }
        Ok(_) => {}
        Err(e) => t.failures.push(format!("the recording is unreadable: {e}")),
    }
    t
}

fn quantile(v: &mut [f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

/// The value after `name` on the command line, parsed; `None` when absent or unreadable.
fn option<T: std::str::FromStr>(args: &[String], name: &str) -> Option<T> {
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .and_then(|v| v.parse().ok())
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let n = option(&args, "--trials").unwrap_or(1000usize);
    let seed = option(&args, "--seed").unwrap_or(SEED);
    // `--only I,J,..`: those trials alone, each with its trace around the stop.
    let only: Option<Vec<usize>> = args
        .iter()
        .position(|a| a == "--only")
        .and_then(|i| args.get(i + 1))
        .map(|v| v.split(',').filter_map(|x| x.trim().parse().ok()).collect());
    if let Some(only) = only {
        for i in only {
            let t = trial(seed, i, true);
            println!(
                "trial {i} ({:?}): {}",
                t.kind.map_or("Outliers".to_owned(), |k| format!("{k:?}")),
                if t.failures.is_empty() {
                    "passed".into()
                } else {
                    t.failures.join("; ")
                }
            );
            for line in &t.trace_near_stop {
                println!("    {line}");
            }
        }
        return;
    }
    if n > 0 {
        simulated(seed, n);
    }
    emulated_subset(&args, seed);
}

/// The simulated trials, in parallel, and their figures.
fn simulated(seed: u64, n: usize) {
    let t0 = Instant::now();
    let trials: Vec<Trial> = (0..n)
        .into_par_iter()
        .map(|i| trial(seed, i, false))
        .collect();
    let failed: Vec<(usize, &Trial)> = trials
        .iter()
        .enumerate()
        .filter(|(_, t)| !t.failures.is_empty())
        .collect();
    println!(
        "fault campaign, seed {seed}: {n} simulated scans, {} passed every check ({:.1} %), {} failed",
        n - failed.len(),
        100.0 * (n - failed.len()) as f64 / n as f64,
        failed.len()
    );
    for (label, kind) in [
        ("F_crit spike", FaultKind::Spike),
        ("non-finite sample", FaultKind::Nan),
        ("sensor silence", FaultKind::Dropout),
        ("frame stall", FaultKind::FrameStall),
        ("arm link loss", FaultKind::ArmLinkLoss),
    ] {
        let of: Vec<&Trial> = trials.iter().filter(|t| t.kind == Some(kind)).collect();
        let mut lat: Vec<f64> = of
            .iter()
            .filter_map(|t| t.latency_s)
            .map(|l| l * 1e3)
            .collect();
        let bound = of.first().map_or(f64::NAN, |t| t.bound_s * 1e3);
        let not_due = of.iter().filter(|t| t.no_stop_due).count();
        println!(
            "  {label:<18} {:>4} trials: stop latency median {:.1} ms, p95 {:.1} ms, worst {:.1} ms (bound {bound:.1} ms); {} failed{}",
            of.len(),
            quantile(&mut lat.clone(), 0.5),
            quantile(&mut lat.clone(), 0.95),
            quantile(&mut lat, 1.0),
            of.iter().filter(|t| !t.failures.is_empty()).count(),
            if not_due > 0 {
                format!(
                    "; {not_due} began within the timeout of the climb's end (completed, no stop due)"
                )
            } else {
                String::new()
            }
        );
    }
    let outliers: Vec<&Trial> = trials.iter().filter(|t| t.kind.is_none()).collect();
    println!(
        "  {:<18} {:>4} trials (5-40 % of frames): {} completed, {} stopped safely; {} failed",
        "localizer outliers",
        outliers.len(),
        outliers.iter().filter(|t| t.completed).count(),
        outliers
            .iter()
            .filter(|t| !t.completed && t.failures.is_empty())
            .count(),
        outliers.iter().filter(|t| !t.failures.is_empty()).count()
    );
    for (i, t) in failed.iter().take(20) {
        let kind = t.kind.map_or("Outliers".to_owned(), |k| format!("{k:?}"));
        println!("  trial {i} ({kind}): {}", t.failures.join("; "));
    }
    println!("({:.0} s wall)", t0.elapsed().as_secs_f64());
}

/// The emulated trials (`--emulated M`, default 20), one at a time, and their figures.
fn emulated_subset(args: &[String], seed: u64) {
    let m = option(args, "--emulated").unwrap_or(20usize);
    if m == 0 {
        return;
    }
    // One at a time: each runs in real time against its own emulator.
    let t1 = Instant::now();
    let mut emulated = Vec::with_capacity(m);
    for i in 0..m {
        let t = emulated::trial(seed, i);
        eprintln!(
            "  emulated {}/{m}: {}",
            i + 1,
            if t.failures.is_empty() {
                "passed"
            } else {
                "FAILED"
            }
        );
        emulated.push(t);
    }
    let bad: Vec<(usize, &emulated::EmulatedTrial)> = emulated
        .iter()
        .enumerate()
        .filter(|(_, t)| !t.failures.is_empty())
        .collect();
    let mut lat: Vec<f64> = emulated
        .iter()
        .filter_map(|t| t.latency_s)
        .map(|l| l * 1e3)
        .collect();
    println!(
        "protective stop through the emulator (hardware drivers, real time): {m} scans, {} passed every check ({:.1} %); stop latency median {:.1} ms, p95 {:.1} ms, worst {:.1} ms (bound {:.1} ms)",
        m - bad.len(),
        100.0 * (m - bad.len()) as f64 / m as f64,
        quantile(&mut lat.clone(), 0.5),
        quantile(&mut lat.clone(), 0.95),
        quantile(&mut lat, 1.0),
        emulated.first().map_or(f64::NAN, |t| t.bound_s * 1e3)
    );
    let mut rise: Vec<f64> = emulated.iter().filter_map(|t| t.force_rise_n).collect();
    println!(
        "  true force after the stop above the force at it (the arm held by the robot, the patient breathing): median {:.2} N, p95 {:.2} N, worst {:.2} N",
        quantile(&mut rise.clone(), 0.5),
        quantile(&mut rise.clone(), 0.95),
        quantile(&mut rise, 1.0)
    );
    for (i, t) in bad {
        println!("  emulated trial {i}: {}", t.failures.join("; "));
    }
    println!("({:.0} s wall)", t1.elapsed().as_secs_f64());
}
