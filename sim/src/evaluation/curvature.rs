//! Curvature over a cohort: one row per true curve, the spinous-process angle measured
//! against the same code run on the true tips, its relation to Cobb, and the counted
//! top level against the true one. Simulated.

use super::PatientRow;
use crate::scan::SimScanResult;
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;

/// One true curve of one patient's scan.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CurveRow {
    /// Scenario name.
    pub patient: String,
    /// The scan completed.
    pub completed: bool,
    /// Cobb angle on the generated geometry (deg).
    pub cobb_deg: f64,
    /// SPA by the geometric definition (tip chords over the end vertebrae, deg).
    pub spa_geometric_deg: f64,
    /// SPA by the measuring code on the true tips (deg).
    pub spa_truth_deg: Option<f64>,
    /// SPA measured on the scanned path (deg).
    pub spa_measured_deg: Option<f64>,
    /// Its reported standard deviation (deg).
    pub spa_sd_deg: Option<f64>,
    /// The curve's end vertebrae in the scenario (the endplates' Cobb ends), "T5-T12".
    pub cobb_ends: String,
    /// The measured curve's end vertebrae as counted, "T4-T10".
    pub counted_ends: Option<String>,
}

impl CurveRow {
    /// Measured minus true SPA (deg), where both exist.
    pub fn error_deg(&self) -> Option<f64> {
        self.spa_measured_deg
            .zip(self.spa_truth_deg)
            .map(|(m, t)| m - t)
    }

    /// The rows of one scan.
    pub fn of_scan(
        name: &str,
        curves: &[spinetwin_core::config::Curve],
        r: &SimScanResult,
    ) -> Vec<Self> {
        let rep = &r.report;
        let (Some(t), Some(m)) = (&rep.truth, &rep.measured) else {
            return Vec::new();
        };
        (0..t.cobb_deg.len())
            .map(|k| Self {
                patient: name.to_owned(),
                completed: rep.completed,
                cobb_deg: t.cobb_deg[k],
                spa_geometric_deg: t.spa_geometric_deg.get(k).copied().unwrap_or(f64::NAN),
                spa_truth_deg: t.spa_deg.get(k).copied().flatten(),
                spa_measured_deg: m.spa_deg.get(k).copied().flatten(),
                spa_sd_deg: m.spa_sd_deg.get(k).copied().flatten(),
                cobb_ends: curves
                    .get(k)
                    .map_or(String::new(), |c| format!("{}-{}", c.upper, c.lower)),
                counted_ends: m
                    .spa_levels
                    .get(k)
                    .copied()
                    .flatten()
                    .map(|[lo, hi]| format!("{hi}-{lo}")),
            })
            .collect()
    }
}

/// The curvature figures of a cohort.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CurvatureSummary {
    /// True curves of the scans that completed.
    pub curves: usize,
    /// Of them, with a measured angle and a truth angle.
    pub measured: usize,
    /// True curves of scans that did not complete (not in the angles below).
    pub curves_of_failed_scans: usize,
    /// Mean signed error (deg).
    pub bias_deg: Option<f64>,
    /// Mean absolute error (deg).
    pub mean_abs_deg: Option<f64>,
    /// Median absolute error (deg).
    pub median_abs_deg: Option<f64>,
    /// 95th percentile absolute error (deg).
    pub p95_abs_deg: Option<f64>,
    /// Largest absolute error (deg).
    pub max_abs_deg: Option<f64>,
    /// Fraction of errors within twice the reported standard deviation.
    pub within_2sd: Option<f64>,
    /// Completed scans whose counted top level equals the true one.
    pub top_level_equal: usize,
    /// Completed scans.
    pub completed_scans: usize,
    /// Levels the length prior counted without a cue, median and most over completed
    /// scans.
    pub levels_by_prior: (u32, u32),
    /// Least-squares slope of the true SPA (measuring code) on Cobb, through the origin.
    pub spa_over_cobb_slope: Option<f64>,
    /// The same for the measured SPA.
    pub measured_spa_over_cobb_slope: Option<f64>,
    /// Curves of 10 deg Cobb or more whose true SPA is smaller than Cobb, and how many
    /// such curves there are.
    pub spa_below_cobb: (usize, usize),
}

