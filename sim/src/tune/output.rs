//! Tuning outputs: the Markdown report and the convergence plot.

use super::run::{Evaluation, TuneOutcome};
use super::space::TuneSpace;
use image::{Rgb, RgbImage};
use std::fmt::Write;

fn opt(v: Option<f64>, digits: usize) -> String {
    v.map_or("-".to_owned(), |v| format!("{v:.digits$}"))
}

/// The report: the space, the top candidates, and the winner against the start per
/// scenario. All numbers are from simulated scans.
pub fn report_markdown(space: &TuneSpace, outcome: &TuneOutcome, plot_file: &str) -> String {
    let mut s = String::new();
    let feasible = outcome
        .evaluations
        .iter()
        .filter(|e| e.objective.is_some())
        .count();
    let _ = writeln!(s, "# Gain tuning report (simulated scans)\n");
    let _ = writeln!(
        s,
        "{} evaluations over {} generations (seed {}), {} feasible. Objective per scenario: {} x deviation (mm) + {} x force RMS error (N) + {} x contact lost (s) + {} x time (s); over scenarios {} x mean + {} x worst.\n",
        outcome.evaluations.len(),
        outcome.generations,
        space.seed,
        feasible,
        space.objective.deviation,
        space.objective.force,
        space.objective.contact,
        space.objective.time,
        1.0 - space.objective.worst_case,
        space.objective.worst_case
    );
    let names: Vec<&str> = space.param.iter().map(|p| p.name.as_str()).collect();
    let _ = writeln!(s, "## Top candidates\n");
    let _ = writeln!(
        s,
        "| rank | generation | objective | {} |",
        names.join(" | ")
    );
    let _ = writeln!(s, "|---|---|---|{}", "---|".repeat(names.len()));
    let mut ranked: Vec<&Evaluation> = outcome
        .evaluations
        .iter()
        .filter(|e| e.objective.is_some())
        .collect();
    ranked.sort_by(|a, b| {
        a.objective
            .unwrap_or(f64::INFINITY)
            .total_cmp(&b.objective.unwrap_or(f64::INFINITY))
    });
    for (i, e) in ranked.iter().take(10).enumerate() {
        let vals: Vec<String> = e.values.iter().map(|v| format!("{v:.4e}")).collect();
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} |",
            i + 1,
            e.generation,
            opt(e.objective, 4),
            vals.join(" | ")
        );
    }
    let _ = writeln!(s, "\n## Winner against the starting gains, per scenario\n");
    let _ = writeln!(
        s,
        "| scenario | gains | feasible | deviation mean abs (mm) | force RMS error (N) | force max (N) | contact lost (s) | cost |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|");
    for (label, e) in [
        ("start", Some(&outcome.start)),
        ("winner", outcome.best.as_ref()),
    ] {
        let Some(e) = e else { continue };
        for r in &e.scenarios {
            let _ = writeln!(
                s,
                "| {} | {} | {} | {} | {} | {} | {:.2} | {} |",
                r.scenario,
                label,
                if r.feasible {
                    "yes".to_owned()
                } else {
                    format!("no: {}", r.reason.clone().unwrap_or_default())
                },
                opt(r.deviation_mean_abs_mm, 3),
                opt(r.force_rms_error_n, 3),
                opt(r.force_max_n, 1),
                r.contact_lost_s,
                if r.feasible {
                    format!("{:.4}", r.cost)
                } else {
                    "-".into()
                }
            );
        }
    }
    let feasible: Vec<f64> = outcome
        .evaluations
        .iter()
        .filter_map(|e| e.objective)
        .collect();
    let (lo, hi) = feasible
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(*v), b.max(*v))
        });
    let _ = writeln!(
        s,
        "\nObjective: start {}, winner {}.\n\n![convergence]({plot_file})\n\nThe plot shows each feasible evaluation's objective (grey) and the best so far (blue) against the evaluation count (0 to {}), on a logarithmic axis from {lo:.4} (bottom) to {hi:.4} (top).",
        opt(outcome.start.objective, 4),
        opt(outcome.best.as_ref().and_then(|b| b.objective), 4),
        outcome.evaluations.len().saturating_sub(1)
    );
    s
}

fn line(img: &mut RgbImage, (x0, y0): (f64, f64), (x1, y1): (f64, f64), c: Rgb<u8>) {
    let n = ((x1 - x0).abs().max((y1 - y0).abs()).ceil() as usize).max(1);
    for i in 0..=n {
        let t = i as f64 / n as f64;
        let (x, y) = (x0 + t * (x1 - x0), y0 + t * (y1 - y0));
        if x >= 0.0 && y >= 0.0 && (x as u32) < img.width() && (y as u32) < img.height() {
            img.put_pixel(x as u32, y as u32, c);
        }
    }
}

/// The convergence plot (PNG bytes): per-evaluation objective and best so far against
/// the evaluation count, on a log objective axis (axes only; the report gives the scale).
pub fn convergence_png(outcome: &TuneOutcome) -> Result<Vec<u8>, image::ImageError> {
    let (w, h, m) = (640u32, 400u32, 40.0);
    let mut img = RgbImage::from_pixel(w, h, Rgb([255, 255, 255]));
    let values: Vec<Option<f64>> = outcome.evaluations.iter().map(|e| e.objective).collect();
    let finite: Vec<f64> = values
        .iter()
        .flatten()
        .copied()
        .filter(|v| *v > 0.0)
        .collect();
    let (lo, hi) = finite
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(*v), b.max(*v))
        });
    let (lo, hi) = if lo.is_finite() && hi > lo {
        (lo.ln(), hi.ln())
    } else {
        (0.0, 1.0)
    };
    let n = values.len().max(2) as f64;
    let px = |i: usize| m + (i as f64 / (n - 1.0)) * (f64::from(w) - 2.0 * m);
    let py = |v: f64| {
        f64::from(h)
            - m
            - (v.max(1e-12).ln() - lo) / (hi - lo).max(1e-12) * (f64::from(h) - 2.0 * m)
    };
    let axis = Rgb([0, 0, 0]);
    line(&mut img, (m, m), (m, f64::from(h) - m), axis);
    line(
        &mut img,
        (m, f64::from(h) - m),
        (f64::from(w) - m, f64::from(h) - m),
        axis,
    );
    let mut best: Option<f64> = None;
    let mut prev: Option<(f64, f64)> = None;
    for (i, v) in values.iter().enumerate() {
        if let Some(v) = v {
            let (x, y) = (px(i), py(*v));
            for dx in -1..=1 {
                for dy in -1..=1 {
                    line(
                        &mut img,
                        (x + f64::from(dx), y + f64::from(dy)),
                        (x + f64::from(dx), y + f64::from(dy)),
                        Rgb([150, 150, 150]),
                    );
                }
            }
            best = Some(best.map_or(*v, |b: f64| b.min(*v)));
        }
        if let Some(b) = best {
            let p = (px(i), py(b));
            if let Some(q) = prev {
                line(&mut img, q, (p.0, q.1), Rgb([30, 80, 220]));
                line(&mut img, (p.0, q.1), p, Rgb([30, 80, 220]));
            }
            prev = Some(p);
        }
    }
    let mut bytes = Vec::new();
    img.write_to(
        &mut std::io::Cursor::new(&mut bytes),
        image::ImageFormat::Png,
    )?;
    Ok(bytes)
}
