//! The per-cycle controller: the procedure, the tracking and the control laws composed
//! into one TCP twist. It has no devices and no clock: the loop in
//! [`crate::scan_loop`] (or a test) feeds it time, arm state, wrenches and detections.

use crate::anatomy::{SpineRegion, VertebraLevel, typical_spacings};
use crate::config::{RegionSetting, Scenario};
use crate::control::{
    Climb, ForceLimit, ForcePid, LateralServo, MomentRotation, MovingAverage, RegionSchedule,
    YawAlign,
};
use crate::hal::{ArmState, DeviceKind, SpeedCommand, Twist, Wrench, WrenchSample};
use crate::localizer::Detection;
use crate::probe::ProbeGeometry;
use crate::procedure::{
    AbortReason, Procedure, ProcedureInput, ProcedureLimits, ScanState, Transition,
};
use crate::tracking::{
    FrameTrack, Kalman1d, KalmanStep, LevelCounter, PathHeading, SPINE_DEPTH_M, SpineArc,
};
use nalgebra::{Isometry3, Vector3};
use serde::Serialize;

/// What the controller asks of the arm this cycle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Command {
    /// A TCP-frame speed command.
    Speed(SpeedCommand),
    /// Come to rest with this deceleration (m/s^2).
    Stop {
        /// Deceleration (m/s^2).
        decel: f64,
    },
}

/// Everything the controller decided in one cycle, for logging and metrics.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CycleRecord {
    /// Time (s).
    pub t: f64,
    /// State after this cycle's transition.
    pub state: ScanState,
    /// Filtered contact force (N).
    pub force_n: Option<f64>,
    /// Largest raw contact force among this cycle's samples (N).
    pub force_peak_n: Option<f64>,
    /// Filtered wrench in the TCP frame.
    pub wrench_tcp: Option<Wrench>,
    /// Force setpoint in force (N).
    pub setpoint_n: f64,
    /// Pitch gain in force.
    pub pitch_gain: f64,
    /// Region the schedule targets.
    pub region: SpineRegion,
    /// Counted level.
    pub level: VertebraLevel,
    /// Of the levels counted so far, those the length prior counted without a cue.
    pub levels_by_prior: u32,
    /// Times a region anchor set the count (see [`LevelCounter`]).
    pub levels_by_anchor: u32,
    /// Commanded TCP twist (zero when stopping).
    pub command_tcp: Twist,
    /// Which force limit applied.
    pub force_limit: Option<ForceLimit>,
    /// Kalman estimate of the spinous-process column (px).
    pub estimate_px: f64,
    /// Its variance (px^2).
    pub variance_px2: f64,
    /// TCP position in the init frame (m).
    pub position_init: Vector3<f64>,
    /// Climbed length in the scan phase (m).
    pub scanned_length: f64,
    /// Time since the last frame (s).
    pub frame_age_s: f64,
    /// The true contact force at the cycle (N), where the backend knows it (the loop
    /// fills it from the truth beside the devices; the controller never sees it).
    pub true_force_n: Option<f64>,
}

/// The controller's output for one cycle.
#[derive(Clone, Debug, PartialEq)]
pub struct CycleOutput {
    /// The arm command.
    pub command: Command,
    /// The record of the cycle.
    pub record: CycleRecord,
    /// The transition this cycle took, if any.
    pub transition: Option<Transition>,
}

