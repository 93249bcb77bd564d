//! The pieces `cluster/` drives, without Ray: a cohort evaluated in slices and gathered
//! equals one evaluation; the tuning objective as JSON equals the in-process tuner's;
//! bad input is refused with the key named. Simulated scans, oracle localizer.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_spinetwin"))
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("spinetwin-cluster-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn ok(out: Output) -> String {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

fn refused(out: Output, needle: &str) {
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "accepted; stderr: {err}");
    assert!(err.contains(needle), "`{needle}` not in: {err}");
}

fn with_stdin(args: &[&str], json: &str) -> Output {
    let mut child = bin()
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    child
        .stdin
        .take()
        .unwrap()
        .write_all(json.as_bytes())
        .unwrap();
    child.wait_with_output().unwrap()
}

fn evaluate(args: &[&str], out: &Path) -> Output {
    bin()
        .args(["evaluate", "--cohort", "2", "--cohort-seed", "1603"])
        .args(["--localizer", "oracle"])
        .args(args)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap()
}

#[test]
fn a_cohort_evaluated_in_slices_and_gathered_equals_one_evaluation() {
    let d = tmp("evaluate");
    let (a, b) = (d.join("a.jsonl"), d.join("b.jsonl"));
    for (i, f) in [("0", &a), ("1", &b)] {
        ok(evaluate(
            &["--patients", i, "--rows-out", f.to_str().unwrap()],
            &d.join("slice"),
        ));
    }
    assert_eq!(std::fs::read_to_string(&a).unwrap().lines().count(), 1);
    // Given in the other order: rows are matched to patients by name.
    ok(evaluate(
        &["--from-rows", b.to_str().unwrap(), a.to_str().unwrap()],
        &d.join("gathered"),
    ));
    ok(evaluate(&[], &d.join("whole")));
    let strip_wall = |p: PathBuf| -> Vec<String> {
        std::fs::read_to_string(p)
            .unwrap()
            .lines()
            .map(|l| l.rsplit_once(',').unwrap().0.to_owned())
            .collect()
    };
    assert_eq!(
        strip_wall(d.join("gathered/patients.csv")),
        strip_wall(d.join("whole/patients.csv"))
    );
    for f in [
        "patients.md",
        "curves.csv",
        "distributions.svg",
        "success.svg",
    ] {
        assert_eq!(
            std::fs::read(d.join("gathered").join(f)).unwrap(),
            std::fs::read(d.join("whole").join(f)).unwrap(),
            "{f}"
        );
    }
    // Rows that are not exactly the patients named are refused.
    refused(
        evaluate(&["--from-rows", a.to_str().unwrap()], &d.join("x")),
        "no row for patient `clinical1603-001`",
    );
    refused(
        evaluate(
            &["--from-rows", a.to_str().unwrap(), a.to_str().unwrap()],
            &d.join("x"),
        ),
        "a second row for one patient",
    );
    let one = bin()
        .args([
            "evaluate",
            "--cohort",
            "1",
            "--cohort-seed",
            "1603",
            "--from-rows",
        ])
        .args([&a, &b])
        .arg("--out")
        .arg(d.join("x"))
        .output()
        .unwrap();
    refused(
        one,
        "hold `clinical1603-001`, which the options do not name",
    );
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn patient_ranges_are_checked() {
    let d = tmp("ranges");
    let rows = d.join("r.jsonl");
    let r = rows.to_str().unwrap();
    for bad in ["2..1", "1..3", "2", "x", "0..0"] {
        refused(
            evaluate(&["--patients", bad, "--rows-out", r], &d),
            "expected I or A..B",
        );
    }
    // Without --rows-out a slice would write tables of part of a cohort.
    refused(evaluate(&["--patients", "0"], &d), "--rows-out");
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let with_file = bin()
        .args([
            "evaluate",
            "--cohort",
            "2",
            "--patients",
            "0",
            "--rows-out",
            r,
        ])
        .arg("--scenario")
        .arg(root.join("scenarios/mild.toml"))
        .output()
        .unwrap();
    refused(with_file, "without --scenario");
    std::fs::remove_dir_all(&d).ok();
}

/// The small space the Ray Tune test uses too.
fn small_space() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("cluster/tests/small-space.toml")
}

