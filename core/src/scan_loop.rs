//! The one control loop. Written once against the HAL traits, it drives the simulation,
//! the hardware and any other backend alike.

use crate::config::Scenario;
use crate::controller::{Command, CycleRecord, ScanController};
use crate::gravity::ToolGravity;
use crate::hal::{
    Arm, ArmState, Clock, DeviceError, ForceTorqueSensor, FrameSource, LimitedArm, StopRequest,
    UltrasoundFrame, WrenchSample, error_chain,
};
use crate::localizer::{Detection, Heatmap, Localizer};
use crate::pilot::Pilot;
use crate::procedure::{AbortReason, ScanState, Transition};
use crate::tracking::KalmanStep;
use crate::truth::{FrameTruth, TruthSource};
use crate::zeroing::{ZeroingDevices, ZeroingError, zero_out_of_contact};
use serde::Serialize;

/// The devices a scan runs on.
pub struct Devices<'a> {
    /// The arm.
    pub arm: &'a mut dyn Arm,
    /// The force/torque sensor.
    pub force: &'a mut dyn ForceTorqueSensor,
    /// The ultrasound frames.
    pub frames: &'a mut dyn FrameSource,
    /// The clock.
    pub clock: &'a mut dyn Clock,
    /// The operator's stop, read every cycle (none in simulation and replay).
    pub stop: Option<&'a dyn StopRequest>,
    /// Beside the devices: the truth of their frames, where the backend knows it (the
    /// twin, a recording of it); none on a real rig.
    pub truth: Option<&'a dyn TruthSource>,
}

/// A layer between the loop and the devices (the recorder is one): it is handed the
/// devices and runs the loop on its own view of them, so every backend gets it alike.
pub trait DeviceLayer {
    /// Run `scan` on the layered view of `devices`.
    fn run<'a>(
        &'a self,
        devices: Devices<'a>,
        scan: &mut dyn FnMut(Devices<'_>) -> ScanOutcome,
    ) -> ScanOutcome;
}

/// Run `scan` on `devices` through `layer`, or straight on them when there is none.
pub fn run_layered<'a>(
    layer: Option<&'a dyn DeviceLayer>,
    devices: Devices<'a>,
    scan: &mut dyn FnMut(Devices<'_>) -> ScanOutcome,
) -> ScanOutcome {
    match layer {
        Some(l) => l.run(devices, scan),
        None => scan(devices),
    }
}

/// One processed frame, as the observers see it.
#[derive(Debug)]
pub struct FrameRecord<'a> {
    /// The frame.
    pub frame: &'a UltrasoundFrame,
    /// The localizer's detection, if it gave a valid one.
    pub detection: Option<&'a Detection>,
    /// The Kalman step this frame caused.
    pub track: KalmanStep,
    /// The procedure state when the frame was processed.
    pub state: ScanState,
    /// The arm state of the cycle that processed the frame.
    pub arm: &'a ArmState,
    /// The localizer's heatmap for this frame, where it has one.
    pub heatmap: Option<Heatmap<'a>>,
    /// The frame's simulation truth, from the backend's [`TruthSource`], where known.
    pub truth: Option<FrameTruth>,
}

/// Why a frame was not used.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum FrameRejection {
    /// Its size is not the probe's image size.
    WrongSize {
        /// Width (px).
        width: u32,
        /// Height (px).
        height: u32,
    },
    /// The localizer failed on it.
    Localizer {
        /// The error.
        detail: String,
    },
    /// The localizer returned a non-finite or out-of-range detection.
    InvalidDetection,
}

