use super::ramp_toward;

/// Constant climb speed `v_y` along the spine, ramped by the command acceleration, and
/// paused (ramped to zero) while the frames are late.
#[derive(Clone, Debug)]
pub struct Climb {
    speed: f64,
    accel: f64,
    v: f64,
}

impl Climb {
    /// Climb at `speed` (m/s), changing speed by at most `accel` (m/s^2).
    pub fn new(speed: f64, accel: f64) -> Self {
        Self {
            speed,
            accel,
            v: 0.0,
        }
    }

    /// One step of `dt` seconds; `hold` pauses the climb.
    pub fn step(&mut self, dt: f64, hold: bool) -> f64 {
        let target = if hold { 0.0 } else { self.speed };
        self.v = ramp_toward(self.v, target, self.accel * dt.max(0.0));
        self.v
    }

    /// Stop at once (after an abort).
    pub fn reset(&mut self) {
        self.v = 0.0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ramps_to_constant_speed_and_holds() {
        let mut c = Climb::new(0.004, 0.01);
        let dt = 1.0 / 30.0;
        let v: Vec<f64> = (0..30).map(|_| c.step(dt, false)).collect();
        assert!((v[0] - 0.01 * dt).abs() < 1e-12);
        assert!((v[29] - 0.004).abs() < 1e-12, "constant after the ramp");
        assert!(v.windows(2).all(|w| w[1] >= w[0]));
        let held: Vec<f64> = (0..30).map(|_| c.step(dt, true)).collect();
        assert_eq!(*held.last().unwrap(), 0.0);
        assert!(
            held.windows(2)
                .all(|w| (w[0] - w[1]).abs() <= 0.01 * dt + 1e-15),
            "never steps"
        );
    }
}
