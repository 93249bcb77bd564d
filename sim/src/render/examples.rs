//! The example frames shown in the README: a probe placed by hand on generated patients.

use super::{RenderParams, Renderer, Scene};
use crate::anatomy::Anatomy;
use crate::contact::probe_on_skin;
use crate::scenario::SimScenario;
use nalgebra::Isometry3;

/// One example: a file stem, a caption and the frame (640x480 grey).
pub struct Example {
    /// File stem.
    pub name: &'static str,
    /// What it shows.
    pub caption: String,
    /// Pixels.
    pub pixels: Vec<u8>,
}

fn frame(a: &Anatomy, pose: &Isometry3<f64>, seed: u64) -> Vec<u8> {
    let mut img = vec![0u8; 640 * 480];
    if let Some(scene) = Scene::new(a) {
        Renderer::new(
            scene,
            RenderParams {
                seed,
                ..RenderParams::default()
            },
        )
        .render(pose, &mut img);
    }
    img
}

/// The five README examples, from the phantom and moderate scenarios.
pub fn examples(phantom: &SimScenario, moderate: &SimScenario) -> Vec<Example> {
    let p = Anatomy::generate(&phantom.patient);
    let m = Anatomy::generate(&moderate.patient);
    let at = |a: &Anatomy, i: usize| a.vertebrae[i].sp_tip;
    let l3 = at(&m, 3);
    let t7 = at(&m, 11);
    let gap_y = (m.vertebrae[2].centre().y + m.vertebrae[3].centre().y) / 2.0 + 0.004;
    let gap_x = m.back.midline(gap_y).x;
    let ph = at(&p, 3);
    vec![
        Example { name: "phantom", caption: "phantom, L3 spinous process".into(), pixels: frame(&p, &probe_on_skin(&p, ph.x, ph.y, 0.003, 0.0), 1) },
        Example { name: "lumbar", caption: "moderate patient, L3 spinous process (synthetic)".into(), pixels: frame(&m, &probe_on_skin(&m, l3.x, l3.y, 0.004, 0.0), 2) },
        Example { name: "thoracic", caption: "moderate patient, T7 spinous process near the apex (synthetic)".into(), pixels: frame(&m, &probe_on_skin(&m, t7.x, t7.y, 0.003, 0.0), 3) },
        Example { name: "gap", caption: "moderate patient, the L4-L3 intervertebral gap (synthetic)".into(), pixels: frame(&m, &probe_on_skin(&m, gap_x, gap_y, 0.004, 0.0), 4) },
        Example {
            name: "lost_contact",
            caption: "moderate patient, L3 with the probe rolled 15 degrees: one side lifts off (synthetic)".into(),
            pixels: frame(&m, &probe_on_skin(&m, l3.x, l3.y, 0.001, 15f64.to_radians()), 5),
        },
    ]
}
