//! Gain tuning against scenario files: CMA-ES (the `cmaes` crate) over a search space of
//! gains and settings, candidates evaluated in parallel with rayon as whole simulated
//! scans of a cohort, an objective from the reports' metrics, aborted or over-F_crit
//! scans infeasible. Deterministic for a seed; past one machine, `cluster/` runs the same objective on Ray Tune.

mod objective;
mod output;
mod run;
mod space;

pub use objective::{INFEASIBLE, ScenarioResult, aggregate, scenario_result, score};
pub use output::{convergence_png, report_markdown};
pub use run::{
    Evaluation, TuneError, TuneOutcome, TuneRun, candidate_key, candidate_scenario, read_results,
    scenario_objective, write_results,
};
pub use space::{ObjectiveWeights, PARAM_NAMES, ParamSpec, Scale, TuneSpace, get_param, set_param};
