//! Physics checks of the renderer (not pixel snapshots).

use super::*;
use crate::anatomy::Anatomy;
use crate::image_truth::{frame_truth, rendered_frame_truth};
use crate::scenario::SimScenario;
use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion};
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
    let truth = rendered_frame_truth(
        &f.anatomy,
        &f.renderer,
        &Isometry3::identity(),
        &pose,
        &ProbeGeometry::default(),
        0.001,
    );
    let (u, v) = truth.sp_px.unwrap();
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
