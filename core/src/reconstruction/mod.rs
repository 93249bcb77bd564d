//! Reconstruction from a scan: the spinous-process path in space and the curvature
//! angles measured on it.

mod coronal;
mod lamina;
mod path;
mod volume;

pub use coronal::{Coronal, coronal_projection};
pub use lamina::{LaminaPair, LaminaParams, lamina_cover, lamina_curves, lamina_pairs};
pub use path::{
    MeasuredCurve, PathPoint, PathRecorder, curves_of_angles, measure_curves, smooth_path,
};
pub use volume::{Compounding, Volume, VolumeRecorder};
