//! Physics checks of the renderer (not pixel snapshots).

use super::*;
use crate::anatomy::Anatomy;
use crate::image_truth::{frame_truth, rendered_frame_truth};
use crate::scenario::SimScenario;
use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use spinetwin_core::config::Patient;
use spinetwin_core::probe::ProbeGeometry;
use std::sync::OnceLock;

struct Fixture {
    anatomy: Anatomy,
    renderer: Renderer,
}

fn fixture() -> &'static Fixture {
    static F: OnceLock<Fixture> = OnceLock::new();
    F.get_or_init(|| {
        let text = include_str!("../../../scenarios/moderate.toml");
        let sc = SimScenario::from_toml_str(text, "moderate.toml").unwrap();
        let anatomy = Anatomy::generate(&sc.patient);
        let renderer = Renderer::new(
            Scene::new(&anatomy).unwrap(),
            RenderParams {
                seed: 5,
                ..RenderParams::default()
            },
        );
        Fixture { anatomy, renderer }
    })
}

/// A probe on the back over (x, y), pressed `press` into the skin, turned `roll` about
/// its along-spine axis (to lift one edge).
fn probe(a: &Anatomy, x: f64, y: f64, press: f64, roll: f64) -> Isometry3<f64> {
    let z = a.back.skin_z(x, y) - press;
    let r = Rotation3::from_matrix_unchecked(Matrix3::new(
        -1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, -1.0,
    ));
    let q = UnitQuaternion::from_rotation_matrix(&r)
        * UnitQuaternion::from_axis_angle(&nalgebra::Vector3::y_axis(), roll);
    Isometry3::from_parts(Translation3::new(x, y, z), q)
}

/// The labelled tip's pixel in the frame rendered at `pose`, where it is in the image.
fn tip_pixel(pose: &Isometry3<f64>) -> Option<(f64, f64)> {
    let f = fixture();
    rendered_frame_truth(
        &f.anatomy,
        &f.renderer,
        &Isometry3::identity(),
        pose,
        &ProbeGeometry::default(),
        0.001,
    )
    .sp_px
}

fn render(pose: &Isometry3<f64>) -> Vec<u8> {
    let mut img = vec![0u8; 640 * 480];
    fixture().renderer.render(pose, &mut img);
    img
}

fn mean(img: &[u8], u: std::ops::Range<usize>, v: std::ops::Range<usize>) -> f64 {
    let mut s = 0.0;
    let mut n = 0.0;
    for r in v {
        for c in u.clone() {
            s += f64::from(img[r * 640 + c]);
            n += 1.0;
        }
    }
    s / n
}

#[test]
fn bone_is_bright_and_shadows_the_tissue_below() {
    let f = fixture();
    let tip = f.anatomy.vertebrae[3].sp_tip; // L3
    let pose = probe(&f.anatomy, tip.x, tip.y, 0.004, 0.0);
    let img = render(&pose);
    let (u, v) = tip_pixel(&pose).unwrap();
    let geo = frame_truth(
        &f.anatomy,
        &Isometry3::identity(),
        &pose,
        &ProbeGeometry::default(),
        0.001,
    );
    let (u, v) = (u.round() as usize, v.round() as usize);
    let brightest = (0..480).max_by_key(|r| img[r * 640 + u]).unwrap();
    println!(
        "label v {v}, geometric {:?}, brightest row in the column {brightest}",
        geo.sp_px
    );
    // The labelled pixel lies on the bright spinous-process cap.
    let cap = (v.saturating_sub(3)..v + 4)
        .map(|r| img[r * 640 + u])
        .max()
        .unwrap();
    let above = mean(&img, u - 10..u + 10, v / 3..v / 2);
    let shadow = mean(&img, u - 6..u + 6, v + 30..v + 90);
    println!("cap {cap}, tissue above {above:.1}, shadow {shadow:.1}");
    assert!(
        f64::from(cap) > above + 60.0,
        "bone echo brighter than the soft tissue above"
    );
    assert!(
        shadow < 0.3 * above,
        "acoustic shadow far below the tissue above"
    );
}

#[test]
fn an_air_gap_blanks_its_columns() {
    let f = fixture();
    let tip = f.anatomy.vertebrae[3].sp_tip;
    // Barely pressed and rolled 15 degrees: one edge lifts off the skin.
    let img = render(&probe(&f.anatomy, tip.x, tip.y, 0.001, 15f64.to_radians()));
    let left = mean(&img, 0..60, 20..400);
    let right = mean(&img, 580..640, 20..400);
    println!("left {left:.1}, right {right:.1}");
    let (dark, lit) = if left < right {
        (left, right)
    } else {
        (right, left)
    };
    assert!(
        dark < 1.0,
        "columns under the lifted edge are black: {dark}"
    );
    assert!(lit > 20.0, "the coupled side shows tissue: {lit}");
}

