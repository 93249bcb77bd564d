//! Running the optimiser: candidates, parallel evaluation and replay of recorded results.

use super::objective::{INFEASIBLE, ScenarioResult, aggregate, scenario_result, score};
use super::space::{TuneSpace, set_param};
use crate::scan::run_sim_scan;
use crate::scenario::SimScenario;
use cmaes::{CMAESOptions, DVector};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use spinetwin_core::config::Gains;
use std::collections::HashMap;
use std::io::{BufRead, Write};
use std::path::Path;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

/// One evaluated candidate.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Evaluation {
    /// The candidate's key: its coordinates' exact bits (see [`candidate_key`]).
    pub key: String,
    /// Generation (0 = the starting gains).
    pub generation: usize,
    /// The optimiser's coordinates (unit interval per parameter, before clamping).
    pub unit: Vec<f64>,
    /// Parameter values, in the space's order.
    pub values: Vec<f64>,
    /// The cohort objective, `None` when infeasible.
    pub objective: Option<f64>,
    /// What the optimiser saw: the objective when feasible, else the graded blend of
    /// costs and penalties (see `objective::score`).
    #[serde(default = "unscored")]
    pub score: f64,
    /// Per scenario.
    pub scenarios: Vec<ScenarioResult>,
}

fn unscored() -> f64 {
    INFEASIBLE
}

/// What a tuning run produced.
#[derive(Clone, Debug)]
pub struct TuneOutcome {
    /// Every evaluation, the start first, then in generation order.
    pub evaluations: Vec<Evaluation>,
    /// The starting gains' evaluation.
    pub start: Evaluation,
    /// The best feasible evaluation.
    pub best: Option<Evaluation>,
    /// The gains of the best evaluation.
    pub best_gains: Option<Gains>,
    /// Generations run.
    pub generations: usize,
}

/// Tuning failed.
#[derive(Debug, thiserror::Error)]
pub enum TuneError {
    /// The optimiser refused its options.
    #[error("optimiser options rejected: {0}")]
    Options(String),
    /// A results file could not be read or written.
    #[error("results file {path}")]
    Results {
        /// The file.
        path: String,
        /// What failed.
        #[source]
        source: std::io::Error,
    },
    /// A line of a results file is not an evaluation.
    #[error("results file {path}, line {line}: not an evaluation")]
    ResultsLine {
        /// The file.
        path: String,
        /// The line (from 1).
        line: usize,
        /// The parser's error.
        #[source]
        source: serde_json::Error,
    },
    /// No scenario to tune on.
    #[error("no scenario given")]
    NoScenario,
}

/// A stable key for a candidate: its coordinates' bits.
pub fn candidate_key(unit: &[f64]) -> String {
    unit.iter()
        .map(|v| format!("{:016x}", v.to_bits()))
        .collect::<Vec<_>>()
        .join("")
}

/// One patient with a candidate's settings: `start` gains, then each parameter of the
/// space set to its value (in the space's order).
pub fn candidate_scenario(
    space: &TuneSpace,
    base: &SimScenario,
    start: &Gains,
    values: &[f64],
) -> SimScenario {
    let mut s = base.clone();
    s.gains = start.clone();
    for (p, v) in space.param.iter().zip(values) {
        set_param(&mut s, &p.name, *v);
    }
    s
}

/// The objective of one candidate on one patient: its scan (oracle localizer), scored
/// as the tuning scores it; settings that fail validation are infeasible.
pub fn scenario_objective(space: &TuneSpace, s: &SimScenario) -> ScenarioResult {
    let invalid = |reason: String| ScenarioResult {
        scenario: s.name.clone(),
        feasible: false,
        cost: INFEASIBLE,
        climb_fraction: 0.0,
        reason: Some(reason),
        deviation_mean_abs_mm: None,
        force_rms_error_n: None,
        force_max_n: None,
        contact_lost_s: 0.0,
        sim_time_s: 0.0,
    };
    if let Err(e) = s.check(&s.name) {
        return invalid(spinetwin_core::hal::error_chain(&e));
    }
    match run_sim_scan(s, &mut ()) {
        Ok(r) => {
            // The length the procedure finishes at, as it computes it.
            let length_mm =
                1e3 * spinetwin_core::procedure::ProcedureLimits::from_scenario(&s.scenario).length;
            scenario_result(
                &r.report,
                &space.objective,
                s.limits.f_crit_n,
                s.gains.force.f_max_n,
                length_mm,
            )
        }
        Err(e) => invalid(spinetwin_core::hal::error_chain(&e)),
    }
}

