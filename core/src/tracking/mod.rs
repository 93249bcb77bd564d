//! Tracking the spinous process across frames.

mod heading;
mod kalman;
mod level_counter;

pub use heading::PathHeading;
pub use kalman::{GATE_REACQUIRE_FRAMES, Kalman1d, KalmanStep};
pub use level_counter::LevelCounter;
