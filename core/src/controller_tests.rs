//! The controller alone: the force law at the loop's rate with the image laws held at
//! theirs, and the back-off after an abort.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use super::*;
use crate::config::Scenario;
use crate::hal::JointState;

fn arm(t: f64, z: f64) -> ArmState {
    ArmState {
        t,
        base_from_tcp: Isometry3::translation(0.0, 0.0, z),
        tcp_twist_base: Twist::zero(),
        joints: JointState::default(),
    }
}

fn sample(t: f64, f: f64) -> WrenchSample {
    WrenchSample {
        t,
        wrench_tcp: Wrench {
            force: Vector3::new(0.0, 0.0, f),
            torque: Vector3::zeros(),
        },
    }
}

fn detection(u: f64) -> Detection {
    Detection {
        u_px: u,
        v_px: 200.0,
        confidence: 0.9,
        region: None,
        latency_s: None,
    }
}

/// A controller brought into the scan at the first-contact force; returns it and the time.
fn scanning(scenario: &Scenario) -> (ScanController, f64) {
    let mut c = ScanController::new(scenario);
    let dt = c.control_dt();
    c.start(0.0, &arm(0.0, 0.0));
    let mut t = 0.0;
    while c.procedure().state() != ScanState::Scan {
        t += dt;
        c.cycle(t, &arm(t, 0.0), &[sample(t, 15.0)]);
        assert!(t < 10.0, "never reached the scan");
    }
    (c, t)
}

/// Run two seconds of the scan with a detection 20 px right of the centre every 0.1 s and
/// a force swinging around the setpoint; returns (v_x, v_z) per cycle.
fn run_scan(scenario: &Scenario) -> (f64, Vec<(f64, f64)>) {
    let (mut c, mut t) = scanning(scenario);
    let dt = c.control_dt();
    let mut next_frame = t;
    let mut out = Vec::new();
    for k in 0..(2.0 / dt).round() as usize {
        t += dt;
        if t >= next_frame {
            c.observe_frame(t, Some(&detection(340.0 + k as f64 * 0.05)), &arm(t, 0.0));
            next_frame += 0.1;
        }
        let f = 15.0 + 3.0 * (7.0 * t).sin();
        let o = c.cycle(t, &arm(t, 0.0), &[sample(t, f)]);
        assert_eq!(o.record.state, ScanState::Scan);
        out.push((o.record.command_tcp.linear.x, o.record.command_tcp.linear.z));
    }
    (dt, out)
}

fn changes(v: impl Iterator<Item = f64>) -> usize {
    let v: Vec<f64> = v.collect();
    v.windows(2).filter(|w| w[0] != w[1]).count()
}

#[test]
fn the_force_law_runs_at_force_hz_and_the_image_laws_at_control_hz() {
    let mut s = Scenario::new("t", 0, crate::config::Patient::default());
    s.scan.force_hz = Some(100.0);
    let (dt, out) = run_scan(&s);
    assert!((dt - 0.01).abs() < 1e-12);
    let (vx, vz) = (
        changes(out.iter().map(|o| o.0)),
        changes(out.iter().map(|o| o.1)),
    );
    // Two seconds: the force command changes nearly every one of 200 cycles, the lateral
    // command at most at the 60 image-law ticks.
    assert!(vz > 180, "force law changed {vz} times in 200 cycles");
    assert!((50..=61).contains(&vx), "lateral law changed {vx} times");

    // Single-rate: everything at 30 Hz, as the paper ran it.
    s.scan.force_hz = None;
    let (dt, out) = run_scan(&s);
    assert!((dt - 1.0 / 30.0).abs() < 1e-12);
    let vx = changes(out.iter().map(|o| o.0));
    assert!(vx > 50, "the lateral law runs every cycle: {vx}");
    assert_eq!(out.len(), 60);
}

