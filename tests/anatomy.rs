//! Every scenario's generated anatomy: Cobb angles as requested, spinous processes under
//! the skin at plausible depths, bone inside the back, balanced spine; and the
//! `spinetwin anatomy` export.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use spinetwin_core::anatomy::SpineRegion;
use spinetwin_sim::anatomy::Anatomy;
use spinetwin_sim::scenario::{SimScenario, load_sim_scenario};
use std::path::PathBuf;

fn scenarios() -> Vec<(PathBuf, SimScenario)> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scenarios");
    let mut out: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .map(|p| {
            let s = load_sim_scenario(&p).unwrap();
            (p, s)
        })
        .collect();
    out.sort_by(|a, b| a.0.cmp(&b.0));
    assert!(
        out.len() >= 5,
        "phantom, mild, moderate, severe, lordotic at least"
    );
    out
}

#[test]
fn cobb_angle_measured_on_the_geometry_is_within_one_degree() {
    for (path, s) in scenarios() {
        let a = Anatomy::generate(&s.patient);
        assert_eq!(a.truth.curves.len(), s.patient.curve.len());
        for c in &a.truth.curves {
            let err = (c.cobb_deg - c.cobb_requested_deg).abs();
            println!(
                "{}: {}-{}: Cobb {:.2} (asked {}), SPA {:.2}",
                path.display(),
                c.lower,
                c.upper,
                c.cobb_deg,
                c.cobb_requested_deg,
                c.spa_deg
            );
            assert!(
                err <= 1.0,
                "{}: Cobb {} vs {}",
                path.display(),
                c.cobb_deg,
                c.cobb_requested_deg
            );
            // The spinous-process angle reads smaller than Cobb, but is not zero.
            assert!(
                c.spa_deg > 0.2 * c.cobb_deg && c.spa_deg < c.cobb_deg,
                "{}: SPA {}",
                path.display(),
                c.spa_deg
            );
        }
    }
}

#[test]
fn spinous_process_tips_lie_under_the_skin_at_plausible_depths() {
    for (path, s) in scenarios() {
        let a = Anatomy::generate(&s.patient);
        for l in &a.truth.levels {
            let (lo, hi) = match l.region {
                SpineRegion::Thoracic => (5.0, 20.0),
                SpineRegion::Lumbar => (10.0, 35.0),
                SpineRegion::Sacrum => (5.0, 40.0),
            };
            assert!(
                (lo..=hi).contains(&l.sp_depth_mm),
                "{}: {} tip {:.1} mm deep, plausible {lo}-{hi}",
                path.display(),
                l.level,
                l.sp_depth_mm
            );
            // At least skin plus fat over the tip.
            let fat = spinetwin_sim::anatomy::at_level(&s.patient.fat_mm, l.level);
            assert!(
                l.sp_depth_mm >= s.patient.skin_mm + fat - 0.5,
                "{}: {}",
                path.display(),
                l.level
            );
        }
    }
}

#[test]
fn all_bone_lies_inside_the_back() {
    for (path, s) in scenarios() {
        let a = Anatomy::generate(&s.patient);
        let skin = a.back.skin_thickness();
        for v in &a.vertebrae {
            for p in &v.mesh.vertices {
                let margin = a.back.skin_z(p.x, p.y) - p.z;
                assert!(
                    margin > skin,
                    "{}: {} vertex {:?} only {:.1} mm under the skin",
                    path.display(),
                    v.level,
                    p,
                    margin * 1e3
                );
            }
        }
    }
}

#[test]
fn spine_is_balanced_and_sagittal_profile_follows_the_scenario() {
    for (path, s) in scenarios() {
        let a = Anatomy::generate(&s.patient);
        let (s1, t1) = (a.vertebrae[0].centre(), a.vertebrae[17].centre());
        assert!(
            (t1.x - s1.x).abs() < 1e-3 && (t1.z - s1.z).abs() < 1e-3,
            "{}: T1 above S1",
            path.display()
        );
        let t = &a.truth;
        assert!(
            (t.kyphosis_deg - s.patient.kyphosis_deg).abs() <= 1.0,
            "{}: kyphosis {}",
            path.display(),
            t.kyphosis_deg
        );
        assert!(
            (t.lordosis_deg - s.patient.lordosis_deg).abs() <= 1.0,
            "{}: lordosis {}",
            path.display(),
            t.lordosis_deg
        );
    }
}

#[test]
fn the_anatomy_command_writes_meshes_and_truth() {
    let out = std::env::temp_dir().join(format!("spinetwin-anatomy-test-{}", std::process::id()));
    let scenario = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scenarios/severe.toml");
    let status = std::process::Command::new(env!("CARGO_BIN_EXE_spinetwin"))
        .args(["anatomy", "--scenario"])
        .arg(&scenario)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        status.status.success(),
        "{}",
        String::from_utf8_lossy(&status.stderr)
    );
    let truth: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("truth.json")).unwrap()).unwrap();
    assert_eq!(truth["scenario"], "severe-right-thoracic");
    assert_eq!(truth["truth"]["levels"].as_array().unwrap().len(), 18);
    let cobb = truth["truth"]["cobb_deg"].as_array().unwrap();
    assert!((cobb[0].as_f64().unwrap() - 60.0).abs() <= 1.0);
    let spine = std::fs::read_to_string(out.join("spine.obj")).unwrap();
    assert_eq!(spine.lines().filter(|l| l.starts_with("o ")).count(), 18);
    let faces = spine.lines().filter(|l| l.starts_with("f ")).count();
    let verts = spine.lines().filter(|l| l.starts_with("v ")).count();
    assert!(faces > 18 * 50);
    // Every face index refers to a vertex in the file.
    for l in spine.lines().filter(|l| l.starts_with("f ")) {
        assert!(
            l.split_whitespace()
                .skip(1)
                .all(|i| (1..=verts).contains(&i.parse::<usize>().unwrap()))
        );
    }
    let skin = std::fs::read_to_string(out.join("skin.obj")).unwrap();
    assert!(skin.lines().filter(|l| l.starts_with("v ")).count() > 10_000);
    std::fs::remove_dir_all(&out).ok();
}
