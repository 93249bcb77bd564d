//! Who decides the motion each cycle. The loop in [`crate::scan_loop`] is written once
//! against [`Pilot`]: the robotic [`ScanController`] is one pilot, the simulated
//! sonographer of the manual baseline (in `spinetwin-sim`) another, so both run through
//! the same devices, the same command-boundary limits and the same observers.

use crate::controller::{CycleOutput, ScanController};
use crate::hal::{ArmState, WrenchSample};
use crate::localizer::Detection;
use crate::probe::ProbeGeometry;
use crate::procedure::{AbortReason, ScanState, Transition};
use crate::tracking::KalmanStep;

/// The decision-maker the loop drives: it is given time, the arm's state, the force
/// samples and each frame's detection, and answers with one arm command per cycle. It
/// keeps its own state and transition log; it has no devices and no clock.
pub trait Pilot {
    /// The probe geometry (frames of another size are rejected by the loop).
    fn geometry(&self) -> &ProbeGeometry;
    /// The control period (s).
    fn control_dt(&self) -> f64;
    /// The deceleration the loop stops the arm with (m/s^2).
    fn stop_decel(&self) -> f64;
    /// The current state.
    fn state(&self) -> ScanState;
    /// Why it aborted, once it has.
    fn abort_reason(&self) -> Option<&AbortReason>;
    /// Every transition so far.
    fn transitions(&self) -> &[Transition];
    /// Start from the arm's current pose.
    fn start(&mut self, t: f64, arm: &ArmState) -> Option<Transition>;
    /// Abort for a reason found outside the pilot (device error, operator, timeout).
    fn abort(&mut self, t: f64, reason: AbortReason) -> Option<Transition>;
    /// One frame's detection (`None` when the frame gave none).
    fn observe_frame(
        &mut self,
        t: f64,
        detection: Option<&Detection>,
        arm: &ArmState,
    ) -> KalmanStep;
    /// One control cycle with the force samples that arrived since the previous one.
    fn cycle(&mut self, t: f64, arm: &ArmState, wrenches: &[WrenchSample]) -> CycleOutput;
}

impl Pilot for ScanController {
    fn geometry(&self) -> &ProbeGeometry {
        ScanController::geometry(self)
    }
    fn control_dt(&self) -> f64 {
        ScanController::control_dt(self)
    }
    fn stop_decel(&self) -> f64 {
        ScanController::stop_decel(self)
    }
    fn state(&self) -> ScanState {
        self.procedure().state()
    }
    fn abort_reason(&self) -> Option<&AbortReason> {
        self.procedure().abort_reason()
    }
    fn transitions(&self) -> &[Transition] {
        self.procedure().transitions()
    }
    fn start(&mut self, t: f64, arm: &ArmState) -> Option<Transition> {
        ScanController::start(self, t, arm)
    }
    fn abort(&mut self, t: f64, reason: AbortReason) -> Option<Transition> {
        ScanController::abort(self, t, reason)
    }
    fn observe_frame(
        &mut self,
        t: f64,
        detection: Option<&Detection>,
        arm: &ArmState,
    ) -> KalmanStep {
        ScanController::observe_frame(self, t, detection, arm)
    }
    fn cycle(&mut self, t: f64, arm: &ArmState, wrenches: &[WrenchSample]) -> CycleOutput {
        ScanController::cycle(self, t, arm, wrenches)
    }
}
