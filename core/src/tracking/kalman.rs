use crate::config::KalmanGains;

/// What one frame did to the filter.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct KalmanStep {
    /// The estimate after the frame (px).
    pub estimate_px: f64,
    /// Its variance (px^2).
    pub variance_px2: f64,
    /// Whether the detection was used (confidence above the threshold, finite).
    pub accepted: bool,
}

/// The paper's 1-D Kalman filter (eq. 1) on the spinous process's image column.
///
/// Each frame predicts (random walk, variance + Q; optionally shifted by the probe's own
/// lateral motion) and, only when the detection's confidence is above the threshold,
/// updates with measurement variance R. Frames in an intervertebral gap therefore only
/// predict, which bridges the gap with a continuous path.
#[derive(Clone, Debug)]
pub struct Kalman1d {
    gains: KalmanGains,
    x: f64,
    p: f64,
    gated_run: u32,
}

/// After this many confident detections in a row fall outside the gate, the filter
/// re-acquires on the newest one instead of rejecting the target forever.
pub const GATE_REACQUIRE_FRAMES: u32 = 10;

impl Kalman1d {
    /// Start at `initial_px` (the image centre, where the operator placed the probe)
    /// with variance R.
    pub fn new(gains: KalmanGains, initial_px: f64) -> Self {
        Self {
            gains,
            x: initial_px,
            p: gains.r,
            gated_run: 0,
        }
    }

    /// The gains in use.
    pub fn gains(&self) -> &KalmanGains {
        &self.gains
    }

    /// Current estimate (px).
    pub fn estimate(&self) -> f64 {
        self.x
    }

    /// Current variance (px^2).
    pub fn variance(&self) -> f64 {
        self.p
    }

    fn within_gate(&self, z: f64) -> bool {
        let g = self.gains.gate_sigma;
        g <= 0.0 || (z - self.x).abs() <= g * (self.p + self.gains.r).sqrt()
    }

    /// One frame: `shift_px` is the expected image motion of a fixed target since the last
    /// frame (ignored unless motion compensation is on); `measurement` is the detected
    /// column and its confidence, if the localizer gave one.
    pub fn step(&mut self, shift_px: f64, measurement: Option<(f64, f64)>) -> KalmanStep {
        if self.gains.motion_compensation && shift_px.is_finite() {
            self.x += shift_px;
        }
        self.p += self.gains.q;
        let accepted = match measurement {
            Some((z, confidence)) if z.is_finite() && confidence > self.gains.threshold => {
                if self.within_gate(z) {
                    self.gated_run = 0;
                    let k = self.p / (self.p + self.gains.r);
                    self.x += k * (z - self.x);
                    self.p *= 1.0 - k;
                    true
                } else {
                    self.gated_run += 1;
                    if self.gated_run >= GATE_REACQUIRE_FRAMES {
                        self.gated_run = 0;
                        self.x = z;
                        self.p = self.gains.r;
                    }
                    false
                }
            }
            _ => false,
        };
        KalmanStep {
            estimate_px: self.x,
            variance_px2: self.p,
            accepted,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn filter() -> Kalman1d {
        Kalman1d::new(KalmanGains::paper(), 320.0)
    }

    #[test]
    fn converges_to_a_steady_target() {
        let mut f = filter();
        for _ in 0..300 {
            f.step(0.0, Some((360.0, 0.9)));
        }
        assert!((f.estimate() - 360.0).abs() < 1.0, "{}", f.estimate());
        // Steady-state variance of a random walk: P+ = (sqrt(Q^2 + 4QR) - Q) / 2.
        let q: f64 = 0.5;
        let r = 500.0;
        let p_post = ((q * q + 4.0 * q * r).sqrt() - q) / 2.0;
        assert!(
            (f.variance() - p_post).abs() < 0.1,
            "{} vs {p_post}",
            f.variance()
        );
    }

    #[test]
    fn bridges_a_gap_by_prediction() {
        let mut f = filter();
        for _ in 0..200 {
            f.step(0.0, Some((300.0, 0.9)));
        }
        let before = f.estimate();
        let var_before = f.variance();
        for _ in 0..20 {
            let s = f.step(0.0, Some((50.0, 0.2)));
            assert!(!s.accepted);
        }
        assert_eq!(f.estimate(), before, "the estimate holds across the gap");
        assert!(
            (f.variance() - (var_before + 20.0 * 0.5)).abs() < 1e-9,
            "variance grows by Q per frame"
        );
        f.step(0.0, None);
        assert_eq!(f.estimate(), before);
    }

    #[test]
    fn rejects_low_confidence_outliers_and_non_finite() {
        let mut f = filter();
        for _ in 0..100 {
            f.step(0.0, Some((320.0, 0.9)));
        }
        assert!(
            !f.step(0.0, Some((600.0, 0.5))).accepted,
            "at the threshold is rejected"
        );
        assert!(!f.step(0.0, Some((f64::NAN, 0.9))).accepted);
        assert!((f.estimate() - 320.0).abs() < 1e-9);
        // A confident outlier moves the estimate only by K * 280 px, a few px.
        let s = f.step(0.0, Some((600.0, 0.9)));
        assert!(
            s.accepted && s.estimate_px - 320.0 < 15.0,
            "{}",
            s.estimate_px
        );
    }

    #[test]
    fn gating_rejects_far_outliers_only_when_enabled() {
        let gated = KalmanGains {
            gate_sigma: 3.0,
            ..KalmanGains::paper()
        };
        let mut f = Kalman1d::new(gated, 320.0);
        for _ in 0..100 {
            f.step(0.0, Some((320.0, 0.9)));
        }
        // sqrt(P + R) is about 23 px: 600 px is far outside 3 sigma, 340 px inside.
        assert!(!f.step(0.0, Some((600.0, 0.9))).accepted);
        assert!(f.step(0.0, Some((340.0, 0.9))).accepted);
        // A target that really moved is re-acquired after a run of gated detections.
        for i in 0..GATE_REACQUIRE_FRAMES {
            let s = f.step(0.0, Some((500.0, 0.9)));
            assert_eq!(s.estimate_px == 500.0, i + 1 == GATE_REACQUIRE_FRAMES);
        }
        let mut open = Kalman1d::new(KalmanGains::paper(), 320.0);
        assert!(
            open.step(0.0, Some((600.0, 0.9))).accepted,
            "the paper's filter has no gate"
        );
    }

    #[test]
    fn motion_compensation_shifts_the_prediction_only_when_enabled() {
        let mut off = filter();
        off.step(5.0, None);
        assert_eq!(off.estimate(), 320.0);
        let mut on = Kalman1d::new(
            KalmanGains {
                motion_compensation: true,
                ..KalmanGains::paper()
            },
            320.0,
        );
        on.step(5.0, None);
        assert_eq!(on.estimate(), 325.0);
    }
}
