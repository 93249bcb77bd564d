//! Ground truth measured on the generated geometry: per-level landmarks, Cobb angles
//! from end-vertebra tilt, the spinous-process angle, kyphosis, lordosis and depths.

use super::BackSurface;
use super::vertebra::Vertebra;
use serde::Serialize;
use spinetwin_core::anatomy::{SpineRegion, VertebraLevel};
use spinetwin_core::config::{Curve, Side};
use spinetwin_core::curvature::{curve_angle_deg, tangent_angles_deg};
use std::collections::BTreeMap;

/// Truth for one level.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct LevelTruth {
    /// Level name.
    pub level: VertebraLevel,
    /// Region.
    pub region: SpineRegion,
    /// Body centre (m, patient frame).
    pub centre: [f64; 3],
    /// Spinous-process tip (m).
    pub sp_tip: [f64; 3],
    /// Left lamina centre (m).
    pub lamina_left: [f64; 3],
    /// Right lamina centre (m).
    pub lamina_right: [f64; 3],
    /// Coronal tilt of the superior endplate (deg, counter-clockwise seen from behind).
    pub coronal_tilt_deg: f64,
    /// Axial rotation (deg; negative turns the body to the right).
    pub axial_rotation_deg: f64,
    /// Depth of the tip under the skin along the posterior axis (mm).
    pub sp_depth_mm: f64,
}

/// Truth for one coronal curve.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CurveTruth {
    /// Upper end vertebra.
    pub upper: VertebraLevel,
    /// Apex.
    pub apex: VertebraLevel,
    /// Lower end vertebra.
    pub lower: VertebraLevel,
    /// Convex side.
    pub convex: Side,
    /// The Cobb angle the scenario asked for (deg).
    pub cobb_requested_deg: f64,
    /// The Cobb angle measured on the geometry: largest minus smallest endplate tilt
    /// from the lower to the upper end vertebra (deg).
    pub cobb_deg: f64,
    /// The spinous-process angle on the tips' coronal path over the same levels (deg).
    pub spa_deg: f64,
}

/// Depth statistics of the spinous-process tips under the skin (mm).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct DepthStats {
    /// Shallowest.
    pub min_mm: f64,
    /// Mean.
    pub mean_mm: f64,
    /// Deepest.
    pub max_mm: f64,
}

/// All ground truth of a generated anatomy.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct AnatomyTruth {
    /// What the coordinates mean.
    pub frame: &'static str,
    /// Per level, S1 first.
    pub levels: Vec<LevelTruth>,
    /// Per curve, in the scenario's order.
    pub curves: Vec<CurveTruth>,
    /// Measured Cobb angle per curve (deg), as `curves[i].cobb_deg`.
    pub cobb_deg: Vec<f64>,
    /// Spinous-process angle per curve (deg), as `curves[i].spa_deg`.
    pub spa_deg: Vec<f64>,
    /// Kyphosis T4-T12: angle between the end vertebrae's endplate normals on the
    /// sagittal projection (deg).
    pub kyphosis_deg: f64,
    /// Lordosis L1-S1, measured the same way (deg).
    pub lordosis_deg: f64,
    /// Tip depths per region.
    pub sp_depth_mm: BTreeMap<SpineRegion, DepthStats>,
}

/// The frame description written into truth files.
pub const PATIENT_FRAME: &str = "patient frame, metres: origin at the S1 body centre, +x to the patient's right, +y cranial, +z posterior (out of the back)";

fn coronal_tilt_deg(v: &Vertebra, side: f64) -> f64 {
    let (l, r) = v.endplate(side);
    (r.y - l.y).atan2(r.x - l.x).to_degrees()
}

/// Sagittal angle of the endplate normal (the body's axis) on the sagittal projection,
/// from the cranial axis toward posterior (deg). Endplates are parallel in this model,
/// so superior and inferior give the same angle.
fn sagittal_tilt_deg(v: &Vertebra) -> f64 {
    let axis = v.patient_from_vertebra.rotation * nalgebra::Vector3::y();
    axis.z.atan2(axis.y).to_degrees()
}

fn arr(p: nalgebra::Point3<f64>) -> [f64; 3] {
    [p.x, p.y, p.z]
}

impl AnatomyTruth {
    /// Measure the truth on placed vertebrae and their skin.
    pub fn measure(vertebrae: &[Vertebra], back: &BackSurface, curves: &[Curve]) -> Self {
        let levels: Vec<LevelTruth> = vertebrae
            .iter()
            .map(|v| LevelTruth {
                level: v.level,
                region: v.level.region(),
                centre: arr(v.centre()),
                sp_tip: arr(v.sp_tip),
                lamina_left: arr(v.lamina_left),
                lamina_right: arr(v.lamina_right),
                coronal_tilt_deg: coronal_tilt_deg(v, 1.0),
                axial_rotation_deg: v.axial_rotation.to_degrees(),
                sp_depth_mm: (back.skin_z(v.sp_tip.x, v.sp_tip.y) - v.sp_tip.z) * 1e3,
            })
            .collect();
        let tips: Vec<(f64, f64)> = vertebrae.iter().map(|v| (v.sp_tip.x, v.sp_tip.y)).collect();
        let sp_angles = tangent_angles_deg(&tips);
        let curves: Vec<CurveTruth> = curves
            .iter()
            .map(|c| {
                let range = c.lower.index()..=c.upper.index();
                let tilts: Vec<f64> = vertebrae[range.clone()]
                    .iter()
                    .flat_map(|v| [coronal_tilt_deg(v, 1.0), coronal_tilt_deg(v, -1.0)])
                    .collect();
                let max = tilts.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                let min = tilts.iter().copied().fold(f64::INFINITY, f64::min);
                CurveTruth {
                    upper: c.upper,
                    apex: c.apex,
                    lower: c.lower,
                    convex: c.convex,
                    cobb_requested_deg: c.cobb_deg,
                    cobb_deg: max - min,
                    spa_deg: curve_angle_deg(&sp_angles, range).unwrap_or(0.0),
                }
            })
            .collect();
        let by = |name: &str| {
            name.parse::<VertebraLevel>()
                .ok()
                .and_then(|l| vertebrae.get(l.index()))
        };
        let angle_between =
            |a: Option<f64>, b: Option<f64>| a.zip(b).map_or(0.0, |(a, b)| (a - b).abs());
        let kyphosis_deg = angle_between(
            by("T4").map(sagittal_tilt_deg),
            by("T12").map(sagittal_tilt_deg),
        );
        let lordosis_deg = angle_between(
            by("L1").map(sagittal_tilt_deg),
            by("S1").map(sagittal_tilt_deg),
        );
        let mut sp_depth_mm = BTreeMap::new();
        for region in SpineRegion::ALL {
            let d: Vec<f64> = levels
                .iter()
                .filter(|l| l.region == region)
                .map(|l| l.sp_depth_mm)
                .collect();
            if !d.is_empty() {
                let stats = DepthStats {
                    min_mm: d.iter().copied().fold(f64::INFINITY, f64::min),
                    mean_mm: d.iter().sum::<f64>() / d.len() as f64,
                    max_mm: d.iter().copied().fold(f64::NEG_INFINITY, f64::max),
                };
                sp_depth_mm.insert(region, stats);
            }
        }
        Self {
            frame: PATIENT_FRAME,
            cobb_deg: curves.iter().map(|c| c.cobb_deg).collect(),
            spa_deg: curves.iter().map(|c| c.spa_deg).collect(),
            levels,
            curves,
            kyphosis_deg,
            lordosis_deg,
            sp_depth_mm,
        }
    }
}
