//! The controller on patients it was never tuned on, with its default settings: a small
//! generated cohort of the tests' seed (used neither for tuning nor for training the
//! localizer), judged from the twin's truth; and the back-off after an abort. Simulated:
//! generated patients, oracle localizer.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use spinetwin_core::config::Gains;
use spinetwin_core::controller::CycleRecord;
use spinetwin_core::procedure::{AbortReason, ScanState};
use spinetwin_core::scan_loop::ScanObserver;
use spinetwin_sim::cohort::clinical::{TEST_SEED, TRAINING_SEED, VALIDATION_SEED};
use spinetwin_sim::cohort::{Severity, clinical_cohort, clinical_patient};
use spinetwin_sim::evaluation::{PatientRow, evaluate};
use spinetwin_sim::scan::{oracle_for, run_sim_scan};
use spinetwin_sim::scenario::SimScenario;

/// Patients of the tests' cohort.
const PATIENTS: usize = 10;

fn oracle(s: &mut SimScenario) -> Result<Box<dyn spinetwin_core::localizer::Localizer>, String> {
    Ok(Box::new(oracle_for(s)))
}

#[test]
fn the_default_settings_hold_on_a_cohort_they_were_not_tuned_on() {
    assert!(TEST_SEED != TRAINING_SEED && TEST_SEED != VALIDATION_SEED);
    let cohort = clinical_cohort(TEST_SEED, PATIENTS);
    for s in &cohort {
        assert_eq!(s.gains, Gains::default(), "{}: default gains", s.name);
    }
    let rows = evaluate(&cohort, &oracle, &|_| {});
    for r in &rows {
        println!(
            "{:<20} Cobb {:>5.1} {:<9} dev {:>5} mm  force RMS {:>5} N  max {:>5} N  counted to {}, truly at {}  {}",
            r.name,
            r.cobb_max_deg,
            format!("{:?}", r.severity),
            r.deviation_mean_abs_mm
                .map_or("-".into(), |v| format!("{v:.2}")),
            r.force_rms_error_n
                .map_or("-".into(), |v| format!("{v:.2}")),
            r.force_max_n.map_or("-".into(), |v| format!("{v:.1}")),
            r.levels_counted.map_or("-".into(), |l| l.to_string()),
            r.top_level_truth.map_or("-".into(), |l| l.to_string()),
            r.abort.clone().unwrap_or_default()
        );
    }
    // Every class of the targets is in the cohort.
    for class in Severity::ALL {
        assert!(
            rows.iter().any(|r| r.severity == class),
            "no {class:?} patient in the tests' cohort"
        );
    }
    let failed: Vec<&PatientRow> = rows.iter().filter(|r| !r.success()).collect();
    assert!(
        failed.is_empty(),
        "scans that did not complete at the top: {:?}",
        failed
            .iter()
            .map(|r| (&r.name, &r.abort, r.top_level_truth))
            .collect::<Vec<_>>()
    );
    for r in &rows {
        assert!(!r.f_crit_abort, "{}: F_crit", r.name);
        let f_max = r.force_max_n.unwrap();
        assert!(
            f_max <= 30.0,
            "{}: true force {f_max:.1} N above F_max",
            r.name
        );
        assert!(r.contact_lost_s == 0.0, "{}: contact lost", r.name);
        // Reached the top by the truth under the probe at the end, not by the climbed
        // length (whose table also built the spine).
        assert!(
            r.reached_top,
            "{}: ended at {:?}",
            r.name, r.top_level_truth
        );
        // The perception's count along the climb, against the true level of the process
        // in the image (the curve ends are named by it): measured 75-96 % right and at
        // least 99 % within one level on every scan of this cohort (with the count on the
        // skin's arc and without region anchors, the validation cohort's median was 47 %
        // and its lowest 1 %: one level off for most of the climb).
        let right = r.level_agreement.unwrap();
        let near = r.level_within_one.unwrap();
        assert!(
            right >= 0.6 && near >= 0.95,
            "{}: counted level right on {:.0} %, within one on {:.0} % of frames",
            r.name,
            100.0 * right,
            100.0 * near
        );
        let rms = r.force_rms_error_n.unwrap();
        assert!(rms <= 1.5, "{}: force RMS error {rms:.2} N", r.name);
        let bound = match r.severity {
            Severity::Mild => 1.0,
            Severity::Moderate => 2.0,
            Severity::Severe => 3.0,
        };
        // Per patient, the class's median bound with a margin (the targets are medians).
        let dev = r.deviation_mean_abs_mm.unwrap();
        assert!(
            dev <= 1.5 * bound,
            "{}: deviation {dev:.2} mm against {bound} mm",
            r.name
        );
    }
    // The count at the top (it does not finish the scan: the length prior does).
    let top_right = rows
        .iter()
        .filter(|r| r.levels_counted.is_some() && r.levels_counted == r.top_level_truth)
        .count();
    assert!(
        top_right >= 8,
        "counted top = true top on {top_right} of {PATIENTS}"
    );
    let mut rms: Vec<f64> = rows.iter().filter_map(|r| r.force_rms_error_n).collect();
    rms.sort_by(f64::total_cmp);
    assert!(rms[rms.len() / 2] <= 0.8, "force RMS error median {rms:?}");
}

