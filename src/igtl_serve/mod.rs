//! `spinetwin scan --igtl-serve HOST:PORT`: the scan streamed live over OpenIGTLink, as
//! PLUS Server streams a tracked probe, so that 3D Slicer's OpenIGTLinkIF module shows
//! the B-mode frame in 3-D where the probe holds it.
//!
//! Per frame, a TRANSFORM `ProbeToReference` (the TCP in the robot base frame, mm) and
//! an IMAGE `Image_Reference` (the frame, its matrix placing it in the same base frame,
//! spacing in mm), both stamped with the frame's time on the scan's clock; a STRING
//! `ScanState` at each change of the procedure and once a second of scan time. The
//! reference frame is the robot's base; the coordinates are sent as RAS, so Slicer
//! takes the matrices as they are.

mod server;

use nalgebra::{Isometry3, Point3};
pub use server::{ServeError, ServeStats, Server};
use spinetwin_core::controller::CycleRecord;
use spinetwin_core::probe::ProbeGeometry;
use spinetwin_core::procedure::Transition;
use spinetwin_core::scan_loop::{FrameRecord, ScanObserver};
use spinetwin_protocols::igtl::header::{Header, timestamp};
use spinetwin_protocols::igtl::image::{COORD_RAS, RefFromIjkMm, encode_placed};
use spinetwin_protocols::igtl::{string, transform};

/// Device name of the probe's pose.
pub const PROBE_TO_REFERENCE: &str = "ProbeToReference";
/// Device name of the placed frame.
pub const IMAGE_REFERENCE: &str = "Image_Reference";
/// Device name of the scan state.
pub const SCAN_STATE: &str = "ScanState";

/// Slice thickness given to the image's third axis (mm): only its direction matters
/// for one slice.
const SLICE_MM: f64 = 1.0;

/// Scan time between two state messages without a change (s).
const STATE_EVERY_S: f64 = 1.0;

/// `base_from_tcp` as the top rows of a 4x4 matrix, translation in mm.
pub fn probe_to_reference_mm(base_from_tcp: &Isometry3<f64>) -> transform::Matrix3x4Mm {
    let m = base_from_tcp.to_homogeneous();
    std::array::from_fn(|r| std::array::from_fn(|c| m[(r, c)] * if c == 3 { 1e3 } else { 1.0 }))
}

/// Where the frame's pixels lie in the base frame (mm): pixel (u, v) at
/// `base_from_tcp * tcp_from_image(u, v)`.
pub fn image_to_reference_mm(
    base_from_tcp: &Isometry3<f64>,
    geometry: &ProbeGeometry,
) -> RefFromIjkMm {
    let at = |u: f64, v: f64| -> Point3<f64> { base_from_tcp * geometry.tcp_from_image(u, v) };
    let o = at(0.0, 0.0);
    let i = (at(1.0, 0.0) - o) * 1e3;
    let j = (at(0.0, 1.0) - o) * 1e3;
    let k = i.cross(&j).normalize() * SLICE_MM;
    let o = o.coords * 1e3;
    std::array::from_fn(|r| [i[r], j[r], k[r], o[r]])
}

/// The observer that serves the scan.
pub struct IgtlStream {
    server: Server,
    geometry: ProbeGeometry,
    last_state_t: Option<f64>,
}

impl IgtlStream {
    /// Serve on `addr` (HOST:PORT) frames of this probe.
    pub fn bind(addr: &str, geometry: ProbeGeometry) -> Result<Self, ServeError> {
        Ok(Self {
            server: Server::bind(addr)?,
            geometry,
            last_state_t: None,
        })
    }

    /// The address served.
    pub fn local_addr(&self) -> std::net::SocketAddr {
        self.server.local_addr()
    }

    fn send(&mut self, type_name: &str, device: &str, t: f64, body: &[u8]) {
        self.server
            .broadcast(Header::message(1, type_name, device, timestamp(t), body));
    }

    fn state(&mut self, t: f64, text: &str) {
        self.send("STRING", SCAN_STATE, t, &string::encode(text));
        self.last_state_t = Some(t);
    }

    /// Close the clients' connections after what they were sent.
    pub fn finish(self) -> ServeStats {
        self.server.finish()
    }
}

impl ScanObserver for IgtlStream {
    fn on_frame(&mut self, f: &FrameRecord<'_>) {
        let pose = probe_to_reference_mm(&f.arm.base_from_tcp);
        self.send(
            "TRANSFORM",
            PROBE_TO_REFERENCE,
            f.frame.t,
            &transform::encode(&pose),
        );
        let (w, h) = (f.frame.width(), f.frame.height());
        let (Ok(w16), Ok(h16)) = (u16::try_from(w), u16::try_from(h)) else {
            return;
        };
        let m = image_to_reference_mm(&f.arm.base_from_tcp, &self.geometry);
        let body = encode_placed(w16, h16, &m, COORD_RAS, f.frame.pixels());
        self.send("IMAGE", IMAGE_REFERENCE, f.frame.t, &body);
    }

    fn on_cycle(&mut self, c: &CycleRecord) {
        if self.last_state_t.is_none_or(|t0| c.t - t0 >= STATE_EVERY_S) {
            let force = c
                .force_n
                .map_or("force unread".to_owned(), |f| format!("{f:.1} N"));
            let text = format!("{} {} {force}", c.state, c.level);
            self.state(c.t, &text);
        }
    }

    fn on_transition(&mut self, t: &Transition) {
        let text = format!("{} -> {}: {}", t.from, t.to, t.reason);
        self.state(t.t, &text);
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion, Vector3};

    #[test]
    fn the_image_matrix_puts_each_pixel_where_the_probe_geometry_does() {
        let g = ProbeGeometry::default();
        let base_from_tcp = Isometry3::from_parts(
            Translation3::new(0.4, -0.1, 0.3),
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 2.8)
                * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.3),
        );
        let m = image_to_reference_mm(&base_from_tcp, &g);
        for (u, v) in [(0.0, 0.0), (639.0, 0.0), (320.0, 240.0), (17.0, 479.0)] {
            let want = (base_from_tcp * g.tcp_from_image(u, v)).coords * 1e3;
            for r in 0..3 {
                let got = m[r][0] * u + m[r][1] * v + m[r][3];
                assert!((got - want[r]).abs() < 1e-9, "pixel ({u}, {v}) axis {r}");
            }
        }
        // Spacing: the aperture over the columns, the depth over the rows.
        let norm = |c: usize| (0..3).map(|r| m[r][c] * m[r][c]).sum::<f64>().sqrt();
        assert!((norm(0) - 80.0 / 640.0).abs() < 1e-12);
        assert!((norm(1) - 60.0 / 480.0).abs() < 1e-12);
        let pose = probe_to_reference_mm(&base_from_tcp);
        assert_eq!(pose[0][3], 400.0);
        assert!((pose[1][1] - base_from_tcp.rotation.to_rotation_matrix()[(1, 1)]).abs() < 1e-15);
    }
}
