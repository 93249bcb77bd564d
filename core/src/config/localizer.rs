use serde::{Deserialize, Serialize};

/// Which localizer finds the spinous process.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LocalizerKind {
    /// The learned network (ONNX) on the B-mode frames; the simulator renders them.
    #[default]
    Model,
    /// The simulation's oracle: ground truth with configurable noise (`[sim.oracle]`).
    Oracle,
}

/// `[localizer]`: which localizer the scan uses and, for the network, which model file.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LocalizerConfig {
    /// `model` (default) or `oracle`.
    pub kind: LocalizerKind,
    /// ONNX model file (relative paths from the working directory); omitted: the model
    /// shipped in `assets/models/`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub model: Option<String>,
}