/// Receives everything the loop does: metrics, logging and recording hook in here,
/// in one place, instead of being sprinkled through the code.
pub trait ScanObserver {
    /// A frame was processed.
    fn on_frame(&mut self, _frame: &FrameRecord<'_>) {}
    /// A frame was rejected (it still counts as received).
    fn on_rejected_frame(&mut self, _t: f64, _reason: &FrameRejection) {}
    /// A control cycle ran.
    fn on_cycle(&mut self, _record: &CycleRecord) {}
    /// The procedure changed state.
    fn on_transition(&mut self, _transition: &Transition) {}
}

/// An observer that ignores everything.
impl ScanObserver for () {}

/// An observer that may be absent (an optional logging layer).
impl<T: ScanObserver> ScanObserver for Option<T> {
    fn on_frame(&mut self, f: &FrameRecord<'_>) {
        if let Some(o) = self {
            o.on_frame(f);
        }
    }
    fn on_rejected_frame(&mut self, t: f64, r: &FrameRejection) {
        if let Some(o) = self {
            o.on_rejected_frame(t, r);
        }
    }
    fn on_cycle(&mut self, r: &CycleRecord) {
        if let Some(o) = self {
            o.on_cycle(r);
        }
    }
    fn on_transition(&mut self, t: &Transition) {
        if let Some(o) = self {
            o.on_transition(t);
        }
    }
}

/// Several observers as one.
pub struct Fanout<'a, 'b>(pub &'a mut [&'b mut dyn ScanObserver]);

impl ScanObserver for Fanout<'_, '_> {
    fn on_frame(&mut self, f: &FrameRecord<'_>) {
        self.0.iter_mut().for_each(|o| o.on_frame(f));
    }
    fn on_rejected_frame(&mut self, t: f64, r: &FrameRejection) {
        self.0.iter_mut().for_each(|o| o.on_rejected_frame(t, r));
    }
    fn on_cycle(&mut self, r: &CycleRecord) {
        self.0.iter_mut().for_each(|o| o.on_cycle(r));
    }
    fn on_transition(&mut self, t: &Transition) {
        self.0.iter_mut().for_each(|o| o.on_transition(t));
    }
}

/// How a scan ended.
#[derive(Clone, Debug, Serialize)]
pub struct ScanOutcome {
    /// Final state: `done` or `aborted`.
    pub final_state: ScanState,
    /// Why it aborted, if it did.
    pub abort_reason: Option<AbortReason>,
    /// Every transition.
    pub transitions: Vec<Transition>,
    /// Control cycles run.
    pub cycles: u64,
    /// Frames received (those of the zeroing window included, though not localized).
    pub frames: u64,
    /// Frames rejected.
    pub rejected_frames: u64,
    /// Start time on the injected clock (s).
    pub started_at: f64,
    /// End time on the injected clock (s), after the arm came to rest.
    pub ended_at: f64,
    /// Whether the arm reported rest (below 1 mm/s) after the end.
    pub came_to_rest: bool,
    /// Errors while stopping the arm, if any (the arm may still be moving!).
    pub stop_errors: Vec<String>,
    /// What zeroing the force sensor out of contact found (`None` where it failed or
    /// never ran).
    pub zeroing: Option<crate::zeroing::ZeroingReport>,
}

impl ScanOutcome {
    /// Whether the scan finished normally.
    pub fn completed(&self) -> bool {
        self.final_state == ScanState::Done
    }
}

/// Seconds the loop keeps cycling after the end, waiting for the arm to come to rest.
const SETTLE_S: f64 = 6.0;
/// The arm is at rest once its TCP has stayed within this distance (m) ...
const REST_DISTANCE: f64 = 1.5e-3;
/// ... for this long (s). A stopped probe against a breathing back still yields a little
/// through the arm's compliance, so rest is judged on position, not instant speed.
const REST_WINDOW_S: f64 = 0.5;

struct Loop<'a, 'd> {
    devices: Devices<'d>,
    localizer: &'a mut dyn Localizer,
    observer: &'a mut dyn ScanObserver,
    pilot: &'a mut dyn Pilot,
    outcome: ScanOutcome,
    wrenches: Vec<WrenchSample>,
    /// Samples read before the first cycle (zeroing's last), for it.
    pending: Vec<WrenchSample>,
    frames: Vec<UltrasoundFrame>,
    /// The tool's weight, removed from every force sample.
    gravity: ToolGravity,
}

