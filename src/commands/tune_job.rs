//! `spinetwin tune objective | score | gains`: the pieces of a tuning run as JSON in
//! (standard input) and JSON out (standard output), so that a cluster engine (Ray Tune,
//! `cluster/`) drives the search while the objective stays in one place, this binary.
//!
//! - `objective`: one candidate on one generated patient, `{"space": FILE, "start":
//!   FILE?, "cohort_seed": S, "patient": I, "values": {NAME: VALUE}}` → the patient's
//!   result, as `tune` scores it.
//! - `score`: `{"space": FILE, "results": [RESULT, ...]}` → `{"objective", "score"}`,
//!   the cohort's objective (null when a scan was infeasible) and the value the
//!   optimiser minimises.
//! - `start`: `{"space", "start"?, "cohort_seed"}` → `{"values": {NAME: VALUE}}`, the
//!   point the search starts from (each parameter's `start` in the space, else the start
//!   gains' value, clamped to its range), as `tune` starts.
//! - `gains`: `{"space", "start"?, "cohort_seed", "values"}` → the gains file
//!   `scan --gains` takes, written to `--out`.
//!
//! As in `tune`, the start gains are the first patient's (patient 0 of the seed) with
//! the start file laid over them, and every patient is scanned with them.

use anyhow::{Context, Result, bail};
use serde::Deserialize;
use spinetwin_core::config::Gains;
use spinetwin_sim::tune::{
    ScenarioResult, TuneSpace, aggregate, candidate_scenario, get_param, scenario_objective, score,
};
use std::collections::BTreeMap;
use std::io::Read;
use std::path::{Path, PathBuf};

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Candidate {
    space: PathBuf,
    #[serde(default)]
    start: Option<PathBuf>,
    cohort_seed: u64,
    #[serde(default)]
    patient: Option<usize>,
    #[serde(default)]
    values: BTreeMap<String, f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Scores {
    space: PathBuf,
    results: Vec<ScenarioResult>,
}

fn read_stdin<T: serde::de::DeserializeOwned>(what: &str) -> Result<T> {
    let mut text = String::new();
    std::io::stdin()
        .read_to_string(&mut text)
        .context("reading standard input")?;
    let de = &mut serde_json::Deserializer::from_str(&text);
    serde_path_to_error::deserialize(de).map_err(|e| {
        anyhow::anyhow!(
            "standard input (the {what} JSON), at `{}`: {}",
            e.path(),
            e.inner()
        )
    })
}

/// The candidate's values in the space's order; every parameter named, nothing else.
fn ordered_values(
    space: &TuneSpace,
    space_path: &Path,
    values: &BTreeMap<String, f64>,
) -> Result<Vec<f64>> {
    for name in values.keys() {
        if !space.param.iter().any(|p| &p.name == name) {
            bail!(
                "`values.{name}` is not a parameter of {}; it has: {}",
                space_path.display(),
                space
                    .param
                    .iter()
                    .map(|p| p.name.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            );
        }
    }
    space
        .param
        .iter()
        .map(|p| {
            let v = *values.get(&p.name).with_context(|| {
                format!(
                    "`values` has no `{}` (a parameter of {})",
                    p.name,
                    space_path.display()
                )
            })?;
            if !(v.is_finite() && v >= p.min && v <= p.max) {
                bail!(
                    "`values.{}` = {v} is outside the space's [{}, {}]",
                    p.name,
                    p.min,
                    p.max
                );
            }
            Ok(v)
        })
        .collect()
}

fn start_gains(c: &Candidate) -> Result<Gains> {
    let first = spinetwin_sim::cohort::clinical_patient(c.cohort_seed, 0);
    Ok(match &c.start {
        Some(p) => spinetwin_core::config::apply_gains_file(&first.gains, p)?,
        None => first.gains.clone(),
    })
}

/// `tune objective`: prints the patient's result as JSON.
pub fn objective() -> Result<()> {
    let c: Candidate = read_stdin("candidate")?;
    let space = TuneSpace::load(&c.space)?;
    let values = ordered_values(&space, &c.space, &c.values)?;
    let patient = c
        .patient
        .context("`patient` (the cohort index to scan) is missing")?;
    let start = start_gains(&c)?;
    let base = spinetwin_sim::cohort::clinical_patient(c.cohort_seed, patient);
    let s = candidate_scenario(&space, &base, &start, &values);
    let r = scenario_objective(&space, &s);
    outln!("{}", serde_json::to_string(&r)?);
    Ok(())
}

/// `tune score`: prints the cohort's objective and score as JSON.
pub fn score_cohort() -> Result<()> {
    let s: Scores = read_stdin("scores")?;
    let space = TuneSpace::load(&s.space)?;
    let w = &space.objective;
    outln!(
        "{}",
        serde_json::json!({
            "objective": aggregate(&s.results, w),
            "score": score(&s.results, w),
            "scans": s.results.len(),
            "feasible": s.results.iter().filter(|r| r.feasible).count(),
        })
    );
    Ok(())
}

/// `tune start`: prints the start point's values as JSON.
pub fn start_point() -> Result<()> {
    let c: Candidate = read_stdin("candidate")?;
    let space = TuneSpace::load(&c.space)?;
    let mut first = spinetwin_sim::cohort::clinical_patient(c.cohort_seed, 0);
    first.gains = start_gains(&c)?;
    let values: BTreeMap<&str, f64> = space
        .param
        .iter()
        .map(|p| {
            let v = p
                .start
                .or_else(|| get_param(&first, &p.name))
                .unwrap_or(p.min);
            (p.name.as_str(), v.clamp(p.min, p.max))
        })
        .collect();
    outln!("{}", serde_json::json!({ "values": values }));
    Ok(())
}

/// `tune gains --out FILE`: writes the candidate's gains.
pub fn gains(out: &Path) -> Result<()> {
    let c: Candidate = read_stdin("candidate")?;
    let space = TuneSpace::load(&c.space)?;
    let values = ordered_values(&space, &c.space, &c.values)?;
    let start = start_gains(&c)?;
    let first = spinetwin_sim::cohort::clinical_patient(c.cohort_seed, 0);
    let s = candidate_scenario(&space, &first, &start, &values);
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    std::fs::write(out, toml::to_string_pretty(&s.scenario.gains)?)
        .with_context(|| format!("writing {}", out.display()))?;
    outln!(
        "gains written to {} (use with `spinetwin scan --gains`)",
        out.display()
    );
    Ok(())
}
