//! What streaming to Rerun costs the scan: the default scan (shipped network on rendered
//! frames, simulated moderate patient) run with and without `--rrd`, interleaved, on this
//! machine. Prints, per run, the control loop's wall time (the report's `wall_time_s`)
//! and the whole process's (with start-up, drawing the scene and the final flush), then
//! the medians and the overheads.
//!
//! `cargo bench --bench rerun_overhead` (`SPINETWIN_BENCH_PAIRS`, default 3;
//! `SPINETWIN_BENCH_ARGS` adds scan arguments, e.g. `--localizer oracle`).

use std::process::Command;
use std::time::Instant;

/// (loop wall time, process wall time) in seconds.
fn run(extra: &[String], rrd: Option<&std::path::Path>, report: &std::path::Path) -> (f64, f64) {
    let mut c = Command::new(env!("CARGO_BIN_EXE_spinetwin"));
    c.args(["scan", "--quiet", "--report"])
        .arg(report)
        .args(extra);
    if let Some(p) = rrd {
        c.arg("--rrd").arg(p);
    }
    let t0 = Instant::now();
    let out = c.output();
    let dt = t0.elapsed().as_secs_f64();
    match out {
        Ok(o) if o.status.success() => (loop_seconds(report), dt),
        Ok(o) => {
            eprintln!("scan failed: {}", String::from_utf8_lossy(&o.stderr));
            std::process::exit(1);
        }
        Err(e) => {
            eprintln!("cannot run the scan: {e}");
            std::process::exit(1);
        }
    }
}

fn loop_seconds(report: &std::path::Path) -> f64 {
    let text = std::fs::read_to_string(report).unwrap_or_default();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap_or_default();
    match v["wall_time_s"].as_f64() {
        Some(s) => s,
        None => {
            eprintln!("no wall_time_s in {}", report.display());
            std::process::exit(1);
        }
    }
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let pairs: usize = std::env::var("SPINETWIN_BENCH_PAIRS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(3)
        .max(1);
    let extra: Vec<String> = std::env::var("SPINETWIN_BENCH_ARGS")
        .map(|s| s.split_whitespace().map(str::to_owned).collect())
        .unwrap_or_default();
    let dir = std::env::temp_dir().join(format!("spinetwin-bench-{}", std::process::id()));
    if let Err(e) = std::fs::create_dir_all(&dir) {
        eprintln!("cannot create {}: {e}", dir.display());
        std::process::exit(1);
    }
    let rrd = dir.join("scan.rrd");
    let report = dir.join("report.json");
    let (mut plain, mut logged) = (Vec::new(), Vec::new());
    let (mut plain_all, mut logged_all) = (Vec::new(), Vec::new());
    for i in 0..pairs {
        let a = run(&extra, None, &report);
        let b = run(&extra, Some(&rrd), &report);
        let size = std::fs::metadata(&rrd).map(|m| m.len()).unwrap_or(0);
        println!(
            "pair {}: loop {:.2} s without, {:.2} s with --rrd; process {:.2} s / {:.2} s ({:.0} MB)",
            i + 1,
            a.0,
            b.0,
            a.1,
            b.1,
            size as f64 / 1e6
        );
        plain.push(a.0);
        logged.push(b.0);
        plain_all.push(a.1);
        logged_all.push(b.1);
    }
    let pct = |a: f64, b: f64| 100.0 * (b - a) / a;
    let (a, b) = (median(&mut plain), median(&mut logged));
    let (c, d) = (median(&mut plain_all), median(&mut logged_all));
    println!(
        "median of {pairs}: loop {a:.2} s without, {b:.2} s with --rrd ({:+.1} %); process {c:.2} s / {d:.2} s ({:+.1} %)",
        pct(a, b),
        pct(c, d)
    );
    std::fs::remove_dir_all(&dir).ok();
}