#[test]
fn same_seed_same_image_and_world_fixed_speckle() {
    let f = fixture();
    let y = (f.anatomy.vertebrae[3].centre().y + f.anatomy.vertebrae[4].centre().y) / 2.0;
    let x = f.anatomy.vertebrae[3].sp_tip.x;
    let a = render(&probe(&f.anatomy, x, y, 0.003, 0.0));
    assert_eq!(
        a,
        render(&probe(&f.anatomy, x, y, 0.003, 0.0)),
        "deterministic"
    );
    // Move the probe by exactly 16 lines (5 mm) along its x axis: the overlapping tissue
    // speckles the same way, shifted by 40 columns (image +u is TCP -x).
    let shift = 16.0 * 80e-3 / 256.0;
    let pose_a = probe(&f.anatomy, x, y, 0.003, 0.0);
    let pose_b = pose_a * Translation3::new(shift, 0.0, 0.0);
    let b = render(&pose_b);
    let corr = |dx: i64| {
        let (mut sab, mut saa, mut sbb, mut sa, mut sb, mut n) = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
        for r in 60..200 {
            for c in 100..500 {
                let ca = img_at(&a, r, c);
                let cb = img_at(&b, r, (c as i64 + dx) as usize);
                sab += ca * cb;
                saa += ca * ca;
                sbb += cb * cb;
                sa += ca;
                sb += cb;
                n += 1.0;
            }
        }
        let cov = sab / n - sa / n * sb / n;
        cov / ((saa / n - (sa / n).powi(2)).sqrt() * (sbb / n - (sb / n).powi(2)).sqrt())
    };
    let aligned = corr(40);
    let unaligned = corr(0);
    println!("speckle correlation aligned {aligned:.3}, unaligned {unaligned:.3}");
    assert!(aligned > 0.8 && unaligned < 0.3, "{aligned} {unaligned}");
    // Another seed gives other speckle.
    let other = Renderer::new(
        Scene::new(&f.anatomy).unwrap(),
        RenderParams {
            seed: 6,
            ..RenderParams::default()
        },
    );
    let mut c = vec![0u8; 640 * 480];
    other.render(&pose_a, &mut c);
    assert_ne!(a, c);
}

fn img_at(img: &[u8], r: usize, c: usize) -> f64 {
    f64::from(img[r * 640 + c])
}

#[test]
fn a_straight_phantom_shows_its_process_centred() {
    let p = Patient {
        kyphosis_deg: 0.0,
        lordosis_deg: 0.0,
        ..Patient::default()
    };
    let a = Anatomy::generate(&p);
    let r = Renderer::new(Scene::new(&a).unwrap(), RenderParams::default());
    let tip = a.vertebrae[2].sp_tip;
    let pose = probe(&a, tip.x, tip.y, 0.003, 0.0);
    let mut img = vec![0u8; 640 * 480];
    r.render(&pose, &mut img);
    let truth = frame_truth(
        &a,
        &Isometry3::identity(),
        &pose,
        &ProbeGeometry::default(),
        0.001,
    );
    let (u, _) = truth.sp_px.unwrap();
    assert!((u - 320.0).abs() < 2.0);
    // The brightest column band below the skin line is the process's.
    let band = |c0: usize| mean(&img, c0..c0 + 20, 40..300);
    let centre = band(310);
    let side = band(150);
    assert!(
        centre < side,
        "the shadow under the process darkens the centre: {centre} vs {side}"
    );
}

