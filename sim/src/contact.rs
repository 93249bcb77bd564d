//! Compliant contact between the probe face and the skin.
//!
//! The face (80 mm x 15 mm) is sampled on a grid. Each sample's penetration into the
//! undeformed skin (along the local skin normal) gives a Hunt-Crossley pressure,
//! `f = k' d^1.5 (1 + 1.5 c d')`, with the region's stiffness (the whole face pressed
//! 10 mm in carries `stiffness x 10 mm`) and a stiff bone stop in the last 2 mm of tissue
//! over bone; Coulomb friction (gel, regularised near zero speed) opposes sliding. The
//! sum acts on the tool and is what the force sensor measures.

use crate::anatomy::BackSurface;
use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use spinetwin_core::hal::{Twist, Wrench};

/// Tissue thickness over bone below which the bone stop engages (m).
const BONE_MARGIN: f64 = 0.002;
/// Stiffness of the bone stop for the whole face (N/m).
const BONE_STIFFNESS: f64 = 50_000.0;

/// Probe face geometry and contact law parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactParams {
    /// Face width along TCP x (m).
    pub width: f64,
    /// Face length along TCP y, the elevation (m).
    pub length: f64,
    /// Samples across the width.
    pub nx: usize,
    /// Samples along the length.
    pub ny: usize,
    /// Coulomb friction coefficient.
    pub mu: f64,
    /// Hunt-Crossley damping (s/m).
    pub damping: f64,
    /// Indentation at which the whole face reaches `stiffness x indentation` (m).
    pub reference_indentation: f64,
    /// Sliding speed below which friction is proportional to speed (m/s).
    pub slip_speed: f64,
}

impl Default for ContactParams {
    fn default() -> Self {
        Self {
            width: 0.080,
            length: 0.015,
            nx: 17,
            ny: 5,
            mu: 0.15,
            damping: 5.0,
            reference_indentation: 0.010,
            slip_speed: 0.001,
        }
    }
}

/// The result of one contact evaluation.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ContactState {
    /// Force the patient exerts on the probe (N, base frame).
    pub force_on_probe_base: Vector3<f64>,
    /// Its moment about the TCP (N m, base frame).
    pub torque_on_probe_base: Vector3<f64>,
    /// The load the probe applies to the patient, at the TCP, in the TCP frame (the
    /// sensor convention of the core).
    pub wrench_tcp: Wrench,
    /// Fraction of the face's image-left half (TCP +x, image columns below 320) in contact.
    pub contact_left: f64,
    /// Fraction of the image-right half (TCP -x) in contact.
    pub contact_right: f64,
    /// Deepest tissue compression under the face (m).
    pub compression_max: f64,
    /// Mean compression over the samples in contact (m).
    pub compression_mean: f64,
}

/// The patient's pose and motion at one instant.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PatientPose {
    /// Pose of the patient frame in the robot base frame (breathing included).
    pub base_from_patient: Isometry3<f64>,
    /// Velocity of the back along the patient's +z (m/s), from breathing.
    pub breathing_velocity: f64,
}

/// Unit outward normal of the skin at (x, y), patient frame.
pub fn skin_normal(back: &BackSurface, x: f64, y: f64) -> Vector3<f64> {
    let h = 1e-3;
    let dzdx = (back.skin_z(x + h, y) - back.skin_z(x - h, y)) / (2.0 * h);
    let dzdy = (back.skin_z(x, y + h) - back.skin_z(x, y - h)) / (2.0 * h);
    Vector3::new(-dzdx, -dzdy, 1.0).normalize()
}

/// The skin's mean normal over a face of half-widths `half_x` and `half_y` (m) centred
/// on (x, y): the normal of the skin's slope across the face, as a hand holding a probe
/// flat on the back feels it (the local normal turns sharply over the midline's groove).
pub fn skin_normal_over(
    back: &BackSurface,
    x: f64,
    y: f64,
    half_x: f64,
    half_y: f64,
) -> Vector3<f64> {
    let dzdx = (back.skin_z(x + half_x, y) - back.skin_z(x - half_x, y)) / (2.0 * half_x);
    let dzdy = (back.skin_z(x, y + half_y) - back.skin_z(x, y - half_y)) / (2.0 * half_y);
    Vector3::new(-dzdx, -dzdy, 1.0).normalize()
}

/// A probe over (x, y) on the skin, along its normal, pressed `press` (m) and rolled
/// `roll` (rad) about the along-spine axis.
pub fn probe_on_skin(
    a: &crate::anatomy::Anatomy,
    x: f64,
    y: f64,
    press: f64,
    roll: f64,
) -> Isometry3<f64> {
    probe_along_normal(a, skin_normal(&a.back, x, y), x, y, press, roll)
}