/// The composed scan controller.
#[derive(Clone, Debug)]
pub struct ScanController {
    geometry: ProbeGeometry,
    /// The loop's period: the force law's (s).
    control_dt: f64,
    /// The image and moment laws' period (s); equal to `control_dt` single-rate.
    image_dt: f64,
    /// When the image laws last ran, and what they commanded (held in between).
    image_laws: Option<(f64, ImageLaws)>,
    /// The back-off after an abort in contact: decided once, on the first aborted cycle.
    backoff: Option<Backoff>,
    backoff_speed: f64,
    backoff_accel: f64,
    backoff_max: f64,
    contact_threshold_n: f64,
    first_contact_n: f64,
    touch_n: f64,
    approach_speed: f64,
    retract_speed: f64,
    linear_accel: f64,
    angular_accel: f64,
    stop_decel: f64,
    frame_hold_s: f64,
    force_avg: MovingAverage<6>,
    pid: ForcePid,
    lateral: LateralServo,
    pitch: MomentRotation,
    roll: MomentRotation,
    yaw: YawAlign,
    climb: Climb,
    schedule: RegionSchedule,
    track: FrameTrack,
    levels: LevelCounter,
    heading: PathHeading,
    procedure: Procedure,
    init_from_base: Option<Isometry3<f64>>,
    last_force_t: Option<f64>,
    /// A force sample older than this aborts (s); the probe presses blind for at most
    /// [`BLIND_AFTER_S`] of it.
    sensor_timeout_s: f64,
    last_t: Option<f64>,
    last_position_init: Vector3<f64>,
    last_position_base: Option<Vector3<f64>>,
    climbed: f64,
    /// The climb along the vertebral bodies, where the level counter works.
    spine_arc: SpineArc,
    last_seen_climbed: f64,
}

/// What the image and moment laws command: every twist component but the force law's.
#[derive(Clone, Copy, Debug, Default)]
struct ImageLaws {
    v_x: f64,
    v_y: f64,
    r_x: f64,
    r_y: f64,
    r_z: f64,
}

/// How far past the point where the force fell below the contact threshold the back-off
/// goes on (m): a breath moves the back up to about 15 mm (peak to peak, strong
/// breathing), and a probe held at the edge of contact would be pressed again.
const BACKOFF_CLEARANCE_M: f64 = 0.015;

/// With no force sample newer than this (s; three periods of the FT300's 100 Hz stream)
/// the probe presses no further into the patient: the approach and the force law may
/// hold or draw back, not push, until samples come again or the sensor timeout aborts.
/// (Pressing on blind for the whole 0.1 s timeout raised the true force by 0.6 N before
/// the stop in the fault campaign, and the reversal after it by 0.02 N more.)
pub const BLIND_AFTER_S: f64 = 0.03;

/// The probe backing off the patient after an abort.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Backoff {
    /// Not needed (no contact at the abort, or the arm itself failed).
    NotNeeded,
    /// Moving away along the probe axis from this TCP position (base frame, m).
    Moving {
        /// Where it started.
        from_base: Vector3<f64>,
        /// Where the force first fell below the contact threshold, if it has.
        released_base: Option<Vector3<f64>>,
    },
    /// Done: the force fell below the contact threshold or the distance ran out.
    Held,
}

/// What one cycle's force samples (and the arm's state) say.
#[derive(Clone, Copy, Debug)]
struct Sensed {
    /// A device that delivered a non-finite value this cycle.
    non_finite: Option<DeviceKind>,
    /// The largest raw contact force of the cycle's samples (N).
    peak_n: Option<f64>,
    /// The moving-average contact force (N).
    force_n: Option<f64>,
    /// The moving-average wrench (TCP frame).
    wrench: Option<Wrench>,
}

fn pose_is_finite(p: &Isometry3<f64>) -> bool {
    p.translation.vector.iter().all(|v| v.is_finite())
        && p.rotation.coords.iter().all(|v| v.is_finite())
}

