//! What a scan prints and writes at the end, the same for every backend: the summary
//! table and the JSON report.

use anyhow::Result;
use spinetwin_core::report::ScanReport;
use std::path::Path;

fn fmt(v: Option<f64>, digits: usize) -> String {
    v.map_or("-".to_owned(), |v| format!("{v:.digits$}"))
}

/// The summary's heading line.
fn summary_heading(r: &ScanReport) -> String {
    let what = match r.backend.as_str() {
        "replay" => "a recorded stream played back",
        "hw" => "live devices of the rig file",
        _ => "simulated: synthetic patient and images",
    };
    format!(
        "scan of `{}` on the {} backend ({what}; localizer {})",
        r.scenario, r.backend, r.localizer
    )
}

/// Print the summary table.
pub fn print_summary(r: &ScanReport) {
    outln!("{}", summary_heading(r));
    for (k, v) in summary_rows(r) {
        outln!("  {k:<38} {v}");
    }
}

/// The angles of the summary, as the viewer shows them beside the coronal image.
pub fn angles_text(r: &ScanReport) -> String {
    let mut s = summary_heading(r);
    s.push_str("\n\n");
    for (k, v) in summary_rows(r) {
        if k.contains("SPA") || k.contains("angle") {
            s.push_str(&format!("{k}: {v}\n"));
        }
    }
    s
}

/// Wall time per frame over the whole scan, and the network's own share where the
/// localizer measures it.
fn wall_per_frame(r: &ScanReport) -> String {
    let per_frame = (r.frames > 0).then(|| 1e3 * r.wall_time_s / r.frames as f64);
    match r.metrics.localizer_latency {
        Some(l) => format!(
            "{} ms / median {:.2} ms, p90 {:.2} ms",
            fmt(per_frame, 1),
            l.median_ms,
            l.p90_ms
        ),
        None => format!("{} ms / -", fmt(per_frame, 1)),
    }
}

/// The summary table's rows.
/// " (2 by the length prior, 1 set by a region anchor)", the parts that are not zero.
fn count_notes(by_prior: Option<u32>, by_anchor: Option<u32>) -> String {
    let mut parts = Vec::new();
    if let Some(n) = by_prior.filter(|n| *n > 0) {
        parts.push(format!("{n} by the length prior"));
    }
    if let Some(n) = by_anchor.filter(|n| *n > 0) {
        parts.push(format!("{n} set by a region anchor"));
    }
    if parts.is_empty() {
        String::new()
    } else {
        format!(" ({})", parts.join(", "))
    }
}

