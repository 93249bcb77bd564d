//! The one check at the command boundary: [`LimitedArm`] wraps any [`Arm`] and is an
//! `Arm` itself, so every backend's arm is driven through the same limits (the control
//! loop wraps the arm it is given; nothing else checks commands).

use super::{Arm, ArmState, DeviceError, DeviceKind, SpeedCommand};
use nalgebra::{Isometry3, Vector3};

/// The bounds a speed command must keep, in SI units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArmLimits {
    /// Largest TCP linear speed (m/s), the norm of the commanded linear velocity.
    pub max_linear_m_s: f64,
    /// Largest TCP angular speed (rad/s).
    pub max_angular_rad_s: f64,
    /// Largest commanded linear acceleration (m/s^2).
    pub max_linear_accel: f64,
    /// Largest commanded angular acceleration (rad/s^2).
    pub max_angular_accel: f64,
    /// Longest a command may stay valid (s): a stalled loop stops the arm this soon.
    pub max_hold_s: f64,
    /// The box the TCP must stay in, in the frame of its first reported pose (the scan's
    /// init frame); no motion is commanded once the TCP is outside it.
    pub workspace: Option<WorkspaceBox>,
}

/// An axis-aligned box (m) in the init frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WorkspaceBox {
    /// x range (m).
    pub x: [f64; 2],
    /// y range (m).
    pub y: [f64; 2],
    /// z range (m).
    pub z: [f64; 2],
}

impl WorkspaceBox {
    /// Whether `p` (m, init frame) is inside.
    pub fn contains(&self, p: &Vector3<f64>) -> bool {
        let inside = |v: f64, r: [f64; 2]| v >= r[0] && v <= r[1];
        inside(p.x, self.x) && inside(p.y, self.y) && inside(p.z, self.z)
    }
}

/// Deceleration used when a refused command stops the arm (m/s^2).
pub const REFUSAL_STOP_DECEL: f64 = 1.0;

/// An arm behind [`ArmLimits`]: a command that is not finite or breaks a bound is
/// refused, the arm is stopped, and the refusal latches: every later motion command is
/// refused too (stops always pass) until a new `LimitedArm` is made. States pass
/// through unchanged.
#[derive(Debug)]
pub struct LimitedArm<A: Arm> {
    inner: A,
    limits: ArmLimits,
    latched: Option<String>,
    init_from_base: Option<Isometry3<f64>>,
    position_init: Option<Vector3<f64>>,
}

impl<A: Arm> LimitedArm<A> {
    /// `inner` behind `limits`.
    pub fn new(inner: A, limits: ArmLimits) -> Self {
        Self {
            inner,
            limits,
            latched: None,
            init_from_base: None,
            position_init: None,
        }
    }

    /// The wrapped arm, to change it (a test's dummy).
    pub fn inner_mut(&mut self) -> &mut A {
        &mut self.inner
    }

    /// Why motion is refused, once a command was.
    pub fn latched(&self) -> Option<&str> {
        self.latched.as_deref()
    }

    /// The wrapped arm.
    pub fn into_inner(self) -> A {
        self.inner
    }

    /// What is wrong with `c`, if anything.
    fn violation(&self, c: &SpeedCommand) -> Option<String> {
        let l = &self.limits;
        if !(c.twist_tcp.is_finite()
            && c.linear_accel.is_finite()
            && c.angular_accel.is_finite()
            && c.hold.is_finite())
        {
            return Some("non-finite speed command".into());
        }
        let v = c.twist_tcp.linear.norm();
        if v > l.max_linear_m_s {
            return Some(format!(
                "linear speed {:.1} mm/s above the limit {:.1} mm/s",
                v * 1e3,
                l.max_linear_m_s * 1e3
            ));
        }
        let w = c.twist_tcp.angular.norm();
        if w > l.max_angular_rad_s {
            return Some(format!(
                "angular speed {:.1} deg/s above the limit {:.1} deg/s",
                w.to_degrees(),
                l.max_angular_rad_s.to_degrees()
            ));
        }
        if !(c.linear_accel > 0.0 && c.linear_accel <= l.max_linear_accel) {
            return Some(format!(
                "linear acceleration {:.0} mm/s^2 outside (0, {:.0}]",
                c.linear_accel * 1e3,
                l.max_linear_accel * 1e3
            ));
        }
        if !(c.angular_accel > 0.0 && c.angular_accel <= l.max_angular_accel) {
            return Some(format!(
                "angular acceleration {:.0} deg/s^2 outside (0, {:.0}]",
                c.angular_accel.to_degrees(),
                l.max_angular_accel.to_degrees()
            ));
        }
        if let (Some(w), Some(p)) = (&l.workspace, &self.position_init)
            && !w.contains(p)
        {
            return Some(format!(
                "the TCP is outside the workspace box at ({:.1}, {:.1}, {:.1}) mm",
                p.x * 1e3,
                p.y * 1e3,
                p.z * 1e3
            ));
        }
        if !(c.hold > 0.0 && c.hold <= l.max_hold_s) {
            return Some(format!(
                "hold {:.3} s outside (0, {:.3}] s",
                c.hold, l.max_hold_s
            ));
        }
        None
    }
}

impl<A: Arm> Arm for LimitedArm<A> {
    fn state(&mut self) -> Result<ArmState, DeviceError> {
        let s = self.inner.state()?;
        let init_from_base = *self
            .init_from_base
            .get_or_insert_with(|| s.base_from_tcp.inverse());
        self.position_init = Some((init_from_base * s.base_from_tcp).translation.vector);
        Ok(s)
    }