#[test]
fn every_region_shows_a_bright_cap_over_a_column_darker_than_beside_it() {
    let f = fixture();
    for (name, k) in [("S1", 0), ("L3", 3), ("T12", 6), ("T8", 10), ("T3", 15)] {
        let tip = f.anatomy.vertebrae[k].sp_tip;
        let pose = probe(&f.anatomy, tip.x, tip.y, 0.004, 0.0);
        let img = render(&pose);
        let (u, v) = tip_pixel(&pose).expect("the tip is in the image");
        let (u, v) = (u.round() as usize, v.round() as usize);
        let cap = (v.saturating_sub(3)..v + 4)
            .map(|r| img[r * 640 + u])
            .max()
            .unwrap();
        // Below the cap: the column under the process and the tissue 4-8 mm and
        // 15-25 mm to each side, at the same depths.
        let below = (v + 30).min(470)..(v + 90).min(479);
        let column = mean(&img, u - 6..u + 6, below.clone());
        let beside = [
            mean(&img, u - 64..u - 32, below.clone()),
            mean(&img, u + 32..u + 64, below.clone()),
            mean(&img, u - 200..u - 120, below.clone()),
            mean(&img, u + 120..u + 200, below.clone()),
        ];
        let tissue = beside.iter().copied().fold(f64::INFINITY, f64::min);
        let above = mean(&img, u - 10..u + 10, v / 3..v / 2);
        println!(
            "{name}: cap {cap} at row {v}, tissue above {above:.1}, column below {column:.1}, beside {beside:.1?}"
        );
        assert!(
            f64::from(cap) > above.max(tissue) + 60.0,
            "{name}: the cap is brighter than the tissue around it"
        );
        assert!(
            column < 0.5 * tissue,
            "{name}: the column under the process is darker than the tissue beside it"
        );
    }
}

/// The image columns whose scan lines meet bone within `max` of the face, cast from the
/// face along `dir` (patient frame; `None`: along the beam), as a run around `near`.
fn bone_run(pose: &Isometry3<f64>, dir: Option<Vector3<f64>>, max: f64, near: f64) -> (f64, f64) {
    let f = fixture();
    let scene = Scene::new(&f.anatomy).unwrap();
    let p = RenderParams::default();
    let spacing = p.width / p.lines as f64;
    let beam = pose.rotation * Vector3::z();
    let d = dir.unwrap_or(beam);
    let hits: Vec<f64> = (0..p.lines)
        .filter(|&i| {
            let x_tcp = p.width / 2.0 - (i as f64 + 0.5) * spacing;
            let o = pose * Point3::new(x_tcp, 0.0, 0.0);
            first_hit(&scene.bone, [o.x, o.y, o.z], [d.x, d.y, d.z], max).is_some()
        })
        .map(|i| (i as f64 + 0.5) * 640.0 / p.lines as f64)
        .filter(|c| (c - near).abs() < 120.0)
        .collect();
    (hits[0], hits[hits.len() - 1])
}

#[test]
fn the_shadow_follows_the_beam_when_the_probe_tilts() {
    let f = fixture();
    let tip = f.anatomy.vertebrae[3].sp_tip; // L3
    for roll_deg in [-12.0f64, 12.0] {
        let pose = probe(&f.anatomy, tip.x, tip.y, 0.006, roll_deg.to_radians());
        let img = render(&pose);
        let (u, v) = tip_pixel(&pose).expect("the tip is in the image");
        // 8-14 mm under the cap: the dark run of columns around the tip's column.
        let rows = (v as usize + 64)..(v as usize + 112).min(479);
        let col = |c: usize| mean(&img, c..c + 1, rows.clone());
        let uc = u.round() as usize;
        let tissue = (mean(&img, uc - 200..uc - 120, rows.clone())
            + mean(&img, uc + 120..uc + 200, rows.clone()))
            / 2.0;
        let dark = |c: usize| col(c) < 0.3 * tissue;
        assert!(dark(uc), "roll {roll_deg}: no shadow under the tip");
        let left = (0..uc).rev().take_while(|&c| dark(c)).last().unwrap_or(uc) as f64;
        let right = (uc..640).take_while(|&c| dark(c)).last().unwrap_or(uc) as f64;
        // Where bone lies along the beam, and where it would lie below the face along
        // the patient's vertical (a shadow that ignored the tilt).
        let depth = (v + 64.0) * 0.000125;
        let beam = bone_run(&pose, None, depth, u);
        let vertical = bone_run(&pose, Some(-Vector3::z()), depth, u);
        let miss = |r: (f64, f64)| (left - r.0).abs() + (right - r.1).abs();
        println!(
            "roll {roll_deg}: shadow columns {left}-{right}; bone along the beam {beam:.1?} (off by {:.1} px), along the vertical {vertical:.1?} (off by {:.1} px)",
            miss(beam),
            miss(vertical)
        );
        assert!(
            miss(beam) < 12.0,
            "roll {roll_deg}: the shadow is where the beam meets bone"
        );
        assert!(
            miss(vertical) > 2.0 * miss(beam) + 6.0,
            "roll {roll_deg}: the shadow is not where a vertical cast would put it"
        );
    }
}

