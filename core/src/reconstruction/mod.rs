//! Reconstruction from a scan: the spinous-process path in space and the curvature
//! angles measured on it.

mod coronal;
mod lamina;
mod path;
mod plane;
mod spa;
mod tips;
mod volume;

pub use coronal::{Coronal, coronal_projection};
pub use lamina::{LaminaPair, LaminaParams, lamina_cover, lamina_curves, lamina_pairs};
pub use path::{
    MeasuredCurve, PathPoint, PathRecorder, curves_of_angles, measure_curves, smooth_path,
};
pub use plane::CoronalPlane;
pub use spa::{
    FittedStep, SpaCurve, SpaParams, SpaResult, fit_range, polyline_samples, spa_curves,
    spa_curves_within,
};
pub use tips::{Detected, Tip, TipParams, detection_spread, vertebra_tips};
pub use volume::{Compounding, Volume, VolumeRecorder};
