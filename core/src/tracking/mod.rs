//! Tracking the spinous process across frames.

mod heading;
mod kalman;
mod level_counter;

pub use heading::PathHeading;
pub use kalman::{Kalman1d, KalmanStep};
pub use level_counter::LevelCounter;
