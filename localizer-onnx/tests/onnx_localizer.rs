//! The ONNX localizer against the contract, on small untrained fixtures written by
//! `train/make_fixtures.py`.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use spinetwin_core::hal::{ImagingSettings, UltrasoundFrame};
use spinetwin_core::localizer::{LocalizeError, Localizer};
use spinetwin_localizer_onnx::{InputPath, ModelError, OnnxLocalizer, PreferredPath};
use std::path::PathBuf;

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(name)
}

fn frame(w: u32, h: u32) -> UltrasoundFrame {
    let px: Vec<u8> = (0..w * h).map(|i| (i % 251) as u8).collect();
    UltrasoundFrame::new(0.0, w, h, px, ImagingSettings::default()).unwrap()
}

#[test]
fn a_model_keeping_the_contract_gives_valid_detections() {
    let mut m = OnnxLocalizer::load(&fixture("tiny-localizer.onnx"))
        .unwrap()
        .with_clock(|| 0.0);
    assert_eq!(m.name(), "tiny-localizer.onnx");
    assert_eq!(m.info().heatmap_size, 16);
    assert!(m.info().metadata["spinetwin.training"].contains("untrained"));
    let d = m.localize(&frame(640, 480)).unwrap();
    assert!(d.is_valid(), "{d:?}");
    assert!((0.0..640.0).contains(&d.u_px) && (0.0..480.0).contains(&d.v_px));
    assert!(d.region.unwrap().is_valid());
    assert_eq!(d.latency_s, Some(0.0));
    // The same frame gives the same answer.
    assert_eq!(m.localize(&frame(640, 480)).unwrap(), d);
    // The heatmap behind it: 16x16, its peak cell holds the detection.
    let h = m.heatmap().unwrap();
    assert_eq!((h.size, h.values.len()), (16, 256));
    let (i, _) = h
        .values
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(b.1))
        .unwrap();
    let (cx, cy) = ((i % 16) as f64 * 40.0, (i / 16) as f64 * 30.0);
    assert!(
        (cx - 20.0..cx + 60.0).contains(&d.u_px) && (cy - 15.0..cy + 45.0).contains(&d.v_px),
        "peak cell {i} vs detection {d:?}"
    );
}

#[test]
fn a_frame_of_another_size_is_refused_not_resized() {
    let mut m = OnnxLocalizer::load(&fixture("tiny-localizer.onnx")).unwrap();
    let e = m.localize(&frame(320, 240)).unwrap_err();
    assert!(
        matches!(
            e,
            LocalizeError::BadFrame {
                width: 320,
                height: 240,
                ..
            }
        ),
        "{e}"
    );
}

#[test]
fn mismatched_models_name_what_is_wrong_and_the_contract() {
    let e = OnnxLocalizer::load(&fixture("wrong-heatmap-size.onnx")).unwrap_err();
    let msg = e.to_string();
    assert!(matches!(e, ModelError::Contract { .. }), "{msg}");
    assert!(
        msg.contains("heatmap shape") && msg.contains("32x32"),
        "{msg}"
    );
    assert!(
        msg.contains("1x1x480x640"),
        "states the expected contract: {msg}"
    );
    let e = OnnxLocalizer::load(&fixture("no-contract.onnx")).unwrap_err();
    assert!(e.to_string().contains("no spinetwin.contract"), "{e}");
    let e = OnnxLocalizer::load(&fixture("missing.onnx")).unwrap_err();
    assert!(matches!(e, ModelError::Read { .. }), "{e}");
    // Inputs declared otherwise than the contract were once run as 1x1x480x640.
    for (file, says) in [
        ("input-224.onnx", "declared 1x1x224x224"),
        ("input-3-channels.onnx", "declared 1x3x480x640"),
        (
            "input-dynamic.onnx",
            "declared `batch` (dynamic)x1x`height` (dynamic)",
        ),
    ] {
        let e = OnnxLocalizer::load(&fixture(file)).unwrap_err();
        assert!(
            matches!(e, ModelError::Contract { .. }) && e.to_string().contains(says),
            "{file}: {e}"
        );
    }
    // An empty file says so.
    let e = OnnxLocalizer::from_bytes(&[], "empty.onnx").unwrap_err();
    assert!(e.to_string().contains("empty"), "{e}");
}

/// A frame with structure: speckle-like noise, a bright curved cap and a dark column.
fn textured_frame(seed: u32) -> UltrasoundFrame {
    let (w, h) = (640u32, 480u32);
    let mut state = seed.wrapping_mul(2_654_435_761).wrapping_add(1);
    let px: Vec<u8> = (0..w * h)
        .map(|i| {
            state ^= state << 13;
            state ^= state >> 17;
            state ^= state << 5;
            let (x, y) = (f64::from(i % w), f64::from(i / w));
            let cap = (-((x - 300.0 - f64::from(seed % 60)).powi(2) / 800.0
                + (y - 180.0 - 0.002 * (x - 300.0).powi(2)).powi(2) / 30.0))
                .exp();
            let shadow = if (x - 300.0).abs() < 25.0 && y > 190.0 {
                0.2
            } else {
                1.0
            };
            let v = (60.0 + f64::from(state % 80)) * shadow + 200.0 * cap;
            v.min(255.0) as u8
        })
        .collect();
    UltrasoundFrame::new(0.0, w, h, px, ImagingSettings::default()).unwrap()
}

#[test]
fn the_sparse_input_resize_gives_what_the_whole_graph_gives() {
    let shipped =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../assets/models/spinetwin-localizer.onnx");
    for path in [fixture("tiny-localizer.onnx"), shipped] {
        let bytes = std::fs::read(&path).unwrap();
        let name = path.display().to_string();
        let mut fast = OnnxLocalizer::from_bytes(&bytes, &name).unwrap();
        let mut whole =
            OnnxLocalizer::from_bytes_with(&bytes, &name, PreferredPath::WholeGraph).unwrap();
        assert!(
            matches!(fast.info().input_path, InputPath::SeparableResize { .. }),
            "{name}: {:?}",
            fast.info().input_path
        );
        assert_eq!(whole.info().input_path, InputPath::WholeGraph);
        for seed in 0..4 {
            let f = textured_frame(seed);
            let (a, b) = (fast.localize(&f).unwrap(), whole.localize(&f).unwrap());
            let (ha, hb) = (fast.heatmap().unwrap(), whole.heatmap().unwrap());
            let worst = ha
                .values
                .iter()
                .zip(hb.values)
                .map(|(x, y)| (x - y).abs())
                .fold(0.0f32, f32::max);
            assert!(
                worst < 1e-4,
                "{name} seed {seed}: heatmaps differ by {worst}"
            );
            assert!(
                (a.u_px - b.u_px).abs() < 0.05
                    && (a.v_px - b.v_px).abs() < 0.05
                    && (a.confidence - b.confidence).abs() < 1e-4,
                "{name} seed {seed}: {a:?} vs {b:?}"
            );
            let (ra, rb) = (a.region.unwrap().0, b.region.unwrap().0);
            assert!(
                ra.iter().zip(rb).all(|(x, y)| (x - y).abs() < 1e-4),
                "{name}: {ra:?} vs {rb:?}"
            );
        }
    }
}
