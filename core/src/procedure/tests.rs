#![allow(clippy::unwrap_used)]
use super::*;
use crate::anatomy::typical_arc_from_s1;
use crate::config::{Patient, Scenario};

fn scenario() -> Scenario {
    Scenario::new("t", 0, Patient::default())
}

fn input(t: f64) -> ProcedureInput {
    ProcedureInput {
        t,
        force_n: Some(15.0),
        force_peak_n: Some(15.0),
        sensor_age_s: 0.01,
        frame_age_s: 0.05,
        non_finite: None,
        position_init: Vector3::zeros(),
        scanned_length: 0.0,
        unseen_length: 0.0,
        level: VertebraLevel::S1,
    }
}

/// A procedure already climbing.
fn scanning() -> Procedure {
    let mut p = Procedure::new(ProcedureLimits::from_scenario(&scenario()));
    p.start(0.0, Vector3::zeros());
    assert_eq!(p.step(&input(0.1)).map(|t| t.to), Some(ScanState::Scan));
    p
}

fn aborts(p: &mut Procedure, i: ProcedureInput) -> AbortReason {
    let tr = p.step(&i).cloned();
    assert_eq!(p.state(), ScanState::Aborted, "{tr:?}");
    p.abort_reason().cloned().unwrap()
}

#[test]
fn normal_run_logs_every_transition() {
    let mut p = Procedure::new(ProcedureLimits::from_scenario(&scenario()));
    assert_eq!(p.step(&input(0.0)), None, "idle ignores cycles");
    p.start(0.0, Vector3::zeros());
    let mut i = input(0.1);
    i.force_n = Some(3.0);
    assert_eq!(p.step(&i), None, "still approaching");
    i.force_n = Some(15.2);
    i.position_init.z = 0.02;
    assert_eq!(
        p.step(&i).unwrap().reason,
        TransitionReason::FirstContact { force_n: 15.2 }
    );
    i.t = 50.0;
    i.position_init.y = 0.3;
    i.scanned_length = 0.3;
    i.level = "T2".parse().unwrap();
    assert_eq!(p.step(&i), None);
    // A count to T1 short of the length prior does not end the climb.
    i.level = VertebraLevel::T1;
    assert_eq!(p.step(&i), None, "counted to T1 at 300 mm");
    i.scanned_length = p.limits().length;
    assert_eq!(
        p.step(&i).unwrap().reason,
        TransitionReason::TopReached {
            level: VertebraLevel::T1
        }
    );
    i.position_init.z = 0.0;
    i.force_n = Some(0.0);
    assert_eq!(p.step(&i), None, "10 mm lifted is short of 30 mm");
    i.position_init.z = -0.011;
    assert_eq!(p.step(&i).unwrap().to, ScanState::Done);
    let states: Vec<_> = p.transitions().iter().map(|t| t.to).collect();
    assert_eq!(
        states,
        [
            ScanState::Approach,
            ScanState::Scan,
            ScanState::Retract,
            ScanState::Done
        ]
    );
    assert_eq!(p.step(&i), None, "done is final");
}

#[test]
fn the_default_length_is_the_typical_arc_to_the_top() {
    let limits = ProcedureLimits::from_scenario(&scenario());
    let expected = typical_arc_from_s1(VertebraLevel::T1, 1.60);
    assert!((limits.length - expected).abs() < 1e-12);
}

#[test]
fn length_cap_finishes() {
    let mut s = scenario();
    s.scan.length_mm = Some(100.0);
    let mut p = Procedure::new(ProcedureLimits::from_scenario(&s));
    p.start(0.0, Vector3::zeros());
    p.step(&input(0.1));
    let mut i = input(1.0);
    i.scanned_length = 0.0999;
    assert_eq!(p.step(&i), None);
    i.scanned_length = 0.1001;
    assert!(matches!(
        p.step(&i).unwrap().reason,
        TransitionReason::LengthReached { .. }
    ));
}

#[test]
fn force_critical_aborts_from_every_moving_state() {
    for state in [ScanState::Approach, ScanState::Scan, ScanState::Retract] {
        let mut p = scanning();
        if state == ScanState::Approach {
            p = Procedure::new(ProcedureLimits::from_scenario(&scenario()));
            p.start(0.0, Vector3::zeros());
        } else if state == ScanState::Retract {
            let mut i = input(1.0);
            i.level = VertebraLevel::T1;
            i.scanned_length = p.limits().length;
            p.step(&i);
        }
        assert_eq!(p.state(), state);
        let mut i = input(2.0);
        i.force_peak_n = Some(35.0);
        assert_eq!(
            aborts(&mut p, i),
            AbortReason::ForceCritical {
                force_n: 35.0,
                limit_n: 35.0
            }
        );
    }
}

