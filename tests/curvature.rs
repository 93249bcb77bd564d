//! The spinous-process angle measured on the scan's path against the generated truth
//! (simulated scans, oracle localizer).

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use spinetwin_sim::scan::run_sim_scan;
use spinetwin_sim::scenario::load_sim_scenario;
use std::path::PathBuf;

#[test]
fn the_measured_spinous_process_angle_is_within_3_deg_and_the_path_within_2_mm() {
    for name in ["mild", "moderate"] {
        let s = load_sim_scenario(
            &PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!("scenarios/{name}.toml")),
        )
        .unwrap();
        let r = run_sim_scan(&s, &mut ()).unwrap().report;
        let truth = r.truth.as_ref().unwrap();
        let measured = r.measured.as_ref().unwrap();
        let errors = r.spa_error_deg.as_ref().unwrap();
        println!(
            "{name}: truth SPA {:?}, measured {:?}, error {:?}, path error {:?} mm",
            truth.spa_deg, measured.spa_deg, errors, measured.path_error_max_mm
        );
        assert_eq!(errors.len(), s.patient.curve.len());
        for e in errors {
            let e = e.expect("every curve is found on the path");
            assert!(e.abs() <= 3.0, "{name}: SPA error {e} deg");
        }
        assert!(
            measured.path_error_max_mm.unwrap() <= 2.0,
            "{name}: path {:?} mm from the true tips",
            measured.path_error_max_mm
        );
    }
}
