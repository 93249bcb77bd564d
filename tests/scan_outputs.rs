//! What `spinetwin scan` does at its edges: exit codes that tell a completed scan (0)
//! from an aborted one (2) and from an error (1); outputs that clash, exist or cannot be
//! written refused before the scan starts; the report written atomically.
//!
//! Simulated scans (synthetic patient, oracle localizer), 30 mm long.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::{Path, PathBuf};
use std::process::Command;

fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("spinetwin-outputs-{}-{name}", std::process::id()));
    std::fs::remove_dir_all(&d).ok();
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The mild patient, 30 mm of climb, with `extra` appended.
fn scenario(d: &Path, extra: &str) -> PathBuf {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(root.join("scenarios/mild.toml")).unwrap();
    let text = text.replace("top = \"T1\"", "top = \"T1\"\nlength_mm = 30");
    assert!(text.contains("length_mm = 30"));
    let p = d.join("short.toml");
    std::fs::write(&p, format!("{text}\n{extra}")).unwrap();
    p
}

fn scan(args: &[&std::ffi::OsStr]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_spinetwin"))
        .args(["scan", "--quiet", "--localizer", "oracle"])
        .args(args)
        .output()
        .unwrap()
}

fn os(s: &str) -> &std::ffi::OsStr {
    s.as_ref()
}

#[test]
fn exit_codes_tell_completed_from_aborted_from_error() {
    let d = dir("codes");
    let ok = scenario(&d, "");
    let report = d.join("ok.json");
    let r = scan(&[
        os("--scenario"),
        ok.as_os_str(),
        os("--report"),
        report.as_os_str(),
    ]);
    assert_eq!(
        r.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&r.stderr)
    );
    // A one-sample force spike above F_crit on the climb (`duration_s = 0`, which once
    // fell between two samples and never fired): the procedure aborts; the report says
    // so, and when the fault took effect.
    let d2 = dir("codes-abort");
    let spiked = scenario(
        &d2,
        "[[sim.fault]]\nkind = \"spike\"\nat_s = 6.0\nduration_s = 0.0\nmagnitude_n = 60.0\n",
    );
    let report = d2.join("aborted.json");
    let r = scan(&[
        os("--scenario"),
        spiked.as_os_str(),
        os("--report"),
        report.as_os_str(),
    ]);
    assert_eq!(
        r.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&r.stderr)
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    assert_eq!(json["completed"], false);
    let took = json["sim"]["faults"][0]["took_effect_at_s"]
        .as_f64()
        .unwrap();
    // The 6.0 s sample (its time carries rounding), or the next.
    assert!((6.0 - 1e-6..6.011).contains(&took), "{took}");
    assert_eq!(json["sim"]["faults"][0]["kind"], "spike");
    // An error: no such scenario.
    let r = scan(&[os("--scenario"), d.join("none.toml").as_os_str()]);
    assert_eq!(r.status.code(), Some(1));
    std::fs::remove_dir_all(&d).ok();
    std::fs::remove_dir_all(&d2).ok();
}

