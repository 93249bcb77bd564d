//! `spinetwin check`: validate scenario files.

use anyhow::Result;
use clap::Args;
use spinetwin_sim::scenario::load_sim_scenario;
use std::path::PathBuf;

/// Arguments of `spinetwin check`.
#[derive(Args, Debug)]
pub struct CheckArgs {
    /// Scenario files to check.
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
    /// Print each scenario with every default filled in, as TOML.
    #[arg(long)]
    pub resolved: bool,
}

/// Run the subcommand: every file is checked; the first error is returned after all
/// files have been reported.
pub fn run(args: CheckArgs) -> Result<()> {
    let mut failed = 0usize;
    for f in &args.files {
        match load_sim_scenario(f) {
            // What `scan` would load must load: the scenario's model file too.
            Ok(s)
                if s.localizer.model.is_some()
                    && crate::localizer_arg::load_model(
                        s.localizer.model.as_deref().map(std::path::Path::new),
                    )
                    .is_err() =>
            {
                failed += 1;
                let m = s.localizer.model.as_deref().map(std::path::Path::new);
                let e = crate::localizer_arg::load_model(m)
                    .err()
                    .map_or_else(String::new, |e| format!("{e:#}"));
                outln!("FAIL {}: key `localizer.model`: {e}", f.display());
            }
            Ok(s) => {
                outln!("ok   {} ({})", f.display(), s.name);
                if args.resolved {
                    outln!("{}", s.to_toml()?);
                }
            }
            Err(e) => {
                failed += 1;
                outln!("FAIL {}", spinetwin_core::hal::error_chain(&e));
            }
        }
    }
    if failed > 0 {
        anyhow::bail!(
            "{failed} of {} scenario files are invalid",
            args.files.len()
        );
    }
    Ok(())
}
