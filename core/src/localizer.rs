//! The perception interface: a frame in, a spinous-process detection out.
//!
//! The oracle localizer (simulation) and the learned ONNX network both implement
//! [`Localizer`]; the control loop only sees [`Detection`].

use crate::anatomy::RegionClass;
use crate::hal::UltrasoundFrame;
use crate::truth::FrameTruth;

/// Class probabilities of the region head, in [`RegionClass::ALL`] order.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct RegionProbabilities(pub [f64; 4]);

impl RegionProbabilities {
    /// Probability of one class.
    pub fn get(&self, class: RegionClass) -> f64 {
        let i = RegionClass::ALL
            .iter()
            .position(|c| *c == class)
            .unwrap_or(0);
        self.0[i]
    }

    /// The most probable class and its probability.
    pub fn argmax(&self) -> (RegionClass, f64) {
        RegionClass::ALL.iter().zip(self.0).fold(
            (RegionClass::Gap, f64::NEG_INFINITY),
            |best, (c, p)| {
                if p > best.1 { (*c, p) } else { best }
            },
        )
    }

    /// All probabilities finite, non-negative, and summing to about one.
    pub fn is_valid(&self) -> bool {
        let sum: f64 = self.0.iter().sum();
        self.0.iter().all(|p| p.is_finite() && *p >= 0.0) && (sum - 1.0).abs() < 1e-3
    }
}

/// One frame's detection: where the spinous process is and how sure the localizer is.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Detection {
    /// Column of the spinous-process tip in the 640x480 frame (px).
    pub u_px: f64,
    /// Row (depth) of the tip (px).
    pub v_px: f64,
    /// Confidence in [0, 1] (for the network, the heatmap peak value).
    pub confidence: f64,
    /// Region class probabilities, when the localizer has a region head.
    pub region: Option<RegionProbabilities>,
    /// Time the localizer took for this frame (s), when it measured it.
    pub latency_s: Option<f64>,
}

impl Detection {
    /// Whether the location and confidence are finite and the confidence is in [0, 1].
    pub fn is_valid(&self) -> bool {
        self.u_px.is_finite()
            && self.v_px.is_finite()
            && (0.0..=1.0).contains(&self.confidence)
            && self.region.is_none_or(|r| r.is_valid())
    }
}

/// Why a localizer produced no detection.
#[derive(Debug, thiserror::Error)]
pub enum LocalizeError {
    /// The frame does not match what the localizer accepts.
    #[error("frame {width}x{height} not accepted by localizer `{localizer}`: {detail}")]
    BadFrame {
        /// Localizer name.
        localizer: String,
        /// Frame width.
        width: u32,
        /// Frame height.
        height: u32,
        /// What it expects.
        detail: String,
    },
    /// Inference itself failed.
    #[error("localizer `{localizer}` failed")]
    Inference {
        /// Localizer name.
        localizer: String,
        /// What failed (the inference engine's error, or what was wrong with its output).
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
}

/// A localizer's square confidence map for the last frame (row-major, `size` x `size`,
/// covering the whole 640x480 frame: cell (i, j) spans 640/size x 480/size pixels).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Heatmap<'a> {
    /// Cells per side.
    pub size: usize,
    /// `size * size` values, row 0 at the top (skin).
    pub values: &'a [f32],
}

/// Finds the spinous process in a B-mode frame. One frame at a time (no batching).
pub trait Localizer {
    /// A short name for reports.
    fn name(&self) -> &str;
    /// Detect the spinous process in `frame`.
    fn localize(&mut self, frame: &UltrasoundFrame) -> Result<Detection, LocalizeError>;
    /// As [`Localizer::localize`], offered the frame's simulation truth when the backend
    /// knows it (see [`crate::truth`]). Only a localizer that reads the truth (the
    /// simulation's oracle) uses it; the default ignores it.
    fn localize_with_truth(
        &mut self,
        frame: &UltrasoundFrame,
        _truth: Option<&FrameTruth>,
    ) -> Result<Detection, LocalizeError> {
        self.localize(frame)
    }
    /// The heatmap behind the last successful [`Localizer::localize`], for display;
    /// `None` for localizers without one.
    fn heatmap(&self) -> Option<Heatmap<'_>> {
        None
    }
}
