//! Pictures of an evaluation (SVG): each metric's distribution per severity class, and
//! the success rate per class.

use super::PatientRow;
use crate::cohort::Severity;
use plotters::prelude::*;

/// A drawing failed (the SVG backend writes into a string, so only a bad range fails).
#[derive(Debug, thiserror::Error)]
#[error("drawing {what}: {detail}")]
pub struct PlotError {
    /// Which plot.
    pub what: &'static str,
    /// What the backend said.
    pub detail: String,
}

fn err<E: std::fmt::Debug>(what: &'static str) -> impl Fn(E) -> PlotError {
    move |e| PlotError {
        what,
        detail: format!("{e:?}"),
    }
}

/// One panel: every scan's value as a dot over its class (jittered), failed scans as red
/// crosses at the top, and the target as a dashed line where there is one.
struct Panel<'a> {
    title: &'a str,
    unit: &'a str,
    value: fn(&PatientRow) -> Option<f64>,
    /// Per class, the target line (for example the deviation bound).
    target: [Option<f64>; 3],
    /// Only rows this keeps.
    applies: fn(&PatientRow) -> bool,
    /// The value counts for every scan, aborted or not (the force maximum); otherwise a
    /// scan that did not succeed is drawn as a failure.
    whole_scan: bool,
}

fn class_x(s: Severity) -> f64 {
    match s {
        Severity::Mild => 0.0,
        Severity::Moderate => 1.0,
        Severity::Severe => 2.0,
    }
}

fn jitter(name: &str) -> f64 {
    let h = name.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    });
    (h % 1000) as f64 / 1000.0 * 0.5 - 0.25
}

fn draw_panel(
    area: &DrawingArea<SVGBackend<'_>, plotters::coord::Shift>,
    rows: &[PatientRow],
    p: &Panel<'_>,
) -> Result<(), PlotError> {
    let kept: Vec<&PatientRow> = rows.iter().filter(|r| (p.applies)(r)).collect();
    let finite: Vec<f64> = kept
        .iter()
        .filter(|r| r.success() || p.whole_scan)
        .filter_map(|r| (p.value)(r))
        .collect();
    let top = finite
        .iter()
        .copied()
        .chain(p.target.iter().flatten().copied())
        .fold(0.0_f64, f64::max)
        .max(1e-3)
        * 1.15;
    let mut chart = ChartBuilder::on(area)
        .caption(p.title, ("sans-serif", 17))
        .margin(8)
        .x_label_area_size(28)
        .y_label_area_size(48)
        .build_cartesian_2d(-0.5f64..2.5f64, 0.0..top * 1.08)
        .map_err(err("a panel"))?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(3)
        .x_label_formatter(&|x| {
            match x.round() as i64 {
                0 => Severity::Mild.label(),
                1 => Severity::Moderate.label(),
                2 => Severity::Severe.label(),
                _ => "",
            }
            .to_owned()
        })
        .y_desc(p.unit)
        .draw()
        .map_err(err("a panel's axes"))?;
    for (k, target) in p.target.iter().enumerate() {
        if let Some(t) = target {
            let x = k as f64;
            chart
                .draw_series(DashedLineSeries::new(
                    [(x - 0.45, *t), (x + 0.45, *t)],
                    6,
                    4,
                    RGBColor(30, 140, 60).stroke_width(2),
                ))
                .map_err(err("a target"))?;
        }
    }
    let ok_dots = kept.iter().filter_map(|r| {
        let counts = r.success() || p.whole_scan;
        let v = (p.value)(r).filter(|_| counts)?;
        Some(Circle::new(
            (class_x(r.severity) + jitter(&r.name), v),
            3,
            RGBColor(40, 80, 220).filled(),
        ))
    });
    chart.draw_series(ok_dots).map_err(err("the scans"))?;
    let failed = kept.iter().filter_map(|r| {
        let counts = r.success() || p.whole_scan;
        ((p.value)(r).is_none() || !counts).then(|| {
            Cross::new(
                (class_x(r.severity) + jitter(&r.name), top * 1.02),
                5,
                RGBColor(220, 40, 40).stroke_width(2),
            )
        })
    });
    chart.draw_series(failed).map_err(err("the failures"))?;
    Ok(())
}

