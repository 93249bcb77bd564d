//! `spinetwin scan --backend replay --recording FILE`: a recorded scan fed back through
//! the core (localizer, Kalman filter, procedure, metrics) with no arm.

use super::args::ScanArgs;
use super::summary::{print_summary, write_report};
use crate::localizer_arg;
use anyhow::{Context, Result};
use spinetwin_core::report::{ReportContext, ScanReport};
use spinetwin_recording::replay::{Recording, replay_scan};
use spinetwin_sim::scenario::{SimScenario, load_sim_scenario};
use std::time::Instant;

/// Run the replay; returns whether the replayed scan completed.
pub fn run(args: &ScanArgs) -> Result<bool> {
    let path = args
        .recording
        .as_ref()
        .context("--backend replay needs --recording FILE")?;
    let shown = path.display().to_string();
    let bytes = std::fs::read(path).with_context(|| format!("reading {shown}"))?;
    let recording = Recording::read(&bytes, &shown)?;
    let mut scenario = match &args.scenario {
        Some(p) => load_sim_scenario(p)?,
        None => SimScenario::from_toml_str(&recording.scenario_toml, &format!("{shown} (config)"))?,
    };
    if let Some(g) = &args.gains {
        scenario.gains = spinetwin_core::config::apply_gains_file(&scenario.gains, g)?;
        scenario.check(&g.display().to_string())?;
    }
    let mut localizer = localizer_arg::build(args.localizer, args.model.as_deref(), &mut scenario)?;
    // The recorded patient is not known (the recording may come from a person): no
    // patient meshes. The replay clock is not the wall, so the stream is complete.
    let mut outlets = crate::outlets::Outlets::open(
        args,
        spinetwin_core::probe::ProbeGeometry::from(&scenario.probe),
        None,
        false,
    )?;
    let wall = Instant::now();
    let r = replay_scan(&recording, &scenario, localizer.as_mut(), &mut outlets);
    outlets.finish()?;
    let ctx = ReportContext {
        scenario: scenario.name.clone(),
        backend: "replay".into(),
        localizer: localizer.name().to_owned(),
        wall_time_s: wall.elapsed().as_secs_f64(),
        ..ReportContext::default()
    };
    let report = ScanReport::new(ctx, r.outcome, r.metrics);
    outln!("replayed {} frames from {shown}", r.frames);
    if let Some(why) = &r.truncated {
        outln!("  the recording is truncated {why}; replayed up to the cut");
    }
    if let Some(first) = r.damage.first() {
        outln!(
            "  the recording is CORRUPT at byte {}: {}; replayed up to it, nothing damaged was read as data",
            first.offset,
            first.detail
        );
        if r.damage.len() > 1 {
            outln!("  {} more damaged stretches after it", r.damage.len() - 1);
        }
        outln!(
            "  {} intact messages recovered after the damage (not replayed: the stream has a gap there)",
            r.recovered_after_damage
        );
    }
    print_summary(&report);
    let mut json = serde_json::to_value(&report)?;
    if let Some(o) = json.as_object_mut() {
        o.insert("recording_truncated".into(), serde_json::json!(r.truncated));
        o.insert("recording_damage".into(), serde_json::json!(r.damage));
        o.insert(
            "recording_recovered_after_damage".into(),
            serde_json::json!(r.recovered_after_damage),
        );
    }
    write_report(&args.report, &json)?;
    Ok(report.completed)
}