fn quantile(sorted: &[f64], p: f64) -> Option<f64> {
    (!sorted.is_empty())
        .then(|| sorted[((p * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len()) - 1])
}

fn slope_through_origin(pairs: impl Iterator<Item = (f64, f64)>) -> Option<f64> {
    let (sxy, sxx) = pairs.fold((0.0, 0.0), |(a, b), (x, y)| (a + x * y, b + x * x));
    (sxx > 0.0).then(|| sxy / sxx)
}

/// Summarise the curve rows of a cohort (and its patients, for the counted levels).
pub fn summarise(curves: &[CurveRow], patients: &[PatientRow]) -> CurvatureSummary {
    let done: Vec<&CurveRow> = curves.iter().filter(|c| c.completed).collect();
    let errors: Vec<f64> = done.iter().filter_map(|c| c.error_deg()).collect();
    let mut abs: Vec<f64> = errors.iter().map(|e| e.abs()).collect();
    abs.sort_by(f64::total_cmp);
    let n = errors.len() as f64;
    let mean = |v: &[f64]| (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64);
    let with_sd: Vec<(f64, f64)> = done
        .iter()
        .filter_map(|c| c.error_deg().zip(c.spa_sd_deg))
        .collect();
    let completed: Vec<&PatientRow> = patients.iter().filter(|p| p.completed).collect();
    let large: Vec<&&CurveRow> = done.iter().filter(|c| c.cobb_deg >= 10.0).collect();
    CurvatureSummary {
        curves: done.len(),
        measured: errors.len(),
        curves_of_failed_scans: curves.len() - done.len(),
        bias_deg: mean(&errors),
        mean_abs_deg: (n > 0.0).then(|| abs.iter().sum::<f64>() / n),
        median_abs_deg: quantile(&abs, 0.5),
        p95_abs_deg: quantile(&abs, 0.95),
        max_abs_deg: abs.last().copied(),
        within_2sd: (!with_sd.is_empty()).then(|| {
            with_sd.iter().filter(|(e, sd)| e.abs() <= 2.0 * sd).count() as f64
                / with_sd.len() as f64
        }),
        top_level_equal: completed
            .iter()
            .filter(|p| p.levels_counted.is_some() && p.levels_counted == p.top_level_truth)
            .count(),
        completed_scans: completed.len(),
        levels_by_prior: {
            let mut v: Vec<u32> = completed.iter().filter_map(|p| p.levels_by_prior).collect();
            v.sort_unstable();
            (
                v.get(v.len() / 2).copied().unwrap_or(0),
                v.last().copied().unwrap_or(0),
            )
        },
        spa_over_cobb_slope: slope_through_origin(
            done.iter()
                .filter_map(|c| c.spa_truth_deg.map(|s| (c.cobb_deg, s))),
        ),
        measured_spa_over_cobb_slope: slope_through_origin(
            done.iter()
                .filter_map(|c| c.spa_measured_deg.map(|s| (c.cobb_deg, s))),
        ),
        spa_below_cobb: (
            large
                .iter()
                .filter(|c| c.spa_truth_deg.is_some_and(|s| s < c.cobb_deg))
                .count(),
            large.len(),
        ),
    }
}

fn f(v: Option<f64>, d: usize) -> String {
    v.map_or("-".into(), |v| format!("{v:.d$}"))
}

/// The curvature section of `patients.md`: the summary and every curve.
pub fn markdown(curves: &[CurveRow], s: &CurvatureSummary) -> String {
    let mut md = String::from(
        "## Curvature (simulated)\n\nSPA error = measured SPA minus the SPA the same code finds on the true spinous-process tips over the stretch the scan covered. Curves of scans that did not complete are left out of the angles and counted here.\n\n",
    );
    let _ = writeln!(
        md,
        "| curves (completed scans) | with an angle | of failed scans | bias (deg) | mean abs (deg) | median abs | p95 abs | worst abs | within 2 SD | counted top = true top |\n|---|---|---|---|---|---|---|---|---|---|"
    );
    let _ = writeln!(
        md,
        "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {}/{} |\n",
        s.curves,
        s.measured,
        s.curves_of_failed_scans,
        f(s.bias_deg, 2),
        f(s.mean_abs_deg, 2),
        f(s.median_abs_deg, 2),
        f(s.p95_abs_deg, 2),
        f(s.max_abs_deg, 2),
        f(s.within_2sd.map(|w| 100.0 * w), 0) + " %",
        s.top_level_equal,
        s.completed_scans
    );
    let _ = writeln!(
        md,
        "Of the 17 levels above S1, the length prior counted a median of {} and at most {} per scan where no cue (gap, depth drop) came.\n",
        s.levels_by_prior.0, s.levels_by_prior.1
    );
    let _ = writeln!(
        md,
        "SPA against Cobb: the true SPA is {} times Cobb (least squares through the origin; measured: {}), and smaller than Cobb on {} of {} curves of 10 deg or more (axial rotation turns the processes toward the concave side and flattens their path).\n",
        f(s.spa_over_cobb_slope, 2),
        f(s.measured_spa_over_cobb_slope, 2),
        s.spa_below_cobb.0,
        s.spa_below_cobb.1
    );
    md.push_str("| patient | completed | Cobb ends | Cobb (deg) | SPA tip chords (deg) | SPA true (deg) | SPA measured (deg) | SD (deg) | error (deg) | measured ends, as counted |\n|---|---|---|---|---|---|---|---|---|---|\n");
    for c in curves {
        let _ = writeln!(
            md,
            "| {} | {} | {} | {:.1} | {:.1} | {} | {} | {} | {} | {} |",
            c.patient,
            if c.completed { "yes" } else { "no" },
            c.cobb_ends,
            c.cobb_deg,
            c.spa_geometric_deg,
            f(c.spa_truth_deg, 1),
            f(c.spa_measured_deg, 1),
            f(c.spa_sd_deg, 2),
            f(c.error_deg(), 2),
            c.counted_ends.as_deref().unwrap_or("-")
        );
    }
    md
}

/// `curves.csv`.
pub fn csv(curves: &[CurveRow]) -> String {
    let mut out = String::from(
        "patient,completed,cobb_ends,cobb_deg,spa_geometric_deg,spa_truth_deg,spa_measured_deg,spa_sd_deg,error_deg,counted_ends\n",
    );
    let o = |v: Option<f64>| v.map_or(String::new(), |v| format!("{v:.3}"));
    for c in curves {
        let _ = writeln!(
            out,
            "{},{},{},{:.3},{:.3},{},{},{},{},{}",
            c.patient,
            c.completed,
            c.cobb_ends,
            c.cobb_deg,
            c.spa_geometric_deg,
            o(c.spa_truth_deg),
            o(c.spa_measured_deg),
            o(c.spa_sd_deg),
            o(c.error_deg()),
            c.counted_ends.as_deref().unwrap_or("")
        );
    }
    out
}