/// A configured tuning run.
pub struct TuneRun<'a> {
    /// The search space.
    pub space: &'a TuneSpace,
    /// The cohort.
    pub scenarios: &'a [SimScenario],
    /// The gains the search starts from (and every unlisted gain keeps).
    pub start: Gains,
    /// Maximum number of candidate evaluations (besides the start).
    pub budget: usize,
    /// Results already known (an earlier run's `results.jsonl`), by candidate key:
    /// replayed instead of scanned, so a run resumed or given a larger budget repeats
    /// none of its scans (the search is deterministic for a seed).
    pub recorded: HashMap<String, Evaluation>,
}

impl TuneRun<'_> {
    fn candidate(&self, unit: &[f64]) -> (Vec<f64>, Gains) {
        let values: Vec<f64> = self
            .space
            .param
            .iter()
            .zip(unit)
            .map(|(p, u)| p.from_unit(*u))
            .collect();
        let s = candidate_scenario(self.space, &self.scenarios[0], &self.start, &values);
        (values, s.scenario.gains)
    }

    /// Evaluate gains (with the candidate's scan settings) on every scenario.
    fn evaluate(&self, generation: usize, unit: &[f64]) -> Evaluation {
        let (values, _) = self.candidate(unit);
        let w = &self.space.objective;
        let scenarios: Vec<ScenarioResult> = self
            .scenarios
            .par_iter()
            .map(|base| {
                scenario_objective(
                    self.space,
                    &candidate_scenario(self.space, base, &self.start, &values),
                )
            })
            .collect();
        Evaluation {
            key: candidate_key(unit),
            generation,
            unit: unit.to_vec(),
            objective: aggregate(&scenarios, w),
            score: score(&scenarios, w),
            values,
            scenarios,
        }
    }

    /// Run: the start, then CMA-ES generations until the budget is spent. `progress` is
    /// called after every evaluation with (evaluations so far, best objective so far).
    pub fn run(
        &self,
        progress: &(dyn Fn(usize, Option<f64>) + Sync),
    ) -> Result<TuneOutcome, TuneError> {
        if self.scenarios.is_empty() {
            return Err(TuneError::NoScenario);
        }
        let start_unit: Vec<f64> = self
            .space
            .param
            .iter()
            .map(|p| {
                let mut s = self.scenarios[0].clone();
                s.gains = self.start.clone();
                let v = p
                    .start
                    .or_else(|| super::space::get_param(&s, &p.name))
                    .unwrap_or(p.min);
                p.to_unit(v.clamp(p.min, p.max))
            })
            .collect();
        let start_key = candidate_key(&start_unit);
        let start = match self.recorded.get(&start_key) {
            Some(e) => e.clone(),
            None => self.evaluate(0, &start_unit),
        };
        let done = AtomicUsize::new(1);
        let best_so_far = Mutex::new(start.objective);
        progress(1, start.objective);
        let generation = AtomicUsize::new(1);
        let new_results: Mutex<Vec<Evaluation>> = Mutex::new(Vec::new());
        let objective = |x: &DVector<f64>| -> f64 {
            let unit: Vec<f64> = x.iter().copied().collect();
            let key = candidate_key(&unit);
            let g = generation.load(Ordering::SeqCst);
            let e = match self.recorded.get(&key) {
                Some(e) => e.clone(),
                None => self.evaluate(g, &unit),
            };
            // Keep the search inside the box: clamping plus a penalty for leaving it.
            let outside: f64 = unit.iter().map(|u| (u - u.clamp(0.0, 1.0)).powi(2)).sum();
            let value = e.score + 1e3 * outside;
            if let Ok(mut b) = best_so_far.lock()
                && let Some(o) = e.objective
                && b.is_none_or(|v| o < v)
            {
                *b = Some(o);
            }
            if let Ok(mut r) = new_results.lock() {
                r.push(e);
            }
            let n = done.fetch_add(1, Ordering::SeqCst) + 1;
            progress(n, best_so_far.lock().ok().and_then(|b| *b));
            value
        };
        let dims = start_unit.len();
        let mut options = CMAESOptions::new(start_unit.clone(), self.space.sigma)
            .seed(self.space.seed)
            .max_function_evals(self.budget.max(2));
        if let Some(p) = self.space.population {
            options = options.population_size(p);
        }
        let _ = dims;
        let mut cmaes = options
            .build(objective)
            .map_err(|e| TuneError::Options(format!("{e:?}")))?;
        let mut generations = 0;
        loop {
            generation.store(cmaes.generation() + 1, Ordering::SeqCst);
            let finished = cmaes.next_parallel();
            generations += 1;
            if finished.is_some() || done.load(Ordering::SeqCst) > self.budget {
                break;
            }
        }
        drop(cmaes);
        let mut evaluations = new_results.into_inner().unwrap_or_default();
        evaluations.sort_by(|a, b| a.generation.cmp(&b.generation).then(a.key.cmp(&b.key)));
        evaluations.dedup_by(|a, b| a.key == b.key);
        evaluations.insert(0, start.clone());
        let best = evaluations
            .iter()
            .filter(|e| e.objective.is_some())
            .min_by(|a, b| {
                a.objective
                    .unwrap_or(f64::INFINITY)
                    .total_cmp(&b.objective.unwrap_or(f64::INFINITY))
            })
            .cloned();
        let best_gains = best.as_ref().map(|b| self.candidate(&b.unit).1);
        Ok(TuneOutcome {
            evaluations,
            start,
            best,
            best_gains,
            generations,
        })
    }
}

