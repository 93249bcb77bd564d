//! The manual baseline: a simulated sonographer sweeping the probe by hand along the
//! palpated midline, with human-like lateral wander and pressure variation and no image
//! feedback, through the same simulated patient, sensor, frames and metrics.

use crate::error::SimError;
use crate::oracle::OracleLocalizer;
use crate::render::probe_on_skin;
use crate::rig::{SimRig, sub_seed};
use crate::scan::{SimScanResult, measure};
use crate::scenario::SimScenario;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use spinetwin_core::anatomy::typical_level_at;
use spinetwin_core::controller::CycleRecord;
use spinetwin_core::hal::{ArmState, JointState, Twist, WrenchSample};
use spinetwin_core::localizer::Localizer;
use spinetwin_core::probe::ProbeGeometry;
use spinetwin_core::procedure::ScanState;
use spinetwin_core::reconstruction::PathRecorder;
use spinetwin_core::report::{ReportContext, ReportTruth, ScanReport};
use spinetwin_core::scan_loop::{Fanout, FrameRecord, ScanObserver, ScanOutcome};
use spinetwin_core::tracking::Kalman1d;
use std::time::Instant;

/// How the simulated sonographer moves.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SonographerModel {
    /// Sweep speed along the spine (m/s).
    pub speed: f64,
    /// Lateral wander around the palpated midline: standard deviation (m) ...
    pub wander: f64,
    /// ... and correlation time (s).
    pub wander_time: f64,
    /// Force the sonographer aims for by feel (N).
    pub force_n: f64,
    /// How fast they correct the pressure ((m/s)/N).
    pub pressure_gain: f64,
    /// Random pressure variation (m/sqrt(s)).
    pub pressure_noise: f64,
}

impl Default for SonographerModel {
    fn default() -> Self {
        Self {
            speed: 0.004,
            wander: 0.004,
            wander_time: 3.0,
            force_n: 15.0,
            pressure_gain: 2e-4,
            pressure_noise: 0.0005,
        }
    }
}

