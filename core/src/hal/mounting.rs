//! Where a force/torque sensor (the FT300) sits relative to the TCP, and the change of frame between what the
//! sensor reads and what the core wants.
//!
//! The sensor reads the load the environment puts on the tool, at the sensor's origin
//! in the sensor's axes. The core wants the load the tool puts on the patient, at the
//! TCP in TCP axes ([`super::WrenchSample`]): the opposite load, moved.

use super::Wrench;
use nalgebra::{Isometry3, Vector3};

/// The sensor's pose: `sensor_from_tcp` (the TCP in the sensor frame).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Mounting {
    /// The TCP's pose in the sensor frame.
    pub sensor_from_tcp: Isometry3<f64>,
}

impl Mounting {
    /// The sensor on the flange axis, `offset_m` behind the TCP, axes aligned.
    pub fn on_axis(offset_m: f64) -> Self {
        Self {
            sensor_from_tcp: Isometry3::translation(0.0, 0.0, offset_m),
        }
    }

    /// A sensor reading (environment on tool, sensor frame) as the core's wrench (tool
    /// on patient, at the TCP, TCP frame).
    pub fn tcp_wrench(&self, reading: &[f64; 6]) -> Wrench {
        let r = self.sensor_from_tcp.rotation;
        let p = self.sensor_from_tcp.translation.vector;
        let f_s = Vector3::new(reading[0], reading[1], reading[2]);
        let m_s = Vector3::new(reading[3], reading[4], reading[5]);
        let f_env = r.inverse() * f_s;
        let m_env = r.inverse() * (m_s - p.cross(&f_s));
        Wrench {
            force: -f_env,
            torque: -m_env,
        }
    }

    /// The reading a sensor would give for the core's wrench (the emulator's side).
    pub fn reading(&self, w: &Wrench) -> [f64; 6] {
        let r = self.sensor_from_tcp.rotation;
        let p = self.sensor_from_tcp.translation.vector;
        let f_s = r * -w.force;
        let m_s = r * -w.torque + p.cross(&f_s);
        [f_s.x, f_s.y, f_s.z, m_s.x, m_s.y, m_s.z]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion};

    #[test]
    fn pressing_reads_as_a_push_on_the_sensor_and_converts_back() {
        let m = Mounting::on_axis(0.28);
        // The probe presses 15 N into the back, along its axis.
        let w = Wrench {
            force: Vector3::new(0.0, 0.0, 15.0),
            torque: Vector3::zeros(),
        };
        let r = m.reading(&w);
        assert!(
            (r[2] + 15.0).abs() < 1e-12,
            "the back pushes the tool back: {r:?}"
        );
        // A sideways force at the tip becomes a moment at the sensor.
        let side = Wrench {
            force: Vector3::new(2.0, 0.0, 0.0),
            torque: Vector3::zeros(),
        };
        let r = m.reading(&side);
        assert!((r[4] + 2.0 * 0.28).abs() < 1e-12, "{r:?}");
        // Any mounting: the round trip is exact.
        let turned = Mounting {
            sensor_from_tcp: Isometry3::from_parts(
                Translation3::new(0.01, -0.02, 0.3),
                UnitQuaternion::from_euler_angles(0.1, -0.2, 1.3),
            ),
        };
        let w = Wrench {
            force: Vector3::new(1.0, -2.0, 14.0),
            torque: Vector3::new(0.1, 0.3, -0.05),
        };
        let back = turned.tcp_wrench(&turned.reading(&w));
        assert!((back.force - w.force).norm() < 1e-12 && (back.torque - w.torque).norm() < 1e-12);
    }
}
