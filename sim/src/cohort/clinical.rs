//! Generated patients for validating the controller: drawn over the ranges a scoliosis
//! clinic sees, with breathing and tissue that vary from patient to patient. Gains are
//! chosen on the [`TRAINING_SEED`] cohort and reported on the [`VALIDATION_SEED`] one;
//! the closed-loop tests run on the [`TEST_SEED`] one. Every patient is synthetic.
//!
//! Ranges (uniform unless said): height 1.45-1.95 m; kyphosis 20-70 deg; lordosis
//! 25-70 deg; lumbar fat 5-45 mm (thoracic 30-80 % of it, at least 3 mm); lumbar muscle
//! 10-40 mm (thoracic 50-85 % of it, at least 8 mm); tissue moduli 0.6-1.6 times the
//! published in-vivo means and trunk stiffness 5-12 N/mm lumbar, 8-18 N/mm thoracic (an
//! assumed spread around the published means, see the `tissue` module); breathing
//! 1-6 mm at 3-6 s with a breath-to-breath spread of 0.05-0.15 (uniform, so one breath is
//! at most 26 % deeper or shorter than the mean); no curve (15 %), one
//! (45 %) or two (40 %), the major 0-80 deg, a second one 40-90 % of it on the other
//! side, at the usual levels (thoracic, thoraco-lumbar, lumbar; apex moved by up to one
//! level).

use crate::scenario::SimScenario;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use spinetwin_core::anatomy::VertebraLevel;
use spinetwin_core::config::{Breathing, Curve, Patient, RegionPair, Side};

/// The cohort the shipped default gains were chosen on.
pub const TRAINING_SEED: u64 = 1601;
/// The cohort the defaults are reported on (never used to choose anything).
pub const VALIDATION_SEED: u64 = 1602;
/// The cohort the closed-loop tests run on (used neither for tuning nor for training).
pub const TEST_SEED: u64 = 1603;

/// Curve placements as (upper, apex, lower) level indices (S1 = 0, L5 = 1, ..., L1 = 5,
/// T12 = 6, ..., T1 = 17): thoracic, thoraco-lumbar, lumbar.
const SINGLE: [(usize, usize, usize); 3] = [(13, 10, 6), (9, 6, 3), (6, 3, 1)];
/// Double curves: a thoracic one over a lumbar one.
const DOUBLE: [[(usize, usize, usize); 2]; 2] = [
    [(13, 10, 6), (6, 3, 1)], // T5-T8-T12, T12-L3-L5
    [(15, 11, 7), (7, 5, 2)], // T3-T7-T11, T11-L1-L4
];

/// Severity classes of the targets, by the largest true Cobb angle.
#[derive(
    Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "snake_case")]
pub enum Severity {
    /// Up to 20 deg (straight spines included).
    Mild,
    /// Above 20 up to 45 deg.
    Moderate,
    /// Above 45 deg.
    Severe,
}

impl Severity {
    /// The class of a largest Cobb angle (deg).
    pub fn of_cobb(cobb_deg: f64) -> Self {
        if cobb_deg <= 20.0 {
            Self::Mild
        } else if cobb_deg <= 45.0 {
            Self::Moderate
        } else {
            Self::Severe
        }
    }

    /// A short label.
    pub fn label(self) -> &'static str {
        match self {
            Self::Mild => "Cobb <= 20",
            Self::Moderate => "Cobb 20-45",
            Self::Severe => "Cobb > 45",
        }
    }

    /// All classes, mildest first.
    pub const ALL: [Self; 3] = [Self::Mild, Self::Moderate, Self::Severe];
}

fn level(index: usize) -> VertebraLevel {
    VertebraLevel::from_index(index).unwrap_or(VertebraLevel::T1)
}

fn other(side: Side) -> Side {
    match side {
        Side::Left => Side::Right,
        Side::Right => Side::Left,
    }
}

fn curve(rng: &mut ChaCha8Rng, at: (usize, usize, usize), cobb_deg: f64, side: Side) -> Curve {
    let shift: i64 = rng.random_range(-1..=1);
    let apex = (at.1 as i64 + shift).clamp(at.2 as i64 + 1, at.0 as i64 - 1) as usize;
    Curve {
        upper: level(at.0),
        apex: level(apex),
        lower: level(at.2),
        cobb_deg,
        convex: side,
    }
}

