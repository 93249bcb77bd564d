//! Recording the raw device stream of a simulated scan (MCAP) and replaying it through the
//! same core with no arm: the same perception metrics; a cut file replays up to the cut.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use spinetwin_recording::record::Recorder;
use spinetwin_recording::replay::{Recording, replay_scan};
use spinetwin_sim::scan::{oracle_for, run_sim_scan_recorded};
use spinetwin_sim::scenario::{SimScenario, load_sim_scenario};
use std::path::PathBuf;

fn record(name: &str) -> (SimScenario, PathBuf, spinetwin_core::report::ScanReport) {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let mut s = load_sim_scenario(&root.join("scenarios/mild.toml")).unwrap();
    s.scan.length_mm = Some(40.0);
    s.expect.top_level = None;
    let path = std::env::temp_dir().join(format!("spinetwin-{name}-{}.mcap", std::process::id()));
    let file = std::io::BufWriter::new(std::fs::File::create(&path).unwrap());
    let rec = Recorder::new(file, &s.to_toml().unwrap()).unwrap();
    let live = run_sim_scan_recorded(
        &s,
        &mut oracle_for(&s),
        &mut (),
        Some(&rec as &dyn spinetwin_core::scan_loop::DeviceLayer),
    )
    .unwrap();
    // Before `finish` (as after a crash or a kill) the file on disk already holds the
    // stream up to the last one-second flush.
    let on_disk = Recording::read(&std::fs::read(&path).unwrap(), "unfinished.mcap").unwrap();
    let end = live.report.sim_time_s;
    let last = on_disk.arm.last().map_or(0.0, |a| a.t);
    assert!(last > end - 1.0 - 0.05, "on disk up to {last} s of {end} s");
    let n = rec.finish().unwrap();
    assert!(n > 1000, "{n} messages");
    (s, path, live.report)
}

#[test]
fn a_recorded_scan_replays_to_the_same_perception_metrics() {
    let (s, path, live) = record("replay");
    let bytes = std::fs::read(&path).unwrap();
    let recording = Recording::read(&bytes, "test.mcap").unwrap();
    assert_eq!(recording.truncated, None);
    // Every frame is recorded, the approach's and retract's too.
    assert!(
        recording.frames.len() > live.metrics.frames,
        "{}",
        recording.frames.len()
    );
    assert!(recording.wrenches.len() > 1000 && recording.arm.len() > 300);
    assert!(
        recording.frame_truths.iter().all(Option::is_some),
        "truth recorded"
    );
    let replayed_scenario: SimScenario =
        SimScenario::from_toml_str(&recording.scenario_toml, "recording").unwrap();
    assert_eq!(
        replayed_scenario, s,
        "the config travels with the recording"
    );
    let r = replay_scan(&recording, &replayed_scenario, &mut oracle_for(&s), &mut ());
    assert!(r.outcome.completed(), "{:?}", r.outcome.abort_reason);
    let m = &r.metrics;
    let l = &live.metrics;
    assert!(l.frames > 50, "{} climb frames", l.frames);
    assert!(l.localization_error_mm.is_some() && l.detection_recall.is_some());
    assert!(l.region_accuracy.is_some() && l.deviation_mm.is_some());
    assert_eq!(m.frames, l.frames);
    assert_eq!(m.localization_error_mm, l.localization_error_mm);
    assert_eq!(m.pck_2mm, l.pck_2mm);
    assert_eq!(m.pck_5mm, l.pck_5mm);
    assert_eq!(m.detection_precision, l.detection_precision);
    assert_eq!(m.detection_recall, l.detection_recall);
    assert_eq!(m.region_accuracy, l.region_accuracy);
    assert_eq!(m.deviation_mm, l.deviation_mm);
    assert_eq!(m.estimate_deviation_mm, l.estimate_deviation_mm);
    std::fs::remove_file(&path).ok();
}

#[test]
fn a_recording_cut_at_a_random_byte_replays_up_to_the_cut_and_says_so() {
    let (s, path, _) = record("cut");
    let bytes = std::fs::read(&path).unwrap();
    let full = Recording::read(&bytes, "full.mcap").unwrap();
    // A fixed pseudo-random byte in the middle half of the file.
    let cut = bytes.len() / 4 + 0x9E37_79B9_usize % (bytes.len() / 2);
    let part = Recording::read(&bytes[..cut], "cut.mcap").unwrap();
    let why = part.truncated.clone().expect("the cut is reported");
    assert!(why.contains("after"), "{why}");
    assert!(part.messages < full.messages && part.messages > 10);
    assert!(part.frames.len() < full.frames.len());
    // Every frame before the cut is intact.
    assert_eq!(part.frames[..], full.frames[..part.frames.len()]);
    let r = replay_scan(&part, &s, &mut oracle_for(&s), &mut ());
    assert!(
        !r.outcome.completed(),
        "a cut recording cannot finish the scan"
    );
    assert!(r.truncated.is_some());
    // The core stops on the missing stream with a stated reason rather than running on.
    assert!(r.outcome.abort_reason.is_some());
    // Not a recording at all: a clear error.
    assert!(Recording::read(b"not an mcap file", "junk.mcap").is_err());
    std::fs::remove_file(&path).ok();
}
