//! Synthetic B-mode: a ray-cast ultrasound renderer over the anatomy's tissue meshes.
//! The images are synthetic: a physics-flavoured model, not measured data.

mod bmode;
mod cull;
mod examples;
mod jitter;
mod labelled;
mod path;
mod scene;
pub mod structure;
mod tissue;

pub use crate::contact::probe_on_skin;
pub use bmode::{FACE_REFLECTION, RenderParams, Renderer, derived_elevation_mm, derived_psf_mm};
pub use examples::{Example, examples};
pub use jitter::ImagingJitter;
pub use labelled::{Label, LabelledFrame, labelled_frames};
pub use scene::{Hit, Scene, first_hit, parry_mesh};
pub use tissue::{BONE_SPECULAR, Tissue, echo_amplitude, reflection};

#[cfg(test)]
mod acoustics_tests;
#[cfg(test)]
mod ligament_tests;
#[cfg(test)]
mod psf_tests;
#[cfg(test)]
mod refraction_tests;
#[cfg(test)]
mod tests;
