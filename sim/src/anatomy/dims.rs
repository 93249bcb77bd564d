//! Per-level vertebra dimensions for a reference adult of 1.70 m, scaled by height.
//!
//! Values follow published morphometry (lumbar body height ~28 mm, width ~47 mm, depth
//! ~35 mm, spinous process ~24 mm high; thoracic bodies 16-23 mm high, endplates 24 mm
//! wide at T1 growing to ~40 mm at T12), rounded; index 0 is S1, 17 is T1.

pub use spinetwin_core::anatomy::REFERENCE_HEIGHT_M;
use spinetwin_core::anatomy::{BODY_HEIGHT_MM, DISC_ABOVE_MM};

/// Dimensions of one vertebra (m).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VertebraDims {
    /// Body height along the spine.
    pub body_height: f64,
    /// Body width (lateral).
    pub body_width: f64,
    /// Body depth (antero-posterior).
    pub body_depth: f64,
    /// Disc between this vertebra and the next one up.
    pub disc_above: f64,
    /// From the body's posterior wall to the laminae's anterior face (the canal).
    pub canal_depth: f64,
    /// Lamina thickness.
    pub lamina_thickness: f64,
    /// Spinous process length from the lamina junction to the tip.
    pub sp_length: f64,
    /// Spinous process downward angle from the posterior axis (rad).
    pub sp_angle: f64,
    /// Spinous process cranio-caudal height at its base.
    pub sp_height: f64,
    /// Transverse process reach from the midline.
    pub tp_reach: f64,
}

const MM: f64 = 1e-3;

// S1, L5, L4, L3, L2, L1, T12, T11, T10, T9, T8, T7, T6, T5, T4, T3, T2, T1
const BODY_WIDTH: [f64; 18] = [
    50.0, 50.0, 49.0, 48.0, 46.0, 44.0, 40.0, 38.0, 36.0, 34.0, 32.0, 31.0, 30.0, 29.0, 28.0, 27.0,
    26.0, 24.0,
];
const BODY_DEPTH: [f64; 18] = [
    35.0, 35.0, 35.0, 35.0, 34.0, 33.0, 30.0, 29.0, 28.0, 27.0, 26.0, 25.0, 24.0, 23.0, 21.0, 19.0,
    18.0, 17.0,
];
const SP_LENGTH: [f64; 18] = [
    14.0, 26.0, 28.0, 29.0, 29.0, 28.0, 30.0, 32.0, 34.0, 36.0, 38.0, 38.0, 38.0, 37.0, 36.0, 34.0,
    32.0, 30.0,
];
const SP_ANGLE_DEG: [f64; 18] = [
    15.0, 10.0, 5.0, 5.0, 5.0, 10.0, 20.0, 30.0, 40.0, 50.0, 55.0, 60.0, 60.0, 55.0, 50.0, 40.0,
    30.0, 20.0,
];
const SP_HEIGHT: [f64; 18] = [
    14.0, 20.0, 23.0, 24.0, 24.0, 22.0, 16.0, 12.0, 10.0, 9.0, 9.0, 8.0, 8.0, 8.0, 8.0, 8.0, 9.0,
    10.0,
];
const TP_REACH: [f64; 18] = [
    55.0, 42.0, 40.0, 42.0, 38.0, 32.0, 28.0, 33.0, 36.0, 38.0, 38.0, 39.0, 40.0, 41.0, 42.0, 43.0,
    44.0, 45.0,
];

/// Dimensions of the level at `index` (0 = S1) for a patient of `height_m`.
pub fn dims(index: usize, height_m: f64) -> VertebraDims {
    let k = height_m / REFERENCE_HEIGHT_M * MM;
    let i = index.min(17);
    let lumbar = i <= 5;
    VertebraDims {
        body_height: BODY_HEIGHT_MM[i] * k,
        body_width: BODY_WIDTH[i] * k,
        body_depth: BODY_DEPTH[i] * k,
        disc_above: DISC_ABOVE_MM[i] * k,
        canal_depth: if lumbar { 17.0 * k } else { 15.0 * k },
        lamina_thickness: 6.0 * k,
        sp_length: SP_LENGTH[i] * k,
        sp_angle: SP_ANGLE_DEG[i].to_radians(),
        sp_height: SP_HEIGHT[i] * k,
        tp_reach: TP_REACH[i] * k,
    }
}
