//! Tracking the spinous process across frames.

mod frame_track;
mod heading;
mod kalman;
mod level_counter;
mod spine_arc;

pub use frame_track::FrameTrack;
pub use heading::PathHeading;
pub use kalman::{GATE_REACQUIRE_FRAMES, Kalman1d, KalmanStep};
pub use level_counter::LevelCounter;
pub use spine_arc::{SPINE_DEPTH_M, SpineArc};
