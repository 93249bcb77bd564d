//! Probe geometry and the image-to-TCP calibration.

use nalgebra::Point3;

use crate::config::ProbeConfig;

/// Geometry of the linear probe's image: pixel sizes and the image-to-TCP mapping.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ProbeGeometry {
    /// Aperture width spanned by the image columns (m).
    pub width: f64,
    /// Imaging depth spanned by the image rows (m).
    pub depth: f64,
    /// Image width (px).
    pub width_px: u32,
    /// Image height (px).
    pub height_px: u32,
}

impl Default for ProbeGeometry {
    fn default() -> Self {
        Self {
            width: 0.080,
            depth: 0.060,
            width_px: 640,
            height_px: 480,
        }
    }
}

impl From<&ProbeConfig> for ProbeGeometry {
    fn from(c: &ProbeConfig) -> Self {
        Self {
            width: c.width_mm * 1e-3,
            depth: c.depth_mm * 1e-3,
            width_px: c.width_px,
            height_px: c.height_px,
        }
    }
}

impl ProbeGeometry {
    /// Lateral pixel size (m/px): 0.125 mm for 80 mm over 640 px.
    pub fn lateral_m_per_px(&self) -> f64 {
        self.width / f64::from(self.width_px)
    }

    /// How far (px) a target fixed in the base frame moves across the image when the
    /// probe moves from `prev_base_from_tcp` to `base_from_tcp`: by +dx/px for a move
    /// of dx along the TCP's x (what the Kalman filter's motion compensation adds).
    pub fn image_shift_px(
        &self,
        prev_base_from_tcp: &nalgebra::Isometry3<f64>,
        base_from_tcp: &nalgebra::Isometry3<f64>,
    ) -> f64 {
        let moved_base = base_from_tcp.translation.vector - prev_base_from_tcp.translation.vector;
        let x_axis = base_from_tcp.rotation * nalgebra::Vector3::x();
        moved_base.dot(&x_axis) / self.lateral_m_per_px()
    }

    /// Axial pixel size (m/px): 0.125 mm for 60 mm over 480 px.
    pub fn axial_m_per_px(&self) -> f64 {
        self.depth / f64::from(self.height_px)
    }

    /// The image centre column (px), where the spinous process should be.
    pub fn centre_u_px(&self) -> f64 {
        f64::from(self.width_px) / 2.0
    }

    /// Offset of a column from the image centre, in pixels (the paper's `dx_pixels`).
    pub fn offset_px(&self, u_px: f64) -> f64 {
        u_px - self.centre_u_px()
    }

    /// Offset of a column from the image centre, in metres (the paper's `dx`).
    pub fn offset_m(&self, u_px: f64) -> f64 {
        self.offset_px(u_px) * self.lateral_m_per_px()
    }

    /// `tcp_from_image`: an image pixel's position in the TCP frame (m). Row 0 is the
    /// probe face (z = 0), depth grows along +z; image +u maps to TCP -x (the rig's
    /// convention, see the crate docs).
    pub fn tcp_from_image(&self, u_px: f64, v_px: f64) -> Point3<f64> {
        Point3::new(-self.offset_m(u_px), 0.0, v_px * self.axial_m_per_px())
    }

    /// Inverse of [`Self::tcp_from_image`] for points in the image plane: (u, v) in px.
    pub fn image_from_tcp(&self, p_tcp: &Point3<f64>) -> (f64, f64) {
        (
            self.centre_u_px() - p_tcp.x / self.lateral_m_per_px(),
            p_tcp.z / self.axial_m_per_px(),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pixel_sizes_and_round_trip() {
        let g = ProbeGeometry::default();
        assert!((g.lateral_m_per_px() - 0.125e-3).abs() < 1e-12);
        assert!((g.offset_m(420.0) - 0.0125).abs() < 1e-12);
        let p = g.tcp_from_image(100.0, 240.0);
        assert!(p.x > 0.0, "image left of centre is TCP +x");
        let (u, v) = g.image_from_tcp(&p);
        assert!((u - 100.0).abs() < 1e-9 && (v - 240.0).abs() < 1e-9);
    }
}