impl ScanController {
    /// A controller for `scenario`, idle until [`Self::start`].
    pub fn new(scenario: &Scenario) -> Self {
        let s = &scenario.scan;
        let g = &scenario.gains;
        let geometry = ProbeGeometry::from(&scenario.probe);
        Self {
            geometry,
            control_dt: 1.0 / s.force_hz.unwrap_or(s.control_hz),
            image_dt: 1.0 / s.control_hz,
            image_laws: None,
            backoff: None,
            // Never faster than the command boundary lets through.
            backoff_speed: s
                .abort_backoff_speed_mm_s
                .min(scenario.limits.max_tcp_speed_mm_s)
                * 1e-3,
            // The reversal at the largest acceleration the limits allow: the force climbs
            // for as long as the probe still moves into the patient.
            backoff_accel: scenario.limits.max_linear_accel_mm_s2 * 1e-3,
            backoff_max: s.abort_backoff_mm * 1e-3,
            contact_threshold_n: s.contact_threshold_n,
            first_contact_n: s.first_contact_n,
            touch_n: s.touch_n,
            approach_speed: s.approach_speed_mm_s * 1e-3,
            retract_speed: s.retract_speed_mm_s * 1e-3,
            linear_accel: s.linear_accel_mm_s2 * 1e-3,
            angular_accel: s.angular_accel_deg_s2.to_radians(),
            stop_decel: s.stop_decel_mm_s2 * 1e-3,
            frame_hold_s: s.frame_hold_s,
            force_avg: MovingAverage::new(g.force.moving_average),
            pid: ForcePid::new(g.force),
            lateral: LateralServo::new(g.lateral, geometry),
            pitch: MomentRotation::new(g.pitch),
            roll: MomentRotation::new(g.roll),
            yaw: YawAlign::new(g.yaw),
            climb: Climb::new(s.speed_mm_s * 1e-3, s.linear_accel_mm_s2 * 1e-3),
            schedule: RegionSchedule::new(g.region, SpineRegion::Sacrum),
            track: FrameTrack::new(Kalman1d::new(g.kalman, geometry.centre_u_px())),
            levels: LevelCounter::new(
                VertebraLevel::S1,
                g.kalman.threshold,
                s.min_level_spacing_mm * 1e-3,
            )
            .with_depth_drop(s.level_depth_drop_mm * 1e-3)
            .with_prior(typical_spacings(scenario.patient.height_m)),
            heading: PathHeading::new(g.yaw.window_mm * 1e-3),
            procedure: Procedure::new(ProcedureLimits::from_scenario(scenario)),
            init_from_base: None,
            last_force_t: None,
            sensor_timeout_s: s.sensor_timeout_s,
            last_t: None,
            last_position_init: Vector3::zeros(),
            last_position_base: None,
            climbed: 0.0,
            spine_arc: SpineArc::new(SPINE_DEPTH_M),
            last_seen_climbed: 0.0,
        }
    }

    /// The probe geometry in use.
    pub fn geometry(&self) -> &ProbeGeometry {
        &self.geometry
    }

    /// The control period (s): the loop's, at which the force law runs.
    pub fn control_dt(&self) -> f64 {
        self.control_dt
    }

    /// The stop deceleration (m/s^2).
    pub fn stop_decel(&self) -> f64 {
        self.stop_decel
    }

    /// The procedure (state and transition log).
    pub fn procedure(&self) -> &Procedure {
        &self.procedure
    }

    /// Start the scan from the arm's current pose, which becomes the init frame.
    pub fn start(&mut self, t: f64, arm: &ArmState) -> Option<Transition> {
        self.init_from_base = Some(arm.base_from_tcp.inverse());
        self.last_t = Some(t);
        self.procedure.start(t, Vector3::zeros()).cloned()
    }

    /// Abort for a reason found outside the controller (device error, operator).
    pub fn abort(&mut self, t: f64, reason: AbortReason) -> Option<Transition> {
        let p = self.last_position_init;
        self.procedure.abort(t, reason, p).cloned()
    }

    fn init_from_tcp(&self, arm: &ArmState) -> Isometry3<f64> {
        self.init_from_base.unwrap_or_else(Isometry3::identity) * arm.base_from_tcp
    }

    /// One frame's detection (or `None` when the frame gave none): updates the Kalman
    /// filter, the level counter, the region schedule and the path heading.
    pub fn observe_frame(
        &mut self,
        t: f64,
        detection: Option<&Detection>,
        arm: &ArmState,
    ) -> KalmanStep {
        let step = self
            .track
            .observe(t, detection, &arm.base_from_tcp, &self.geometry);
        let init_from_tcp = self.init_from_tcp(arm);
        let confidence = detection.map_or(0.0, |d| d.confidence);
        let depth = detection.map(|d| self.geometry.tcp_from_image(d.u_px, d.v_px).z);
        let region_class = detection.and_then(|d| d.region).map(|p| p.argmax());
        self.levels.observe_frame(
            confidence,
            depth,
            region_class.and_then(|(class, _)| class.region()),
            self.spine_arc.arc(),
        );
        match region_class {
            Some((class, prob)) => {
                self.schedule.observe(class.region(), prob);
            }
            None => {
                self.schedule
                    .observe(Some(self.levels.level().region()), 1.0);
            }
        }
        if step.accepted && self.procedure.state() == ScanState::Scan {
            self.last_seen_climbed = self.climbed;
            let sp_init = init_from_tcp * self.geometry.tcp_from_image(step.estimate_px, 0.0);
            self.heading.push(sp_init.x, sp_init.y);
        }
        step
    }

