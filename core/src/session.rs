//! One session runner for every backend (simulation, hardware, replay): devices in,
//! behind an optional [`DeviceLayer`] (the recorder), observers beside (progress,
//! Rerun, reconstruction), the outcome and the metrics out, counted the same way
//! whichever backend ran. The backend adds what only it knows (truth, its name, the
//! wall time it measured) as a [`ReportContext`] to make the report.

use crate::config::Scenario;
use crate::controller::ScanController;
use crate::localizer::Localizer;
use crate::metrics::{MetricsCollector, ScanMetrics};
use crate::pilot::Pilot;
use crate::probe::ProbeGeometry;
use crate::report::{ReportContext, ScanReport};
use crate::scan_loop::{
    DeviceLayer, Devices, Fanout, ScanObserver, ScanOutcome, run_layered, run_piloted,
};

/// What a session produced.
#[derive(Debug)]
pub struct SessionResult {
    /// The procedure's outcome.
    pub outcome: ScanOutcome,
    /// Metrics, against simulation truth where the frames carry it.
    pub metrics: ScanMetrics,
}

impl SessionResult {
    /// The report, with what the backend knows.
    pub fn report(self, ctx: ReportContext) -> ScanReport {
        ScanReport::new(ctx, self.outcome, self.metrics)
    }
}

/// The metrics collector of a session of `scenario`: its contact threshold, and
/// detections counted above the Kalman filter's acceptance threshold.
pub fn metrics_for(scenario: &Scenario) -> MetricsCollector {
    MetricsCollector::new(
        ProbeGeometry::from(&scenario.probe),
        scenario.scan.contact_threshold_n,
    )
    .with_detection_threshold(scenario.gains.kalman.threshold)
}

/// Run one scan of `scenario` on `devices` (through `layer` when given), piloted by the
/// scenario's [`ScanController`], with every event also going to `observer`.
pub fn run_session<'a>(
    devices: Devices<'a>,
    localizer: &mut dyn Localizer,
    scenario: &Scenario,
    layer: Option<&'a dyn DeviceLayer>,
    observer: &mut dyn ScanObserver,
) -> SessionResult {
    let mut controller = ScanController::new(scenario);
    run_piloted_session(
        devices,
        localizer,
        &mut controller,
        scenario,
        layer,
        observer,
    )
}

/// Run one session with any [`Pilot`] (the manual baseline's sonographer is one): the
/// same loop, limits, metrics and observers as [`run_session`].
pub fn run_piloted_session<'a>(
    devices: Devices<'a>,
    localizer: &mut dyn Localizer,
    pilot: &mut dyn Pilot,
    scenario: &Scenario,
    layer: Option<&'a dyn DeviceLayer>,
    observer: &mut dyn ScanObserver,
) -> SessionResult {
    let mut metrics = metrics_for(scenario);
    let outcome = {
        let observers: &mut [&mut dyn ScanObserver] = &mut [&mut metrics, observer];
        run_layered(layer, devices, &mut |d| {
            run_piloted(d, localizer, pilot, scenario, &mut Fanout(&mut *observers))
        })
    };
    SessionResult {
        outcome,
        metrics: metrics.metrics(),
    }
}
