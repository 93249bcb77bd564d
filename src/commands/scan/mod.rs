//! `spinetwin scan`: one closed-loop scan, with a progress bar, a summary table and a
//! JSON report, on the simulated twin ([`sim`]), a real rig ([`hw`]) or a recording
//! ([`replay`]). The arguments are in [`args`], the summary and report in [`summary`],
//! the reconstruction outputs of `--out` in [`reconstruction`].

pub mod args;
pub mod hw;
pub mod outputs;
pub mod reconstruction;
pub mod replay;
pub mod sim;
pub mod summary;
pub mod tracking;

use crate::scenario_arg;
use anyhow::Result;
use args::Backend;
pub use args::ScanArgs;

/// Run the subcommand: check the outputs, load the scenario (and `--gains`), then the
/// chosen backend. Returns whether the scan completed (the exit code tells a completed
/// scan, 0, from an aborted one, 2, and from an error, 1).
pub fn run(args: ScanArgs) -> Result<bool> {
    if args.backend == Backend::Replay && args.record.is_some() {
        anyhow::bail!(
            "--record records live devices; a replay has none (the recording it plays is one already)"
        );
    }
    if args.backend == Backend::Hw && args.realtime {
        anyhow::bail!(
            "--realtime paces a simulated or replayed scan; a hardware scan runs on the wall clock already"
        );
    }
    outputs::check(&args)?;
    let mut scenario = scenario_arg::load(args.scenario.as_deref())?;
    if let Some(path) = &args.gains {
        scenario.gains = spinetwin_core::config::apply_gains_file(&scenario.gains, path)?;
        scenario.check(&path.display().to_string())?;
    }
    match args.backend {
        Backend::Replay => replay::run(&args),
        Backend::Hw => {
            if !scenario.sim.fault.is_empty() {
                errln!(
                    "  note: the scenario's [[sim.fault]] entries are the simulator's; a real rig gets none of them"
                );
            }
            // The rig gets the core's scenario only: no `[sim]`, no `[expect]`.
            hw::run(&args, scenario.scenario)
        }
        Backend::Sim => sim::run(&args, scenario),
    }
}