impl Loop<'_, '_> {
    fn note(&mut self, transition: Option<Transition>) {
        if let Some(t) = transition {
            self.observer.on_transition(&t);
        }
    }

    fn device_abort(&mut self, t: f64, e: &DeviceError) {
        let reason = AbortReason::Device {
            device: e.device(),
            detail: error_chain(e),
        };
        let tr = self.pilot.abort(t, reason);
        self.note(tr);
    }

    fn process_frames(&mut self, arm: &ArmState) {
        let g = *self.pilot.geometry();
        let frames = std::mem::take(&mut self.frames);
        for frame in &frames {
            self.outcome.frames += 1;
            if frame.width() != g.width_px || frame.height() != g.height_px {
                let r = FrameRejection::WrongSize {
                    width: frame.width(),
                    height: frame.height(),
                };
                self.outcome.rejected_frames += 1;
                self.observer.on_rejected_frame(frame.t, &r);
                continue;
            }
            let truth = self.devices.truth.and_then(|s| s.frame_truth(frame));
            let detection = match self.localizer.localize_with_truth(frame, truth.as_ref()) {
                Ok(d) if d.is_valid() => Some(d),
                Ok(_) => {
                    self.observer
                        .on_rejected_frame(frame.t, &FrameRejection::InvalidDetection);
                    None
                }
                Err(e) => {
                    let r = FrameRejection::Localizer {
                        detail: error_chain(&e),
                    };
                    self.observer.on_rejected_frame(frame.t, &r);
                    None
                }
            };
            let track = self.pilot.observe_frame(frame.t, detection.as_ref(), arm);
            let state = self.pilot.state();
            let heatmap = detection.and(self.localizer.heatmap());
            self.observer.on_frame(&FrameRecord {
                frame,
                detection: detection.as_ref(),
                track,
                state,
                arm,
                heatmap,
                truth,
            });
        }
        self.frames = frames;
        self.frames.clear();
    }

    /// One cycle; returns the arm state when it could be read.
    fn cycle(&mut self, t: f64) -> Option<ArmState> {
        let arm = match self.devices.arm.state() {
            Ok(a) => a,
            Err(e) => {
                self.device_abort(t, &e);
                // Without a state there is no cycle, but the arm is still told to stop.
                if let Err(e) = self.devices.arm.stop(self.pilot.stop_decel()) {
                    self.outcome.stop_errors.push(error_chain(&e));
                }
                return None;
            }
        };
        self.wrenches.clear();
        self.wrenches.append(&mut self.pending);
        if let Err(e) = self.devices.force.poll(&mut self.wrenches) {
            self.device_abort(t, &e);
        }
        for w in &mut self.wrenches {
            self.gravity.compensate(w, &arm.base_from_tcp);
        }
        if let Err(e) = self.devices.frames.poll(&mut self.frames) {
            self.device_abort(t, &e);
        }
        self.process_frames(&arm);
        let mut out = self.pilot.cycle(t, &arm, &self.wrenches);
        out.record.true_force_n = self.devices.truth.and_then(|s| s.contact_force_n());
        self.outcome.cycles += 1;
        self.note(out.transition);
        self.observer.on_cycle(&out.record);
        let sent = match out.command {
            Command::Speed(cmd) => self.devices.arm.speed_tcp(&cmd),
            Command::Stop { decel } => self.devices.arm.stop(decel),
        };
        if let Err(e) = sent {
            if matches!(out.command, Command::Stop { .. }) {
                self.outcome.stop_errors.push(error_chain(&e));
            }
            self.device_abort(t, &e);
        }
        Some(arm)
    }
}

