//! One vertebra: its frame, triangle mesh and landmarks.
//!
//! Local frame: origin at the body centre, +y along the spine (cranial), +z posterior,
//! +x to the patient's right. The posterior elements sit behind the body: pedicles, two
//! laminae meeting at the midline, the spinous process running posteriorly and
//! inferiorly from their junction, and a transverse process on each side.

use super::dims::VertebraDims;
use crate::mesh::TriMesh;
use nalgebra::{Isometry3, Point3, Vector3};
use spinetwin_core::anatomy::VertebraLevel;

/// A bony process seen in transverse images: a plate spanned by the segment `a -> b`
/// and, across it, `up` with half-extents `half_a` at `a` and `half_b` at `b` (m).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ProcessFeature {
    /// Start of the process's axis.
    pub a: Point3<f64>,
    /// End of the axis (the spinous-process tip).
    pub b: Point3<f64>,
    /// Unit direction across the plate.
    pub up: Vector3<f64>,
    /// Half-extent along `up` at `a`.
    pub half_a: f64,
    /// Half-extent along `up` at `b`.
    pub half_b: f64,
}

impl ProcessFeature {
    /// The feature moved by `to_from_local`.
    pub fn transformed(&self, to_from_local: &Isometry3<f64>) -> Self {
        Self {
            a: to_from_local * self.a,
            b: to_from_local * self.b,
            up: to_from_local * self.up,
            ..*self
        }
    }
}

/// Landmarks of a vertebra in its local frame (m).
#[derive(Clone, Debug, PartialEq)]
pub struct LocalLandmarks {
    /// Tip of the spinous process.
    pub sp_tip: Point3<f64>,
    /// Centre of the left lamina.
    pub lamina_left: Point3<f64>,
    /// Centre of the right lamina.
    pub lamina_right: Point3<f64>,
    /// The processes an image plane can cut: the spinous process (and the sacral crest).
    pub processes: Vec<ProcessFeature>,
}

