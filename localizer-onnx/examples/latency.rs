//! Localizer latency per frame, side by side in one process: each model file through
//! the whole graph and through the sparse input resize, interleaved in rounds so that
//! the machine's noise falls on all alike.
//!
//! `cargo run --release -p spinetwin-localizer-onnx --example latency -- DATA A.onnx [B.onnx ...]`
//! where DATA is a `spinetwin dataset` folder (its first 40 frames are used: rendered
//! frames, since the time depends on the pixels: noise frames take longer).

use spinetwin_core::hal::{ImagingSettings, UltrasoundFrame};
use spinetwin_core::localizer::Localizer;
use spinetwin_localizer_onnx::{OnnxLocalizer, PreferredPath};
use std::path::Path;
use std::time::Instant;

fn frames(dir: &Path, n: usize) -> anyhow::Result<Vec<UltrasoundFrame>> {
    let labels = std::fs::read_to_string(dir.join("labels.jsonl"))?;
    let mut out = Vec::new();
    for line in labels.lines().take(n) {
        let label: serde_json::Value = serde_json::from_str(line)?;
        let name = label["frame"]
            .as_str()
            .ok_or_else(|| anyhow::anyhow!("no frame in {line}"))?;
        let img = image::open(dir.join(name))?.into_luma8();
        let (w, h) = img.dimensions();
        out.push(UltrasoundFrame::new(
            0.0,
            w,
            h,
            img.into_raw(),
            ImagingSettings::default(),
        )?);
    }
    Ok(out)
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    anyhow::ensure!(args.len() >= 2, "usage: latency DATA A.onnx [B.onnx ...]");
    let (data, files) = (Path::new(&args[0]), &args[1..]);
    let mut runs = Vec::new();
    for f in files {
        let bytes = std::fs::read(f)?;
        for path in [PreferredPath::WholeGraph, PreferredPath::Fastest] {
            let m = OnnxLocalizer::from_bytes_with(&bytes, f, path)?;
            let label = format!("{f} [{}]", m.info().input_path);
            runs.push((label, m, Vec::new()));
        }
    }
    let frames = frames(data, 40)?;
    for round in 0..6 {
        for (_, m, times) in &mut runs {
            for f in &frames {
                let t = Instant::now();
                m.localize(f)?;
                if round > 0 {
                    times.push(t.elapsed().as_secs_f64() * 1e3);
                }
            }
        }
    }
    println!("{:>9} {:>7}  model [input path]", "median ms", "p90 ms");
    for (label, _, times) in &mut runs {
        times.sort_by(f64::total_cmp);
        let p = |q: f64| times[((times.len() - 1) as f64 * q) as usize];
        println!("{:>9.2} {:>7.2}  {label}", p(0.5), p(0.9));
    }
    Ok(())
}