/// Tracks whether the TCP has stayed put for [`REST_WINDOW_S`].
#[derive(Default)]
struct RestDetector {
    anchor: Option<(f64, nalgebra::Vector3<f64>)>,
}

impl RestDetector {
    fn at_rest(&mut self, t: f64, arm: &ArmState) -> bool {
        let p = arm.base_from_tcp.translation.vector;
        match self.anchor {
            Some((t0, p0)) if (p - p0).norm() <= REST_DISTANCE => t - t0 >= REST_WINDOW_S,
            _ => {
                self.anchor = Some((t, p));
                false
            }
        }
    }
}

/// Run one scan: bias the sensor, approach, climb, retract, and stop the arm, with every
/// event going to `observer`, piloted by the scenario's [`ScanController`]. See
/// [`run_piloted`].
pub fn run_scan(
    devices: Devices<'_>,
    localizer: &mut dyn Localizer,
    scenario: &Scenario,
    observer: &mut dyn ScanObserver,
) -> ScanOutcome {
    let mut controller = ScanController::new(scenario);
    run_piloted(devices, localizer, &mut controller, scenario, observer)
}

/// Run one scan with any [`Pilot`], with every event going to `observer`. The arm is
/// driven through a [`LimitedArm`] with the scenario's `[limits]`: a refused command
/// aborts the scan as a device error. Device errors abort the scan (the arm is told to
/// stop) and are reported in the outcome; the loop is bounded by the scenario's duration
/// limit.
pub fn run_piloted(
    devices: Devices<'_>,
    localizer: &mut dyn Localizer,
    pilot: &mut dyn Pilot,
    scenario: &Scenario,
    observer: &mut dyn ScanObserver,
) -> ScanOutcome {
    let dt = pilot.control_dt();
    let t0 = devices.clock.now();
    // The one command-boundary check: whatever the backend, the loop drives its arm
    // through the scenario's limits.
    let Devices {
        arm,
        force,
        frames,
        clock,
        stop,
        truth,
    } = devices;
    let mut limited = LimitedArm::new(arm, scenario.limits.arm(&scenario.scan.workspace));
    let mut lp = Loop {
        devices: Devices {
            arm: &mut limited,
            force,
            frames,
            clock,
            stop,
            truth,
        },
        localizer,
        observer,
        pilot,
        outcome: ScanOutcome {
            final_state: ScanState::Idle,
            abort_reason: None,
            transitions: Vec::new(),
            cycles: 0,
            frames: 0,
            rejected_frames: 0,
            started_at: t0,
            ended_at: t0,
            came_to_rest: false,
            stop_errors: Vec::new(),
            zeroing: None,
        },
        wrenches: Vec::new(),
        pending: Vec::new(),
        frames: Vec::new(),
        gravity: ToolGravity::of_probe(&scenario.probe),
    };
    match lp.devices.arm.state() {
        Ok(arm) => {
            let tr = lp.pilot.start(t0, &arm);
            lp.note(tr);
        }
        Err(e) => {
            // Abort before starting: mark started so the abort is logged.
            let tr = lp.pilot.abort(
                t0,
                AbortReason::Device {
                    device: e.device(),
                    detail: error_chain(&e),
                },
            );
            lp.note(tr);
        }
    }
    if !lp.pilot.state().is_terminal() {
        // Zeroed out of contact, with the tool's weight at the pose of the zero noted.
        let limits = &scenario.limits;
        let speed = (scenario
            .scan
            .retract_speed_mm_s
            .min(limits.max_tcp_speed_mm_s))
            * 1e-3;
        let accel = (scenario
            .scan
            .stop_decel_mm_s2
            .min(limits.max_linear_accel_mm_s2))
            * 1e-3;
        let mut z = ZeroingDevices {
            arm: &mut *lp.devices.arm,
            force: &mut *lp.devices.force,
            clock: &mut *lp.devices.clock,
            gravity: &mut lp.gravity,
        };
        match zero_out_of_contact(&mut z, &scenario.scan.zeroing, speed, accel, dt) {
            Ok(mut report) => {
                lp.pending.extend(report.last_sample);
                // The frames of the zeroing window show the probe in the air. Localizing
                // them all in the first cycle would delay its command by their inference
                // time (a rig's watchdog trips on that); they are counted and dropped.
                if let Err(e) = lp.devices.frames.poll(&mut lp.frames) {
                    let now = lp.devices.clock.now();
                    lp.device_abort(now, &e);
                }
                report.frames_skipped = lp.frames.len() as u64;
                lp.outcome.frames += report.frames_skipped;
                lp.frames.clear();
                lp.outcome.zeroing = Some(report);
            }
            Err(e) => {
                let now = lp.devices.clock.now();
                let reason = match &e {
                    ZeroingError::Device(d) => AbortReason::Device {
                        device: d.device(),
                        detail: error_chain(&e),
                    },
                    _ => AbortReason::NotZeroed {
                        detail: e.to_string(),
                    },
                };
                let tr = lp.pilot.abort(now, reason);
                lp.note(tr);
                if let Err(e) = lp.devices.arm.stop(lp.pilot.stop_decel()) {
                    lp.outcome.stop_errors.push(error_chain(&e));
                }
            }
        }
    }
    // The control cycles run from the end of zeroing.
    let t0 = lp.devices.clock.now();
    let max_cycles = ((scenario.scan.duration_limit_s() + SETTLE_S + 10.0) / dt).ceil() as u64;
    let mut ended_at_cycle: Option<u64> = None;
    let mut rest = RestDetector::default();
    for k in 1..=max_cycles {
        let t = t0 + k as f64 * dt;
        // The operator's stop: an abort like any other, then the same bounded wait for
        // the arm to come to rest (the cycles below command the stop).
        if !lp.pilot.state().is_terminal() && lp.devices.stop.is_some_and(|s| s.requested()) {
            let tr = lp
                .pilot
                .abort(lp.devices.clock.now(), AbortReason::Operator);
            lp.note(tr);
            if let Err(e) = lp.devices.arm.stop(lp.pilot.stop_decel()) {
                lp.outcome.stop_errors.push(error_chain(&e));
            }
        }
        if let Err(e) = lp.devices.clock.sleep_until(t) {
            lp.device_abort(t, &e);
            if let Err(e) = lp.devices.arm.stop(lp.pilot.stop_decel()) {
                lp.outcome.stop_errors.push(error_chain(&e));
            }
            lp.outcome.ended_at = lp.devices.clock.now();
            break;
        }
        let arm = lp.cycle(t);
        lp.outcome.ended_at = t;
        if lp.pilot.state().is_terminal() {
            // An arm that stopped itself (a protective stop) refuses its state but can
            // still be watched coming to rest.
            let arm = arm.or_else(|| lp.devices.arm.stopped_state());
            let end = *ended_at_cycle.get_or_insert(k);
            let at_rest = arm.as_ref().is_some_and(|a| rest.at_rest(t, a));
            if at_rest || (k - end) as f64 * dt > SETTLE_S || arm.is_none() {
                lp.outcome.came_to_rest = at_rest;
                break;
            }
        }
    }
    if !lp.pilot.state().is_terminal() {
        let t = lp.outcome.ended_at;
        let tr = lp.pilot.abort(
            t,
            AbortReason::Timeout {
                limit_s: scenario.scan.duration_limit_s(),
            },
        );
        lp.note(tr);
        if let Err(e) = lp.devices.arm.stop(lp.pilot.stop_decel()) {
            lp.outcome.stop_errors.push(error_chain(&e));
        }
    }
    let p = &*lp.pilot;
    lp.outcome.final_state = p.state();
    lp.outcome.abort_reason = p.abort_reason().cloned();
    lp.outcome.transitions = p.transitions().to_vec();
    lp.outcome
}