/// Build the local mesh and landmarks of a vertebra with the given dimensions.
pub fn local_geometry(level: VertebraLevel, d: &VertebraDims) -> (TriMesh, LocalLandmarks) {
    let (x, y, z) = (Vector3::x(), Vector3::y(), Vector3::z());
    let mut mesh =
        TriMesh::elliptic_cylinder(d.body_width / 2.0, d.body_depth / 2.0, d.body_height, 20);
    let back = d.body_depth / 2.0;
    let lamina_z = back + d.canal_depth + d.lamina_thickness / 2.0;
    let pedicle_x = 0.32 * d.body_width;
    // Pedicles: body's posterior wall to the laminae.
    for side in [-1.0, 1.0] {
        let a = Point3::new(side * pedicle_x, 0.05 * d.body_height, back - 0.002);
        let b = Point3::new(side * pedicle_x, 0.05 * d.body_height, lamina_z);
        mesh.append(&TriMesh::frustum(
            a,
            (0.004, 0.006),
            b,
            (0.004, 0.006),
            x,
            y,
        ));
    }
    // Laminae: from the pedicles to the midline, sloping back.
    let junction = Point3::new(0.0, -0.05 * d.body_height, lamina_z + 0.004);
    let mut lamina_centres = [Point3::origin(); 2];
    for (k, side) in [-1.0, 1.0].into_iter().enumerate() {
        let a = Point3::new(side * (pedicle_x + 0.003), 0.0, lamina_z);
        let dir = (junction - a).normalize();
        let w = z.cross(&dir).normalize();
        mesh.append(&TriMesh::frustum(
            a,
            (0.4 * d.body_height, d.lamina_thickness / 2.0),
            junction,
            (0.35 * d.body_height, d.lamina_thickness / 2.0),
            y,
            w.cross(&y).normalize(),
        ));
        lamina_centres[k] = Point3::from((a.coords + junction.coords) / 2.0);
    }
    // Spinous process: posteriorly and inferiorly from the junction.
    let sp_dir = Vector3::new(0.0, -d.sp_angle.sin(), d.sp_angle.cos());
    let sp_tip = junction + sp_dir * d.sp_length;
    let sp_up = x.cross(&sp_dir).normalize();
    let mut processes = vec![ProcessFeature {
        a: junction,
        b: sp_tip,
        up: sp_up,
        half_a: d.sp_height / 2.0,
        half_b: 0.3 * d.sp_height,
    }];
    mesh.append(&TriMesh::frustum(
        junction,
        (0.004, d.sp_height / 2.0),
        sp_tip,
        (0.003, 0.3 * d.sp_height),
        x,
        sp_up,
    ));
    // Transverse processes (the sacral alae for S1).
    let tp_z = if level == VertebraLevel::S1 {
        lamina_z - 0.004
    } else {
        back + 0.6 * d.canal_depth
    };
    for side in [-1.0, 1.0] {
        let a = Point3::new(side * pedicle_x, 0.1 * d.body_height, tp_z);
        let b = Point3::new(side * d.tp_reach, 0.1 * d.body_height, tp_z + 0.006);
        let (ha, hb) = if level == VertebraLevel::S1 {
            ((0.014, 0.008), (0.010, 0.006))
        } else {
            ((0.005, 0.004), (0.004, 0.003))
        };
        mesh.append(&TriMesh::frustum(a, ha, b, hb, y, z));
    }
    if level == VertebraLevel::S1 {
        // The rest of the sacrum below S1: a tapering dorsal plate with its median crest.
        let top = Point3::new(0.0, -0.5 * d.body_height, lamina_z);
        let bottom = Point3::new(0.0, -0.5 * d.body_height - 0.08, lamina_z - 0.02);
        mesh.append(&TriMesh::frustum(
            top,
            (0.045, d.lamina_thickness),
            bottom,
            (0.015, d.lamina_thickness),
            x,
            z,
        ));
        let crest_top = Point3::new(
            0.0,
            -0.5 * d.body_height - 0.01,
            lamina_z + d.lamina_thickness,
        );
        let crest_bottom = Point3::new(0.0, -0.5 * d.body_height - 0.07, lamina_z - 0.012);
        mesh.append(&TriMesh::frustum(
            crest_top,
            (0.003, 0.006),
            crest_bottom,
            (0.002, 0.004),
            x,
            z,
        ));
        // The crest's posterior edge, as a process an image plane can cut.
        let back = {
            let b = (crest_bottom - crest_top).cross(&x).normalize();
            if b.z < 0.0 { -b } else { b }
        };
        processes.push(ProcessFeature {
            a: crest_top + back * 0.006,
            b: crest_bottom + back * 0.004,
            up: (crest_bottom - crest_top).normalize(),
            half_a: 0.0,
            half_b: 0.0,
        });
    }
    (
        mesh,
        LocalLandmarks {
            sp_tip,
            lamina_left: lamina_centres[0],
            lamina_right: lamina_centres[1],
            processes,
        },
    )
}

/// A vertebra placed in the patient frame.
#[derive(Clone, Debug)]
pub struct Vertebra {
    /// Its level.
    pub level: VertebraLevel,
    /// Its dimensions.
    pub dims: VertebraDims,
    /// Pose of the vertebra's local frame in the patient frame.
    pub patient_from_vertebra: Isometry3<f64>,
    /// Axial rotation about the spine (rad, right-handed about the local +y).
    pub axial_rotation: f64,
    /// Mesh in the patient frame.
    pub mesh: TriMesh,
    /// Spinous-process tip (patient frame).
    pub sp_tip: Point3<f64>,
    /// Left lamina centre (patient frame).
    pub lamina_left: Point3<f64>,
    /// Right lamina centre (patient frame).
    pub lamina_right: Point3<f64>,
    /// Processes an image plane can cut (patient frame).
    pub processes: Vec<ProcessFeature>,
}

impl Vertebra {
    /// The body centre (patient frame).
    pub fn centre(&self) -> Point3<f64> {
        Point3::from(self.patient_from_vertebra.translation.vector)
    }

    /// Left and right ends of an endplate (`+1` superior, `-1` inferior), patient frame.
    pub fn endplate(&self, side: f64) -> (Point3<f64>, Point3<f64>) {
        let h = side * self.dims.body_height / 2.0;
        let w = self.dims.body_width / 2.0;
        (
            self.patient_from_vertebra * Point3::new(-w, h, 0.0),
            self.patient_from_vertebra * Point3::new(w, h, 0.0),
        )
    }
}
