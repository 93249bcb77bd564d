//! Gain tuning end to end: from deliberately poor gains to good ones on two scenarios,
//! a resumed run replaying an earlier one's results, and the CLI's outputs. Simulated scans with the
//! oracle localizer.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use spinetwin_sim::expect::check_expect;
use spinetwin_sim::scan::run_sim_scan;
use spinetwin_sim::scenario::{SimScenario, load_sim_scenario};
use spinetwin_sim::tune::{TuneOutcome, TuneRun, TuneSpace};
use std::collections::HashMap;
use std::path::PathBuf;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A shortened copy of a shipped scenario (150 mm of the lumbar spine, 1 mm breathing)
/// with poor gains: force Kp ten times too small, lateral gains five times too small.
fn poor(name: &str, length_mm: f64) -> SimScenario {
    let mut s = load_sim_scenario(&root().join("scenarios").join(format!("{name}.toml"))).unwrap();
    s.scan.length_mm = Some(length_mm);
    s.expect.top_level = None;
    s.patient.breathing.amplitude_mm = 1.0;
    s.gains.force.kp /= 10.0;
    s.gains.lateral.gain_near /= 5.0;
    s.gains.lateral.gain_far /= 5.0;
    s
}

fn space(text_changes: &[(&str, &str)]) -> TuneSpace {
    let mut text = std::fs::read_to_string(root().join("examples/tune/space.toml")).unwrap();
    for (a, b) in text_changes {
        text = text.replace(a, b);
    }
    TuneSpace::from_toml_str(&text, "space.toml").unwrap()
}

fn run(
    space: &TuneSpace,
    scenarios: &[SimScenario],
    budget: usize,
    recorded: HashMap<String, spinetwin_sim::tune::Evaluation>,
) -> TuneOutcome {
    let run = TuneRun {
        space,
        scenarios,
        start: scenarios[0].gains.clone(),
        budget,
        recorded,
    };
    run.run(&|_, _| {}).unwrap()
}

#[test]
fn from_poor_gains_to_gains_that_pass_the_scenarios() {
    let scenarios = [poor("mild", 150.0), poor("lordotic", 150.0)];
    let space = space(&[]);
    let outcome = run(&space, &scenarios, 40, HashMap::new());
    let start = outcome
        .start
        .objective
        .expect("the poor start is feasible, only bad");
    let best = outcome.best.as_ref().unwrap().objective.unwrap();
    println!(
        "objective: start {start:.4}, best {best:.4} after {} evaluations",
        outcome.evaluations.len()
    );
    assert!(
        best <= 0.7 * start,
        "at least 30% better: {best} vs {start}"
    );
    // The winner passes each scenario's [expect] criteria when scanned again.
    let gains = outcome.best_gains.unwrap();
    for base in &scenarios {
        let mut s = base.clone();
        s.gains = gains.clone();
        let r = run_sim_scan(&s, &mut ()).unwrap().report;
        let failures = check_expect(&s.expect, &r.outcome, &r.metrics, r.top_level_truth);
        assert!(failures.is_empty(), "{}: {failures:?}", s.name);
        let mut with_poor = base.clone();
        with_poor.gains = scenarios[0].gains.clone();
        let before = run_sim_scan(&with_poor, &mut ()).unwrap().report;
        assert!(r.deviation_mean_abs_mm.unwrap() < before.deviation_mean_abs_mm.unwrap());
    }
    assert!(
        outcome.evaluations.len() <= 41 + 8,
        "within the budget (one generation of slack)"
    );
}

#[test]
fn a_resumed_run_replays_the_recorded_results_and_ends_as_a_whole_run() {
    let scenarios = [poor("mild", 40.0)];
    let space = space(&[("population = 8", "population = 4")]);
    let whole = run(&space, &scenarios, 12, HashMap::new());
    let first = run(&space, &scenarios, 6, HashMap::new());
    assert!(first.evaluations.len() < whole.evaluations.len());
    // Mark one recorded result (a field the search does not read): if the resumed run
    // scanned it again instead of replaying it, the mark would be gone.
    let mut recorded: HashMap<_, _> = first
        .evaluations
        .iter()
        .map(|e| (e.key.clone(), e.clone()))
        .collect();
    let marked = first.evaluations[1].key.clone();
    recorded.get_mut(&marked).unwrap().scenarios[0].sim_time_s = -1.0;
    let resumed = run(&space, &scenarios, 12, recorded);
    assert_eq!(resumed.evaluations.len(), whole.evaluations.len());
    for (r, w) in resumed.evaluations.iter().zip(&whole.evaluations) {
        if r.key == marked {
            assert_eq!(
                r.scenarios[0].sim_time_s, -1.0,
                "replayed, not scanned again"
            );
        } else {
            assert_eq!(r, w, "same candidates, same results");
        }
    }
    assert_eq!(resumed.best_gains, whole.best_gains);
}

