use super::clip;
use crate::config::LateralGains;
use crate::probe::ProbeGeometry;

/// The paper's lateral image servo (eq. 2):
/// `v_x(t) = alpha * (-K dx) + (1 - alpha) * v_x(t-1)`, with `dx` the spinous process's
/// offset from the image centre in metres and `K` switched by the offset in pixels.
#[derive(Clone, Debug)]
pub struct LateralServo {
    gains: LateralGains,
    geometry: ProbeGeometry,
    v_prev: f64,
}

impl LateralServo {
    /// A servo at rest.
    pub fn new(gains: LateralGains, geometry: ProbeGeometry) -> Self {
        Self {
            gains,
            geometry,
            v_prev: 0.0,
        }
    }

    /// One control step from the estimated spinous-process column (px): `v_x` (m/s).
    pub fn step(&mut self, u_px: f64) -> f64 {
        let dx_px = self.geometry.offset_px(u_px);
        if !dx_px.is_finite() {
            return self.v_prev;
        }
        let k = if dx_px.abs() < self.gains.switch_px {
            self.gains.gain_near
        } else {
            self.gains.gain_far
        };
        let raw = -k * self.geometry.offset_m(u_px);
        let a = self.gains.alpha;
        self.v_prev = clip(
            a * raw + (1.0 - a) * self.v_prev,
            self.gains.v_max_mm_s * 1e-3,
        );
        self.v_prev
    }

    /// Forget the previous output (after a stop).
    pub fn reset(&mut self) {
        self.v_prev = 0.0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn servo(alpha: f64) -> LateralServo {
        LateralServo::new(
            LateralGains {
                alpha,
                ..LateralGains::paper()
            },
            ProbeGeometry::default(),
        )
    }

    #[test]
    fn centred_gives_no_motion() {
        let mut s = servo(0.5);
        assert_eq!(s.step(320.0), 0.0);
    }

    #[test]
    fn near_and_far_gains_and_sign() {
        let mut s = servo(1.0);
        // 80 px right of centre = 10 mm: near gain 0.2 -> -2 mm/s.
        assert!((s.step(400.0) + 0.002).abs() < 1e-12);
        // 160 px left = -20 mm: far gain 0.5 -> +10 mm/s (at the clip).
        assert!((s.step(160.0) - 0.010).abs() < 1e-12);
        // 200 px right = 25 mm: 0.5 * 25 mm/s = 12.5, clipped to 10.
        assert!((s.step(520.0) + 0.010).abs() < 1e-12);
    }

    #[test]
    fn step_response_is_exponentially_smoothed() {
        let mut s = servo(0.5);
        let target = -0.2 * 0.010; // 80 px = 10 mm at the near gain
        let v: Vec<f64> = (0..6).map(|_| s.step(400.0)).collect();
        assert!((v[0] - 0.5 * target).abs() < 1e-12);
        assert!((v[1] - 0.75 * target).abs() < 1e-12);
        assert!(
            v.windows(2).all(|w| w[1].abs() > w[0].abs()),
            "monotone approach: {v:?}"
        );
        assert!((v[5] - target).abs() < 0.02 * target.abs());
    }

    #[test]
    fn non_finite_input_keeps_previous_output() {
        let mut s = servo(1.0);
        let v = s.step(400.0);
        assert_eq!(s.step(f64::NAN), v);
        s.reset();
        assert_eq!(s.step(f64::INFINITY), 0.0);
    }
}
