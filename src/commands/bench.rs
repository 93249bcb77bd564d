//! `spinetwin bench`: the real-time factor of simulated closed-loop scans.

use crate::scenario_arg;
use anyhow::{Context, Result};
use clap::Args;
use spinetwin_sim::scan::run_sim_scan;
use std::path::PathBuf;

/// Arguments of `spinetwin bench`.
#[derive(Args, Debug)]
pub struct BenchArgs {
    /// Scenario file (TOML); the embedded default (moderate) when omitted.
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// Number of scans to time.
    #[arg(long, default_value_t = 5)]
    pub runs: usize,
}

/// Run the subcommand.
pub fn run(args: BenchArgs) -> Result<()> {
    let scenario = scenario_arg::load(args.scenario.as_deref())?;
    let runs = args.runs.max(1);
    println!(
        "benchmark: {} closed-loop scans of `{}` (simulation, oracle localizer, {} Hz physics), {} CPU threads available",
        runs,
        scenario.name,
        scenario.sim.physics_hz,
        std::thread::available_parallelism().map_or(1, |n| n.get())
    );
    let mut factors = Vec::with_capacity(runs);
    for i in 0..runs {
        let r = run_sim_scan(&scenario, &mut ())
            .context("simulation failed")?
            .report;
        println!(
            "  run {}: {:.1} s simulated in {:.3} s wall: {:.1}x real time{}",
            i + 1,
            r.sim_time_s,
            r.wall_time_s,
            r.realtime_factor,
            if r.completed {
                ""
            } else {
                " (scan did not complete)"
            }
        );
        factors.push(r.realtime_factor);
    }
    let single = factors[0];
    factors.sort_by(f64::total_cmp);
    let median = factors[factors.len() / 2];
    println!("real-time factor: single run {single:.1}x, median of {runs} {median:.1}x");
    Ok(())
}
