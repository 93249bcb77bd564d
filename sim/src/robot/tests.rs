use super::*;
use nalgebra::{Matrix3, Rotation3, UnitQuaternion};

/// The scanning orientation: TCP z along base +x (into the patient), TCP y up.
fn scan_pose(x: f64, y: f64, z: f64) -> Isometry3<f64> {
    let r =
        Rotation3::from_matrix_unchecked(Matrix3::new(0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0));
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_rotation_matrix(&r),
    )
}

/// Forward kinematics from the published DH parameters, for checking the URDF.
fn dh_flange(q: &[f64; 6]) -> Isometry3<f64> {
    use std::f64::consts::FRAC_PI_2;
    let d = [0.089159, 0.0, 0.0, 0.10915, 0.09465, 0.0823];
    let a = [0.0, -0.425, -0.39225, 0.0, 0.0, 0.0];
    let alpha = [FRAC_PI_2, 0.0, 0.0, FRAC_PI_2, -FRAC_PI_2, 0.0];
    let mut t = Isometry3::identity();
    for i in 0..6 {
        t = t
            * Isometry3::rotation(Vector3::z() * q[i])
            * Isometry3::translation(0.0, 0.0, d[i])
            * Isometry3::translation(a[i], 0.0, 0.0)
            * Isometry3::rotation(Vector3::x() * alpha[i]);
    }
    t
}

#[test]
fn urdf_matches_the_dh_parameters() {
    let start = scan_pose(0.80, 0.0, -0.20);
    let arm = Ur5::new(&start, 500.0).unwrap();
    let q = arm.q();
    let flange = arm.tcp_pose() * arm.flange_from_tcp.inverse();
    let dh = dh_flange(&q);
    assert!(
        (flange.translation.vector - dh.translation.vector).norm() < 1e-5,
        "{flange} vs {dh}"
    );
    assert!(flange.rotation.angle_to(&dh.rotation) < 1e-4);
    assert!((arm.tcp_pose().translation.vector - start.translation.vector).norm() < 5e-4);
}

#[test]
fn follows_a_tcp_velocity_command_and_holds_still() {
    let start = scan_pose(0.80, 0.0, -0.20);
    let mut arm = Ur5::new(&start, 500.0).unwrap();
    let dt = 0.002;
    // Hold still under gravity for a second.
    for i in 0..500 {
        arm.step(i as f64 * dt);
    }
    let sag = (arm.tcp_pose().translation.vector - start.translation.vector).norm();
    assert!(sag < 1e-3, "holds its pose under gravity: {sag}");
    // Climb along TCP +y (base +z) at 4 mm/s for 5 s, renewing the command at 30 Hz.
    let p0 = arm.tcp_pose().translation.vector;
    let cmd = SpeedCommand {
        twist_tcp: Twist {
            linear: Vector3::new(0.0, 0.004, 0.0),
            angular: Vector3::zeros(),
        },
        linear_accel: 0.05,
        angular_accel: 0.5,
        hold: 0.1,
    };
    let mut t = 1.0;
    for k in 0..150 {
        arm.command(&cmd, t);
        for _ in 0..((1.0 / 30.0) / dt).round() as usize {
            arm.step(t);
            t += dt;
        }
        if k == 100 {
            let v = arm.tcp_twist_base().linear;
            assert!(
                (v.z - 0.004).abs() < 2e-4 && v.x.abs() < 2e-4 && v.y.abs() < 2e-4,
                "{v:?}"
            );
        }
    }
    let moved = arm.tcp_pose().translation.vector - p0;
    assert!((moved.z - 0.020).abs() < 1e-3, "climbed {moved:?}");
    assert!(moved.x.abs() < 5e-4 && moved.y.abs() < 5e-4);
    assert!(
        arm.tcp_pose().rotation.angle_to(&start.rotation) < 2e-3,
        "keeps its orientation"
    );
    // Not renewed: it comes to rest.
    for _ in 0..500 {
        arm.step(t);
        t += dt;
    }
    assert!(arm.tcp_twist_base().linear.norm() < 1e-4);
}

#[test]
fn an_external_force_deflects_the_arm_a_little() {
    let start = scan_pose(0.80, 0.0, -0.20);
    let mut arm = Ur5::new(&start, 500.0).unwrap();
    for i in 0..500 {
        arm.step(i as f64 * 0.002);
    }
    let before = arm.tcp_pose().translation.vector;
    // 30 N pushing the probe back toward the robot (the patient's reaction).
    arm.set_external_wrench(Vector3::new(-30.0, 0.0, 0.0), Vector3::zeros());
    for i in 500..1000 {
        arm.step(i as f64 * 0.002);
    }
    let d = arm.tcp_pose().translation.vector - before;
    assert!(d.x < 0.0, "the arm yields toward the force: {d:?}");
    assert!(
        d.norm() < 2e-3,
        "servo stiffness keeps it within 2 mm: {d:?}"
    );
}

#[test]
fn an_unreachable_start_is_an_error() {
    assert!(matches!(
        Ur5::new(&scan_pose(2.0, 0.0, 0.0), 500.0),
        Err(SimError::Unreachable { .. })
    ));
}

