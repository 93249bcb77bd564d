//! Loading the scenario named on the command line, or the embedded default.

use anyhow::Result;
use spinetwin_sim::scenario::{SimScenario, load_sim_scenario};
use std::path::Path;

/// The default scenario (`scenarios/moderate.toml`), embedded so a fresh clone runs
/// without arguments.
pub const DEFAULT_SCENARIO: &str = include_str!("../scenarios/moderate.toml");

/// Name of the embedded default in messages.
pub const DEFAULT_ORIGIN: &str = "<embedded default: scenarios/moderate.toml>";

/// Load `path`, or the embedded default when `None`.
/// The file's `[sim]` and `[expect]` tables come with it; a real-rig scan drops them.
pub fn load(path: Option<&Path>) -> Result<SimScenario> {
    Ok(match path {
        Some(p) => load_sim_scenario(p)?,
        None => SimScenario::from_toml_str(DEFAULT_SCENARIO, DEFAULT_ORIGIN)?,
    })
}