/// Write evaluations as JSON lines.
pub fn write_results(path: &Path, evaluations: &[Evaluation]) -> Result<(), TuneError> {
    let err = |source: std::io::Error| TuneError::Results {
        path: path.display().to_string(),
        source,
    };
    let mut f = std::io::BufWriter::new(std::fs::File::create(path).map_err(err)?);
    for e in evaluations {
        serde_json::to_writer(&mut f, e).map_err(|e| err(e.into()))?;
        writeln!(f).map_err(err)?;
    }
    f.flush().map_err(err)
}

/// Read evaluations written by [`write_results`] (one or several files), keyed by
/// candidate.
pub fn read_results(paths: &[&Path]) -> Result<HashMap<String, Evaluation>, TuneError> {
    let mut out = HashMap::new();
    for path in paths {
        let err = |source: std::io::Error| TuneError::Results {
            path: path.display().to_string(),
            source,
        };
        let f = std::fs::File::open(path).map_err(err)?;
        for (i, line) in std::io::BufReader::new(f).lines().enumerate() {
            let line = line.map_err(err)?;
            if line.trim().is_empty() {
                continue;
            }
            let e: Evaluation =
                serde_json::from_str(&line).map_err(|source| TuneError::ResultsLine {
                    path: path.display().to_string(),
                    line: i + 1,
                    source,
                })?;
            let mut e = e;
            if !e.score.is_finite() || e.score == super::objective::INFEASIBLE {
                // Written before scores were kept: the objective where feasible.
                e.score = e.objective.unwrap_or(super::objective::INFEASIBLE);
            }
            out.insert(e.key.clone(), e);
        }
    }
    Ok(out)
}