#[test]
fn outputs_that_clash_exist_or_cannot_be_written_are_refused_before_the_scan() {
    let d = dir("refuse");
    let s = scenario(&d, "");
    let same = d.join("x.mcap");
    // --record X --report X: one would replace the other.
    let r = scan(&[
        os("--scenario"),
        s.as_os_str(),
        os("--record"),
        same.as_os_str(),
        os("--report"),
        d.join(".").join("x.mcap").as_os_str(),
    ]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert_eq!(r.status.code(), Some(1), "{err}");
    assert!(
        err.contains("--report and --record both name") || err.contains("both name"),
        "{err}"
    );
    assert!(!same.exists(), "nothing is written");
    // An earlier recording is not truncated without --force.
    std::fs::write(&same, b"an earlier recording").unwrap();
    let report = d.join("r.json");
    let args = [
        os("--scenario"),
        s.as_os_str(),
        os("--record"),
        same.as_os_str(),
        os("--report"),
        report.as_os_str(),
    ];
    let r = scan(&args);
    let err = String::from_utf8_lossy(&r.stderr);
    assert_eq!(r.status.code(), Some(1), "{err}");
    assert!(err.contains("exists") && err.contains("--force"), "{err}");
    assert_eq!(std::fs::read(&same).unwrap(), b"an earlier recording");
    assert!(!report.exists());
    let mut forced = args.to_vec();
    forced.push(os("--force"));
    let r = scan(&forced);
    assert_eq!(
        r.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&r.stderr)
    );
    assert!(std::fs::metadata(&same).unwrap().len() > 1000);
    // --out onto an earlier scan.
    let out = d.join("out");
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("report.json"), b"{}").unwrap();
    let r = scan(&[
        os("--scenario"),
        s.as_os_str(),
        os("--out"),
        out.as_os_str(),
    ]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        r.status.code() == Some(1) && err.contains("--out (report.json)"),
        "{err}"
    );
    assert_eq!(std::fs::read(out.join("report.json")).unwrap(), b"{}");
    // A folder that takes no file: refused at once, before the scan.
    let t0 = std::time::Instant::now();
    let r = scan(&[
        os("--scenario"),
        s.as_os_str(),
        os("--report"),
        os("/proc/spinetwin/report.json"),
    ]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert_eq!(r.status.code(), Some(1), "{err}");
    assert!(err.contains("--report"), "{err}");
    assert!(t0.elapsed().as_secs_f64() < 5.0);
    // No temporary file is left beside a report.
    let left: Vec<String> = std::fs::read_dir(&d)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains(".tmp-") || n.contains("write-check"))
        .collect();
    assert!(left.is_empty(), "{left:?}");
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn ctrl_c_or_sigterm_on_a_simulated_scan_is_the_operators_stop_with_report_and_footer() {
    let d = dir("sigint");
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    for signal in ["-INT", "-TERM"] {
        let report = d.join(format!("r{signal}.json"));
        let record = d.join(format!("r{signal}.mcap"));
        // The rendered, network-localized scan runs a few times faster than real time:
        // long enough to be stopped mid-climb.
        let child = Command::new(env!("CARGO_BIN_EXE_spinetwin"))
            .args(["scan", "--quiet", "--scenario"])
            .arg(root.join("scenarios/mild.toml"))
            .arg("--report")
            .arg(&report)
            .arg("--record")
            .arg(&record)
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        std::thread::sleep(std::time::Duration::from_secs(3));
        let sent = Command::new("kill")
            .args([signal, &child.id().to_string()])
            .status()
            .unwrap();
        assert!(sent.success());
        let out = child.wait_with_output().unwrap();
        let text = String::from_utf8_lossy(&out.stdout);
        assert_eq!(
            out.status.code(),
            Some(2),
            "{signal}: {text}{}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(text.contains("stopped by the operator"), "{text}");
        assert!(
            text.contains("came to rest                           yes"),
            "{text}"
        );
        let json: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
        assert_eq!(json["outcome"]["abort_reason"]["kind"], "operator");
        assert_eq!(json["outcome"]["came_to_rest"], true);
        // The recording has its footer: it reads whole.
        let bytes = std::fs::read(&record).unwrap();
        let rec = spinetwin_recording::replay::Recording::read(&bytes, "r.mcap").unwrap();
        assert_eq!(rec.truncated, None, "{signal}");
        assert!(!rec.frames.is_empty());
    }
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn options_that_would_be_ignored_are_refused() {
    let d = dir("ignored");
    let s = scenario(&d, "");
    // `--model` with `--localizer oracle`: the model would not be used.
    let r = scan(&[os("--scenario"), s.as_os_str(), os("--model"), os("x.onnx")]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert_eq!(r.status.code(), Some(1), "{err}");
    assert!(err.contains("--localizer oracle uses none"), "{err}");
    // `--record` on a replay: nothing live to record.
    let r = Command::new(env!("CARGO_BIN_EXE_spinetwin"))
        .args([
            "scan",
            "--backend",
            "replay",
            "--recording",
            "a.mcap",
            "--record",
        ])
        .arg(d.join("b.mcap"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&r.stderr);
    assert_eq!(r.status.code(), Some(1), "{err}");
    assert!(err.contains("a replay has none"), "{err}");
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn check_refuses_what_scan_would() {
    let d = dir("check");
    let check = |p: &Path| {
        Command::new(env!("CARGO_BIN_EXE_spinetwin"))
            .arg("check")
            .arg(p)
            .output()
            .unwrap()
    };
    // A model file that does not exist.
    let s = scenario(&d, "[localizer]\nmodel = \"no-such-model.onnx\"\n");
    let r = check(&s);
    let out = String::from_utf8_lossy(&r.stdout);
    assert_eq!(r.status.code(), Some(1), "{out}");
    assert!(
        out.contains("localizer.model") && out.contains("no-such-model.onnx"),
        "{out}"
    );
    // A duration no scan can run in.
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(root.join("scenarios/mild.toml")).unwrap();
    let p = d.join("short-time.toml");
    std::fs::write(
        &p,
        text.replace("top = \"T1\"", "top = \"T1\"\nmax_duration_s = 1e-9"),
    )
    .unwrap();
    let r = check(&p);
    let out = String::from_utf8_lossy(&r.stdout);
    assert_eq!(r.status.code(), Some(1), "{out}");
    assert!(out.contains("scan.max_duration_s"), "{out}");
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn a_rig_that_requires_its_recording_refuses_a_scan_without_one() {
    let d = dir("required");
    let rig = d.join("rig.toml");
    std::fs::write(
        &rig,
        "[robot]\nhost = \"127.0.0.1\"\n[force]\nlink = \"urcap\"\n[frames]\nsource = \"openigtlink\"\n[recording]\nrequired = true\n",
    )
    .unwrap();
    let r = Command::new(env!("CARGO_BIN_EXE_spinetwin"))
        .args(["scan", "--backend", "hw", "--rig"])
        .arg(&rig)
        .arg("--report")
        .arg(d.join("r.json"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&r.stderr);
    assert_eq!(r.status.code(), Some(1), "{err}");
    assert!(
        err.contains("recording.required = true") && err.contains("--record"),
        "{err}"
    );
    assert!(err.contains("nothing was moved"), "{err}");
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn a_replay_of_a_damaged_recording_says_corrupt_at_its_offset_and_reads_no_damaged_force() {
    let d = dir("damaged");
    let s = scenario(&d, "");
    let (record, live) = (d.join("r.mcap"), d.join("live.json"));
    let r = scan(&[
        os("--scenario"),
        s.as_os_str(),
        os("--record"),
        record.as_os_str(),
        os("--report"),
        live.as_os_str(),
    ]);
    assert_eq!(r.status.code(), Some(0), "{r:?}");
    // One bit of one force sample in the middle of the file.
    let mut bytes = std::fs::read(&record).unwrap();
    let needle = b"\"force\":[";
    let at = bytes[bytes.len() / 2..]
        .windows(needle.len())
        .position(|w| w == needle)
        .expect("a force sample in the second half")
        + bytes.len() / 2
        + needle.len();
    bytes[at] ^= 0x01;
    let damaged = d.join("damaged.mcap");
    std::fs::write(&damaged, &bytes).unwrap();
    let report = d.join("replay.json");
    let r = Command::new(env!("CARGO_BIN_EXE_spinetwin"))
        .args(["scan", "--quiet", "--backend", "replay", "--recording"])
        .arg(&damaged)
        .args(["--localizer", "oracle", "--report"])
        .arg(&report)
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&r.stdout);
    assert!(out.contains("CORRUPT at byte"), "{out}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    let damage = json["recording_damage"].as_array().unwrap();
    let offset = damage[0]["offset"].as_u64().unwrap() as usize;
    assert!(
        offset <= at,
        "damage reported at {offset}, the flip is at {at}"
    );
    assert!(json["recording_recovered_after_damage"].as_u64().unwrap() > 0);
    // The stream ends at the damage: the replay cannot complete the scan (exit 2 or 1,
    // never a completed scan), and it says why.
    assert_ne!(r.status.code(), Some(0), "{out}");
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn a_closed_console_pipe_does_not_end_the_scan_before_its_report() {
    // `spinetwin scan | head -1`: the reader goes away before the scan prints. Rust
    // ignores SIGPIPE, so `println!` used to panic there (exit 101, no report).
    let d = dir("pipe");
    let s = scenario(&d, "");
    let report = d.join("report.json");
    let mut child = Command::new(env!("CARGO_BIN_EXE_spinetwin"))
        .args(["scan", "--localizer", "oracle", "--scenario"])
        .arg(&s)
        .arg("--report")
        .arg(&report)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert_eq!(out.status.code(), Some(0), "{stderr}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    assert_eq!(json["completed"], true);
    std::fs::remove_dir_all(&d).ok();
}
