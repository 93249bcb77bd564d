//! The objective: per scenario from its report, then over the cohort.

use super::space::ObjectiveWeights;
use serde::{Deserialize, Serialize};
use spinetwin_core::report::ScanReport;

/// The value the optimiser sees for an infeasible candidate (an aborted scan, one that
/// reached F_crit, or settings that fail validation): worse than any feasible one, and
/// never reported as a result.
pub const INFEASIBLE: f64 = 1.0e6;

/// One scenario's outcome for a candidate.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ScenarioResult {
    /// Scenario name.
    pub scenario: String,
    /// Completed without abort and below F_crit.
    pub feasible: bool,
    /// The weighted cost (meaningful when feasible).
    pub cost: f64,
    /// Why it is infeasible.
    pub reason: Option<String>,
    /// Mean absolute deviation (mm).
    pub deviation_mean_abs_mm: Option<f64>,
    /// Force RMS error (N).
    pub force_rms_error_n: Option<f64>,
    /// Largest force (N).
    pub force_max_n: Option<f64>,
    /// Contact lost in total (s).
    pub contact_lost_s: f64,
    /// Simulated scan time (s).
    pub sim_time_s: f64,
}

/// Score one scan.
pub fn scenario_result(report: &ScanReport, w: &ObjectiveWeights, f_crit_n: f64) -> ScenarioResult {
    let over = report.force_max_n.is_some_and(|f| f >= f_crit_n);
    let reason = if !report.completed {
        Some(
            report
                .abort_reason
                .clone()
                .unwrap_or_else(|| "did not complete".into()),
        )
    } else if over {
        Some(format!(
            "force reached F_crit ({:.1} N)",
            report.force_max_n.unwrap_or(0.0)
        ))
    } else {
        None
    };
    let dev = report.deviation_mean_abs_mm.unwrap_or(f64::INFINITY);
    let force = report.force_rms_error_n.unwrap_or(f64::INFINITY);
    let cost = w.deviation * dev
        + w.force * force
        + w.contact * report.contact_lost_s
        + w.time * report.sim_time_s;
    let feasible = reason.is_none() && cost.is_finite();
    ScenarioResult {
        scenario: report.scenario.clone(),
        feasible,
        cost: if feasible { cost } else { INFEASIBLE },
        reason: if feasible {
            None
        } else {
            reason.or_else(|| Some("metrics missing".into()))
        },
        deviation_mean_abs_mm: report.deviation_mean_abs_mm,
        force_rms_error_n: report.force_rms_error_n,
        force_max_n: report.force_max_n,
        contact_lost_s: report.contact_lost_s,
        sim_time_s: report.sim_time_s,
    }
}

/// The cohort's objective: `(1 - w) mean + w max` of the scenario costs, or `None` when
/// any scenario is infeasible.
pub fn aggregate(results: &[ScenarioResult], w: &ObjectiveWeights) -> Option<f64> {
    if results.is_empty() || results.iter().any(|r| !r.feasible) {
        return None;
    }
    let n = results.len() as f64;
    let mean = results.iter().map(|r| r.cost).sum::<f64>() / n;
    let max = results
        .iter()
        .map(|r| r.cost)
        .fold(f64::NEG_INFINITY, f64::max);
    Some((1.0 - w.worst_case) * mean + w.worst_case * max)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn result(cost: f64, feasible: bool) -> ScenarioResult {
        ScenarioResult {
            scenario: "s".into(),
            feasible,
            cost,
            reason: None,
            deviation_mean_abs_mm: None,
            force_rms_error_n: None,
            force_max_n: None,
            contact_lost_s: 0.0,
            sim_time_s: 0.0,
        }
    }

    #[test]
    fn mean_and_worst_case_and_infeasibility() {
        let w = ObjectiveWeights {
            worst_case: 0.5,
            ..ObjectiveWeights::default()
        };
        let v = aggregate(&[result(1.0, true), result(3.0, true)], &w).unwrap();
        assert!((v - (0.5 * 2.0 + 0.5 * 3.0)).abs() < 1e-12);
        assert_eq!(
            aggregate(&[result(1.0, true), result(INFEASIBLE, false)], &w),
            None,
            "never just expensive"
        );
        assert_eq!(aggregate(&[], &w), None);
    }
}