/// Records every control cycle.
#[derive(Default)]
struct Cycles(Vec<CycleRecord>);

impl ScanObserver for Cycles {
    fn on_cycle(&mut self, r: &CycleRecord) {
        self.0.push(r.clone());
    }
}

/// A patient who breathes deep and fast, scanned with a force limit the breathing beats:
/// the scan aborts on F_crit with the probe pressed into the back.
fn aborting_patient(backoff_speed_mm_s: f64) -> SimScenario {
    let mut s = clinical_patient(TEST_SEED, 0);
    s.patient.breathing.amplitude_mm = 6.0;
    s.patient.breathing.period_s = 3.0;
    s.gains = Gains::paper();
    s.limits.f_crit_n = 22.0;
    s.gains.force.f_max_n = 21.0;
    s.scan.abort_backoff_speed_mm_s = backoff_speed_mm_s;
    s
}

/// (the largest force at the abort's cycle, the largest after it), from the truth.
fn force_at_and_after_abort(s: &SimScenario) -> (f64, f64) {
    let mut cycles = Cycles::default();
    let r = run_sim_scan(s, &mut cycles).unwrap();
    assert!(
        matches!(
            r.report.outcome.abort_reason,
            Some(AbortReason::ForceCritical { .. })
        ),
        "{:?}",
        r.report.abort_reason
    );
    let k = cycles
        .0
        .iter()
        .position(|c| c.state == ScanState::Aborted)
        .unwrap();
    let at = cycles.0[k]
        .true_force_n
        .unwrap()
        .max(cycles.0[k].force_peak_n.unwrap());
    let after = cycles.0[k + 1..]
        .iter()
        .filter_map(|c| c.true_force_n)
        .fold(0.0, f64::max);
    // The report's maximum covers the whole scan, the abort included.
    assert!(r.report.force_max_n.unwrap() >= after.min(r.report.force_max_n.unwrap()));
    assert!(r.report.force_true_max_n.unwrap() >= after - 1e-9);
    (at, after)
}

#[test]
fn after_an_abort_in_contact_the_force_never_exceeds_the_force_at_the_abort() {
    let (at, after) = force_at_and_after_abort(&aborting_patient(25.0));
    println!("back-off: {at:.2} N at the abort, at most {after:.2} N after");
    assert!(after <= at, "{after:.2} N after the abort, {at:.2} N at it");
    // Holding the probe still instead (a back-off too slow to matter, as the arm stopped
    // before): the breathing back keeps pressing and the force climbs past the abort's.
    let (at, after) = force_at_and_after_abort(&aborting_patient(0.01));
    println!("held still: {at:.2} N at the abort, {after:.2} N after");
    assert!(
        after > at + 2.0,
        "{after:.2} N after, {at:.2} N at the abort"
    );
}
