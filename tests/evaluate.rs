//! `spinetwin evaluate` and the manual baseline (simulated sonographer, oracle localizer).

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::PathBuf;

#[test]
fn evaluate_compares_robot_and_manual_and_writes_table_csv_and_figure() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let out = std::env::temp_dir().join(format!("spinetwin-evaluate-test-{}", std::process::id()));
    let run = std::process::Command::new(env!("CARGO_BIN_EXE_spinetwin"))
        .args(["evaluate", "--scenario"])
        .arg(root.join("scenarios/mild.toml"))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let csv = std::fs::read_to_string(out.join("evaluation.csv")).unwrap();
    let rows: Vec<Vec<&str>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    assert_eq!(rows.len(), 2);
    let dev = |op: &str| {
        rows.iter().find(|r| r[1] == op).unwrap()[3]
            .parse::<f64>()
            .unwrap()
    };
    let std = |op: &str| {
        rows.iter().find(|r| r[1] == op).unwrap()[5]
            .parse::<f64>()
            .unwrap()
    };
    println!(
        "robot {} mm (std {}), manual {} mm (std {})",
        dev("robot"),
        std("robot"),
        dev("manual"),
        std("manual")
    );
    // As in the paper: the hand-held sweep wanders several times further from the centre.
    assert!(dev("manual") > 2.0 * dev("robot") && std("manual") > 2.0 * std("robot"));
    let md = std::fs::read_to_string(out.join("evaluation.md")).unwrap();
    assert!(
        md.contains("| mild-right-thoracic | manual |")
            && md.contains("path_mild-right-thoracic.png")
    );
    let png = image::open(out.join("path_mild-right-thoracic.png"))
        .unwrap()
        .to_rgb8();
    assert!(
        png.pixels().any(|p| p.0 == [220, 60, 60]) && png.pixels().any(|p| p.0 == [40, 80, 220])
    );
    std::fs::remove_dir_all(&out).ok();
}

#[test]
fn evaluate_over_a_generated_cohort_writes_aggregates_csv_and_plots() {
    let out =
        std::env::temp_dir().join(format!("spinetwin-evaluate-cohort-{}", std::process::id()));
    let run = std::process::Command::new(env!("CARGO_BIN_EXE_spinetwin"))
        .args([
            "evaluate",
            "--cohort",
            "2",
            "--cohort-seed",
            "1603",
            "--localizer",
            "oracle",
            "--out",
        ])
        .arg(&out)
        .arg("--export")
        .arg(out.join("patients"))
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let csv = std::fs::read_to_string(out.join("patients.csv")).unwrap();
    let rows: Vec<&str> = csv.lines().skip(1).collect();
    assert_eq!(rows.len(), 2, "{csv}");
    assert!(rows[0].starts_with("clinical1603-000,"));
    let md = std::fs::read_to_string(out.join("patients.md")).unwrap();
    assert!(md.contains("| all | 2 |") && md.contains("median / 95th percentile / worst"));
    for (svg, mark) in [("distributions.svg", "<circle"), ("success.svg", "<rect")] {
        let text = std::fs::read_to_string(out.join(svg)).unwrap();
        assert!(text.starts_with("<svg") && text.contains(mark), "{svg}");
    }
    // The exported patient scans alone as the cohort's did.
    assert!(out.join("patients/clinical1603-001.toml").exists());
    // Nothing to evaluate is an error that says what to give.
    let none = std::process::Command::new(env!("CARGO_BIN_EXE_spinetwin"))
        .args(["evaluate", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(!none.status.success());
    assert!(String::from_utf8_lossy(&none.stderr).contains("--cohort N"));
    std::fs::remove_dir_all(&out).ok();
}