/// Four panels: deviation, force RMS error, the true force maximum and the SPA error,
/// per severity class; `deviation_targets_mm` are the deviation bounds per class,
/// `force_targets_n` the RMS-error bound and F_max.
pub fn distributions_svg(
    rows: &[PatientRow],
    deviation_targets_mm: [f64; 3],
    force_rms_target_n: f64,
    f_max_n: f64,
) -> Result<String, PlotError> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (1100, 760)).into_drawing_area();
        root.fill(&WHITE).map_err(err("the background"))?;
        let root = root
            .titled(
                "Simulated cohort: per scan (blue); failed scans or curves not measured (red crosses, at the top); targets (green)",
                ("sans-serif", 19),
            )
            .map_err(err("the title"))?;
        let areas = root.split_evenly((2, 2));
        let dev = deviation_targets_mm.map(Some);
        let panels = [
            Panel {
                title: "Deviation from the image centre, mean abs",
                unit: "mm",
                value: |r| r.deviation_mean_abs_mm,
                target: dev,
                applies: |_| true,
                whole_scan: false,
            },
            Panel {
                title: "Force RMS error (true force)",
                unit: "N",
                value: |r| r.force_rms_error_n,
                target: [Some(force_rms_target_n); 3],
                applies: |_| true,
                whole_scan: false,
            },
            Panel {
                title: "True force maximum (whole scan)",
                unit: "N",
                value: |r| r.force_max_n,
                target: [Some(f_max_n); 3],
                applies: |_| true,
                whole_scan: true,
            },
            Panel {
                title: "SPA error, largest abs per patient",
                unit: "deg",
                value: |r| r.spa_error_abs_max_deg,
                target: [None; 3],
                applies: |r| r.cobb_max_deg > 1.0 || r.spa_missed > 0,
                whole_scan: false,
            },
        ];
        for (area, p) in areas.iter().zip(&panels) {
            draw_panel(area, rows, p)?;
        }
        root.present().map_err(err("the figure"))?;
    }
    Ok(svg)
}

/// The success rate per severity class and overall, as bars with the scan counts.
pub fn success_svg(rows: &[PatientRow]) -> Result<String, PlotError> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (620, 380)).into_drawing_area();
        root.fill(&WHITE).map_err(err("the background"))?;
        let mut chart = ChartBuilder::on(&root)
            .caption(
                "Scans that completed at the top (simulated)",
                ("sans-serif", 18),
            )
            .margin(10)
            .x_label_area_size(30)
            .y_label_area_size(44)
            .build_cartesian_2d(-0.5f64..3.5f64, 0.0f64..105.0)
            .map_err(err("the success plot"))?;
        let groups: Vec<(String, Vec<&PatientRow>)> = Severity::ALL
            .iter()
            .map(|c| {
                (
                    c.label().to_owned(),
                    rows.iter().filter(|r| r.severity == *c).collect(),
                )
            })
            .chain(std::iter::once(("all".to_owned(), rows.iter().collect())))
            .collect();
        let labels: Vec<String> = groups.iter().map(|g| g.0.clone()).collect();
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_labels(4)
            .x_label_formatter(&|x| {
                labels
                    .get(x.round().max(0.0) as usize)
                    .cloned()
                    .unwrap_or_default()
            })
            .y_desc("% of scans")
            .draw()
            .map_err(err("the success axes"))?;
        for (k, (_, g)) in groups.iter().enumerate() {
            let ok = g.iter().filter(|r| r.success()).count();
            let pct = if g.is_empty() {
                0.0
            } else {
                100.0 * ok as f64 / g.len() as f64
            };
            let x = k as f64;
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    [(x - 0.3, 0.0), (x + 0.3, pct)],
                    RGBColor(40, 80, 220).filled(),
                )))
                .map_err(err("a bar"))?;
            chart
                .draw_series(std::iter::once(Text::new(
                    format!("{ok}/{}", g.len()),
                    (x - 0.2, (pct - 8.0).max(2.0)),
                    ("sans-serif", 14).into_font().color(&WHITE),
                )))
                .map_err(err("a count"))?;
        }
        root.present().map_err(err("the success plot"))?;
    }
    Ok(svg)
}
