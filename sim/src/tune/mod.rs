//! Gain tuning against scenario files: CMA-ES (the `cmaes` crate) over a search space of
//! gains and settings, candidates evaluated in parallel with rayon as whole simulated
//! scans of a cohort, an objective from the reports' metrics, aborted or over-F_crit
//! scans infeasible. Deterministic for a seed; shardable across machines.

mod objective;
mod output;
mod run;
mod space;

pub use objective::{INFEASIBLE, ScenarioResult, aggregate, scenario_result};
pub use output::{convergence_png, report_markdown};
pub use run::{
    Evaluation, Shard, TuneError, TuneOutcome, TuneRun, candidate_key, read_results, write_results,
};
pub use space::{ObjectiveWeights, PARAM_NAMES, ParamSpec, Scale, TuneSpace, get_param, set_param};
