//! Reconstruction from a scan: the spinous-process path in space and the curvature
//! angles measured on it.

mod path;

pub use path::{MeasuredCurve, PathPoint, PathRecorder, measure_curves, smooth_path};
