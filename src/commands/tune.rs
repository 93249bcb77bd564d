//! `spinetwin tune`: tune gains against scenario files and generated cohorts; its
//! `objective`, `score`, `start` and `gains` subcommands are the pieces a cluster
//! engine drives (`cluster/`, Ray Tune).

use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use spinetwin_core::config::Gains;
use spinetwin_sim::scenario::load_sim_scenario;
use spinetwin_sim::tune::{
    TuneRun, TuneSpace, convergence_png, read_results, report_markdown, write_results,
};
use std::path::{Path, PathBuf};

/// Arguments of `spinetwin tune`.
#[derive(Args, Debug)]
#[command(args_conflicts_with_subcommands = true)]
pub struct TuneArgs {
    #[command(subcommand)]
    command: Option<TuneCommand>,
    #[command(flatten)]
    run: TuneRunArgs,
}

#[derive(Subcommand, Debug)]
enum TuneCommand {
    /// One candidate on one generated patient: JSON in (standard input), the patient's
    /// result as JSON out (for cluster engines; see `cluster/`).
    Objective,
    /// The cohort's objective from the patients' results: JSON in, JSON out.
    Score,
    /// The point the search starts from: JSON in, JSON out.
    Start,
    /// A candidate's gains as the file `scan --gains` takes: JSON in.
    Gains {
        /// Where to write the gains.
        #[arg(long)]
        out: PathBuf,
    },
}

/// Arguments of a tuning run.
#[derive(Args, Debug)]
pub struct TuneRunArgs {
    /// Scenario files of the cohort (zero or more; with `--cohort`, both).
    #[arg(long = "scenario")]
    scenarios: Vec<PathBuf>,
    /// Generated patients to tune on (the clinical generator).
    #[arg(long, default_value_t = 0)]
    cohort: usize,
    /// The tuning cohort's seed (1601 is the documented training cohort).
    #[arg(long, default_value_t = spinetwin_sim::cohort::clinical::TRAINING_SEED)]
    cohort_seed: u64,
    /// After tuning, evaluate the start and the best gains on this many generated
    /// patients of `--validate-seed` (never tuned on).
    #[arg(long, default_value_t = 0)]
    validate: usize,
    /// The validation cohort's seed; must differ from `--cohort-seed`.
    #[arg(long, default_value_t = spinetwin_sim::cohort::clinical::VALIDATION_SEED)]
    validate_seed: u64,
    /// The search space file.
    #[arg(long)]
    space: Option<PathBuf>,
    /// Candidate evaluations to spend.
    #[arg(long, default_value_t = 48)]
    budget: usize,
    /// Starting gains (TOML, as `scan --gains` takes); defaults to the first scenario's.
    #[arg(long)]
    start: Option<PathBuf>,
    /// Where to write the best gains.
    #[arg(long, default_value = "out/tune/gains.toml")]
    out: PathBuf,
    /// An earlier run's `results.jsonl`: its candidates are replayed instead of scanned
    /// (to resume a run, or to give it a larger budget).
    #[arg(long)]
    results: Option<PathBuf>,
}

fn write(path: &Path, bytes: &[u8]) -> Result<()> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    std::fs::write(path, bytes).with_context(|| format!("writing {}", path.display()))
}

