//! Pass criteria of a scenario (`[expect]`), used by the tests and the tuner, checked
//! against a scan's outcome and metrics (from simulation truth).

use serde::{Deserialize, Serialize};
use spinetwin_core::anatomy::VertebraLevel;
use spinetwin_core::metrics::ScanMetrics;
use spinetwin_core::scan_loop::ScanOutcome;

/// Pass criteria a scan of this scenario must meet (used by tests and tuning).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Expect {
    /// The scan must complete (reach its top and retract) rather than abort.
    pub completed: bool,
    /// Upper bound on the mean absolute deviation of the spinous process from the image
    /// centre (mm), from ground truth.
    pub deviation_mean_abs_mm: Option<f64>,
    /// Upper bound on the force RMS error during the climb (N).
    pub force_rms_error_n: Option<f64>,
    /// Upper bound on the largest contact force (N).
    pub force_max_n: Option<f64>,
    /// Upper bound on the longest contact loss during the climb (s).
    pub contact_lost_max_s: Option<f64>,
    /// The level the scan must reach.
    pub top_level: Option<VertebraLevel>,
}

impl Default for Expect {
    fn default() -> Self {
        Self {
            completed: true,
            deviation_mean_abs_mm: None,
            force_rms_error_n: None,
            force_max_n: None,
            contact_lost_max_s: None,
            top_level: None,
        }
    }
}

/// One unmet pass criterion.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ExpectFailure {
    /// The `[expect]` key.
    pub key: &'static str,
    /// What was measured (text).
    pub measured: String,
    /// What was required.
    pub required: String,
}

fn at_most(
    key: &'static str,
    measured: Option<f64>,
    bound: Option<f64>,
    out: &mut Vec<ExpectFailure>,
) {
    if let Some(b) = bound {
        match measured {
            Some(m) if m <= b => {}
            m => out.push(ExpectFailure {
                key,
                measured: m.map_or("nothing".to_owned(), |m| format!("{m:.3}")),
                required: format!("at most {b}"),
            }),
        }
    }
}

/// Check a scan against its scenario's `[expect]` criteria; empty means it passed.
pub fn check_expect(
    expect: &Expect,
    outcome: &ScanOutcome,
    metrics: &ScanMetrics,
    top: Option<VertebraLevel>,
) -> Vec<ExpectFailure> {
    let mut out = Vec::new();
    if expect.completed && !outcome.completed() {
        let why = outcome
            .abort_reason
            .as_ref()
            .map_or("not finished".to_owned(), |r| r.to_string());
        out.push(ExpectFailure {
            key: "completed",
            measured: why,
            required: "a completed scan".into(),
        });
    }
    at_most(
        "deviation_mean_abs_mm",
        metrics.deviation_mm.map(|s| s.mean_abs),
        expect.deviation_mean_abs_mm,
        &mut out,
    );
    at_most(
        "force_rms_error_n",
        metrics.force_rms_error_n,
        expect.force_rms_error_n,
        &mut out,
    );
    at_most(
        "force_max_n",
        metrics.force_max_n,
        expect.force_max_n,
        &mut out,
    );
    at_most(
        "contact_lost_max_s",
        Some(metrics.contact_lost_max_s),
        expect.contact_lost_max_s,
        &mut out,
    );
    if let Some(required) = expect.top_level
        && top.is_none_or(|t| t < required)
    {
        out.push(ExpectFailure {
            key: "top_level",
            measured: top.map_or("none".to_owned(), |t| t.to_string()),
            required: format!("{required} or above"),
        });
    }
    out
}
