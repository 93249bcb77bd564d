//! `--localizer model|oracle` and `--model FILE`: which localizer a scan uses.

use anyhow::{Context, Result};
use clap::ValueEnum;
use spinetwin_core::config::{LocalizerKind, Scenario};
use spinetwin_core::localizer::Localizer;
use spinetwin_localizer_onnx::OnnxLocalizer;
use spinetwin_sim::scenario::SimScenario;
use std::path::Path;
use std::sync::OnceLock;
use std::time::Instant;

/// The shipped model (trained on synthetic frames; see `assets/models/README.md`).
pub const SHIPPED_MODEL: &[u8] = include_bytes!("../assets/models/spinetwin-localizer.onnx");
/// Its file name, as reports name it.
pub const SHIPPED_MODEL_NAME: &str = "assets/models/spinetwin-localizer.onnx";

/// The localizer choice on the command line.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum LocalizerChoice {
    /// The learned network on rendered frames (the shipped model unless `--model`).
    Model,
    /// The simulation's ground-truth oracle with noise.
    Oracle,
}

/// Wall seconds since first use: the one wall clock the CLI injects into the core (model
/// latency, volume insertion timing).
pub fn wall() -> f64 {
    static START: OnceLock<Instant> = OnceLock::new();
    START.get_or_init(Instant::now).elapsed().as_secs_f64()
}

/// Load a model file, or the shipped one when `path` is `None`.
pub fn load_model(path: Option<&Path>) -> Result<OnnxLocalizer> {
    let model = match path {
        Some(p) => OnnxLocalizer::load(p)?,
        None => OnnxLocalizer::from_bytes(SHIPPED_MODEL, SHIPPED_MODEL_NAME)
            .context("the shipped model")?,
    };
    Ok(model.with_clock(wall))
}

/// Resolve the choice: the command line first, then the scenario's `[localizer]`. A model
/// turns the B-mode renderer on (it needs frames).
pub fn build(
    choice: Option<LocalizerChoice>,
    model: Option<&Path>,
    scenario: &mut SimScenario,
) -> Result<Box<dyn Localizer>> {
    if choice == Some(LocalizerChoice::Oracle) {
        if let Some(m) = model {
            anyhow::bail!(
                "--model {} names a network, but --localizer oracle uses none: drop one of them",
                m.display()
            );
        }
    }
    let kind = match choice {
        Some(LocalizerChoice::Model) => LocalizerKind::Model,
        Some(LocalizerChoice::Oracle) => LocalizerKind::Oracle,
        None if model.is_some() => LocalizerKind::Model,
        None => scenario.localizer.kind,
    };
    Ok(match kind {
        LocalizerKind::Oracle => Box::new(spinetwin_sim::scan::oracle_for(scenario)),
        LocalizerKind::Model => {
            scenario.sim.render = true;
            network(model, scenario)?
        }
    })
}

/// The learned network: `model`, else the scenario's `[localizer] model`, else the
/// shipped one (a real rig's only choice).
pub fn network(model: Option<&Path>, scenario: &Scenario) -> Result<Box<dyn Localizer>> {
    let from_scenario = scenario.localizer.model.as_deref().map(Path::new);
    Ok(Box::new(load_model(model.or(from_scenario))?))
}