/// Run the manual sweep of `scenario` (oracle localizer, the same truth and metrics as
/// the robotic scan); every frame and cycle also goes to `observer`.
pub fn run_manual_scan(
    scenario: &SimScenario,
    model: &SonographerModel,
    observer: &mut dyn ScanObserver,
) -> Result<SimScanResult, SimError> {
    let wall = Instant::now();
    let mut rig = SimRig::new(scenario)?;
    let geometry = ProbeGeometry::from(&scenario.probe);
    let mut oracle = OracleLocalizer::new(scenario.sim.oracle, sub_seed(scenario.seed, 2));
    let mut kalman = Kalman1d::new(scenario.gains.kalman, geometry.centre_u_px());
    // Counted as every session counts (the same thresholds as the robotic scan).
    let mut metrics = spinetwin_core::session::metrics_for(scenario);
    let mut path = PathRecorder::new(geometry);
    let mut rng = ChaCha8Rng::seed_from_u64(sub_seed(scenario.seed, 20));
    let base_from_patient = rig.base_from_patient_rest();
    let (y0, y1) = (
        rig.anatomy.vertebrae[0].sp_tip.y,
        rig.anatomy.vertebrae[scenario.scan.top.index()].sp_tip.y,
    );
    let dt = 1.0 / scenario.scan.control_hz;
    let (mut y, mut wander, mut press) = (y0, 0.0f64, 0.004f64);
    let mut prev_pose: Option<nalgebra::Isometry3<f64>> = None;
    let (mut wrenches, mut frames) = (Vec::<WrenchSample>::new(), Vec::new());
    let (mut cycles, mut n_frames, mut force) = (0u64, 0u64, 0.0);
    let mut last_level = None;
    while y <= y1 {
        let t = rig.time();
        // The hand: along the palpated midline, wandering, pressing by feel.
        let (a, b): (f64, f64) = (
            StandardNormal.sample(&mut rng),
            StandardNormal.sample(&mut rng),
        );
        wander += -wander / model.wander_time * dt
            + model.wander * (2.0 * dt / model.wander_time).sqrt() * a;
        press = (press
            + model.pressure_gain * (model.force_n - force) * dt
            + model.pressure_noise * dt.sqrt() * b)
            .clamp(0.001, 0.015);
        let x = rig.anatomy.back.midline(y).x;
        let pose = base_from_patient * probe_on_skin(&rig.anatomy, x + wander, y, press, 0.0);
        let twist = prev_pose.map_or(Twist::zero(), |p| Twist {
            linear: (pose.translation.vector - p.translation.vector) / dt,
            angular: (pose.rotation * p.rotation.inverse()).scaled_axis() / dt,
        });
        prev_pose = Some(pose);
        rig.set_hand(pose, twist);
        while rig.time() < t + dt - 1e-9 {
            rig.step();
        }
        let arm = ArmState {
            t: rig.time(),
            base_from_tcp: pose,
            tcp_twist_base: twist,
            joints: JointState::default(),
        };
        wrenches.clear();
        rig.drain_wrenches(&mut wrenches);
        if !wrenches.is_empty() {
            force =
                wrenches.iter().map(|w| w.wrench_tcp.force.z).sum::<f64>() / wrenches.len() as f64;
        }
        frames.clear();
        rig.drain_frames(&mut frames);
        let observers: &mut [&mut dyn ScanObserver] = &mut [&mut metrics, &mut path, observer];
        let mut all = Fanout(observers);
        for frame in &frames {
            n_frames += 1;
            let truth = rig.frame_truth(frame);
            let detection = oracle
                .localize_with_truth(frame, truth.as_ref())
                .ok()
                .filter(|d| d.is_valid());
            let track = kalman.step(0.0, detection.map(|d| (d.u_px, d.confidence)));
            last_level = truth.and_then(|t| t.level).or(last_level);
            all.on_frame(&FrameRecord {
                frame,
                detection: detection.as_ref(),
                track,
                state: ScanState::Scan,
                arm: &arm,
                heatmap: None,
                truth,
            });
        }
        let climbed = y - y0;
        let level = typical_level_at(climbed, scenario.patient.height_m);
        all.on_cycle(&CycleRecord {
            t: arm.t,
            state: ScanState::Scan,
            force_n: Some(force),
            force_peak_n: wrenches
                .iter()
                .map(|w| w.wrench_tcp.force.z)
                .reduce(f64::max),
            wrench_tcp: wrenches.last().map(|w| w.wrench_tcp),
            setpoint_n: model.force_n,
            pitch_gain: 0.0,
            region: level.region(),
            level,
            command_tcp: Twist::zero(),
            force_limit: None,
            estimate_px: kalman.estimate(),
            variance_px2: kalman.variance(),
            position_init: nalgebra::Vector3::new(0.0, climbed, 0.0),
            scanned_length: climbed,
            frame_age_s: 0.0,
        });
        cycles += 1;
        y += model.speed * dt;
    }
    let outcome = ScanOutcome {
        final_state: ScanState::Done,
        abort_reason: None,
        transitions: Vec::new(),
        cycles,
        frames: n_frames,
        rejected_frames: 0,
        started_at: 0.0,
        ended_at: rig.time(),
        came_to_rest: true,
        stop_errors: Vec::new(),
    };
    let measured = measure(&rig, &path, &scenario.patient.curve);
    let truth = ReportTruth {
        cobb_deg: rig.anatomy.truth.cobb_deg.clone(),
        spa_deg: rig.anatomy.truth.spa_deg.clone(),
    };
    let ctx = ReportContext {
        scenario: scenario.name.clone(),
        backend: "sim, manual sonographer".into(),
        localizer: "none (manual sweep, no image feedback)".into(),
        wall_time_s: wall.elapsed().as_secs_f64(),
        top_level_reached: Some(typical_level_at(y1 - y0, scenario.patient.height_m)),
        levels_counted: None,
        top_level_truth: last_level,
        truth: Some(truth),
        measured: Some(measured),
    };
    Ok(SimScanResult {
        report: ScanReport::new(ctx, outcome, metrics.metrics()),
        arm: rig.arm.diagnostics(),
        frame_contacts: rig.frame_contacts().to_vec(),
        path: path.points,
    })
}
