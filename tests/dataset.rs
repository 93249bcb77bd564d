//! `spinetwin dataset`: frames and labels in the documented layout (synthetic images).

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::PathBuf;

#[test]
fn the_dataset_command_writes_frames_and_labels_in_the_documented_layout() {
    let out = std::env::temp_dir().join(format!("spinetwin-dataset-test-{}", std::process::id()));
    let scenario = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scenarios/moderate.toml");
    let run = std::process::Command::new(env!("CARGO_BIN_EXE_spinetwin"))
        .args(["dataset", "--step-mm", "15", "--scenario"])
        .arg(&scenario)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let text = std::fs::read_to_string(out.join("labels.jsonl")).unwrap();
    let labels: Vec<serde_json::Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert!(
        labels.len() >= 2 * 25,
        "two sweeps of about 30 frames: {}",
        labels.len()
    );
    let mut visible = 0;
    let mut regions = std::collections::BTreeSet::new();
    for l in &labels {
        let png = image::open(out.join(l["frame"].as_str().unwrap()))
            .unwrap()
            .to_luma8();
        assert_eq!(png.dimensions(), (640, 480));
        let region = l["region"].as_str().unwrap();
        assert!(
            ["sacrum", "lumbar", "thoracic", "gap"].contains(&region),
            "{region}"
        );
        regions.insert(region.to_owned());
        assert_eq!(l["visible"].as_bool().unwrap(), l["x_px"].is_number());
        if l["visible"].as_bool().unwrap() {
            visible += 1;
            let (x, y) = (l["x_px"].as_f64().unwrap(), l["y_px"].as_f64().unwrap());
            assert!((0.0..640.0).contains(&x) && (0.0..480.0).contains(&y));
            assert_ne!(region, "gap");
        }
        assert_eq!(l["probe_pose"].as_array().unwrap().len(), 7);
        assert_eq!(l["scenario"], "moderate-right-thoracic");
        assert!(["straight", "wander"].contains(&l["sweep"].as_str().unwrap()));
    }
    assert!(
        visible > labels.len() / 3,
        "most frames see a process: {visible} of {}",
        labels.len()
    );
    assert!(
        regions.contains("lumbar") && regions.contains("thoracic"),
        "{regions:?}"
    );
    std::fs::remove_dir_all(&out).ok();
}
