//! Checking the force sensor's mounting before first contact. A wrong `sensor_yaw_deg`
//! swaps or negates the moments the pitch and balance laws steer by, and they then tilt
//! the probe the wrong way, loading one edge harder and harder. The operator pushes the
//! probe tip by hand toward the probe's +x, then its +y; each push must read, after the
//! rig file's change of frame, as the tool's load pointing back at the hand (the core's
//! convention: the load the tool applies). A disagreement refuses the scan and says by
//! how much the sensor seems turned.

use crate::clock::WallClock;
use spinetwin_core::hal::{DeviceError, ForceTorqueSensor, WrenchSample};
use std::time::Duration;

/// The push that counts (N, in the TCP's xy plane).
pub const PUSH_N: f64 = 4.0;
/// A push is read over this many samples once it is strong enough.
const PUSH_SAMPLES: usize = 10;
/// Below this the hand has let go (N).
const RELEASED_N: f64 = 1.0;
/// The largest disagreement accepted (deg).
pub const TOLERANCE_DEG: f64 = 30.0;

/// Which way the operator is asked to push the probe tip.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PushAxis {
    /// Toward the probe's +x: the image's right-hand side (column 639).
    X,
    /// Toward the probe's +y: along the spine, toward the head.
    Y,
}

impl PushAxis {
    /// The direction the tool's load must point, in the TCP's xy plane (deg): back at
    /// the hand.
    pub fn expected_deg(self) -> f64 {
        match self {
            Self::X => 180.0,
            Self::Y => -90.0,
        }
    }

    /// What the operator is asked.
    pub fn instruction(self) -> &'static str {
        match self {
            Self::X => {
                "push the probe tip sideways toward the probe's +x (the image's right-hand side), firmly (about 1 kg), and hold until told"
            }
            Self::Y => {
                "push the probe tip toward the probe's +y (along the spine, toward the head), firmly (about 1 kg), and hold until told"
            }
        }
    }
}

/// One push as read.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PushReading {
    /// The push asked for.
    pub axis: PushAxis,
    /// The direction of the tool's load read (deg, TCP xy plane); `None`: no push felt.
    pub measured_deg: Option<f64>,
    /// Its strength (N).
    pub force_n: f64,
    /// Measured minus expected, wrapped to (-180, 180] (deg).
    pub error_deg: Option<f64>,
}

/// The verdict on the rig file's mounting.
#[derive(Clone, Debug, PartialEq)]
pub struct MountingVerdict {
    /// Each push.
    pub pushes: Vec<PushReading>,
    /// Whether every push read within [`TOLERANCE_DEG`].
    pub ok: bool,
    /// What it says, in words.
    pub detail: String,
}

fn wrap_deg(a: f64) -> f64 {
    let w = (a + 180.0).rem_euclid(360.0) - 180.0;
    if w <= -180.0 { w + 360.0 } else { w }
}

fn xy(w: &WrenchSample) -> (f64, f64) {
    (w.wrench_tcp.force.x, w.wrench_tcp.force.y)
}

