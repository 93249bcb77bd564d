//! URScript `speedl(xd, a, t)` semantics: the TCP twist ramps toward the target with the
//! given accelerations and ramps down to rest when the command is not renewed in time.

use spinetwin_core::hal::{SpeedCommand, Twist};

/// The state of the Cartesian speed interface.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SpeedlState {
    target: Twist,
    current: Twist,
    linear_accel: f64,
    angular_accel: f64,
    valid_until: f64,
}

fn ramp_vector(
    current: &mut nalgebra::Vector3<f64>,
    target: &nalgebra::Vector3<f64>,
    max_step: f64,
) {
    let d = target - *current;
    let n = d.norm();
    if n <= max_step || n == 0.0 {
        *current = *target;
    } else {
        *current += d * (max_step / n);
    }
}

impl SpeedlState {
    /// A new command at time `t`.
    pub fn command(&mut self, cmd: &SpeedCommand, t: f64) {
        if !cmd.twist_tcp.is_finite() {
            self.stop(cmd.linear_accel.abs().max(0.1), t);
            return;
        }
        self.target = cmd.twist_tcp;
        self.linear_accel = cmd.linear_accel.abs();
        self.angular_accel = cmd.angular_accel.abs();
        self.valid_until = t + cmd.hold.max(0.0);
    }

    /// Ramp to rest with `decel` (m/s^2; angular at the same number in rad/s^2).
    pub fn stop(&mut self, decel: f64, t: f64) {
        self.target = Twist::zero();
        self.linear_accel = decel.abs();
        self.angular_accel = decel.abs().max(self.angular_accel);
        self.valid_until = t;
    }

    /// The twist to follow during the step starting at `t` of length `dt`.
    pub fn advance(&mut self, t: f64, dt: f64) -> Twist {
        let target = if t <= self.valid_until {
            self.target
        } else {
            Twist::zero()
        };
        ramp_vector(
            &mut self.current.linear,
            &target.linear,
            self.linear_accel * dt,
        );
        ramp_vector(
            &mut self.current.angular,
            &target.angular,
            self.angular_accel * dt,
        );
        self.current
    }

    /// The twist being followed now.
    pub fn current(&self) -> Twist {
        self.current
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    fn cmd(vy: f64, hold: f64) -> SpeedCommand {
        SpeedCommand {
            twist_tcp: Twist {
                linear: Vector3::new(0.0, vy, 0.0),
                angular: Vector3::zeros(),
            },
            linear_accel: 0.05,
            angular_accel: 0.5,
            hold,
        }
    }

    #[test]
    fn ramps_with_a_and_stops_when_not_renewed() {
        let mut s = SpeedlState::default();
        s.command(&cmd(0.01, 0.1), 0.0);
        let dt = 0.002;
        let v: Vec<f64> = (0..50)
            .map(|i| s.advance(i as f64 * dt, dt).linear.y)
            .collect();
        assert!((v[0] - 0.05 * dt).abs() < 1e-12, "ramps at a");
        assert!((v[49] - 0.005).abs() < 1e-9, "half-way after 0.1 s");
        // The command expires at 0.1 s: the twist ramps back down and reaches rest.
        let mut last = s.advance(0.1, dt).linear.y;
        for i in 51..200 {
            let now = s.advance(i as f64 * dt, dt).linear.y;
            assert!(now <= last + 1e-15);
            last = now;
        }
        assert_eq!(last, 0.0);
    }

    #[test]
    fn stop_and_non_finite_commands_bring_it_to_rest() {
        let mut s = SpeedlState::default();
        s.command(&cmd(0.01, 10.0), 0.0);
        for i in 0..500 {
            s.advance(i as f64 * 0.002, 0.002);
        }
        assert!((s.current().linear.y - 0.01).abs() < 1e-12);
        s.stop(0.2, 1.0);
        for i in 0..30 {
            s.advance(1.0 + i as f64 * 0.002, 0.002);
        }
        assert_eq!(
            s.current().linear.y,
            0.0,
            "0.01 m/s at 0.2 m/s^2 stops in 50 ms"
        );
        let mut bad = cmd(f64::NAN, 10.0);
        bad.linear_accel = 0.05;
        s.command(&cmd(0.01, 10.0), 2.0);
        s.advance(2.0, 0.002);
        s.command(&bad, 2.002);
        let after = s.advance(2.004, 0.002);
        assert!(after.is_finite() && after.linear.y < 0.0001 + 1e-12);
    }
}