/// Patient `index` of the clinical cohort `seed`, named `clinical<seed>-<index>`.
pub fn clinical_patient(seed: u64, index: usize) -> SimScenario {
    let mut rng = ChaCha8Rng::seed_from_u64(
        seed.wrapping_mul(2_654_435_761)
            .wrapping_add(index as u64)
            .wrapping_add(0x5eed),
    );
    let side = if rng.random_bool(0.5) {
        Side::Right
    } else {
        Side::Left
    };
    let major = rng.random_range(0.0..80.0);
    let kind = rng.random_range(0.0..1.0);
    let curves = if kind < 0.15 {
        Vec::new()
    } else if kind < 0.60 {
        let at = SINGLE[rng.random_range(0..SINGLE.len())];
        vec![curve(&mut rng, at, major, side)]
    } else {
        let at = DOUBLE[rng.random_range(0..DOUBLE.len())];
        let minor = major * rng.random_range(0.4..0.9);
        let (first, second) = if rng.random_bool(0.5) {
            (major, minor)
        } else {
            (minor, major)
        };
        vec![
            curve(&mut rng, at[0], first, side),
            curve(&mut rng, at[1], second, other(side)),
        ]
    };
    let fat = rng.random_range(5.0..45.0);
    let muscle = rng.random_range(10.0..40.0);
    let patient = Patient {
        height_m: rng.random_range(1.45..1.95),
        kyphosis_deg: rng.random_range(20.0..70.0),
        lordosis_deg: rng.random_range(25.0..70.0),
        fat_mm: RegionPair {
            lumbar: fat,
            thoracic: (fat * rng.random_range(0.3..0.8)).max(3.0),
        },
        muscle_mm: RegionPair {
            lumbar: muscle,
            thoracic: (muscle * rng.random_range(0.5..0.85)).max(8.0),
        },
        tissue_modulus_scale: RegionPair {
            lumbar: rng.random_range(0.6..1.6),
            thoracic: rng.random_range(0.6..1.6),
        },
        trunk_stiffness_n_per_mm: RegionPair {
            lumbar: rng.random_range(5.0..12.0),
            thoracic: rng.random_range(8.0..18.0),
        },
        breathing: Breathing {
            amplitude_mm: rng.random_range(1.0..6.0),
            period_s: rng.random_range(3.0..6.0),
            period_cv: rng.random_range(0.05..0.15),
        },
        curve: curves,
        ..Patient::default()
    };
    let name = format!("clinical{seed}-{index:03}");
    SimScenario::new(
        &name,
        seed.wrapping_mul(104_729).wrapping_add(index as u64),
        patient,
    )
}

/// The first `n` patients of the clinical cohort `seed`.
pub fn clinical_cohort(seed: u64, n: usize) -> Vec<SimScenario> {
    (0..n).map(|i| clinical_patient(seed, i)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn patients_are_valid_span_the_ranges_and_differ_by_seed() {
        let c = clinical_cohort(TRAINING_SEED, 60);
        for s in &c {
            s.check(&s.name).unwrap();
        }
        let heights: Vec<f64> = c.iter().map(|s| s.patient.height_m).collect();
        assert!(heights.iter().all(|h| (1.45..1.95).contains(h)));
        assert!(heights.iter().any(|h| *h < 1.55) && heights.iter().any(|h| *h > 1.85));
        let max_cobb = |s: &SimScenario| {
            s.patient
                .curve
                .iter()
                .map(|k| k.cobb_deg)
                .fold(0.0, f64::max)
        };
        for class in Severity::ALL {
            let n = c
                .iter()
                .filter(|s| Severity::of_cobb(max_cobb(s)) == class)
                .count();
            assert!(n >= 8, "{class:?}: only {n} of 60");
        }
        assert!(c.iter().any(|s| s.patient.curve.is_empty()));
        assert!(c.iter().any(|s| s.patient.curve.len() == 2));
        assert!(c.iter().any(|s| s.patient.fat_mm.lumbar > 35.0));
        assert!(c.iter().any(|s| s.patient.breathing.amplitude_mm > 5.0));
        assert_eq!(clinical_patient(7, 3), clinical_patient(7, 3));
        let a = clinical_cohort(TRAINING_SEED, 10);
        let b = clinical_cohort(VALIDATION_SEED, 10);
        for (x, y) in a.iter().zip(&b) {
            assert_ne!(x.patient, y.patient);
        }
    }
}
