//! `spinetwin scan`.
//!
//! The simulation backend (the UR5 in Rapier, contact and the FT300) is the next
//! milestone; until it lands, `scan` validates the scenario, generates the patient's
//! anatomy and writes it, and says so plainly. It never reports scan metrics it did not
//! measure.

use crate::commands::anatomy;
use crate::scenario_arg;
use anyhow::{Result, bail};
use clap::{Args, ValueEnum};
use std::path::PathBuf;

/// Which backend drives the scan.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Backend {
    /// The simulated twin.
    Sim,
    /// The real UR5, FT300 and probe.
    Hw,
}

/// Arguments of `spinetwin scan`.
#[derive(Args, Debug)]
pub struct ScanArgs {
    /// Scenario file (TOML); the embedded default (moderate) when omitted.
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// Backend.
    #[arg(long, value_enum, default_value_t = Backend::Sim)]
    pub backend: Backend,
    /// Output folder.
    #[arg(long, default_value = "out/scan")]
    pub out: PathBuf,
}

/// Run the subcommand.
pub fn run(args: ScanArgs) -> Result<()> {
    let scenario = scenario_arg::load(args.scenario.as_deref())?;
    if args.backend == Backend::Hw {
        bail!("the hardware backend is not implemented yet; nothing was moved");
    }
    println!(
        "note: the closed-loop simulation backend is not implemented yet; `scan` generates \
         and exports the patient's anatomy instead (no robot motion, no scan metrics)."
    );
    anatomy::export(&scenario, &args.out.join("anatomy"))
}