    /// One control cycle at time `t` with the arm state and the force samples that
    /// arrived since the previous cycle, in named steps: sense the force, track the
    /// probe's position, step the procedure (the safety checks and the state), compose
    /// the twist of the state's control laws, and turn it into the arm command.
    pub fn cycle(&mut self, t: f64, arm: &ArmState, wrenches: &[WrenchSample]) -> CycleOutput {
        let sensed = self.sense_force(arm, wrenches);
        let (position_init, init_from_tcp) = self.track_position(arm, sensed.non_finite);
        let dt = self
            .last_t
            .map_or(self.control_dt, |l| t - l)
            .clamp(1e-6, 1.0);
        self.last_t = Some(t);
        let frame_age_s = self.track.frame_age_s(t);
        let mut transition = self.step_procedure(t, &sensed, position_init, frame_age_s);
        let setting = self.schedule.step(dt);
        let (mut twist, force_limit) =
            self.compose_twist(t, &sensed, &init_from_tcp, setting, frame_age_s, dt);
        if !twist.is_finite() {
            twist = Twist::zero();
            let reason = AbortReason::NonFinite {
                device: DeviceKind::Arm,
            };
            transition = self.procedure.abort(t, reason, position_init).cloned();
        }
        // Blind: press no further in without a fresh force sample (after the finiteness
        // check: `min` would turn a NaN into 0).
        if self.sensor_age_s(t) > BLIND_AFTER_S.min(0.5 * self.sensor_timeout_s) {
            twist.linear.z = twist.linear.z.min(0.0);
        }
        let state = self.procedure.state();
        if state == ScanState::Aborted {
            self.back_off(arm, &sensed, &mut twist);
        }
        let command = self.command_for(state, &mut twist);
        let record = CycleRecord {
            t,
            state,
            force_n: sensed.force_n,
            force_peak_n: sensed.peak_n,
            wrench_tcp: sensed.wrench,
            setpoint_n: setting.force_n,
            pitch_gain: setting.pitch_gain,
            region: self.schedule.active(),
            level: self.levels.level(),
            levels_by_prior: self.levels.counted_by_prior(),
            levels_by_anchor: self.levels.set_by_anchor(),
            command_tcp: twist,
            force_limit,
            estimate_px: self.track.kalman().estimate(),
            variance_px2: self.track.kalman().variance(),
            position_init,
            scanned_length: self.climbed,
            frame_age_s,
            true_force_n: None,
        };
        CycleOutput {
            command,
            record,
            transition,
        }
    }

    /// Push this cycle's finite samples into the moving average; note the peak, the
    /// newest sample time and whether the sensor or the arm delivered a non-finite value.
    fn sense_force(&mut self, arm: &ArmState, wrenches: &[WrenchSample]) -> Sensed {
        let mut non_finite = None;
        let mut peak: Option<f64> = None;
        for w in wrenches {
            if !(w.wrench_tcp.is_finite() && w.t.is_finite()) {
                non_finite = Some(DeviceKind::ForceSensor);
                continue;
            }
            let (f, m) = (w.wrench_tcp.force, w.wrench_tcp.torque);
            self.force_avg.push([f.x, f.y, f.z, m.x, m.y, m.z]);
            peak = Some(peak.map_or(f.z, |p: f64| p.max(f.z)));
            self.last_force_t = Some(self.last_force_t.map_or(w.t, |l: f64| l.max(w.t)));
        }
        if !pose_is_finite(&arm.base_from_tcp) || !arm.tcp_twist_base.is_finite() {
            non_finite = Some(DeviceKind::Arm);
        }
        let wrench = self.force_avg.mean().map(|a| Wrench {
            force: Vector3::new(a[0], a[1], a[2]),
            torque: Vector3::new(a[3], a[4], a[5]),
        });
        Sensed {
            non_finite,
            peak_n: peak,
            force_n: wrench.map(|w| w.force.z),
            wrench,
        }
    }