/// A probe over (x, y) on the skin with its axis along `-n` (`n` the outward normal
/// it is held to), pressed `press` (m) and rolled `roll` (rad) about the along-spine
/// axis.
pub fn probe_along_normal(
    a: &crate::anatomy::Anatomy,
    n: Vector3<f64>,
    x: f64,
    y: f64,
    press: f64,
    roll: f64,
) -> Isometry3<f64> {
    let z = -n;
    let yy = (Vector3::y() - n * n.y).normalize();
    let xx = yy.cross(&z);
    let r = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(
        Matrix3::from_columns(&[xx, yy, z]),
    ));
    let origin = Vector3::new(x, y, a.back.skin_z(x, y)) - n * press;
    Isometry3::from_parts(
        Translation3::from(origin),
        r * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), roll),
    )
}

/// Evaluate the contact for a probe at `base_from_tcp` moving with `tcp_twist_base`.
pub fn evaluate(
    back: &BackSurface,
    patient: &PatientPose,
    base_from_tcp: &Isometry3<f64>,
    tcp_twist_base: &Twist,
    params: &ContactParams,
) -> ContactState {
    let patient_from_base = patient.base_from_patient.inverse();
    let rot_pb = patient.base_from_patient.rotation;
    let n_samples = (params.nx * params.ny) as f64;
    let (mut force_p, mut torque_p) = (Vector3::zeros(), Vector3::zeros());
    let tcp_p = patient_from_base * Point3::from(base_from_tcp.translation.vector);
    let (mut touching_left, mut touching_right) = (0usize, 0usize);
    let (mut comp_max, mut comp_sum, mut comp_n) = (0.0f64, 0.0, 0usize);
    for i in 0..params.nx {
        let x = (i as f64 / (params.nx - 1).max(1) as f64 - 0.5) * params.width;
        for j in 0..params.ny {
            let y = (j as f64 / (params.ny - 1).max(1) as f64 - 0.5) * params.length;
            let r_tcp = Vector3::new(x, y, 0.0);
            let p_base = base_from_tcp * Point3::from(r_tcp);
            let p = patient_from_base * p_base;
            let n = skin_normal(back, p.x, p.y);
            let skin_z = back.skin_z(p.x, p.y);
            let depth = (skin_z - p.z) * n.z;
            let touching = depth > 0.0;
            if !touching {
                continue;
            }
            if x > 0.0 {
                touching_left += 1;
            } else if x < 0.0 {
                touching_right += 1;
            }
            comp_max = comp_max.max(depth);
            comp_sum += depth;
            comp_n += 1;
            let m = back.midline(p.y);
            let k = m.stiffness / n_samples;
            let mut elastic = k * depth.powf(1.5) / params.reference_indentation.sqrt();
            // Bone stop: the last millimetres of tissue over bone are nearly incompressible.
            let remaining = skin_z - back.bone_z(p.x, p.y) - depth;
            if remaining < BONE_MARGIN {
                elastic += BONE_STIFFNESS / n_samples * (BONE_MARGIN - remaining);
            }
            // Velocity of the sample relative to the moving skin, patient frame.
            let v_base = tcp_twist_base.linear
                + tcp_twist_base
                    .angular
                    .cross(&(base_from_tcp.rotation * r_tcp));
            let v_rel =
                rot_pb.inverse() * v_base - Vector3::new(0.0, 0.0, patient.breathing_velocity);
            let depth_rate = -v_rel.dot(&n);
            let normal = (elastic * (1.0 + 1.5 * params.damping * depth_rate)).max(0.0);
            let v_t = v_rel - n * v_rel.dot(&n);
            let friction = -v_t * (params.mu * normal / v_t.norm().max(params.slip_speed));
            let f = n * normal + friction;
            force_p += f;
            torque_p += (p - tcp_p).cross(&f);
        }
    }
    let half = (params.ny * (params.nx / 2)) as f64;
    let force_on_probe_base = rot_pb * force_p;
    let torque_on_probe_base = rot_pb * torque_p;
    let rot_tb = base_from_tcp.rotation.inverse();
    let wrench_tcp = Wrench {
        force: -(rot_tb * force_on_probe_base),
        torque: -(rot_tb * torque_on_probe_base),
    };
    ContactState {
        force_on_probe_base,
        torque_on_probe_base,
        wrench_tcp,
        contact_left: touching_left as f64 / half,
        contact_right: touching_right as f64 / half,
        compression_max: comp_max,
        compression_mean: if comp_n > 0 {
            comp_sum / comp_n as f64
        } else {
            0.0
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::anatomy::MidlineSample;
    use nalgebra::{Matrix3, Rotation3, Translation3, UnitQuaternion};

    /// A back whose midline runs up +y at x = 0, tips at z = 0, 10 mm of fat, and the
    /// laminae deep enough for no furrow beyond the minimum.
    fn back() -> BackSurface {
        let samples: Vec<MidlineSample> = (0..20)
            .map(|i| MidlineSample {
                y: i as f64 * 0.03 - 0.2,
                x: 0.0,
                z_tip: 0.0,
                fat: 0.010,
                muscle: 0.0,
                furrow: 0.0,
                hump: 0.0,
                stiffness: 1000.0,
                z_lamina: 0.0,
            })
            .collect();
        BackSurface::new(samples, 0.002, &[-0.03; 20])
    }

    /// A probe pointing into the back (TCP z = patient -z), TCP y = patient y, with its
    /// face `gap` above the skin at the midline (negative: pressed in).
    fn probe(gap: f64, pitch: f64) -> Isometry3<f64> {
        let r = Rotation3::from_matrix_unchecked(Matrix3::new(
            -1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, -1.0,
        ));
        let tilt = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), pitch);
        Isometry3::from_parts(
            Translation3::new(0.0, 0.0, 0.012 + gap),
            UnitQuaternion::from_rotation_matrix(&r) * tilt,
        )
    }

    fn still() -> PatientPose {
        PatientPose {
            base_from_patient: Isometry3::identity(),
            breathing_velocity: 0.0,
        }
    }

    #[test]
    fn force_grows_with_indentation_and_is_zero_off_the_skin() {
        let p = ContactParams::default();
        let off = evaluate(&back(), &still(), &probe(0.005, 0.0), &Twist::zero(), &p);
        assert_eq!(off.wrench_tcp.force, Vector3::zeros());
        assert_eq!((off.contact_left, off.contact_right), (0.0, 0.0));
        let mut last = 0.0;
        for mm in 1..=12 {
            let s = evaluate(
                &back(),
                &still(),
                &probe(-(mm as f64) * 1e-3, 0.0),
                &Twist::zero(),
                &p,
            );
            let fz = s.wrench_tcp.force.z;
            assert!(fz > last, "monotone: {mm} mm -> {fz} N");
            last = fz;
            assert!(s.contact_left > 0.9 && s.contact_right > 0.9);
        }
        // Pressing gives a positive f_z in the core's convention, of the right size:
        // 1 N/mm x 10 mm at 10 mm; here 8 mm at the midline, 11 mm over the muscles.
        let s = evaluate(&back(), &still(), &probe(-0.008, 0.0), &Twist::zero(), &p);
        assert!(
            (7.0..12.0).contains(&s.wrench_tcp.force.z),
            "{}",
            s.wrench_tcp.force.z
        );
        assert!(s.compression_max > 0.008 && s.compression_mean > 0.0);
    }

    #[test]
    fn a_tilted_probe_gives_the_pitch_moment_the_law_expects() {
        // Rotate about TCP x so the +y edge goes deeper (TCP +z is into the patient).
        let s = evaluate(
            &back(),
            &still(),
            &probe(-0.004, 0.05),
            &Twist::zero(),
            &ContactParams::default(),
        );
        assert!(
            s.wrench_tcp.torque.x > 0.0,
            "upper edge pressed harder gives m_x > 0: {:?}",
            s.wrench_tcp.torque
        );
        let s = evaluate(
            &back(),
            &still(),
            &probe(-0.004, -0.05),
            &Twist::zero(),
            &ContactParams::default(),
        );
        assert!(s.wrench_tcp.torque.x < 0.0);
    }

    #[test]
    fn friction_opposes_sliding_and_breathing_adds_damping() {
        let p = ContactParams::default();
        let pose = probe(-0.006, 0.0);
        let up = Twist {
            linear: Vector3::new(0.0, 0.004, 0.0),
            angular: Vector3::zeros(),
        };
        let s = evaluate(&back(), &still(), &pose, &up, &p);
        // Moving along +y, the probe drags the skin along +y: the load on the patient
        // points along the motion, at most mu times the normal load.
        let load_y = s.wrench_tcp.force.y;
        assert!(
            load_y > 0.0 && load_y <= p.mu * s.wrench_tcp.force.z * 1.01,
            "{:?}",
            s.wrench_tcp.force
        );
        let still_force = evaluate(&back(), &still(), &pose, &Twist::zero(), &p)
            .wrench_tcp
            .force
            .z;
        let inhaling = PatientPose {
            base_from_patient: Isometry3::identity(),
            breathing_velocity: 0.005,
        };
        let pushed = evaluate(&back(), &inhaling, &pose, &Twist::zero(), &p)
            .wrench_tcp
            .force
            .z;
        assert!(
            pushed > still_force,
            "the back moving into the probe raises the force"
        );
    }
}
