//! The Kalman filter stepped frame by frame, with the image shift of the probe's motion
//! since the previous frame: what both the robot's controller and the manual baseline
//! track the spinous process with.

use super::{Kalman1d, KalmanStep};
use crate::localizer::Detection;
use crate::probe::ProbeGeometry;
use nalgebra::{Isometry3, Point3};
use std::collections::VecDeque;

/// Accepted detections kept for the path's slope (base frame) ...
const PATH_POINTS: usize = 16;
/// ... within this distance along the probe's climb (m).
const PATH_WINDOW_M: f64 = 0.040;
/// The slope is used once the points span this much of the climb (m).
const PATH_MIN_SPAN_M: f64 = 0.008;
/// The slope's bound (lateral per along-spine motion): about 56 deg.
const PATH_MAX_SLOPE: f64 = 1.5;

/// The filter and the last frame's pose and time.
#[derive(Clone, Debug)]
pub struct FrameTrack {
    kalman: Kalman1d,
    last_base_from_tcp: Option<Isometry3<f64>>,
    last_t: Option<f64>,
    /// Where accepted detections put the spinous process (base frame), newest last.
    path: VecDeque<Point3<f64>>,
}

impl FrameTrack {
    /// A track with `kalman`, no frame seen yet.
    pub fn new(kalman: Kalman1d) -> Self {
        Self {
            kalman,
            last_base_from_tcp: None,
            last_t: None,
            path: VecDeque::new(),
        }
    }

    /// The spinous-process path's lateral slope in the frame of `base_from_tcp` (TCP x
    /// per TCP y), fitted to the recent accepted detections, once they span enough climb.
    fn path_slope(&mut self, base_from_tcp: &Isometry3<f64>) -> Option<f64> {
        let tcp_from_base = base_from_tcp.inverse();
        let local: Vec<(f64, f64)> = self
            .path
            .iter()
            .map(|p| {
                let q = tcp_from_base * p;
                (q.y, q.x)
            })
            .collect();
        let keep = local.iter().filter(|(y, _)| -y <= PATH_WINDOW_M).count();
        let drop = self.path.len() - keep;
        self.path.drain(..drop.min(self.path.len()));
        let pts = &local[drop..];
        let (lo, hi) = pts
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), (y, _)| {
                (a.min(*y), b.max(*y))
            });
        if pts.len() < 3 || hi - lo < PATH_MIN_SPAN_M {
            return None;
        }
        let n = pts.len() as f64;
        let (my, mx) = pts
            .iter()
            .fold((0.0, 0.0), |(a, b), (y, x)| (a + y / n, b + x / n));
        let (sxy, syy) = pts.iter().fold((0.0, 0.0), |(a, b), (y, x)| {
            (a + (y - my) * (x - mx), b + (y - my) * (y - my))
        });
        Some((sxy / syy).clamp(-PATH_MAX_SLOPE, PATH_MAX_SLOPE))
    }

    /// One frame at `t` with the probe at `base_from_tcp`: the filter moved by the image
    /// shift of the probe's motion since the last frame, then updated with `detection`.
    pub fn observe(
        &mut self,
        t: f64,
        detection: Option<&Detection>,
        base_from_tcp: &Isometry3<f64>,
        geometry: &ProbeGeometry,
    ) -> KalmanStep {
        let mut shift_px = self
            .last_base_from_tcp
            .map_or(0.0, |prev| geometry.image_shift_px(&prev, base_from_tcp));
        if self.kalman.gains().path_prediction
            && let Some(prev) = self.last_base_from_tcp
            && let Some(slope) = self.path_slope(base_from_tcp)
        {
            // The spinous process ahead lies further along the path's slope: over the
            // climb since the last frame it moved by slope * dy across the image.
            let y_axis = base_from_tcp.rotation * nalgebra::Vector3::y();
            let dy = (base_from_tcp.translation.vector - prev.translation.vector).dot(&y_axis);
            shift_px -= slope * dy / geometry.lateral_m_per_px();
        }
        self.last_base_from_tcp = Some(*base_from_tcp);
        self.last_t = Some(t);
        let step = self
            .kalman
            .step(shift_px, detection.map(|d| (d.u_px, d.confidence)));
        if step.accepted
            && let Some(d) = detection
        {
            self.path
                .push_back(base_from_tcp * geometry.tcp_from_image(d.u_px, d.v_px));
            if self.path.len() > PATH_POINTS {
                self.path.pop_front();
            }
        }
        step
    }

    /// Time since the last frame at `t` (s; infinite before the first).
    pub fn frame_age_s(&self, t: f64) -> f64 {
        self.last_t.map_or(f64::INFINITY, |f| t - f)
    }

    /// The filter.
    pub fn kalman(&self) -> &Kalman1d {
        &self.kalman
    }
}