#[test]
fn the_cli_writes_gains_that_scan_accepts_and_a_report_and_plot() {
    let dir = std::env::temp_dir().join(format!("spinetwin-tune-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let s = poor("phantom", 30.0);
    let scenario = dir.join("short.toml");
    std::fs::write(&scenario, s.to_toml().unwrap()).unwrap();
    let space_file = dir.join("space.toml");
    let text = std::fs::read_to_string(root().join("examples/tune/space.toml"))
        .unwrap()
        .replace("population = 8", "population = 4");
    std::fs::write(&space_file, text).unwrap();
    let bin = env!("CARGO_BIN_EXE_spinetwin");
    let gains = dir.join("gains.toml");
    let out = std::process::Command::new(bin)
        .args(["tune", "--budget", "8", "--scenario"])
        .arg(&scenario)
        .arg("--space")
        .arg(&space_file)
        .arg("--out")
        .arg(&gains)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report = std::fs::read_to_string(dir.join("report.md")).unwrap();
    assert!(
        report.contains("Top candidates") && report.contains("Winner against the starting gains")
    );
    let png = std::fs::read(dir.join("convergence.png")).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    let scan = std::process::Command::new(bin)
        .args(["scan", "--quiet", "--scenario"])
        .arg(&scenario)
        .arg("--gains")
        .arg(&gains)
        .arg("--report")
        .arg(dir.join("report.json"))
        .output()
        .unwrap();
    assert!(
        scan.status.success(),
        "{}",
        String::from_utf8_lossy(&scan.stderr)
    );
    // A bad search space is refused with the key named.
    std::fs::write(
        &space_file,
        "[[param]]\nname = \"force.kx\"\nmin = 1\nmax = 2\n",
    )
    .unwrap();
    let bad = std::process::Command::new(bin)
        .args(["tune", "--budget", "4", "--scenario"])
        .arg(&scenario)
        .arg("--space")
        .arg(&space_file)
        .output()
        .unwrap();
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("param[0].name"));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn tuning_from_the_papers_gains_on_a_hard_generated_patient_reaches_a_feasible_set() {
    // A patient of the tests' cohort on which the paper's gains reach F_crit: with a flat
    // penalty every candidate near the start looks the same; graded by how far the climb
    // got and how far over F_crit it went, the search climbs out.
    let dir = std::env::temp_dir().join(format!("spinetwin-tune-hard-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let space = dir.join("space.toml");
    std::fs::write(
        &space,
        "seed = 3\npopulation = 6\nsigma = 0.3\n[[param]]\nname = \"force.kp\"\nmin = 1e-4\nmax = 2e-2\nscale = \"log\"\n[[param]]\nname = \"force.v_lim_mm_s\"\nmin = 1\nmax = 40\n",
    )
    .unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_spinetwin"))
        .args([
            "tune",
            "--cohort",
            "1",
            "--cohort-seed",
            "1603",
            "--budget",
            "12",
            "--validate",
            "2",
            "--validate-seed",
            "1602",
            "--space",
        ])
        .arg(&space)
        .arg("--start")
        .arg(root().join("examples/gains/paper.toml"))
        .arg("--out")
        .arg(dir.join("gains.toml"))
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    println!("{stdout}");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        stdout.contains("start objective infeasible"),
        "the paper's gains were meant to fail here"
    );
    assert!(
        dir.join("gains.toml").exists() && !stdout.contains("best infeasible"),
        "no feasible candidate found"
    );
    let validation = std::fs::read_to_string(dir.join("validation.md")).unwrap();
    assert!(
        validation.contains("Validation, start gains")
            && validation.contains("Validation, best gains"),
        "{validation}"
    );
    // The validation seed must differ from the tuning seed.
    let refused = std::process::Command::new(env!("CARGO_BIN_EXE_spinetwin"))
        .args([
            "tune",
            "--cohort",
            "1",
            "--cohort-seed",
            "7",
            "--validate",
            "1",
            "--validate-seed",
            "7",
            "--space",
        ])
        .arg(&space)
        .output()
        .unwrap();
    assert!(!refused.status.success());
    assert!(String::from_utf8_lossy(&refused.stderr).contains("never saw"));
    std::fs::remove_dir_all(&dir).ok();
}
