use super::clip;
use crate::config::{MomentGains, YawGains};

/// A rotation rate driven by a contact moment, `r = -K clip(m)`, clipped.
///
/// About TCP x it is the paper's pitch law `r_x = -K_pitch m_x`, which tilts the probe
/// until its upper and lower edges press alike. About TCP y (the along-spine axis) it
/// balances the left and right edges so both stay in contact.
#[derive(Clone, Copy, Debug)]
pub struct MomentRotation {
    gains: MomentGains,
}

impl MomentRotation {
    /// The law with the given gains.
    pub fn new(gains: MomentGains) -> Self {
        Self { gains }
    }

    /// The moments about the law's reference point, `moment_arm_mm` in front of the probe
    /// face along the probe axis (inside the tissue), from a wrench at the TCP (TCP frame).
    pub fn moment_at_reference(&self, wrench: &crate::hal::Wrench) -> nalgebra::Vector3<f64> {
        // m_P = m_TCP + (TCP - P) x f with P = (0, 0, d).
        let arm = nalgebra::Vector3::new(0.0, 0.0, -self.gains.moment_arm_mm * 1e-3);
        wrench.torque + arm.cross(&wrench.force)
    }

    /// Rotation rate (rad/s) from the moment (N m) with the configured gain.
    pub fn step(&self, moment_nm: f64) -> f64 {
        self.step_with_gain(moment_nm, self.gains.gain)
    }

    /// Rotation rate (rad/s) with an explicit gain (the region schedule's pitch gain).
    pub fn step_with_gain(&self, moment_nm: f64, gain: f64) -> f64 {
        if !self.gains.enabled {
            return 0.0;
        }
        let m = clip(moment_nm, self.gains.moment_clip_nm);
        clip(-gain * m, self.gains.max_deg_s.to_radians())
    }
}

/// Rotation about the probe axis that keeps the image plane perpendicular to the local
/// spinous-process path: `r_z = -K psi`, with `psi` the path's heading relative to the
/// probe's +y axis (positive toward +x). Not in the paper; off by default.
#[derive(Clone, Copy, Debug)]
pub struct YawAlign {
    gains: YawGains,
}

impl YawAlign {
    /// The law with the given gains.
    pub fn new(gains: YawGains) -> Self {
        Self { gains }
    }

    /// Rotation rate about TCP z (rad/s) from the heading error (rad), if known.
    pub fn step(&self, heading_error: Option<f64>) -> f64 {
        match heading_error {
            Some(psi) if self.gains.enabled => {
                clip(-self.gains.gain * psi, self.gains.max_deg_s.to_radians())
            }
            _ => 0.0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pitch_law_sign_gain_and_clips() {
        let law = MomentRotation::new(MomentGains::default());
        // Upper edge (+y) pressing harder gives m_x > 0 (tool-on-patient convention);
        // a negative rotation about x lifts it.
        assert!((law.step(0.5) + 0.07 * 0.5).abs() < 1e-12);
        assert_eq!(law.step(0.0), 0.0);
        // Moment clip at 0.8 N m: 2 N m acts like 0.8.
        assert!((law.step(2.0) + 0.07 * 0.8).abs() < 1e-12);
        // Rate clip at 5 deg/s with a large gain.
        assert!((law.step_with_gain(0.8, 10.0) + 5f64.to_radians()).abs() < 1e-12);
        assert_eq!(law.step(f64::NAN), 0.0);
    }

    #[test]
    fn moments_move_to_the_reference_point() {
        let law = MomentRotation::new(MomentGains {
            moment_arm_mm: 300.0,
            ..MomentGains::default()
        });
        let w = crate::hal::Wrench {
            force: nalgebra::Vector3::new(1.0, 2.0, 15.0),
            torque: nalgebra::Vector3::new(0.1, 0.2, 0.0),
        };
        let m = law.moment_at_reference(&w);
        // m_ref = m + (0, 0, -d) x f = (m_x + d f_y, m_y - d f_x, m_z).
        assert!(
            (m.x - (0.1 + 0.3 * 2.0)).abs() < 1e-12
                && (m.y - (0.2 - 0.3 * 1.0)).abs() < 1e-12
                && m.z == 0.0
        );
    }

    #[test]
    fn disabled_laws_do_nothing() {
        let off = MomentRotation::new(MomentGains {
            enabled: false,
            ..MomentGains::default()
        });
        assert_eq!(off.step(0.5), 0.0);
        let yaw = YawAlign::new(YawGains::default());
        assert_eq!(yaw.step(Some(0.2)), 0.0, "yaw alignment is off by default");
    }

    #[test]
    fn yaw_turns_toward_the_path() {
        let yaw = YawAlign::new(YawGains {
            enabled: true,
            ..YawGains::default()
        });
        // Path heading toward +x: rotate negatively about z, which turns +y toward +x.
        assert!(yaw.step(Some(0.1)) < 0.0);
        assert!(yaw.step(Some(-0.1)) > 0.0);
        assert_eq!(yaw.step(None), 0.0);
        assert!((yaw.step(Some(10.0)).abs() - 3f64.to_radians()).abs() < 1e-12);
    }
}