/// Run the subcommand.
pub fn run(args: TuneArgs) -> Result<()> {
    match &args.command {
        Some(TuneCommand::Objective) => return super::tune_job::objective(),
        Some(TuneCommand::Score) => return super::tune_job::score_cohort(),
        Some(TuneCommand::Start) => return super::tune_job::start_point(),
        Some(TuneCommand::Gains { out }) => return super::tune_job::gains(out),
        None => {}
    }
    let a = args.run;
    if a.scenarios.is_empty() && a.cohort == 0 {
        bail!("nothing to tune on: give --scenario FILE (one or more) and/or --cohort N");
    }
    if a.validate > 0 && a.cohort > 0 && a.validate_seed == a.cohort_seed {
        bail!(
            "--validate-seed {} is the tuning cohort's seed: validate on patients the tuning never saw",
            a.validate_seed
        );
    }
    let space_path = a
        .space
        .clone()
        .context("give the search space with --space FILE")?;
    let space = TuneSpace::load(&space_path)?;
    let mut scenarios = a
        .scenarios
        .iter()
        .map(|p| load_sim_scenario(p))
        .collect::<Result<Vec<_>, _>>()?;
    scenarios.extend(spinetwin_sim::cohort::clinical_cohort(
        a.cohort_seed,
        a.cohort,
    ));
    // A start file changes only the gains it names, over the first scenario's.
    let start: Gains = match &a.start {
        Some(p) => spinetwin_core::config::apply_gains_file(&scenarios[0].gains, p)?,
        None => scenarios[0].gains.clone(),
    };
    let recorded = match &a.results {
        Some(p) if p.exists() => read_results(&[p.as_path()])?,
        _ => Default::default(),
    };
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    outln!(
        "tuning {} parameters on {} scenarios, budget {} evaluations, {threads} threads (simulated scans, oracle localizer)",
        space.param.len(),
        scenarios.len(),
        a.budget
    );
    let bar = ProgressBar::new(a.budget as u64 + 1);
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} evaluations  {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let progress = |n: usize, best: Option<f64>| {
        bar.set_position(n as u64);
        bar.set_message(best.map_or("best: none feasible yet".into(), |b| {
            format!("best so far {b:.4}")
        }));
    };
    let run = TuneRun {
        space: &space,
        scenarios: &scenarios,
        start,
        budget: a.budget,
        recorded,
    };
    let wall = std::time::Instant::now();
    let outcome = run.run(&progress)?;
    let minutes = wall.elapsed().as_secs_f64() / 60.0;
    bar.finish_and_clear();
    let scans = outcome.evaluations.len() * scenarios.len();
    outln!(
        "{} candidates ({scans} closed-loop scans) in {:.1} s wall: {:.0} scans per minute",
        outcome.evaluations.len(),
        minutes * 60.0,
        scans as f64 / minutes.max(1e-9)
    );
    let dir = a
        .out
        .parent()
        .map_or_else(|| PathBuf::from("."), Path::to_path_buf);
    std::fs::create_dir_all(&dir)?;
    write_results(&dir.join("results.jsonl"), &outcome.evaluations)?;
    let png = convergence_png(&outcome).context("drawing the convergence plot")?;
    write(&dir.join("convergence.png"), &png)?;
    write(
        &dir.join("report.md"),
        report_markdown(&space, &outcome, "convergence.png").as_bytes(),
    )?;
    let fmt = |v: Option<f64>| v.map_or("infeasible".to_owned(), |v| format!("{v:.4}"));
    outln!(
        "start objective {}, best {}",
        fmt(outcome.start.objective),
        fmt(outcome.best.as_ref().and_then(|b| b.objective))
    );
    match &outcome.best_gains {
        Some(g) => {
            write(&a.out, toml::to_string_pretty(g)?.as_bytes())?;
            outln!(
                "best gains written to {} (use with `spinetwin scan --gains`)",
                a.out.display()
            );
        }
        None => outln!("no feasible candidate: no gains written"),
    }
    if a.validate > 0 {
        validate(&a, &dir, &scenarios[0].gains, outcome.best_gains.as_ref())?;
    }
    outln!(
        "report: {}, convergence plot: {}",
        dir.join("report.md").display(),
        dir.join("convergence.png").display()
    );
    Ok(())
}

/// The start and the best gains on a validation cohort the tuning never saw.
fn validate(a: &TuneRunArgs, dir: &Path, start: &Gains, best: Option<&Gains>) -> Result<()> {
    use spinetwin_sim::evaluation;
    let cohort = spinetwin_sim::cohort::clinical_cohort(a.validate_seed, a.validate);
    let mut md = format!(
        "# Validation (simulated, oracle localizer)\n\n{} generated patients of seed {}, none of them tuned on.\n",
        a.validate, a.validate_seed
    );
    for (label, gains) in [("start gains", Some(start)), ("best gains", best)] {
        let Some(gains) = gains else { continue };
        let patients: Vec<_> = cohort
            .iter()
            .map(|p| {
                let mut p = p.clone();
                p.scenario.gains = gains.clone();
                p
            })
            .collect();
        let bar = ProgressBar::new(patients.len() as u64);
        bar.set_message(format!("validating the {label}"));
        let oracle = |s: &mut spinetwin_sim::scenario::SimScenario| {
            Ok(Box::new(spinetwin_sim::scan::oracle_for(s))
                as Box<dyn spinetwin_core::localizer::Localizer>)
        };
        let rows = evaluation::evaluate(&patients, &oracle, &|n| bar.set_position(n as u64));
        bar.finish_and_clear();
        let table =
            evaluation::markdown(&format!("Validation, {label}"), &rows, gains.force.f_max_n);
        let end = table.find("\n## Every patient").unwrap_or(table.len());
        outln!("{}", &table[..end]);
        md.push_str(&format!(
            "\n{}",
            table
                .replacen("# ", "## ", 1)
                .replace("\n## Every patient", "\n### Every patient")
        ));
    }
    write(&dir.join("validation.md"), md.as_bytes())
}