    fn speed_tcp(&mut self, c: &SpeedCommand) -> Result<(), DeviceError> {
        if let Some(why) = &self.latched {
            let detail = format!("motion refused after an earlier refusal ({why})");
            self.inner.stop(REFUSAL_STOP_DECEL)?;
            return Err(DeviceError::Rejected {
                device: DeviceKind::Arm,
                detail,
            });
        }
        if let Some(why) = self.violation(c) {
            self.latched = Some(why.clone());
            self.inner.stop(REFUSAL_STOP_DECEL)?;
            return Err(DeviceError::Rejected {
                device: DeviceKind::Arm,
                detail: why,
            });
        }
        self.inner.speed_tcp(c)
    }

    fn stop(&mut self, decel: f64) -> Result<(), DeviceError> {
        let decel = if decel.is_finite() && decel > 0.0 {
            decel
        } else {
            REFUSAL_STOP_DECEL
        };
        self.inner.stop(decel)
    }

    fn stopped_state(&mut self) -> Option<ArmState> {
        self.inner.stopped_state()
    }
}

impl<A: Arm + ?Sized> Arm for &mut A {
    fn state(&mut self) -> Result<ArmState, DeviceError> {
        (**self).state()
    }
    fn speed_tcp(&mut self, c: &SpeedCommand) -> Result<(), DeviceError> {
        (**self).speed_tcp(c)
    }
    fn stop(&mut self, decel: f64) -> Result<(), DeviceError> {
        (**self).stop(decel)
    }
    fn stopped_state(&mut self) -> Option<ArmState> {
        (**self).stopped_state()
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::super::{DummyArm, Twist};
    use super::*;
    use nalgebra::Vector3;

    fn limits() -> ArmLimits {
        ArmLimits {
            max_linear_m_s: 0.05,
            max_angular_rad_s: 0.5,
            max_linear_accel: 0.5,
            max_angular_accel: 3.0,
            max_hold_s: 0.5,
            workspace: Some(WorkspaceBox {
                x: [-0.1, 0.1],
                y: [-0.1, 0.1],
                z: [-0.1, 0.1],
            }),
        }
    }

    fn command(vx: f64) -> SpeedCommand {
        SpeedCommand {
            twist_tcp: Twist {
                linear: Vector3::new(vx, 0.0, 0.0),
                angular: Vector3::zeros(),
            },
            linear_accel: 0.05,
            angular_accel: 0.5,
            hold: 0.1,
        }
    }

    #[test]
    fn a_command_within_the_limits_passes_unchanged() {
        let mut a = LimitedArm::new(DummyArm::default(), limits());
        a.speed_tcp(&command(0.01)).unwrap();
        assert_eq!(a.into_inner().commands, vec![command(0.01)]);
    }

    #[test]
    fn each_bound_refuses_stops_the_arm_and_latches() {
        let bad: Vec<(&str, SpeedCommand)> = vec![
            ("non-finite", command(f64::NAN)),
            ("linear speed", command(0.06)),
            ("angular speed", {
                let mut c = command(0.0);
                c.twist_tcp.angular.z = 0.6;
                c
            }),
            (
                "linear acceleration",
                SpeedCommand {
                    linear_accel: 0.6,
                    ..command(0.0)
                },
            ),
            (
                "angular acceleration",
                SpeedCommand {
                    angular_accel: 0.0,
                    ..command(0.0)
                },
            ),
            (
                "hold",
                SpeedCommand {
                    hold: 0.6,
                    ..command(0.0)
                },
            ),
            (
                "non-finite",
                SpeedCommand {
                    hold: f64::INFINITY,
                    ..command(0.0)
                },
            ),
        ];
        for (what, c) in bad {
            let mut a = LimitedArm::new(DummyArm::default(), limits());
            let e = a.speed_tcp(&c).unwrap_err();
            assert!(matches!(e, DeviceError::Rejected { .. }), "{what}: {e}");
            assert!(e.to_string().contains(what), "{what}: {e}");
            // The refusal latched: a good command is refused too, and the arm was
            // stopped each time, never moved.
            let e = a.speed_tcp(&command(0.01)).unwrap_err();
            assert!(e.to_string().contains("earlier refusal"), "{e}");
            let inner = a.into_inner();
            assert!(inner.commands.is_empty(), "{what}");
            assert_eq!(inner.stops, vec![REFUSAL_STOP_DECEL; 2], "{what}");
        }
    }

    #[test]
    fn once_the_tcp_leaves_the_workspace_box_no_motion_is_commanded() {
        let mut a = LimitedArm::new(DummyArm::default(), limits());
        a.state().unwrap();
        a.speed_tcp(&command(0.01)).unwrap();
        // 150 mm along x from where it started: outside the +-100 mm box.
        a.inner_mut().pose = nalgebra::Isometry3::translation(0.15, 0.0, 0.0);
        a.state().unwrap();
        let e = a.speed_tcp(&command(0.01)).unwrap_err();
        assert!(
            e.to_string()
                .contains("outside the workspace box at (150.0, 0.0, 0.0) mm"),
            "{e}"
        );
        assert_eq!(a.into_inner().commands.len(), 1);
    }

    #[test]
    fn stops_always_pass_with_a_sane_deceleration() {
        let mut a = LimitedArm::new(DummyArm::default(), limits());
        a.speed_tcp(&command(1.0)).unwrap_err();
        a.stop(0.2).unwrap();
        a.stop(f64::NAN).unwrap();
        a.stop(-1.0).unwrap();
        let inner = a.into_inner();
        assert_eq!(inner.stops, vec![REFUSAL_STOP_DECEL, 0.2, 1.0, 1.0]);
    }
}