#[test]
fn non_finite_and_stale_sensor_abort() {
    let mut p = scanning();
    let mut i = input(1.0);
    i.non_finite = Some(DeviceKind::ForceSensor);
    assert_eq!(
        aborts(&mut p, i),
        AbortReason::NonFinite {
            device: DeviceKind::ForceSensor
        }
    );

    let mut p = scanning();
    let mut i = input(1.0);
    i.sensor_age_s = 0.2;
    assert!(matches!(aborts(&mut p, i), AbortReason::StaleSensor { .. }));

    let mut p = scanning();
    let mut i = input(1.0);
    i.sensor_age_s = f64::INFINITY;
    assert!(
        matches!(aborts(&mut p, i), AbortReason::StaleSensor { .. }),
        "no sample ever"
    );
}

#[test]
fn stale_frames_abort_during_the_scan() {
    let mut p = scanning();
    let mut i = input(1.0);
    i.frame_age_s = 1.9;
    assert_eq!(p.step(&i), None);
    i.frame_age_s = 2.1;
    assert!(matches!(aborts(&mut p, i), AbortReason::StaleFrames { .. }));
}

#[test]
fn contact_lost_aborts_after_grace_only() {
    let mut p = scanning();
    let mut i = input(1.0);
    i.force_n = Some(0.5);
    assert_eq!(p.step(&i), None);
    i.t = 1.4;
    assert_eq!(p.step(&i), None, "within the 0.5 s grace");
    i.force_n = Some(10.0);
    i.t = 1.45;
    assert_eq!(p.step(&i), None, "contact back resets the timer");
    i.force_n = Some(0.5);
    i.t = 1.5;
    assert_eq!(p.step(&i), None);
    i.t = 2.05;
    assert!(
        matches!(aborts(&mut p, i), AbortReason::ContactLost { duration_s, .. } if (duration_s - 0.55).abs() < 1e-9)
    );
}

#[test]
fn climbing_blind_past_the_limit_aborts_with_the_distance() {
    let mut p = scanning();
    let mut i = input(1.0);
    i.unseen_length = 0.059;
    assert_eq!(p.step(&i), None, "a gap the filter bridges");
    i.unseen_length = 0.061;
    let r = aborts(&mut p, i);
    assert!(
        matches!(r, AbortReason::SpineLost { unseen_mm, limit_mm } if (unseen_mm - 61.0).abs() < 1e-9 && limit_mm == 60.0),
        "{r:?}"
    );
    assert!(
        r.to_string()
            .contains("no spinous process accepted over the last 61 mm")
    );
}

#[test]
fn climbing_blind_near_the_top_finishes_the_scan_instead() {
    let s = scenario();
    let length = typical_arc_from_s1(s.scan.top, s.patient.height_m);
    // Below 85 % of the expected length a lost spine aborts ...
    let mut p = scanning();
    let mut i = input(1.0);
    i.scanned_length = 0.84 * length;
    i.unseen_length = 0.061;
    assert!(matches!(aborts(&mut p, i), AbortReason::SpineLost { .. }));
    // ... above it the spine ended: the scan retracts and finishes normally.
    let mut p = scanning();
    let mut i = input(1.0);
    i.scanned_length = 0.86 * length;
    i.unseen_length = 0.059;
    assert_eq!(p.step(&i), None, "still a gap");
    i.unseen_length = 0.061;
    let tr = p.step(&i).cloned().unwrap();
    assert_eq!(tr.to, ScanState::Retract);
    assert!(
        matches!(tr.reason, TransitionReason::SpineEnded { unseen_mm, .. } if (unseen_mm - 61.0).abs() < 1e-9),
        "{tr:?}"
    );
}

#[test]
fn leaving_the_workspace_aborts() {
    let mut p = scanning();
    let mut i = input(1.0);
    i.position_init.x = 0.151;
    assert!(matches!(
        aborts(&mut p, i),
        AbortReason::OutsideWorkspace { .. }
    ));
    let mut p = scanning();
    let mut i = input(1.0);
    i.position_init.y = f64::NAN;
    assert!(
        matches!(aborts(&mut p, i), AbortReason::OutsideWorkspace { .. }),
        "NaN is outside"
    );
}

#[test]
fn approach_without_contact_and_timeout_abort() {
    let mut p = Procedure::new(ProcedureLimits::from_scenario(&scenario()));
    p.start(0.0, Vector3::zeros());
    let mut i = input(1.0);
    i.force_n = Some(0.0);
    i.position_init.z = 0.101;
    assert!(matches!(aborts(&mut p, i), AbortReason::NoContact { .. }));

    let mut p = scanning();
    let limit = ProcedureLimits::from_scenario(&scenario()).duration_s;
    assert!(matches!(
        aborts(&mut p, input(limit + 1.0)),
        AbortReason::Timeout { .. }
    ));
}

#[test]
fn external_abort_and_terminal_states() {
    let mut p = scanning();
    let tr = p
        .abort(1.0, AbortReason::Operator, Vector3::zeros())
        .cloned()
        .unwrap();
    assert_eq!((tr.from, tr.to), (ScanState::Scan, ScanState::Aborted));
    assert_eq!(
        p.abort(2.0, AbortReason::Operator, Vector3::zeros()),
        None,
        "only once"
    );
    assert_eq!(p.step(&input(3.0)), None);
    assert_eq!(p.transitions().len(), 3);
    assert!(tr.reason.to_string().contains("operator"));
}
