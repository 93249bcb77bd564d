//! The oracle localizer: the simulation's truth beside a frame, with noise and outliers,
//! as a network would report it. For control-only tests; it never looks at the pixels.

use crate::config::OracleConfig;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use spinetwin_core::anatomy::RegionClass;
use spinetwin_core::hal::UltrasoundFrame;
use spinetwin_core::localizer::{Detection, LocalizeError, Localizer, RegionProbabilities};
use spinetwin_core::truth::FrameTruth;

/// Probability mass on the true class of the region head.
const CLASS_CONFIDENCE: f64 = 0.85;

/// Ground truth plus noise.
#[derive(Clone, Debug)]
pub struct OracleLocalizer {
    config: OracleConfig,
    rng: ChaCha8Rng,
}

impl OracleLocalizer {
    /// An oracle with its own seeded random stream.
    pub fn new(config: OracleConfig, seed: u64) -> Self {
        Self {
            config,
            rng: ChaCha8Rng::seed_from_u64(seed),
        }
    }

    fn uniform(&mut self, r: [f64; 2]) -> f64 {
        if r[1] > r[0] {
            self.rng.random_range(r[0]..=r[1])
        } else {
            r[0]
        }
    }
}

impl Localizer for OracleLocalizer {
    fn name(&self) -> &str {
        "oracle"
    }

    fn localize(&mut self, frame: &UltrasoundFrame) -> Result<Detection, LocalizeError> {
        self.localize_with_truth(frame, None)
    }

    fn localize_with_truth(
        &mut self,
        frame: &UltrasoundFrame,
        truth: Option<&FrameTruth>,
    ) -> Result<Detection, LocalizeError> {
        let truth = *truth.ok_or_else(|| LocalizeError::BadFrame {
            localizer: "oracle".into(),
            width: frame.width(),
            height: frame.height(),
            detail: "the oracle needs the simulation's truth beside the frames (simulated or recorded from the twin)"
                .into(),
        })?;
        let (w, h) = (f64::from(frame.width()), f64::from(frame.height()));
        let outlier = self.rng.random::<f64>() < self.config.outlier_rate;
        let (mut u, mut v, confidence) = match truth.sp_px {
            Some((u, v)) => (u, v, self.uniform(self.config.confidence)),
            None => (w / 2.0, h / 2.0, self.uniform(self.config.gap_confidence)),
        };
        if outlier {
            u = self.rng.random_range(0.0..w);
            v = self.rng.random_range(0.0..h);
        } else {
            let (a, b): (f64, f64) = (
                self.rng.sample(StandardNormal),
                self.rng.sample(StandardNormal),
            );
            u += self.config.noise_px * a;
            v += self.config.noise_px * b;
        }
        let region = self.config.region_head.then(|| {
            let class = truth.region.unwrap_or(RegionClass::Gap);
            let mut p = [(1.0 - CLASS_CONFIDENCE) / 3.0; 4];
            if let Some(i) = RegionClass::ALL.iter().position(|c| *c == class) {
                p[i] = CLASS_CONFIDENCE;
            }
            RegionProbabilities(p)
        });
        Ok(Detection {
            u_px: u.clamp(0.0, w - 1.0),
            v_px: v.clamp(0.0, h - 1.0),
            confidence,
            region,
            latency_s: None,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use spinetwin_core::hal::ImagingSettings;

    fn bare() -> UltrasoundFrame {
        UltrasoundFrame::new(
            0.0,
            640,
            480,
            vec![0; 640 * 480],
            ImagingSettings::default(),
        )
        .unwrap()
    }

    /// Localize a frame whose truth puts the tip at `sp` (a gap when `None`).
    fn at(o: &mut OracleLocalizer, sp: Option<(f64, f64)>) -> Detection {
        let region = Some(if sp.is_some() {
            RegionClass::Lumbar
        } else {
            RegionClass::Gap
        });
        let truth = FrameTruth {
            sp_px: sp,
            region,
            level: None,
        };
        o.localize_with_truth(&bare(), Some(&truth)).unwrap()
    }

    #[test]
    fn noisy_truth_confident_when_visible_and_not_in_gaps() {
        let mut o = OracleLocalizer::new(
            OracleConfig {
                outlier_rate: 0.0,
                ..OracleConfig::default()
            },
            3,
        );
        let mut errs = Vec::new();
        for _ in 0..2000 {
            let d = at(&mut o, Some((300.0, 150.0)));
            assert!(d.confidence > 0.5 && d.is_valid());
            assert_eq!(d.region.unwrap().argmax().0, RegionClass::Lumbar);
            errs.push(d.u_px - 300.0);
        }
        let sd = (errs.iter().map(|e| e * e).sum::<f64>() / errs.len() as f64).sqrt();
        assert!((sd - 4.0).abs() < 0.3, "{sd}");
        let d = at(&mut o, None);
        assert!(d.confidence < 0.5);
        assert_eq!(d.region.unwrap().argmax().0, RegionClass::Gap);
    }

    #[test]
    fn outliers_at_their_rate_and_frames_without_truth_are_errors() {
        let mut o = OracleLocalizer::new(
            OracleConfig {
                outlier_rate: 0.2,
                noise_px: 0.0,
                ..OracleConfig::default()
            },
            4,
        );
        let far = (0..5000)
            .filter(|_| (at(&mut o, Some((320.0, 100.0))).u_px - 320.0).abs() > 1e-9)
            .count();
        assert!((far as f64 / 5000.0 - 0.2).abs() < 0.02, "{far}");
        // A frame with no truth beside it (a real rig's) is refused.
        assert!(matches!(
            o.localize(&bare()),
            Err(LocalizeError::BadFrame { .. })
        ));
        assert!(matches!(
            o.localize_with_truth(&bare(), None),
            Err(LocalizeError::BadFrame { .. })
        ));
    }
}