#[test]
fn every_tcp_axis_moves_as_commanded() {
    let start = scan_pose(0.80, 0.0, -0.20);
    for axis in 0..6 {
        let mut arm = Ur5::new(&start, 500.0).unwrap();
        let mut twist = Twist::zero();
        let speed = if axis < 3 { 0.005 } else { 0.02 };
        if axis < 3 {
            twist.linear[axis] = speed;
        } else {
            twist.angular[axis - 3] = speed;
        }
        let cmd = SpeedCommand {
            twist_tcp: twist,
            linear_accel: 0.5,
            angular_accel: 2.0,
            hold: 10.0,
        };
        arm.command(&cmd, 0.0);
        let dt = 0.002;
        for i in 0..250 {
            arm.step(i as f64 * dt);
        }
        let p0 = arm.tcp_pose();
        for i in 250..750 {
            arm.step(i as f64 * dt);
        }
        let p1 = arm.tcp_pose();
        // Displacement over 1 s, expressed in the TCP frame at the start.
        let d = p0.rotation.inverse() * (p1.translation.vector - p0.translation.vector);
        let r = (p0.rotation.inverse() * p1.rotation).scaled_axis();
        let mut want = [0.0; 6];
        want[axis] = speed;
        let got = [d.x, d.y, d.z, r.x, r.y, r.z];
        for k in 0..6 {
            let tol = if k < 3 { 2e-4 } else { 1e-3 };
            assert!((got[k] - want[k]).abs() < tol, "axis {axis}: got {got:?}");
        }
    }
}

#[test]
fn the_probe_holds_its_place_against_tangential_load() {
    let start = scan_pose(0.80, 0.0, -0.20);
    let mut arm = Ur5::new(&start, 500.0).unwrap();
    for i in 0..500 {
        arm.step(i as f64 * 0.002);
    }
    let before = arm.tcp_pose().translation.vector;
    // 5 N along TCP y (base +z) at the probe face, 15 N pushing back along the probe.
    arm.set_external_wrench(Vector3::new(-15.0, 0.0, 5.0), Vector3::zeros());
    for i in 500..1500 {
        arm.step(i as f64 * 0.002);
    }
    let d = arm.tcp_pose().translation.vector - before;
    let e: Vec<f64> = arm.q_ref.iter().zip(arm.q()).map(|(a, b)| a - b).collect();
    assert!(
        d.norm() < 1.5e-3,
        "servo compliance under 16 N: {:?} mm, joint errors {e:?}",
        d * 1e3
    );
}

#[test]
fn a_joint_stops_at_its_limit_and_the_stop_is_reported() {
    let start = scan_pose(0.80, 0.0, -0.20);
    let mut arm = Ur5::new(&start, 500.0).unwrap();
    let q0 = arm.q();
    // Narrow the wrist-3 range to 0.05 rad either side of where it is, then spin it.
    let mut limits = *arm.limits();
    limits.lower[5] = q0[5] - 0.05;
    limits.upper[5] = q0[5] + 0.05;
    arm.set_limits(limits);
    let mut twist = Twist::zero();
    twist.angular.z = 0.2; // about the probe axis: mostly wrist 3
    let cmd = SpeedCommand {
        twist_tcp: twist,
        linear_accel: 0.5,
        angular_accel: 2.0,
        hold: 10.0,
    };
    arm.command(&cmd, 0.0);
    for i in 0..1500 {
        arm.step(i as f64 * 0.002);
        let q = arm.q();
        assert!(q.iter().all(|v| v.is_finite()));
        assert!(
            q[5] <= limits.upper[5] + 1e-3 && q[5] >= limits.lower[5] - 1e-3,
            "wrist 3 at {}",
            q[5]
        );
    }
    assert!(arm.diagnostics().joint_limit_steps > 0, "reported");
}

#[test]
fn near_a_wrist_singularity_motion_is_damped_reported_and_bounded() {
    // Wrist 2 at zero aligns wrists 1 and 3: a singular pose.
    let start = scan_pose(0.80, 0.0, -0.20);
    let mut arm = Ur5::new(&start, 500.0).unwrap();
    let mut q = arm.q();
    q[4] = 0.0;
    let cmd = SpeedCommand {
        twist_tcp: Twist {
            linear: Vector3::new(0.003, 0.004, 0.0),
            angular: Vector3::new(0.0, 0.05, 0.0),
        },
        linear_accel: 0.5,
        angular_accel: 2.0,
        hold: 10.0,
    };
    arm.set_joint_positions(&q);
    arm.command(&cmd, 0.0);
    for i in 0..1000 {
        arm.step(i as f64 * 0.002);
        let js = arm.joint_state();
        assert!(
            js.positions
                .iter()
                .chain(js.velocities.iter())
                .all(|v| v.is_finite())
        );
        assert!(
            js.velocities
                .iter()
                .zip(arm.limits().speed)
                .all(|(v, l)| v.abs() <= l * 1.01),
            "{:?}",
            js.velocities
        );
    }
    let d = arm.diagnostics();
    assert!(
        d.singular_steps > 0 && d.min_singular_value < crate::robot::dls::SIGMA_THRESHOLD,
        "{d:?}"
    );
}

#[test]
fn joint_limits_come_from_the_urdf() {
    let robot = urdf_rs::read_from_string(UR5_URDF).unwrap();
    let l = JointLimits::from_urdf(&robot).unwrap();
    // The UR5's published limits: +/- 2 pi, the elbow +/- pi, 180 deg/s.
    use std::f64::consts::{PI, TAU};
    for k in 0..6 {
        let range = if k == 2 { PI } else { TAU };
        assert!((l.upper[k] - range).abs() < 1e-5 && (l.lower[k] + range).abs() < 1e-5);
        assert!((l.speed[k] - PI).abs() < 1e-5);
    }
}
