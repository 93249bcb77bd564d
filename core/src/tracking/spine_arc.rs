//! The climbed length along the spine's vertebral bodies, from the probe's own path.

use nalgebra::UnitQuaternion;

/// Typical depth of the vertebral body centres below the probe face (m): soft tissue
/// (10-40 mm), the spinous process and lamina, half a body. Chosen on the training
/// cohort (seed 1601, 30 patients, both localizers) from 0.03-0.09 m, by how often the
/// counted level is the visible process's true level along the climb.
pub const SPINE_DEPTH_M: f64 = 0.06;

/// The arc length climbed along the line of the vertebral bodies, where the level
/// prior's typical spacings lie, estimated from the probe's path on the skin.
///
/// The probe climbs on the skin, a depth `d` above the bodies. Where the back bends in
/// the sagittal plane, the two arcs differ: over a thoracic kyphosis the skin is on the
/// convex side and its arc is longer than the bodies' (by `d` per radian of bend), over
/// the lumbar lordosis it is shorter. The probe's face follows the skin (the pitch law
/// zeroes the moment), so its pitch turns as the skin does: each step adds the step
/// along the skin minus `d` times the pitch turned (positive where the climbing
/// direction turns into the patient).
#[derive(Clone, Debug)]
pub struct SpineArc {
    depth_m: f64,
    arc: f64,
    last_rotation: Option<UnitQuaternion<f64>>,
}

impl SpineArc {
    /// Bodies `depth_m` below the probe face.
    pub fn new(depth_m: f64) -> Self {
        Self {
            depth_m,
            arc: 0.0,
            last_rotation: None,
        }
    }

    /// The probe's orientation this cycle (base from TCP) and its step along its own +y
    /// since the last one (m; zero outside the climb). The pitch turned counts only
    /// where `climbing`.
    pub fn update(&mut self, base_from_tcp: &UnitQuaternion<f64>, step_m: f64, climbing: bool) {
        if climbing {
            // Rotation about the probe's lateral axis (TCP x): +y toward +z (into the
            // patient) is positive.
            let pitch = self
                .last_rotation
                .map_or(0.0, |last| (last.inverse() * base_from_tcp).scaled_axis().x);
            self.arc += step_m - self.depth_m * pitch;
        }
        self.last_rotation = Some(*base_from_tcp);
    }

    /// The arc climbed along the bodies so far (m).
    pub fn arc(&self) -> f64 {
        self.arc
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Isometry3, Point3, Translation3, Vector3};

    /// A probe climbing a circular arc of radius `r` (m) in the sagittal (y-z) plane by
    /// `phi` radians, its face on the circle, the centre `into` the patient (+z of the
    /// probe: a convex back) or away from it.
    fn climb(r: f64, phi: f64, into: bool, arc: &mut SpineArc) -> f64 {
        let n = 400;
        let mut skin = 0.0;
        let mut last: Option<Isometry3<f64>> = None;
        for k in 0..=n {
            let a = phi * k as f64 / n as f64;
            // Pitch turns into the patient on a convex back (centre at +z).
            let pitch = if into { a } else { -a };
            let rot = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), pitch);
            // The position on the circle whose tangent is the rotated +y.
            let centre_dir = rot * Vector3::z();
            let sign = if into { 1.0 } else { -1.0 };
            let centre = Point3::new(0.0, 0.0, sign * r);
            let p = centre - sign * r * centre_dir;
            let pose = Isometry3::from_parts(Translation3::from(p.coords), rot);
            let step = last.map_or(0.0, |l| {
                (pose.translation.vector - l.translation.vector).dot(&(rot * Vector3::y()))
            });
            skin += step;
            arc.update(&pose.rotation, step, true);
            last = Some(pose);
        }
        skin
    }

    #[test]
    fn the_bodies_arc_is_shorter_under_a_convex_back_and_longer_under_a_hollow_one() {
        let (r, phi, d) = (0.30, 0.6, 0.06);
        let mut convex = SpineArc::new(d);
        let skin = climb(r, phi, true, &mut convex);
        assert!((skin - r * phi).abs() < 1e-4, "skin arc {skin}");
        assert!(
            (convex.arc() - (r - d) * phi).abs() < 1e-4,
            "{}",
            convex.arc()
        );
        let mut hollow = SpineArc::new(d);
        climb(r, phi, false, &mut hollow);
        assert!(
            (hollow.arc() - (r + d) * phi).abs() < 1e-4,
            "{}",
            hollow.arc()
        );
        // At depth zero it is the skin's arc.
        let mut flat = SpineArc::new(0.0);
        climb(r, phi, true, &mut flat);
        assert!((flat.arc() - r * phi).abs() < 1e-4);
    }
}