    /// Age of the newest force sample at time `t` (s; infinite before the first).
    fn sensor_age_s(&self, t: f64) -> f64 {
        self.last_force_t.map_or(f64::INFINITY, |f| t - f)
    }

    /// The TCP in the init frame (the last finite one when the arm's pose is not
    /// finite), and the climbed length: the TCP's motion along its own +y, summed over
    /// the scan phase.
    fn track_position(
        &mut self,
        arm: &ArmState,
        non_finite: Option<DeviceKind>,
    ) -> (Vector3<f64>, Isometry3<f64>) {
        let init_from_tcp = self.init_from_tcp(arm);
        let position_init = if non_finite == Some(DeviceKind::Arm) {
            self.last_position_init
        } else {
            init_from_tcp.translation.vector
        };
        self.last_position_init = position_init;
        let position_base = arm.base_from_tcp.translation.vector;
        if non_finite != Some(DeviceKind::Arm) {
            let climbing = self.procedure.state() == ScanState::Scan;
            let step = match self.last_position_base {
                Some(prev) if climbing => {
                    (position_base - prev).dot(&(arm.base_from_tcp.rotation * Vector3::y()))
                }
                _ => 0.0,
            };
            self.climbed += step;
            self.spine_arc
                .update(&arm.base_from_tcp.rotation, step, climbing);
            self.last_position_base = Some(position_base);
        }
        (position_init, init_from_tcp)
    }

    /// The procedure's step: its safety checks (F_crit among them) and state changes.
    fn step_procedure(
        &mut self,
        t: f64,
        sensed: &Sensed,
        position_init: Vector3<f64>,
        frame_age_s: f64,
    ) -> Option<Transition> {
        let input = ProcedureInput {
            t,
            force_n: sensed.force_n,
            force_peak_n: sensed.peak_n,
            sensor_age_s: self.sensor_age_s(t),
            frame_age_s,
            non_finite: sensed.non_finite,
            position_init,
            scanned_length: self.climbed,
            unseen_length: self.climbed - self.last_seen_climbed,
            level: self.levels.level(),
        };
        self.procedure.step(&input).cloned()
    }

    /// The twist of the current state's control laws: the approach's speed then force
    /// loop; in the scan the lateral servo, the climb, the force loop, pitch, roll and
    /// yaw; the retract's speed.
    fn compose_twist(
        &mut self,
        t: f64,
        sensed: &Sensed,
        init_from_tcp: &Isometry3<f64>,
        setting: RegionSetting,
        frame_age_s: f64,
        dt: f64,
    ) -> (Twist, Option<ForceLimit>) {
        let force = sensed.force_n.unwrap_or(0.0);
        let wrench = sensed.wrench;
        let pitch_moment = wrench.map_or(0.0, |w| self.pitch.moment_at_reference(&w).x);
        let roll_moment = wrench.map_or(0.0, |w| self.roll.moment_at_reference(&w).y);
        let mut twist = Twist::zero();
        let mut force_limit = None;
        match self.procedure.state() {
            ScanState::Approach => {
                twist.linear.z = if force < self.touch_n {
                    self.approach_speed
                } else {
                    let out = self.pid.step(self.first_contact_n, force, dt);
                    force_limit = Some(out.limit);
                    out.v_z
                };
            }
            ScanState::Scan => {
                let laws = match self.image_laws {
                    // Between image-law ticks their command is held.
                    Some((last, laws)) if t - last < self.image_dt - 0.25 * self.control_dt => laws,
                    last => {
                        let image_dt = last.map_or(self.image_dt, |(l, _)| t - l);
                        let frames_late = frame_age_s > self.frame_hold_s;
                        let y_axis = init_from_tcp.rotation * Vector3::y();
                        let probe_heading = y_axis.x.atan2(y_axis.y);
                        let laws = ImageLaws {
                            v_x: if frames_late {
                                0.0
                            } else {
                                self.lateral.step(self.track.kalman().estimate())
                            },
                            v_y: self.climb.step(image_dt, frames_late),
                            r_x: self.pitch.step_with_gain(pitch_moment, setting.pitch_gain),
                            r_y: self.roll.step(roll_moment),
                            r_z: self
                                .yaw
                                .step(self.heading.heading().map(|h| h - probe_heading)),
                        };
                        self.image_laws = Some((t, laws));
                        laws
                    }
                };
                twist.linear.x = laws.v_x;
                twist.linear.y = laws.v_y;
                let out = self.pid.step(setting.force_n, force, dt);
                force_limit = Some(out.limit);
                twist.linear.z = out.v_z;
                twist.angular.x = laws.r_x;
                twist.angular.y = laws.r_y;
                twist.angular.z = laws.r_z;
            }
            ScanState::Retract => {
                // Lift off at the force loop's proportional unloading speed (kp F, within
                // the retreat clip) while it is faster than the retract speed, then at the
                // retract speed: a fixed retract speed let an inhalation, which can outrun
                // it, press a lifting probe to F_crit.
                twist.linear.z = -self.pid.unload_speed(force).max(self.retract_speed);
            }
            ScanState::Idle | ScanState::Done | ScanState::Aborted => {}
        }
        (twist, force_limit)
    }

