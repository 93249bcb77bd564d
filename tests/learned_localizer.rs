//! Closed-loop scans with the shipped learned localizer on rendered (synthetic) frames:
//! physics, rendered frame, network, Kalman filter, control, as in the paper; compared
//! with the oracle localizer on the same scenario.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use spinetwin_core::anatomy::SpineRegion;
use spinetwin_core::controller::CycleRecord;
use spinetwin_core::scan_loop::ScanObserver;
use spinetwin_localizer_onnx::OnnxLocalizer;
use spinetwin_sim::scan::{run_sim_scan, run_sim_scan_with};
use spinetwin_sim::scenario::load_sim_scenario;
use std::path::PathBuf;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Which region the schedule ran in, cycle by cycle while climbing.
#[derive(Default)]
struct Regions(Vec<SpineRegion>);

impl ScanObserver for Regions {
    fn on_cycle(&mut self, r: &CycleRecord) {
        if self.0.last() != Some(&r.region) {
            self.0.push(r.region);
        }
    }
}

fn compare(name: &str) {
    let mut s = load_sim_scenario(&root().join(format!("scenarios/{name}.toml"))).unwrap();
    let oracle = run_sim_scan(&s, &mut ()).unwrap().report;
    s.sim.render = true;
    let mut model =
        OnnxLocalizer::load(&root().join("assets/models/spinetwin-localizer.onnx")).unwrap();
    let mut regions = Regions::default();
    let learned = run_sim_scan_with(&s, &mut model, &mut regions)
        .unwrap()
        .report;
    // The network's region head drives the schedule (force setpoint, pitch gain) through
    // the hysteresis: from the sacrum through the lumbar spine to the thoracic spine,
    // without flickering back and forth.
    assert_eq!(
        regions.0.first(),
        Some(&SpineRegion::Sacrum),
        "{:?}",
        regions.0
    );
    assert_eq!(
        regions.0.last(),
        Some(&SpineRegion::Thoracic),
        "{:?}",
        regions.0
    );
    assert!(regions.0.contains(&SpineRegion::Lumbar), "{:?}", regions.0);
    assert!(regions.0.len() <= 5, "switches: {:?}", regions.0);
    let (o, l) = (
        oracle.deviation_mean_abs_mm.unwrap(),
        learned.deviation_mean_abs_mm.unwrap(),
    );
    println!(
        "{name}: deviation mean |.| oracle {o:.2} mm, learned {l:.2} mm; localization {:?} mm, PCK 2 mm {:?}, precision {:?}, recall {:?}, region {:?}",
        learned.localization_error_mean_mm,
        learned.pck_2mm,
        learned.detection_precision,
        learned.detection_recall,
        learned.region_accuracy
    );
    assert!(learned.completed, "{name}: {:?}", learned.abort_reason);
    assert_eq!(learned.localizer, "spinetwin-localizer.onnx");
    assert_eq!(oracle.localizer, "oracle");
    assert!(
        l <= o + 0.5,
        "{name}: learned {l:.2} mm vs oracle {o:.2} mm"
    );
    for v in [
        learned.pck_2mm,
        learned.pck_5mm,
        learned.detection_precision,
        learned.detection_recall,
        learned.region_accuracy,
    ] {
        let v = v.expect("every perception metric is measured against truth");
        assert!((0.0..=1.0).contains(&v));
    }
    assert!(learned.localization_error_mean_mm.unwrap() < 2.0);
    assert!(learned.detection_recall.unwrap() > 0.8);
}

#[test]
fn learned_localizer_scans_mild_as_well_as_the_oracle() {
    compare("mild");
}

#[test]
fn learned_localizer_scans_moderate_as_well_as_the_oracle() {
    compare("moderate");
}