#[test]
fn an_abort_in_contact_backs_the_probe_off_then_holds() {
    let s = Scenario::new("t", 0, crate::config::Patient::default());
    let (mut c, mut t) = scanning(&s);
    let dt = c.control_dt();
    // F_crit: the scan aborts and the probe moves away along -z at the back-off speed.
    t += dt;
    let o = c.cycle(t, &arm(t, 0.0), &[sample(t, 40.0)]);
    assert_eq!(o.record.state, ScanState::Aborted);
    let v = s.scan.abort_backoff_speed_mm_s * 1e-3;
    match o.command {
        Command::Speed(cmd) => {
            assert!((cmd.twist_tcp.linear.z + v).abs() < 1e-12, "{cmd:?}");
            assert_eq!(cmd.twist_tcp.linear.x, 0.0);
        }
        Command::Stop { .. } => panic!("stopped against the patient"),
    }
    // Still pressing a few mm further: it keeps backing off.
    t += dt;
    let o = c.cycle(t, &arm(t, -0.005), &[sample(t, 20.0)]);
    assert!(matches!(o.command, Command::Speed(_)));
    // Below the contact threshold: it goes on until clear of the skin by the clearance
    // (a breath can bring the back up again), then stops and holds.
    t += dt;
    let o = c.cycle(t, &arm(t, -0.010), &[sample(t, 0.5)]);
    assert!(
        matches!(o.command, Command::Speed(_)),
        "stopped at the skin"
    );
    t += dt;
    let o = c.cycle(t, &arm(t, -0.020), &[sample(t, 0.5)]);
    assert!(
        matches!(o.command, Command::Speed(_)),
        "stopped within the clearance"
    );
    t += dt;
    let o = c.cycle(t, &arm(t, -0.010 - BACKOFF_CLEARANCE_M), &[sample(t, 0.5)]);
    assert!(matches!(o.command, Command::Stop { .. }));
    t += dt;
    let o = c.cycle(t, &arm(t, -0.026), &[sample(t, 5.0)]);
    assert!(
        matches!(o.command, Command::Stop { .. }),
        "once held it stays held"
    );

    // The distance runs out even if the force never falls (a stuck sensor).
    let (mut c, mut t) = scanning(&s);
    t += dt;
    c.cycle(t, &arm(t, 0.0), &[sample(t, 40.0)]);
    let far = -(s.scan.abort_backoff_mm + 1.0) * 1e-3;
    t += dt;
    let o = c.cycle(t, &arm(t, far), &[sample(t, 40.0)]);
    assert!(matches!(o.command, Command::Stop { .. }));

    // No contact at the abort: nothing to back off from.
    let (mut c, mut t) = scanning(&s);
    c.abort(t, AbortReason::Operator);
    t += dt;
    let o = c.cycle(t, &arm(t, 0.0), &[sample(t, 0.2)]);
    assert!(matches!(o.command, Command::Stop { .. }));

    // A silent sensor at the abort: the force is unknown, so the probe backs off the
    // whole distance (it did not move before).
    let (mut c, mut t) = scanning(&s);
    c.abort(
        t,
        AbortReason::Device {
            device: DeviceKind::ForceSensor,
            detail: "silent".into(),
        },
    );
    t += 1.0;
    let o = c.cycle(t, &arm(t, 0.0), &[]);
    assert!(matches!(o.command, Command::Speed(_)), "{:?}", o.command);
    t += dt;
    let o = c.cycle(t, &arm(t, far), &[]);
    assert!(matches!(o.command, Command::Stop { .. }));

    // The arm failed: never commanded to move.
    let (mut c, mut t) = scanning(&s);
    c.abort(
        t,
        AbortReason::Device {
            device: DeviceKind::Arm,
            detail: "protective stop".into(),
        },
    );
    t += dt;
    let o = c.cycle(t, &arm(t, 0.0), &[sample(t, 20.0)]);
    assert!(matches!(o.command, Command::Stop { .. }));
}

#[test]
fn the_retract_draws_back_faster_when_the_back_rises_into_the_probe() {
    let mut s = Scenario::new("t", 0, crate::config::Patient::default());
    s.scan.length_mm = Some(5.0);
    let (mut c, mut t) = scanning(&s);
    let dt = c.control_dt();
    let at = |t: f64, y: f64| ArmState {
        base_from_tcp: Isometry3::translation(0.0, y, 0.0),
        ..arm(t, 0.0)
    };
    // Climb past the scan's length at the setpoint force, then the retract begins.
    let mut y = 0.0;
    let mut next_frame = t;
    while c.procedure().state() == ScanState::Scan {
        t += dt;
        y += 0.5e-3;
        if t >= next_frame {
            c.observe_frame(t, Some(&detection(320.0)), &at(t, y));
            next_frame += 0.1;
        }
        c.cycle(t, &at(t, y), &[sample(t, 15.0)]);
        assert!(t < 20.0, "never retracted");
    }
    assert_eq!(c.procedure().state(), ScanState::Retract);
    let retract = s.scan.retract_speed_mm_s * 1e-3;
    let vz = |o: CycleOutput| match o.command {
        Command::Speed(cmd) => cmd.twist_tcp.linear.z,
        Command::Stop { .. } => panic!("stopped while retracting"),
    };
    // A light touch (past the force average's window): the retract speed.
    let last = |c: &mut ScanController, t: &mut f64, f: f64| {
        let mut v = 0.0;
        for _ in 0..10 {
            *t += dt;
            v = vz(c.cycle(*t, &at(*t, y), &[sample(*t, f)]));
        }
        v
    };
    let light = last(&mut c, &mut t, 1.0);
    assert!((light + retract).abs() < 1e-12, "{light}");
    // The back rising into the probe at 22 N: faster, up to the retreat clip.
    let pressed = last(&mut c, &mut t, 22.0);
    let back = s.gains.force.retreat_v_lim_mm_s * 1e-3;
    assert!(
        pressed < -retract - 1e-3 && pressed >= -back - 1e-12,
        "{pressed}"
    );
}

/// A force sensor that goes silent mid-scan: within three of its sample periods the probe
/// stops pressing in (it may draw back), long before the timeout aborts the scan.
#[test]
fn a_silent_sensor_stops_the_probe_pressing_in_before_the_timeout() {
    let s = Scenario::new("t", 0, crate::config::Patient::default());
    let (mut c, mut t) = scanning(&s);
    let dt = c.control_dt();
    // Under the setpoint: the force law presses in while samples come.
    for _ in 0..20 {
        t += dt;
        c.observe_frame(t, Some(&detection(320.0)), &arm(t, 0.0));
        c.cycle(t, &arm(t, 0.0), &[sample(t, 11.0)]);
    }
    t += dt;
    let pressing = c.cycle(t, &arm(t, 0.0), &[sample(t, 11.0)]);
    assert!(
        pressing.record.command_tcp.linear.z > 1e-4,
        "{:?} {:?} {:?}",
        pressing.record.command_tcp,
        c.procedure().state(),
        c.procedure().abort_reason()
    );
    let silent_from = t;
    let mut z_after = Vec::new();
    while t - silent_from < s.scan.sensor_timeout_s * 0.9 {
        t += dt;
        c.observe_frame(t, Some(&detection(320.0)), &arm(t, 0.0));
        let out = c.cycle(t, &arm(t, 0.0), &[]);
        assert_eq!(out.record.state, ScanState::Scan);
        if t - silent_from > BLIND_AFTER_S + dt {
            z_after.push(out.record.command_tcp.linear.z);
        }
    }
    assert!(!z_after.is_empty());
    assert!(z_after.iter().all(|z| *z <= 0.0), "{z_after:?}");
}
