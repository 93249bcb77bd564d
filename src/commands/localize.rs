//! `spinetwin localize`: run the ONNX localizer over a dataset folder (the layout
//! `spinetwin dataset` writes) and print its accuracy against the labels and its latency
//! per frame (preprocess + inference + peak, this machine, one thread).

use crate::localizer_arg;
use anyhow::{Context, Result, bail};
use clap::Args;
use spinetwin_core::anatomy::RegionClass;
use spinetwin_core::hal::{ImagingSettings, UltrasoundFrame};
use spinetwin_core::localizer::Localizer;
use std::path::PathBuf;
use std::time::Instant;

/// Arguments of `spinetwin localize`.
#[derive(Args, Debug)]
pub struct LocalizeArgs {
    /// Dataset folder (`labels.jsonl` and `frames/`).
    #[arg(long)]
    pub data: PathBuf,
    /// ONNX model (default: the shipped one).
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// At most this many frames (in file order).
    #[arg(long)]
    pub limit: Option<usize>,
    /// Also write the figures as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

#[derive(serde::Deserialize)]
struct Label {
    frame: String,
    x_px: Option<f64>,
    y_px: Option<f64>,
    visible: bool,
    region: RegionClass,
}

fn quantile(sorted: &[f64], q: f64) -> f64 {
    sorted
        .get(((sorted.len().saturating_sub(1)) as f64 * q).round() as usize)
        .copied()
        .unwrap_or(f64::NAN)
}

/// Run the subcommand.
pub fn run(args: LocalizeArgs) -> Result<()> {
    let mut model = localizer_arg::load_model(args.model.as_deref())?;
    let labels_path = args.data.join("labels.jsonl");
    let text = std::fs::read_to_string(&labels_path)
        .with_context(|| format!("reading {}", labels_path.display()))?;
    let mut labels = Vec::new();
    for (n, line) in text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
    {
        let l: Label = serde_json::from_str(line)
            .with_context(|| format!("{}:{}", labels_path.display(), n + 1))?;
        labels.push(l);
    }
    labels.truncate(args.limit.unwrap_or(usize::MAX));
    if labels.is_empty() {
        bail!("{} has no frames", labels_path.display());
    }
    let (mm_u, mm_v) = (80.0 / 640.0, 60.0 / 480.0);
    let (mut errors, mut latency) = (Vec::new(), Vec::new());
    let (mut tp, mut fp, mut fn_, mut region_ok) = (0usize, 0usize, 0usize, 0usize);
    for l in &labels {
        let path = args.data.join(&l.frame);
        let img = image::open(&path)
            .with_context(|| format!("reading {}", path.display()))?
            .to_luma8();
        let (w, h) = img.dimensions();
        let frame = UltrasoundFrame::new(0.0, w, h, img.into_raw(), ImagingSettings::default())
            .with_context(|| format!("{}", path.display()))?;
        let t0 = Instant::now();
        let d = model
            .localize(&frame)
            .with_context(|| format!("{}", path.display()))?;
        latency.push(t0.elapsed().as_secs_f64() * 1e3);
        let present = d.confidence > 0.5;
        match (present, l.visible) {
            (true, true) => tp += 1,
            (true, false) => fp += 1,
            (false, true) => fn_ += 1,
            _ => {}
        }
        if let (true, Some(x), Some(y)) = (l.visible, l.x_px, l.y_px) {
            errors.push(((d.u_px - x) * mm_u).hypot((d.v_px - y) * mm_v));
        }
        if d.region.is_some_and(|r| r.argmax().0 == l.region) {
            region_ok += 1;
        }
    }
    latency.sort_by(f64::total_cmp);
    let n = labels.len() as f64;
    let mean = errors.iter().sum::<f64>() / errors.len().max(1) as f64;
    let pck =
        |t: f64| errors.iter().filter(|e| **e <= t).count() as f64 / errors.len().max(1) as f64;
    let ratio = |a: usize, b: usize| if b > 0 { a as f64 / b as f64 } else { f64::NAN };
    let out = serde_json::json!({
        "model": model.name(),
        "frames": labels.len(),
        "visible_frames": errors.len(),
        "localization_error_mean_mm": mean,
        "pck_2mm": pck(2.0),
        "pck_5mm": pck(5.0),
        "detection_precision": ratio(tp, tp + fp),
        "detection_recall": ratio(tp, tp + fn_),
        "region_accuracy": region_ok as f64 / n,
        "latency_median_ms": quantile(&latency, 0.5),
        "latency_p90_ms": quantile(&latency, 0.9),
        "latency_p99_ms": quantile(&latency, 0.99),
    });
    outln!(
        "{} on {} ({} frames, synthetic images if made by `spinetwin dataset`):",
        model.name(),
        args.data.display(),
        labels.len()
    );
    outln!(
        "  localization error mean {mean:.3} mm, PCK 2 mm {:.4}, PCK 5 mm {:.4}",
        pck(2.0),
        pck(5.0)
    );
    outln!(
        "  detection precision {:.4}, recall {:.4}; region accuracy {:.4}",
        ratio(tp, tp + fp),
        ratio(tp, tp + fn_),
        region_ok as f64 / n
    );
    outln!(
        "  latency per frame (tract, preprocess + inference + peak): median {:.2} ms, p90 {:.2} ms, p99 {:.2} ms",
        quantile(&latency, 0.5),
        quantile(&latency, 0.9),
        quantile(&latency, 0.99)
    );
    if let Some(p) = &args.json {
        std::fs::write(p, serde_json::to_string_pretty(&out)?)
            .with_context(|| format!("writing {}", p.display()))?;
    }
    Ok(())
}
