//! `spinetwin scan --backend hw --rig RIG.toml`: the same control core on the real rig.
//! Connect, run the preflight checklist, move only after the operator confirms (or
//! `--yes`), stop the arm on Ctrl-C.

use super::args::{ScanArgs, finish_outputs, open_recorder};
use super::summary::{print_summary, write_report};
use crate::localizer_arg::{self, LocalizerChoice};
use anyhow::{Context, Result, bail};
use spinetwin_core::config::Scenario;
use spinetwin_core::hal::StopFlag;
use spinetwin_core::probe::ProbeGeometry;
use spinetwin_core::procedure::Transition;
use spinetwin_core::report::ReportContext;
use spinetwin_core::scan_loop::{DeviceLayer, Devices, Fanout, ScanObserver};
use spinetwin_core::session::run_session;
use spinetwin_hw::clock::WallClock;
use spinetwin_hw::preflight::HwRig;
use spinetwin_hw::rig::RigConfig;
use std::io::BufRead;
use std::time::Instant;

/// Prints each transition as it happens.
struct Transitions;

impl ScanObserver for Transitions {
    fn on_transition(&mut self, t: &Transition) {
        outln!("  t={:7.2} s  {} -> {}: {}", t.t, t.from, t.to, t.reason);
    }
}

/// Run the scan on the rig.
/// Returns whether the scan completed.
pub fn run(args: &ScanArgs, mut scenario: Scenario) -> Result<bool> {
    let rig_path = args
        .rig
        .as_ref()
        .context("--backend hw needs --rig RIG.toml (README: connecting a real rig)")?;
    let rig = RigConfig::load(rig_path)?;
    if rig.recording.required && args.record.is_none() {
        bail!(
            "{} requires every scan recorded (`recording.required = true`): pass --record FILE.mcap; nothing was moved",
            rig_path.display()
        );
    }
    rig.apply(&mut scenario);
    scenario.check(&rig_path.display().to_string())?;
    if args.localizer == Some(LocalizerChoice::Oracle) {
        bail!(
            "the oracle reads the simulation's truth; real frames have none: use --localizer model"
        );
    }
    let mut localizer = localizer_arg::network(args.model.as_deref(), &scenario)?;
    // The viewer stream, the OpenIGTLink server and the recording open before the rig
    // connects: once the control program runs, its watchdog stops the arm when commands
    // pause, and nothing slow may sit between the preflight and the first cycle.
    let geometry = ProbeGeometry::from(&scenario.probe);
    let mut outlets = crate::outlets::Outlets::open(args, geometry, None, true)?;
    let recorder = open_recorder(
        args,
        &toml::to_string(&scenario).context("the scenario as TOML")?,
    )?
    // A rig that requires its recording stops the scan when the recording fails.
    .map(|r| {
        if rig.recording.required {
            r.required()
        } else {
            r
        }
    });
    outln!("connecting to rig `{}` ({})", rig.name, rig_path.display());
    let mut hw = HwRig::connect(&rig, WallClock::new())
        .context("connecting to the rig; nothing was moved")?;
    outln!("preflight:");
    crate::commands::preflight::print(&hw.preflight(
        &rig,
        1.0,
        &mut crate::commands::preflight::ask_push,
    ))
    .context("nothing was moved")?;
    if !args.yes {
        outln!(
            "The arm will approach the patient and scan `{}` (stop force {} N). Type `yes` to start:",
            scenario.name,
            scenario.limits.f_crit_n
        );
        // The answer is read on its own thread while the arm is held at rest (the
        // controller's watchdog needs commands meanwhile).
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            let mut line = String::new();
            let r = std::io::stdin().lock().read_line(&mut line).map(|_| line);
            let _ = tx.send(r);
        });
        let mut answer = None;
        hw.hold(|| {
            if answer.is_none() {
                answer = rx.try_recv().ok();
            }
            answer.is_some()
        })
        .context("holding the arm while waiting for the confirmation; nothing was moved")?;
        let line = answer
            .context("no confirmation")?
            .context("reading the confirmation")?;
        if line.trim() != "yes" {
            bail!("not confirmed; nothing was moved");
        }
    }
    let stop = StopFlag::new();
    {
        let stop = stop.clone();
        // A second handler cannot be set in one process; then Ctrl-C ends the process
        // and the controller's watchdog stops the arm.
        if let Err(e) = ctrlc::set_handler(move || stop.request()) {
            errln!(
                "  warning: no Ctrl-C handler ({e}); the watchdog still stops the arm if this process ends"
            );
        }
    }
    let mut clock = hw.clock;
    let wall = Instant::now();
    let session = {
        let mut watch = super::args::RecorderWatch {
            recorder: recorder.as_ref(),
            warned: false,
        };
        let observers: &mut [&mut dyn ScanObserver] =
            &mut [&mut Transitions, &mut outlets, &mut watch];
        let HwRig {
            arm, ft, frames, ..
        } = &mut hw;
        let devices = Devices {
            arm,
            force: ft,
            frames,
            clock: &mut clock,
            stop: Some(&stop),
            truth: None,
        };
        let layer = recorder.as_ref().map(|r| r as &dyn DeviceLayer);
        run_session(
            devices,
            localizer.as_mut(),
            &scenario,
            layer,
            &mut Fanout(observers),
        )
    };
    drop(hw);
    let ctx = ReportContext {
        scenario: scenario.name.clone(),
        backend: "hw".into(),
        localizer: localizer.name().to_owned(),
        wall_time_s: wall.elapsed().as_secs_f64(),
        ..ReportContext::default()
    };
    let report = session.report(ctx);
    // The report first, whatever the recording and the stream do.
    print_summary(&report);
    write_report(&args.report, &serde_json::to_value(&report)?)?;
    finish_outputs(outlets, recorder, args.record.as_deref(), Vec::new())?;
    Ok(report.completed)
}