#[test]
fn the_json_objective_is_the_in_process_tuners() {
    let d = tmp("objective");
    let space = small_space();
    let sp = space.to_str().unwrap();
    let start: serde_json::Value = serde_json::from_str(&ok(with_stdin(
        &["tune", "start"],
        &format!(r#"{{"space": "{sp}", "cohort_seed": 1603}}"#),
    )))
    .unwrap();
    let values = &start["values"];
    assert!(values["lateral.gain_near"].as_f64().unwrap() > 0.0);
    let result = ok(with_stdin(
        &["tune", "objective"],
        &format!(r#"{{"space": "{sp}", "cohort_seed": 1603, "patient": 0, "values": {values}}}"#),
    ));
    let scored: serde_json::Value = serde_json::from_str(&ok(with_stdin(
        &["tune", "score"],
        &format!(r#"{{"space": "{sp}", "results": [{result}]}}"#),
    )))
    .unwrap();
    // The in-process tuner on the same one-patient cohort: its start evaluation.
    ok(bin()
        .args([
            "tune",
            "--cohort",
            "1",
            "--cohort-seed",
            "1603",
            "--budget",
            "1",
        ])
        .args(["--space", sp, "--out"])
        .arg(d.join("tune/gains.toml"))
        .output()
        .unwrap());
    let results = std::fs::read_to_string(d.join("tune/results.jsonl")).unwrap();
    let first: serde_json::Value = serde_json::from_str(results.lines().next().unwrap()).unwrap();
    assert_eq!(first["generation"], 0);
    assert_eq!(first["score"], scored["score"]);
    assert_eq!(
        first["scenarios"][0],
        serde_json::from_str::<serde_json::Value>(&result).unwrap()
    );
    // The winner's gains, as `scan --gains` reads them.
    let gains = d.join("g.toml");
    ok(with_stdin(
        &["tune", "gains", "--out", gains.to_str().unwrap()],
        &format!(
            r#"{{"space": "{sp}", "cohort_seed": 1603, "values": {{"lateral.gain_near": 0.5, "force.v_lim_mm_s": 9.0}}}}"#
        ),
    ));
    let g = spinetwin_core::config::load_gains(&gains).unwrap();
    assert_eq!((g.lateral.gain_near, g.force.v_lim_mm_s), (0.5, 9.0));
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn bad_candidates_are_refused_with_the_key_named() {
    let d = tmp("bad");
    let space = small_space();
    let sp = space.to_str().unwrap();
    let call = |json: String| with_stdin(&["tune", "objective"], &json);
    refused(
        call(format!(
            r#"{{"space": "{sp}", "cohort_seed": 1, "patient": 0, "values": {{"lateral.gain_near": 1.0, "force.v_lim_mm_s": 9.0, "force.kp": 1.0}}}}"#
        )),
        "`values.force.kp` is not a parameter",
    );
    refused(
        call(format!(
            r#"{{"space": "{sp}", "cohort_seed": 1, "patient": 0, "values": {{"lateral.gain_near": 1.0}}}}"#
        )),
        "`values` has no `force.v_lim_mm_s`",
    );
    refused(
        call(format!(
            r#"{{"space": "{sp}", "cohort_seed": 1, "patient": 0, "values": {{"lateral.gain_near": 9.0, "force.v_lim_mm_s": 9.0}}}}"#
        )),
        "outside the space's [0.1, 4]",
    );
    refused(
        call(format!(
            r#"{{"space": "{sp}", "cohort_seed": 1, "patient": 0, "valus": {{}}}}"#
        )),
        "at `valus`",
    );
    refused(
        call(format!(
            r#"{{"space": "{sp}", "cohort_seed": 1, "values": {{"lateral.gain_near": 1.0, "force.v_lim_mm_s": 9.0}}}}"#
        )),
        "`patient`",
    );
    refused(call("not json".into()), "standard input");
    std::fs::remove_dir_all(&d).ok();
}
