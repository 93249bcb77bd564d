//! `spinetwin anatomy`: generate a patient and write its meshes and truth.

use crate::scenario_arg;
use anyhow::{Context, Result};
use clap::Args;
use spinetwin_core::config::Scenario;
use spinetwin_sim::anatomy::{Anatomy, write_anatomy};
use std::path::PathBuf;

/// Arguments of `spinetwin anatomy`.
#[derive(Args, Debug)]
pub struct AnatomyArgs {
    /// Scenario file (TOML); the embedded default (moderate) when omitted.
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// Output folder (created if missing).
    #[arg(long, default_value = "out/anatomy")]
    pub out: PathBuf,
}

/// Generate and export; print a summary of the truth.
pub fn export(scenario: &Scenario, out: &std::path::Path) -> Result<()> {
    let anatomy = Anatomy::generate(&scenario.patient);
    let files = write_anatomy(out, &anatomy, &scenario.name)
        .with_context(|| format!("writing the anatomy of `{}`", scenario.name))?;
    let t = &anatomy.truth;
    outln!(
        "anatomy of `{}` (geometry generated from the scenario, not a real patient)",
        scenario.name
    );
    outln!("  levels S1..T1: {}", t.levels.len());
    outln!(
        "  kyphosis T4-T12 {:.1} deg, lordosis L1-S1 {:.1} deg",
        t.kyphosis_deg,
        t.lordosis_deg
    );
    for c in &t.curves {
        outln!(
            "  curve {}-{}-{} convex {:?}: Cobb requested {:.1} deg, measured {:.2} deg; spinous-process angle {:.2} deg",
            c.lower,
            c.apex,
            c.upper,
            c.convex,
            c.cobb_requested_deg,
            c.cobb_deg,
            c.spa_deg
        );
    }
    if t.curves.is_empty() {
        outln!("  no coronal curve");
    }
    for (region, d) in &t.sp_depth_mm {
        outln!(
            "  spinous-process tip depth {region}: {:.1}-{:.1} mm (mean {:.1})",
            d.min_mm,
            d.max_mm,
            d.mean_mm
        );
    }
    for f in files {
        outln!("  wrote {}", f.display());
    }
    Ok(())
}

/// Run the subcommand.
pub fn run(args: AnatomyArgs) -> Result<()> {
    let scenario = scenario_arg::load(args.scenario.as_deref())?;
    export(&scenario, &args.out)
}
