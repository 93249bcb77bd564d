//! Breathing: the back moves along its skin normal, most over the thorax and hardly at
//! the sacrum, breath by breath with irregular periods and depths.
//!
//! Each breath has its own period (the scenario's mean, with a coefficient of variation)
//! and depth (the same spread); within a breath, inspiration takes 40 % of the period and
//! expiration the rest, each a half cosine, so the motion and its velocity are continuous
//! and a breath is not a sine. The displacement at height `s` along the spine (0 at S1, 1
//! at T1) is the breath's excursion times a profile that is 5 % at the sacrum (on the
//! pelvis), 40 % at mid-lumbar, 100 % over the mid-thorax and 85 % at T1 (the chest wall
//! moves most). The sequence is drawn once from the scenario's seed.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use spinetwin_core::config::Breathing;

/// Fraction of each breath spent inhaling.
const INHALE_FRACTION: f64 = 0.4;
/// Breaths drawn ahead (a scan longer than this many breaths repeats the sequence).
const BREATHS: usize = 256;

/// One drawn breath.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Breath {
    start_s: f64,
    period_s: f64,
    depth: f64,
}

/// The breathing motion of one patient.
#[derive(Clone, Debug, PartialEq)]
pub struct BreathingMotion {
    amplitude_m: f64,
    breaths: Vec<Breath>,
    cycle_s: f64,
}

/// The breathing profile along the spine: the fraction of the excursion at height `s`
/// (0 at S1, 1 at T1).
pub fn profile(s: f64) -> f64 {
    const KNOTS: [(f64, f64); 5] = [
        (0.0, 0.05),
        (0.15, 0.4),
        (0.35, 0.7),
        (0.6, 1.0),
        (1.0, 0.85),
    ];
    let s = s.clamp(0.0, 1.0);
    for w in KNOTS.windows(2) {
        let ((s0, v0), (s1, v1)) = (w[0], w[1]);
        if s <= s1 {
            let x = (s - s0) / (s1 - s0);
            let x = x * x * (3.0 - 2.0 * x);
            return v0 + x * (v1 - v0);
        }
    }
    KNOTS[KNOTS.len() - 1].1
}

impl BreathingMotion {
    /// Draw the breaths of `breathing` from `seed`.
    pub fn new(breathing: &Breathing, seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mean = breathing.period_s.max(0.5);
        let cv = breathing.period_cv.clamp(0.0, 0.5);
        let mut start = 0.0;
        let mut breaths = Vec::with_capacity(BREATHS);
        for _ in 0..BREATHS {
            // Uniform spreads with the given coefficient of variation (sqrt(3) sigma).
            let period = mean * (1.0 + cv * 3f64.sqrt() * rng.random_range(-1.0..1.0));
            let depth = 1.0 + cv * 3f64.sqrt() * rng.random_range(-1.0..1.0);
            breaths.push(Breath {
                start_s: start,
                period_s: period,
                depth,
            });
            start += period;
        }
        Self {
            amplitude_m: breathing.amplitude_mm * 1e-3,
            breaths,
            cycle_s: start,
        }
    }

    /// The largest outward excursion of any breath, before the profile (m).
    pub fn max_excursion(&self) -> f64 {
        self.breaths
            .iter()
            .map(|b| self.amplitude_m * (2.0 * b.depth - 1.0))
            .fold(0.0, f64::max)
    }

    /// The excursion at time `t` before the profile (m, along the outward normal; the
    /// mean over a breath is near zero) and its rate (m/s).
    pub fn excursion(&self, t: f64) -> (f64, f64) {
        if self.amplitude_m == 0.0 || self.breaths.is_empty() {
            return (0.0, 0.0);
        }
        let t = t.rem_euclid(self.cycle_s);
        let i = self
            .breaths
            .partition_point(|b| b.start_s <= t)
            .saturating_sub(1);
        let b = self.breaths[i];
        let tau = t - b.start_s;
        let ti = INHALE_FRACTION * b.period_s;
        let te = b.period_s - ti;
        let pi = std::f64::consts::PI;
        // Shape from 0 (end of expiration) to 1 (end of inspiration) and back.
        let (shape, rate) = if tau < ti {
            (
                0.5 * (1.0 - (pi * tau / ti).cos()),
                0.5 * pi / ti * (pi * tau / ti).sin(),
            )
        } else {
            let x = (tau - ti) / te;
            (
                0.5 * (1.0 + (pi * x).cos()),
                -0.5 * pi / te * (pi * x).sin(),
            )
        };
        // Every breath starts and ends at full expiration (-amplitude), so breaths of
        // different depths join without a step.
        let a = self.amplitude_m * b.depth;
        (2.0 * a * shape - self.amplitude_m, 2.0 * a * rate)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_largest_excursion_bounds_every_instant() {
        let m = motion(0.3);
        let top = m.max_excursion();
        let seen = (0..20_000)
            .map(|k| m.excursion(k as f64 * 0.01).0)
            .fold(f64::NEG_INFINITY, f64::max);
        assert!(seen <= top + 1e-12 && seen > 0.9 * top, "{seen} {top}");
    }

    fn motion(cv: f64) -> BreathingMotion {
        BreathingMotion::new(
            &Breathing {
                amplitude_mm: 3.0,
                period_s: 4.0,
                period_cv: cv,
            },
            7,
        )
    }

    #[test]
    fn the_sacrum_barely_moves_and_the_thorax_moves_most() {
        assert!(profile(0.0) <= 0.05);
        assert!(profile(0.6) > 0.99);
        let mut last = 0.0;
        for k in 0..=60 {
            let v = profile(k as f64 / 100.0);
            assert!(v >= last, "rises to the mid-thorax");
            last = v;
        }
    }

    #[test]
    fn breaths_are_irregular_continuous_and_bounded() {
        let m = motion(0.15);
        let dt = 0.002;
        let (mut last, mut peaks) = (m.excursion(0.0).0, Vec::new());
        let mut rising = false;
        for k in 1..30_000 {
            let t = k as f64 * dt;
            let (x, v) = m.excursion(t);
            assert!(x.abs() <= 3e-3 * (1.0 + 2.0 * 0.15 * 3f64.sqrt()) + 1e-12);
            assert!(
                (x - last).abs() <= v.abs().max(1e-3) * dt * 2.0 + 1e-6,
                "continuous at {t}"
            );
            if rising && x < last {
                peaks.push(t);
            }
            rising = x > last;
            last = x;
        }
        let gaps: Vec<f64> = peaks.windows(2).map(|w| w[1] - w[0]).collect();
        let (lo, hi) = gaps
            .iter()
            .fold((f64::INFINITY, 0.0f64), |(a, b), g| (a.min(*g), b.max(*g)));
        assert!(gaps.len() > 10 && hi - lo > 0.5, "periods vary: {lo}..{hi}");
        // Regular breathing has one period.
        let r = motion(0.0);
        assert!((r.excursion(1.0).0 - r.excursion(5.0).0).abs() < 1e-9);
    }
}
