use super::ramp_toward;
use crate::anatomy::SpineRegion;
use crate::config::{RegionGains, RegionSetting};

/// Region-specific force setpoint and pitch gain (the paper's section II-H).
///
/// The schedule moves only cranially (sacrum, lumbar, thoracic), as the scan does. It
/// switches to a region once that region has been the most probable, at or above
/// `min_probability`, on `min_frames` frames in a row (intervertebral-gap frames neither
/// count nor reset), and then ramps the setpoint and the gain toward the new region's
/// values at the configured rates: they never step.
#[derive(Clone, Debug)]
pub struct RegionSchedule {
    gains: RegionGains,
    active: SpineRegion,
    candidate: Option<(SpineRegion, u32)>,
    current: RegionSetting,
}

fn rank(r: SpineRegion) -> u8 {
    match r {
        SpineRegion::Sacrum => 0,
        SpineRegion::Lumbar => 1,
        SpineRegion::Thoracic => 2,
    }
}

impl RegionSchedule {
    /// Start in `start` with its settings.
    pub fn new(gains: RegionGains, start: SpineRegion) -> Self {
        Self {
            gains,
            active: start,
            candidate: None,
            current: gains.setting(start),
        }
    }

    /// The region whose settings are the target.
    pub fn active(&self) -> SpineRegion {
        self.active
    }

    /// The current (ramped) setting.
    pub fn current(&self) -> RegionSetting {
        self.current
    }

    /// One frame's evidence: the most probable region and its probability, or `None` for
    /// an intervertebral gap. Returns the new region when this frame switched it.
    pub fn observe(
        &mut self,
        region: Option<SpineRegion>,
        probability: f64,
    ) -> Option<SpineRegion> {
        let region = region?;
        let confident = probability >= self.gains.min_probability;
        if region == self.active || rank(region) < rank(self.active) || !confident {
            self.candidate = None;
            return None;
        }
        let count = match self.candidate {
            Some((r, n)) if r == region => n + 1,
            _ => 1,
        };
        if count >= self.gains.min_frames {
            self.active = region;
            self.candidate = None;
            Some(region)
        } else {
            self.candidate = Some((region, count));
            None
        }
    }

    /// Advance the ramps by `dt` seconds and return the current setting.
    pub fn step(&mut self, dt: f64) -> RegionSetting {
        let target = self.gains.setting(self.active);
        let dt = dt.max(0.0);
        self.current.force_n = ramp_toward(
            self.current.force_n,
            target.force_n,
            self.gains.force_ramp_n_per_s * dt,
        );
        self.current.pitch_gain = ramp_toward(
            self.current.pitch_gain,
            target.pitch_gain,
            self.gains.pitch_gain_ramp_per_s * dt,
        );
        self.current
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gains() -> RegionGains {
        RegionGains {
            sacrum: RegionSetting {
                force_n: 15.0,
                pitch_gain: 0.07,
            },
            lumbar: RegionSetting {
                force_n: 18.0,
                pitch_gain: 0.05,
            },
            thoracic: RegionSetting {
                force_n: 12.0,
                pitch_gain: 0.10,
            },
            min_frames: 3,
            ..RegionGains::default()
        }
    }

    #[test]
    fn flicker_does_not_switch() {
        let mut s = RegionSchedule::new(gains(), SpineRegion::Sacrum);
        for _ in 0..10 {
            assert_eq!(s.observe(Some(SpineRegion::Lumbar), 0.9), None);
            assert_eq!(s.observe(Some(SpineRegion::Sacrum), 0.9), None);
        }
        // Low-probability frames do not count either.
        for _ in 0..10 {
            s.observe(Some(SpineRegion::Lumbar), 0.4);
        }
        assert_eq!(s.active(), SpineRegion::Sacrum);
    }

    #[test]
    fn sustained_evidence_switches_and_gaps_do_not_reset() {
        let mut s = RegionSchedule::new(gains(), SpineRegion::Sacrum);
        assert_eq!(s.observe(Some(SpineRegion::Lumbar), 0.8), None);
        assert_eq!(s.observe(None, 0.0), None);
        assert_eq!(s.observe(Some(SpineRegion::Lumbar), 0.8), None);
        assert_eq!(
            s.observe(Some(SpineRegion::Lumbar), 0.8),
            Some(SpineRegion::Lumbar)
        );
        // Never back down the spine.
        for _ in 0..10 {
            s.observe(Some(SpineRegion::Sacrum), 1.0);
        }
        assert_eq!(s.active(), SpineRegion::Lumbar);
    }

    #[test]
    fn settings_ramp_never_step() {
        let g = gains();
        let mut s = RegionSchedule::new(g, SpineRegion::Lumbar);
        let dt = 1.0 / 30.0;
        for _ in 0..3 {
            s.observe(Some(SpineRegion::Thoracic), 0.9);
        }
        let mut prev = s.current();
        let mut steps = 0;
        while s.current() != g.thoracic {
            let c = s.step(dt);
            assert!((c.force_n - prev.force_n).abs() <= g.force_ramp_n_per_s * dt + 1e-12);
            assert!((c.pitch_gain - prev.pitch_gain).abs() <= g.pitch_gain_ramp_per_s * dt + 1e-12);
            prev = c;
            steps += 1;
            assert!(steps < 30 * 10, "reaches the target");
        }
        // 6 N at 2 N/s takes 3 s.
        assert!((steps as f64 * dt - 3.0).abs() < 0.1, "{steps}");
    }
}
