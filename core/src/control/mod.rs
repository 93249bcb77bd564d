//! The control laws, each a small unit with its own tests. All work in SI units.

mod climb;
mod force;
mod lateral;
mod moving_average;
mod orientation;
mod schedule;

pub use climb::Climb;
pub use force::{ForceLimit, ForceOutput, ForcePid};
pub use lateral::LateralServo;
pub use moving_average::MovingAverage;
pub use orientation::{MomentRotation, YawAlign};
pub use schedule::RegionSchedule;

/// Clamp `v` to `[-limit, limit]`; a non-finite `v` gives 0 so it never reaches a command.
pub fn clip(v: f64, limit: f64) -> f64 {
    if v.is_finite() {
        v.clamp(-limit, limit)
    } else {
        0.0
    }
}

/// Move `current` toward `target` by at most `max_step`.
pub fn ramp_toward(current: f64, target: f64, max_step: f64) -> f64 {
    current + (target - current).clamp(-max_step, max_step)
}
