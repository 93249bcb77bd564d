//! The objective: per scenario from its report, then over the cohort.

use super::space::ObjectiveWeights;
use serde::{Deserialize, Serialize};
use spinetwin_core::report::ScanReport;

/// The value the optimiser sees for a candidate whose settings fail validation: worse
/// than any scan, and never reported as a result.
pub const INFEASIBLE: f64 = 1.0e6;

/// The least cost of an infeasible scan (an abort, or F_crit reached): above any feasible
/// cost the weights give in practice. On top of it the penalty is graded, so that the
/// optimiser can climb out of an infeasible region: [`CLIMB_PENALTY`] times the part of
/// the climb not done, and [`FORCE_PENALTY_PER_N`] per N the force went above F_crit.
pub const INFEASIBLE_BASE: f64 = 1.0e3;
/// See [`INFEASIBLE_BASE`].
pub const CLIMB_PENALTY: f64 = 1.0e3;
/// See [`INFEASIBLE_BASE`].
pub const FORCE_PENALTY_PER_N: f64 = 20.0;

/// One scenario's outcome for a candidate.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ScenarioResult {
    /// Scenario name.
    pub scenario: String,
    /// Completed without abort and below F_crit.
    pub feasible: bool,
    /// The weighted cost when feasible; else the graded penalty (see [`INFEASIBLE_BASE`]).
    pub cost: f64,
    /// The part of the climb done, 0 to 1 (scanned length over the scan's length).
    #[serde(default)]
    pub climb_fraction: f64,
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

/// The graded cost of an infeasible scan that climbed `climb_fraction` of its length
/// and saw at most `force_max_n` (see [`INFEASIBLE_BASE`]).
pub fn penalty(climb_fraction: f64, force_max_n: f64, f_crit_n: f64) -> f64 {
    INFEASIBLE_BASE
        + CLIMB_PENALTY * (1.0 - climb_fraction.clamp(0.0, 1.0))
        + FORCE_PENALTY_PER_N * (force_max_n - f_crit_n).max(0.0)
}

/// Score one scan: `length_mm` is the scan's full climb, `f_max_n` the soft force limit.
pub fn scenario_result(
    report: &ScanReport,
    w: &ObjectiveWeights,
    f_crit_n: f64,
    f_max_n: f64,
    length_mm: f64,
) -> ScenarioResult {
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
    // The true force where the backend knows it (the twin), else the sensed one.
    let force = report
        .force_true_rms_error_n
        .or(report.force_rms_error_n)
        .unwrap_or(f64::INFINITY);
    let force_max = report
        .force_true_max_n
        .or(report.force_max_n)
        .unwrap_or(0.0);
    let cost = w.deviation * dev
        + w.force * force
        + w.contact * report.contact_lost_s
        + w.time * report.sim_time_s
        + w.over_f_max * (force_max - f_max_n).max(0.0);
    let feasible = reason.is_none() && cost.is_finite();
    let climb_fraction = (report.scanned_length_mm / length_mm.max(1.0)).clamp(0.0, 1.0);
    let penalty = penalty(climb_fraction, report.force_max_n.unwrap_or(0.0), f_crit_n);
    ScenarioResult {
        scenario: report.scenario.clone(),
        feasible,
        cost: if feasible { cost } else { penalty },
        climb_fraction,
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
    Some(score(results, w))
}

/// What the optimiser minimises: [`aggregate`] when every scan is feasible; otherwise the
/// same mean and worst-case blend of the costs, in which each infeasible scan carries its
/// graded penalty, plus [`INFEASIBLE_BASE`] per infeasible scan: fewer failures always
/// score better, then longer climbs and smaller overshoots.
pub fn score(results: &[ScenarioResult], w: &ObjectiveWeights) -> f64 {
    if results.is_empty() {
        return INFEASIBLE;
    }
    let n = results.len() as f64;
    let mean = results.iter().map(|r| r.cost).sum::<f64>() / n;
    let max = results
        .iter()
        .map(|r| r.cost)
        .fold(f64::NEG_INFINITY, f64::max);
    let failed = results.iter().filter(|r| !r.feasible).count() as f64;
    (1.0 - w.worst_case) * mean + w.worst_case * max + INFEASIBLE_BASE * failed
}

#[cfg(test)]
mod tests {
    use super::*;

    fn result(cost: f64, feasible: bool) -> ScenarioResult {
        ScenarioResult {
            scenario: "s".into(),
            feasible,
            cost,
            climb_fraction: 1.0,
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

    #[test]
    fn infeasible_scans_are_graded_by_how_far_they_got() {
        let w = ObjectiveWeights::default();
        let short = penalty(0.25, 36.0, 35.0);
        let long = penalty(0.75, 36.0, 35.0);
        let harder = penalty(0.75, 40.0, 35.0);
        assert!(long < short && long < harder && INFEASIBLE_BASE <= long);
        let failed = |cost| ScenarioResult {
            climb_fraction: 0.5,
            ..result(cost, false)
        };
        let (done, long, short) = (result(3.0, true), failed(long), failed(short));
        assert!(
            score(&[done.clone(), long.clone()], &w) < score(&[done.clone(), short.clone()], &w)
        );
        assert!(
            score(&[done.clone(), done.clone()], &w) < score(&[done.clone(), long.clone()], &w)
        );
        // Fewer failures first, however far the failures got.
        let late = failed(penalty(0.99, 35.1, 35.0));
        assert!(
            score(&[done.clone(), short.clone(), done.clone()], &w)
                < score(&[done, late.clone(), late], &w)
        );
    }
}