/// Ask for each push through `ask` and read it from `ft` (zeroed out of contact; the
/// arm is held meanwhile by `hold`), waiting at most `timeout` for each.
pub fn verify_mounting(
    ft: &mut dyn ForceTorqueSensor,
    clock: WallClock,
    timeout: Duration,
    ask: &mut dyn FnMut(PushAxis),
    hold: &mut dyn FnMut() -> Result<(), DeviceError>,
) -> Result<MountingVerdict, DeviceError> {
    let mut pushes = Vec::new();
    let mut samples = Vec::new();
    for axis in [PushAxis::X, PushAxis::Y] {
        ask(axis);
        let t0 = clock.now_s();
        let mut strong: Vec<(f64, f64)> = Vec::new();
        let mut reading = PushReading {
            axis,
            measured_deg: None,
            force_n: 0.0,
            error_deg: None,
        };
        while clock.now_s() - t0 < timeout.as_secs_f64() {
            hold()?;
            samples.clear();
            ft.poll(&mut samples)?;
            for s in &samples {
                let (x, y) = xy(s);
                if x.hypot(y) >= PUSH_N {
                    strong.push((x, y));
                } else {
                    strong.clear();
                }
            }
            if strong.len() >= PUSH_SAMPLES {
                let n = strong.len() as f64;
                let (x, y) = strong
                    .iter()
                    .fold((0.0, 0.0), |(a, b), (x, y)| (a + x / n, b + y / n));
                let deg = y.atan2(x).to_degrees();
                reading.measured_deg = Some(deg);
                reading.force_n = x.hypot(y);
                reading.error_deg = Some(wrap_deg(deg - axis.expected_deg()));
                break;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        pushes.push(reading);
        if reading.measured_deg.is_none() {
            break;
        }
        // Wait for the hand to let go.
        let t1 = clock.now_s();
        let mut quiet_since = None;
        while clock.now_s() - t1 < timeout.as_secs_f64() {
            hold()?;
            samples.clear();
            ft.poll(&mut samples)?;
            let released = samples.iter().all(|s| {
                let (x, y) = xy(s);
                x.hypot(y) < RELEASED_N
            });
            let now = clock.now_s();
            if released {
                if now - *quiet_since.get_or_insert(now) > 0.2 {
                    break;
                }
            } else {
                quiet_since = None;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
    Ok(verdict(pushes, timeout))
}

fn verdict(pushes: Vec<PushReading>, timeout: Duration) -> MountingVerdict {
    let ok = pushes.len() == 2
        && pushes
            .iter()
            .all(|p| p.error_deg.is_some_and(|e| e.abs() <= TOLERANCE_DEG));
    let describe = |p: &PushReading| match (p.measured_deg, p.error_deg) {
        (Some(m), Some(e)) => format!(
            "a push toward +{:?} read as a {:.1} N load toward {m:.0} deg (expected {:.0} deg, off by {e:.0} deg)",
            p.axis,
            p.force_n,
            p.axis.expected_deg()
        ),
        _ => format!(
            "no push toward +{:?} of {PUSH_N} N felt within {} s",
            p.axis,
            timeout.as_secs()
        ),
    };
    let mut detail = pushes.iter().map(describe).collect::<Vec<_>>().join("; ");
    if !ok {
        let errors: Vec<f64> = pushes.iter().filter_map(|p| p.error_deg).collect();
        if errors.len() == 2 && wrap_deg(errors[0] - errors[1]).abs() <= TOLERANCE_DEG {
            let turned = wrap_deg(errors[0] + wrap_deg(errors[1] - errors[0]) / 2.0);
            detail.push_str(&format!(
                "; the sensor reads as if turned by about {turned:.0} deg about the tool axis from the rig file's `force.sensor_yaw_deg`: add {turned:.0} deg to it and check again"
            ));
        } else if errors.len() == 2 {
            detail.push_str(
                "; the two pushes disagree differently: the sensor's axes are mirrored or the pushes were not along the axes asked; check the mounting",
            );
        }
    }
    MountingVerdict { pushes, ok, detail }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn reading(axis: PushAxis, deg: f64) -> PushReading {
        PushReading {
            axis,
            measured_deg: Some(deg),
            force_n: 8.0,
            error_deg: Some(wrap_deg(deg - axis.expected_deg())),
        }
    }

    #[test]
    fn the_verdict_names_a_turned_or_mirrored_sensor() {
        let t = Duration::from_secs(5);
        assert!(
            verdict(
                vec![reading(PushAxis::X, 178.0), reading(PushAxis::Y, -85.0)],
                t
            )
            .ok
        );
        let turned = verdict(
            vec![reading(PushAxis::X, -90.0), reading(PushAxis::Y, 0.0)],
            t,
        );
        assert!(
            !turned.ok && turned.detail.contains("turned by about 90 deg"),
            "{}",
            turned.detail
        );
        let mirrored = verdict(
            vec![reading(PushAxis::X, 180.0), reading(PushAxis::Y, 90.0)],
            t,
        );
        assert!(
            !mirrored.ok && mirrored.detail.contains("mirrored"),
            "{}",
            mirrored.detail
        );
        let none = verdict(
            vec![PushReading {
                axis: PushAxis::X,
                measured_deg: None,
                force_n: 0.0,
                error_deg: None,
            }],
            t,
        );
        assert!(
            !none.ok && none.detail.contains("no push toward +X"),
            "{}",
            none.detail
        );
        assert_eq!(wrap_deg(190.0), -170.0);
        assert_eq!(wrap_deg(-180.0), 180.0);
    }
}