fn summary_rows(r: &ScanReport) -> Vec<(&'static str, String)> {
    vec![
        ("completed", r.completed.to_string()),
        (
            "abort reason",
            r.abort_reason.clone().unwrap_or_else(|| "-".into()),
        ),
        (
            "came to rest",
            if r.outcome.came_to_rest {
                "yes".into()
            } else if r.outcome.stop_errors.is_empty() {
                "NO: the arm did not report rest within the settling time".into()
            } else {
                format!("NO: stopping failed: {}", r.outcome.stop_errors.join("; "))
            },
        ),
        ("scanned length", format!("{:.0} mm", r.scanned_length_mm)),
        (
            "top level (reached / counted / true)",
            format!(
                "{} / {}{} / {}",
                r.top_level_reached.map_or("-".into(), |l| l.to_string()),
                r.levels_counted.map_or("-".into(), |l| l.to_string()),
                count_notes(r.levels_counted_by_prior, r.levels_set_by_anchor),
                r.top_level_truth.map_or("-".into(), |l| l.to_string())
            ),
        ),
        (
            "counted level along the climb (truth)",
            match (r.metrics.level_agreement, r.metrics.level_within_one) {
                (Some(a), Some(b)) => format!(
                    "right on {:.0} % of frames with a process, within one level on {:.0} %",
                    100.0 * a,
                    100.0 * b
                ),
                _ => "-".into(),
            },
        ),
        ("frames", r.frames.to_string()),
        (
            "deviation from centre (truth)",
            format!(
                "mean {} mm, mean |.| {} mm, std {} mm ({} / {} / {} px)",
                fmt(r.deviation_mean_mm, 2),
                fmt(r.deviation_mean_abs_mm, 2),
                fmt(r.deviation_std_mm, 2),
                fmt(r.deviation_mean_px, 1),
                fmt(r.deviation_mean_abs_px, 1),
                fmt(r.deviation_std_px, 1)
            ),
        ),
        (
            "deviation of the Kalman path",
            format!("mean |.| {} mm", fmt(r.estimate_deviation_mean_abs_mm, 2)),
        ),
        (
            "force RMS error / max",
            format!(
                "{} N / {} N",
                fmt(r.force_rms_error_n, 2),
                fmt(r.force_max_n, 1)
            ),
        ),
        (
            "true force RMS error / max (twin)",
            format!(
                "{} N / {} N",
                fmt(r.force_true_rms_error_n, 2),
                fmt(r.force_true_max_n, 1)
            ),
        ),
        (
            "contact lost (total / longest)",
            format!("{:.2} s / {:.2} s", r.contact_lost_s, r.contact_lost_max_s),
        ),
        (
            "truth Cobb / SPA (same code on the true tips) / SPA (tip chords)",
            r.truth.as_ref().map_or("-".into(), |t| {
                let spa: Vec<String> = t
                    .spa_deg
                    .iter()
                    .map(|a| a.map_or("-".into(), |a| format!("{a:.1}")))
                    .collect();
                format!(
                    "{:.1?} deg / [{}] deg / {:.1?} deg",
                    t.cobb_deg,
                    spa.join(", "),
                    t.spa_geometric_deg
                )
            }),
        ),
        (
            "SPA measured on the path",
            r.measured.as_ref().map_or("-".into(), |m| {
                let v: Vec<String> = m
                    .spa_deg
                    .iter()
                    .zip(&m.spa_sd_deg)
                    .map(|(a, sd)| match (a, sd) {
                        (Some(a), Some(sd)) => format!("{a:.1} +/- {sd:.1}"),
                        (Some(a), None) => format!("{a:.1}"),
                        _ => "-".into(),
                    })
                    .collect();
                format!("[{}] deg", v.join(", "))
            }),
        ),
        (
            "curves found (levels as counted)",
            r.measured.as_ref().map_or("-".into(), |m| {
                if m.curves.is_empty() {
                    "none".into()
                } else {
                    m.curves
                        .iter()
                        .map(|c| c.label())
                        .collect::<Vec<_>>()
                        .join("; ")
                }
            }),
        ),
        (
            "lamina-line angle (coronal image)",
            r.measured.as_ref().and_then(|m| m.lamina.as_ref()).map_or(
                "- (needs --out)".into(),
                |l| {
                    let v: Vec<String> = l
                        .angle_deg
                        .iter()
                        .map(|a| a.map_or("-".into(), |a| format!("{a:.1}")))
                        .collect();
                    format!("[{}] deg from {} arch axes", v.join(", "), l.axes)
                },
            ),
        ),
        (
            "time (sim / wall)",
            format!(
                "{:.1} s / {:.2} s, {:.0}x real time",
                r.sim_time_s, r.wall_time_s, r.realtime_factor
            ),
        ),
        ("wall per frame (all work / network)", wall_per_frame(r)),
    ]
}

/// Write the JSON report to `path` (its folder is made) and say where it went.
pub fn write_report(path: &Path, json: &serde_json::Value) -> Result<()> {
    let text = serde_json::to_string_pretty(json)?;
    super::outputs::write_atomic(path, text.as_bytes())?;
    outln!("  report written to {}", path.display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::count_notes;

    #[test]
    fn count_notes_name_only_what_happened() {
        assert_eq!(count_notes(Some(0), Some(0)), "");
        assert_eq!(count_notes(None, None), "");
        assert_eq!(count_notes(Some(2), Some(0)), " (2 by the length prior)");
        assert_eq!(
            count_notes(Some(1), Some(1)),
            " (1 by the length prior, 1 set by a region anchor)"
        );
    }
}
