//! Randomized scanner settings for training data: each sweep of a dataset rendered as a
//! different scanner would show it, so that a network does not learn one machine's
//! look. The image geometry (width, depth, pixels) is kept: the labels are in pixels.

use super::RenderParams;
use rand::{Rng, RngExt};

/// The ranges each setting is drawn from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImagingJitter {
    /// Centre frequency (MHz), uniform; the point-spread function's widths (axial,
    /// lateral and elevation) scale as `1 / frequency` from the base settings' at their
    /// frequency.
    pub frequency_mhz: (f64, f64),
    /// Added to the overall gain (dB), uniform.
    pub gain_db: (f64, f64),
    /// Displayed dynamic range (dB), uniform.
    pub dynamic_range_db: (f64, f64),
    /// Factor on the time-gain compensation, uniform.
    pub tgc_factor: (f64, f64),
    /// Scan-line counts, one drawn.
    pub lines: &'static [usize],
}

impl Default for ImagingJitter {
    /// Linear probes for the spine: 5-10 MHz, gain +/-6 dB, 50-70 dB shown, TGC
    /// +/-20 %, 192-320 lines.
    fn default() -> Self {
        Self {
            frequency_mhz: (5.0, 10.0),
            gain_db: (-6.0, 6.0),
            dynamic_range_db: (50.0, 70.0),
            tgc_factor: (0.8, 1.2),
            lines: &[192, 256, 320],
        }
    }
}

impl ImagingJitter {
    /// `base` with each setting drawn from its range and a new speckle `seed`.
    pub fn draw(&self, base: &RenderParams, seed: u64, rng: &mut impl Rng) -> RenderParams {
        let f = rng.random_range(self.frequency_mhz.0..=self.frequency_mhz.1);
        let psf = base.frequency_mhz / f;
        let lines = self
            .lines
            .get(rng.random_range(0..self.lines.len().max(1)))
            .copied()
            .unwrap_or(base.lines);
        RenderParams {
            lines,
            frequency_mhz: f,
            gain_db: base.gain_db + rng.random_range(self.gain_db.0..=self.gain_db.1),
            dynamic_range_db: rng.random_range(self.dynamic_range_db.0..=self.dynamic_range_db.1),
            tgc_db_per_cm_mhz: base.tgc_db_per_cm_mhz
                * rng.random_range(self.tgc_factor.0..=self.tgc_factor.1),
            axial_fwhm: base.axial_fwhm * psf,
            lateral_fwhm: (base.lateral_fwhm.0 * psf, base.lateral_fwhm.1 * psf),
            elevation_fwhm: base.elevation_fwhm * psf,
            seed,
            ..*base
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn draws_stay_in_their_ranges_and_keep_the_image_geometry() {
        let base = RenderParams::default();
        let j = ImagingJitter::default();
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut freqs = Vec::new();
        for k in 0..200 {
            let p = j.draw(&base, k, &mut rng);
            assert!((5.0..=10.0).contains(&p.frequency_mhz));
            assert!((base.gain_db - 6.0..=base.gain_db + 6.0).contains(&p.gain_db));
            assert!((50.0..=70.0).contains(&p.dynamic_range_db));
            assert!(j.lines.contains(&p.lines));
            // A higher frequency resolves finer: the PSF shrinks as 1 / f.
            let k_f = p.axial_fwhm * p.frequency_mhz;
            assert!((k_f - base.axial_fwhm * base.frequency_mhz).abs() < 1e-12);
            let e_f = p.elevation_fwhm * p.frequency_mhz;
            assert!((e_f - base.elevation_fwhm * base.frequency_mhz).abs() < 1e-12);
            assert_eq!(
                (p.width, p.depth, p.width_px, p.height_px),
                (base.width, base.depth, base.width_px, base.height_px)
            );
            assert_eq!(p.seed, k);
            freqs.push(p.frequency_mhz);
        }
        // The draws spread over the range (not one value).
        let (lo, hi) = freqs
            .iter()
            .fold((f64::MAX, f64::MIN), |(l, h), &f| (l.min(f), h.max(f)));
        assert!(lo < 5.5 && hi > 9.5, "{lo}..{hi}");
    }
}
