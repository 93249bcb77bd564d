//! `tracking.svg` of `scan --out`: the lateral deviation of the spinous process from the
//! image centre and the contact force over the scan, as the simulation's truth and as
//! the controller saw them.

use anyhow::{Context, Result};
use plotters::prelude::*;
use spinetwin_core::controller::CycleRecord;
use spinetwin_core::probe::ProbeGeometry;
use spinetwin_core::scan_loop::{FrameRecord, ScanObserver};
use std::path::Path;

/// One control cycle: time, measured, true (twin) and setpoint force (N, NaN unknown).
type ForceRow = (f64, f64, f64, f64);

/// Collects what the plot draws.
pub struct TrackingPlot {
    geometry: ProbeGeometry,
    /// Per frame: time, the Kalman estimate's and the truth's offset (mm, NaN unknown).
    frames: Vec<(f64, f64, f64)>,
    /// Per cycle.
    cycles: Vec<ForceRow>,
}

/// A chart of the plot: seconds against a value.
type Chart<'a, 'b> = ChartContext<
    'a,
    SVGBackend<'b>,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

/// One line per stretch of `points` where the value is known (finite), labelled once.
fn draw_known_runs(
    chart: &mut Chart<'_, '_>,
    points: &[(f64, f64)],
    label: &str,
    color: RGBColor,
    width: u32,
) -> Result<(), String> {
    let mut first = true;
    for run in points.split(|p| !p.1.is_finite()) {
        if run.is_empty() {
            continue;
        }
        let s = chart
            .draw_series(LineSeries::new(
                run.iter().copied(),
                color.stroke_width(width),
            ))
            .map_err(|e| format!("{e:?}"))?;
        if first {
            let label = label.to_owned();
            s.label(label).legend(move |(x, y)| {
                PathElement::new([(x, y), (x + 18, y)], color.stroke_width(2))
            });
            first = false;
        }
    }
    Ok(())
}

impl TrackingPlot {
    /// An empty plot for frames of this probe.
    pub fn new(geometry: ProbeGeometry) -> Self {
        Self {
            geometry,
            frames: Vec::new(),
            cycles: Vec::new(),
        }
    }

    /// Draw `tracking.svg` into `dir`.
    pub fn write(&self, dir: &Path) -> Result<()> {
        let path = dir.join("tracking.svg");
        let svg = self.draw().map_err(|e| anyhow::anyhow!("{e}"))?;
        std::fs::write(&path, svg).with_context(|| format!("writing {}", path.display()))
    }

    fn draw(&self) -> Result<String, String> {
        let mut svg = String::new();
        {
            let root = SVGBackend::with_string(&mut svg, (1000, 640)).into_drawing_area();
            root.fill(&WHITE).map_err(|e| format!("{e:?}"))?;
            let (top, bottom) = root.split_vertically(320);
            let t_end = self
                .cycles
                .last()
                .map(|c| c.0)
                .into_iter()
                .chain(self.frames.last().map(|f| f.0))
                .fold(1.0_f64, f64::max);
            let dev_max = self
                .frames
                .iter()
                .flat_map(|f| [f.1.abs(), f.2.abs()])
                .filter(|v| v.is_finite())
                .fold(2.0_f64, f64::max)
                * 1.1;
            let mut chart = ChartBuilder::on(&top)
                .caption(
                    "Lateral deviation of the spinous process from the image centre",
                    ("sans-serif", 18),
                )
                .margin(10)
                .x_label_area_size(30)
                .y_label_area_size(50)
                .build_cartesian_2d(0.0..t_end, -dev_max..dev_max)
                .map_err(|e| format!("{e:?}"))?;
            chart
                .configure_mesh()
                .x_desc("scan time (s)")
                .y_desc("mm")
                .draw()
                .map_err(|e| format!("{e:?}"))?;
            let truth = RGBColor(230, 150, 0);
            let estimate = RGBColor(30, 110, 220);
            for (k, (label, color)) in
                [("truth (simulation)", truth), ("Kalman estimate", estimate)]
                    .into_iter()
                    .enumerate()
            {
                let pick = |f: &(f64, f64, f64)| if k == 0 { f.2 } else { f.1 };
                let points: Vec<(f64, f64)> = self.frames.iter().map(|f| (f.0, pick(f))).collect();
                draw_known_runs(&mut chart, &points, label, color, 2)?;
            }
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .draw()
                .map_err(|e| format!("{e:?}"))?;

            let f_max = self
                .cycles
                .iter()
                .flat_map(|c| [c.1, c.2, c.3])
                .filter(|v| v.is_finite())
                .fold(1.0_f64, f64::max)
                * 1.15;
            let mut chart = ChartBuilder::on(&bottom)
                .caption("Contact force along the probe axis", ("sans-serif", 18))
                .margin(10)
                .x_label_area_size(30)
                .y_label_area_size(50)
                .build_cartesian_2d(0.0..t_end, 0.0..f_max)
                .map_err(|e| format!("{e:?}"))?;
            chart
                .configure_mesh()
                .x_desc("scan time (s)")
                .y_desc("N")
                .draw()
                .map_err(|e| format!("{e:?}"))?;
            let series: [(&str, RGBColor, fn(&ForceRow) -> f64); 3] = [
                ("setpoint", RGBColor(120, 120, 120), |c| c.3),
                ("measured (FT300)", RGBColor(200, 40, 40), |c| c.1),
                ("true (twin)", RGBColor(230, 150, 0), |c| c.2),
            ];
            for (label, color, pick) in series {
                let points: Vec<(f64, f64)> = self.cycles.iter().map(|c| (c.0, pick(c))).collect();
                let width = if label == "measured (FT300)" { 2 } else { 1 };
                draw_known_runs(&mut chart, &points, label, color, width)?;
            }
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::LowerRight)
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .draw()
                .map_err(|e| format!("{e:?}"))?;
            root.present().map_err(|e| format!("{e:?}"))?;
        }
        Ok(svg)
    }
}

impl ScanObserver for TrackingPlot {
    fn on_frame(&mut self, f: &FrameRecord<'_>) {
        let truth = f
            .truth
            .and_then(|t| t.sp_px)
            .map_or(f64::NAN, |(u, _)| self.geometry.offset_m(u) * 1e3);
        let estimate = self.geometry.offset_m(f.track.estimate_px) * 1e3;
        self.frames.push((f.frame.t, estimate, truth));
    }

    fn on_cycle(&mut self, c: &CycleRecord) {
        self.cycles.push((
            c.t,
            c.force_n.unwrap_or(f64::NAN),
            c.true_force_n.unwrap_or(f64::NAN),
            c.setpoint_n,
        ));
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn the_plot_draws_each_known_stretch_and_skips_the_unknown() {
        let mut p = TrackingPlot::new(ProbeGeometry::default());
        p.frames = vec![
            (0.0, 0.0, f64::NAN),
            (0.1, 0.5, 1.0),
            (0.2, 0.4, 0.8),
            (0.3, 0.3, f64::NAN),
            (0.4, 0.2, 0.5),
            (0.5, 0.1, 0.4),
        ];
        p.cycles = vec![(0.0, f64::NAN, 0.0, 15.0), (0.1, 14.0, 14.5, 15.0)];
        let svg = p.draw().unwrap();
        // Orange: the true deviation in two stretches (a gap at 0.3 s) and its legend
        // mark, the true force and its legend mark.
        let orange = svg.matches(r##"stroke="#E69600""##).count();
        assert_eq!(orange, 5);
        assert!(svg.contains("Kalman estimate") && svg.contains("measured (FT300)"));
    }
}