    /// After an abort: decide once whether the probe must back off (it was in contact and
    /// the arm itself did not fail), then move it away along its axis until a fresh force
    /// sample is below the contact threshold or the back-off distance is spent, then hold.
    /// `twist` is the back-off's while it moves.
    fn back_off(&mut self, arm: &ArmState, sensed: &Sensed, twist: &mut Twist) {
        let position = arm.base_from_tcp.translation.vector;
        let backoff = *self.backoff.get_or_insert_with(|| {
            let arm_failed = matches!(
                self.procedure.abort_reason(),
                Some(
                    AbortReason::NonFinite {
                        device: DeviceKind::Arm
                    } | AbortReason::Device {
                        device: DeviceKind::Arm,
                        ..
                    }
                )
            ) || sensed.non_finite == Some(DeviceKind::Arm);
            // A force known to be under the contact threshold needs no back-off; an
            // unknown one (a silent or non-finite sensor) gets the whole distance.
            let force = sensed.peak_n.or(sensed.force_n);
            if arm_failed || force.is_some_and(|f| f < self.contact_threshold_n) {
                Backoff::NotNeeded
            } else {
                Backoff::Moving {
                    from_base: position,
                    released_base: None,
                }
            }
        });
        let Backoff::Moving {
            from_base,
            mut released_base,
        } = backoff
        else {
            return;
        };
        if released_base.is_none() && sensed.peak_n.is_some_and(|f| f < self.contact_threshold_n) {
            released_base = Some(position);
        }
        // Clear of the skin by BACKOFF_CLEARANCE_M past the release (a breath can bring
        // the back up again), within the back-off's distance.
        let cleared = released_base.is_some_and(|r| (position - r).norm() >= BACKOFF_CLEARANCE_M);
        if cleared || (position - from_base).norm() >= self.backoff_max {
            self.backoff = Some(Backoff::Held);
            return;
        }
        self.backoff = Some(Backoff::Moving {
            from_base,
            released_base,
        });
        *twist = Twist::zero();
        twist.linear.z = -self.backoff_speed;
    }

    /// The arm command for `state`: the twist while moving (and backing off after an
    /// abort), else a stop (and the twist recorded as zero, the servos reset).
    fn command_for(&mut self, state: ScanState, twist: &mut Twist) -> Command {
        let backing_off =
            state == ScanState::Aborted && matches!(self.backoff, Some(Backoff::Moving { .. }));
        match state {
            // Away from the patient as promptly as a stop brakes.
            _ if backing_off => Command::Speed(SpeedCommand {
                twist_tcp: *twist,
                linear_accel: self.backoff_accel,
                angular_accel: self.angular_accel,
                hold: 3.0 * self.control_dt,
            }),
            ScanState::Approach | ScanState::Scan | ScanState::Retract => {
                Command::Speed(SpeedCommand {
                    twist_tcp: *twist,
                    linear_accel: self.linear_accel,
                    angular_accel: self.angular_accel,
                    hold: 3.0 * self.control_dt,
                })
            }
            _ => {
                self.lateral.reset();
                self.climb.reset();
                *twist = Twist::zero();
                Command::Stop {
                    decel: self.stop_decel,
                }
            }
        }
    }
}

#[cfg(test)]
#[path = "controller_tests.rs"]
mod tests;
