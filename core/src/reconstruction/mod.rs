//! Reconstruction from a scan: the spinous-process path in space and the curvature
//! angles measured on it.

mod coronal;
mod path;
mod volume;

pub use coronal::{Coronal, coronal_projection};
pub use path::{MeasuredCurve, PathPoint, PathRecorder, measure_curves, smooth_path};
pub use volume::{Compounding, Volume, VolumeRecorder};