#[test]
fn a_furrow_the_face_bridges_is_imaged_through_gel() {
    use spinetwin_core::config::RegionPair;
    // A muscular back (36 mm of paraspinal muscle at the lumbar levels): a midline furrow
    // about 13 mm deep between the muscles.
    let patient = Patient {
        kyphosis_deg: 0.0,
        lordosis_deg: 0.0,
        muscle_mm: RegionPair {
            lumbar: 36.0,
            thoracic: 22.0,
        },
        ..Patient::default()
    };
    let anatomy = Anatomy::generate(&patient);
    let tip = anatomy.vertebrae[3].sp_tip;
    // The flat face resting on the higher of the two sides, 30 mm from the midline.
    let side = anatomy
        .back
        .skin_z(tip.x - 0.03, tip.y)
        .max(anatomy.back.skin_z(tip.x + 0.03, tip.y));
    let furrow = side - anatomy.back.skin_z(tip.x, tip.y);
    assert!(furrow > 0.008, "the furrow is {furrow} m deep");
    let pose = probe(
        &anatomy,
        tip.x,
        tip.y,
        anatomy.back.skin_z(tip.x, tip.y) - side + 0.001,
        0.0,
    );
    let scene = Scene::new(&anatomy).unwrap();
    let frame = |gel_furrow: f64| {
        let r = Renderer::new(
            scene.clone(),
            RenderParams {
                seed: 5,
                gel_furrow,
                ..RenderParams::default()
            },
        );
        let mut img = vec![0u8; 640 * 480];
        r.render(&pose, &mut img);
        let truth = rendered_frame_truth(
            &anatomy,
            &r,
            &Isometry3::identity(),
            &pose,
            &ProbeGeometry::default(),
            0.001,
        );
        (img, truth.sp_px)
    };
    // Dry, the centre under the furrow is air: black, and no process in the picture.
    let (dry, dry_tip) = frame(0.0);
    let centre_dry = mean(&dry, 310..330, 20..400);
    assert!(centre_dry < 1.0, "dry furrow: {centre_dry}");
    assert!(dry_tip.is_none(), "{dry_tip:?}");
    // With gel it is imaged: the gel itself anechoic under the face, then tissue, and
    // the process's cap where the truth puts it, brighter than the tissue above it.
    let (wet, wet_tip) = frame(RenderParams::default().gel_furrow);
    let (u, v) = wet_tip.expect("the process under the gel is in the picture");
    let (u, v) = (u as usize, v as usize);
    assert!((u as f64 - 320.0).abs() < 20.0, "centred: {u}");
    let gel = mean(&wet, 314..326, 2..(furrow / 2.0 / 0.000125) as usize);
    let tissue = mean(&wet, u - 8..u + 8, v / 2 + 10..v - 10);
    let cap = (v.saturating_sub(4)..v + 4)
        .map(|r| wet[r * 640 + u])
        .max()
        .unwrap();
    println!("furrow {furrow:.4} m, gel {gel:.1}, tissue {tissue:.1}, cap {cap}");
    assert!(gel < 0.3 * tissue, "the gel is anechoic: {gel} vs {tissue}");
    assert!(f64::from(cap) > tissue + 40.0, "cap {cap} over {tissue}");
    // The lines away from the furrow (beyond the lateral PSF) are as they were dry.
    for r in 0..480 {
        assert_eq!(
            &wet[r * 640..r * 640 + 100],
            &dry[r * 640..r * 640 + 100],
            "row {r}"
        );
    }
}

#[test]
fn a_buffer_longer_than_the_image_gets_the_image_in_its_first_rows() {
    // `spinetwin bench --render` once passed a 640x480 buffer whatever the probe, and a
    // smaller image's renderer indexed rows it does not have.
    let f = fixture();
    let tip = f.anatomy.vertebrae[4].sp_tip;
    let pose = probe(
        &f.anatomy,
        f.anatomy.back.midline(tip.y).x,
        tip.y,
        0.004,
        0.0,
    );
    let small = Renderer::new(
        Scene::new(&f.anatomy).unwrap(),
        RenderParams {
            width_px: 320,
            height_px: 200,
            seed: 5,
            ..RenderParams::default()
        },
    );
    let mut exact = vec![0u8; 320 * 200];
    small.render(&pose, &mut exact);
    let mut long = vec![7u8; 640 * 480];
    small.render(&pose, &mut long);
    assert_eq!(&long[..exact.len()], &exact[..]);
    assert!(long[exact.len()..].iter().all(|&v| v == 7));
    assert!(exact.iter().any(|&v| v > 0));
}
