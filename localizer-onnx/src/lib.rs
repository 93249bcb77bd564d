//! The learned localizer: an ONNX network (trained by `train/`) run with tract.
//!
//! Contract `localizer-v1` (checked on load; `assets/models/README.md` has it in full):
//! input `frame`, float32 `1x1x480x640`, pixel value / 255 (the model resizes it
//! itself); output `heatmap`, float32 `1x1xHxH`, whose peak is the spinous-process tip
//! and whose peak value is the confidence; optional output `region_logits`, float32
//! `1x4`, in the order of the metadata's `spinetwin.region_classes`; metadata
//! `spinetwin.contract = localizer-v1` and `spinetwin.heatmap_size = H`.

use spinetwin_core::anatomy::RegionClass;
use spinetwin_core::hal::UltrasoundFrame;
use spinetwin_core::localizer::{
    Detection, Heatmap, LocalizeError, Localizer, RegionProbabilities,
};
use std::collections::HashMap;
use std::path::Path;
use std::sync::Arc;
use tract_onnx::prelude::*;

mod resize;
use resize::SeparableResize;

/// The frame size the contract takes (px).
pub const MODEL_FRAME: (u32, u32) = (640, 480);

/// What the loader expects, for error messages.
pub const CONTRACT_HELP: &str = "an ONNX localizer (contract localizer-v1): input `frame` float32 1x1x480x640 = pixel/255; output `heatmap` float32 1x1xHxH (peak = tip, peak value = confidence); optional output `region_logits` float32 1x4; metadata spinetwin.contract = localizer-v1, spinetwin.heatmap_size = H, spinetwin.region_classes = gap,lumbar,sacrum,thoracic (see assets/models/README.md)";

/// A model could not be used.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// The file could not be read.
    #[error("model {path}: cannot read it")]
    Read {
        /// The model file.
        path: String,
        /// What failed.
        #[source]
        source: std::io::Error,
    },
    /// The bytes are not an ONNX model tract can load.
    #[error("model {path}: not a loadable ONNX model; expected {CONTRACT_HELP}")]
    Parse {
        /// The model file.
        path: String,
        /// What failed (tract's error and its causes).
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// The model does not keep the contract.
    #[error("model {path}: {detail}; expected {CONTRACT_HELP}")]
    Contract {
        /// The model file.
        path: String,
        /// What does not match.
        detail: String,
    },
}

/// What the model's metadata says.
#[derive(Clone, Debug, PartialEq)]
pub struct ModelInfo {
    /// Heatmap side (px).
    pub heatmap_size: usize,
    /// Region classes in the order of `region_logits`, when the model has the head.
    pub region_classes: Option<Vec<RegionClass>>,
    /// Every metadata entry (`spinetwin.training` says what data trained it).
    pub metadata: HashMap<String, String>,
    /// How frames reach the network.
    pub input_path: InputPath,
}

/// How a frame reaches the network.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum InputPath {
    /// tract runs the whole graph on the frame as the contract gives it.
    WholeGraph,
    /// The graph's leading resize (`rows @ frame @ cols`, constant matrices) is applied
    /// in Rust from the file's own matrices, over each row's nonzero band; tract runs
    /// the rest of the graph on the resized image (`height x width`).
    SeparableResize {
        /// Network input height (px).
        height: usize,
        /// Network input width (px).
        width: usize,
    },
}

impl InputPath {
    /// The network's input shape on this path.
    fn network_input_shape(self) -> [usize; 4] {
        match self {
            Self::WholeGraph => [1, 1, MODEL_FRAME.1 as usize, MODEL_FRAME.0 as usize],
            Self::SeparableResize { height, width } => [1, 1, height, width],
        }
    }
}

impl std::fmt::Display for InputPath {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::WholeGraph => write!(f, "whole graph in tract"),
            Self::SeparableResize { height, width } => write!(
                f,
                "the model's resize to {width}x{height} applied sparsely in Rust, the network in tract"
            ),
        }
    }
}

/// Which input path to use when loading.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum PreferredPath {
    /// The separable resize where the graph begins with one, else the whole graph.
    #[default]
    Fastest,
    /// Always the whole graph (for comparisons).
    WholeGraph,
}

type Plan = TypedSimplePlan<TypedModel>;
type State = TypedSimpleState<TypedModel, Arc<Plan>>;

/// The ONNX localizer.
pub struct OnnxLocalizer {
    name: String,
    info: ModelInfo,
    /// The plan's run state, kept between frames (no allocation per frame).
    state: State,
    resize: Option<SeparableResize>,
    input: Vec<f32>,
    heatmap: Vec<f32>,
    clock: Option<fn() -> f64>,
}

impl std::fmt::Debug for OnnxLocalizer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OnnxLocalizer")
            .field("name", &self.name)
            .field("info", &self.info)
            .finish_non_exhaustive()
    }
}

fn parse_classes(s: &str) -> Option<Vec<RegionClass>> {
    s.split(',')
        .map(|c| match c.trim() {
            "gap" => Some(RegionClass::Gap),
            "lumbar" => Some(RegionClass::Lumbar),
            "sacrum" => Some(RegionClass::Sacrum),
            "thoracic" => Some(RegionClass::Thoracic),
            _ => None,
        })
        .collect()
}

impl OnnxLocalizer {
    /// Load and check a model file.
    pub fn load(path: &Path) -> Result<Self, ModelError> {
        let p = path.display().to_string();
        let bytes = std::fs::read(path).map_err(|source| ModelError::Read {
            path: p.clone(),
            source,
        })?;
        let name = path
            .file_name()
            .map_or_else(|| p.clone(), |n| n.to_string_lossy().into_owned());
        Self::from_bytes(&bytes, &name)
    }

    /// Load and check a model from its bytes; `name` names it in reports and errors.
    pub fn from_bytes(bytes: &[u8], name: &str) -> Result<Self, ModelError> {
        Self::from_bytes_with(bytes, name, PreferredPath::Fastest)
    }

    /// As [`OnnxLocalizer::from_bytes`], choosing the input path.
    pub fn from_bytes_with(
        bytes: &[u8],
        name: &str,
        path: PreferredPath,
    ) -> Result<Self, ModelError> {
        let contract = |detail: String| ModelError::Contract {
            path: name.to_owned(),
            detail,
        };
        let parse = |e: TractError| ModelError::Parse {
            path: name.to_owned(),
            source: e.into(),
        };
        if bytes.is_empty() {
            return Err(contract("the file is empty".into()));
        }
        let onnx = tract_onnx::onnx();
        let mut proto = onnx.proto_model_for_read(&mut &bytes[..]).map_err(parse)?;
        let metadata: HashMap<String, String> = proto
            .metadata_props
            .iter()
            .map(|e| (e.key.clone(), e.value.clone()))
            .collect();
        match metadata.get("spinetwin.contract").map(String::as_str) {
            Some("localizer-v1") => {}
            Some(other) => return Err(contract(format!("contract `{other}`"))),
            None => return Err(contract("no spinetwin.contract metadata".into())),
        }
        let heatmap_size: usize = metadata
            .get("spinetwin.heatmap_size")
            .and_then(|v| v.parse().ok())
            .filter(|h| (2..=1024).contains(h))
            .ok_or_else(|| contract("spinetwin.heatmap_size missing or not a size".into()))?;
        let graph = proto
            .graph
            .as_ref()
            .ok_or_else(|| contract("no graph".into()))?;
        let inputs: Vec<&str> = graph
            .input
            .iter()
            .map(|i| i.name.as_str())
            .filter(|n| !graph.initializer.iter().any(|t| t.name == *n))
            .collect();
        if inputs != ["frame"] {
            return Err(contract(format!("inputs {inputs:?}")));
        }
        // The input as declared: float, exactly 1x1x480x640 (a model declaring another
        // size or a dynamic one would otherwise be run on frames it was not made for).
        let declared = graph
            .input
            .iter()
            .find(|i| i.name == "frame")
            .and_then(|i| i.r#type.as_ref())
            .and_then(|t| match &t.value {
                Some(tract_onnx::pb::type_proto::Value::TensorType(t)) => Some(t),
                None => None,
            });
        let (w, h) = (MODEL_FRAME.0 as i64, MODEL_FRAME.1 as i64);
        match declared {
            Some(t) => {
                // ONNX element type 1: float32.
                if t.elem_type != 1 {
                    return Err(contract(format!(
                        "input `frame` of element type {} (not float32)",
                        t.elem_type
                    )));
                }
                use tract_onnx::pb::tensor_shape_proto::dimension::Value as Dim;
                let dims: Vec<String> = t
                    .shape
                    .as_ref()
                    .map(|s| {
                        s.dim
                            .iter()
                            .map(|d| match &d.value {
                                Some(Dim::DimValue(v)) => v.to_string(),
                                Some(Dim::DimParam(p)) => format!("`{p}` (dynamic)"),
                                None => "? (dynamic)".into(),
                            })
                            .collect()
                    })
                    .unwrap_or_default();
                let want = ["1".to_owned(), "1".into(), h.to_string(), w.to_string()];
                if dims != want {
                    return Err(contract(format!(
                        "input `frame` declared {}",
                        if dims.is_empty() {
                            "without a shape".to_owned()
                        } else {
                            dims.join("x")
                        }
                    )));
                }
            }
            None => return Err(contract("input `frame` without a tensor type".into())),
        }
        let outputs: Vec<&str> = graph.output.iter().map(|o| o.name.as_str()).collect();
        let has_region = match outputs.as_slice() {
            ["heatmap"] => false,
            ["heatmap", "region_logits"] => true,
            _ => return Err(contract(format!("outputs {outputs:?}"))),
        };
        let region_classes = if has_region {
            let classes = metadata
                .get("spinetwin.region_classes")
                .and_then(|s| parse_classes(s))
                .filter(|c| c.len() == 4 && RegionClass::ALL.iter().all(|k| c.contains(k)))
                .ok_or_else(|| {
                    contract("spinetwin.region_classes is not the four classes".into())
                })?;
            Some(classes)
        } else {
            None
        };
        let (w, h) = (MODEL_FRAME.0 as usize, MODEL_FRAME.1 as usize);
        let resize = match (path, proto.graph.as_mut()) {
            (PreferredPath::Fastest, Some(g)) => resize::split_leading_resize(g, "frame", h, w),
            _ => None,
        };
        let input_path = match &resize {
            Some(r) => {
                let (height, width) = r.output_size();
                InputPath::SeparableResize { height, width }
            }
            None => InputPath::WholeGraph,
        };
        let input_shape = input_path.network_input_shape();
        let model = onnx
            .model_for_proto_model(&proto)
            .and_then(|m| m.with_input_fact(0, f32::fact(input_shape).into()))
            .and_then(|m| m.into_optimized())
            .map_err(parse)?;
        // The output shapes the contract names.
        let shape = |i: usize| -> Option<Vec<usize>> {
            let fact = model.output_fact(i).ok()?;
            fact.shape.as_concrete().map(<[usize]>::to_vec)
        };
        if shape(0) != Some(vec![1, 1, heatmap_size, heatmap_size]) {
            return Err(contract(format!(
                "heatmap shape {:?}, metadata says {heatmap_size}x{heatmap_size}",
                shape(0)
            )));
        }
        if has_region && shape(1) != Some(vec![1, 4]) {
            return Err(contract(format!("region_logits shape {:?}", shape(1))));
        }
        let plan = Arc::new(model.into_runnable().map_err(parse)?);
        let state = State::new(plan).map_err(parse)?;
        Ok(Self {
            name: name.to_owned(),
            info: ModelInfo {
                heatmap_size,
                region_classes,
                metadata,
                input_path,
            },
            state,
            resize,
            input: vec![0.0; input_shape.iter().product()],
            heatmap: Vec::new(),
            clock: None,
        })
    }

    /// Measure each frame's latency (preprocess + inference + peak) with `clock` (wall
    /// seconds), injected so the core never reads the wall clock itself.
    pub fn with_clock(mut self, clock: fn() -> f64) -> Self {
        self.clock = Some(clock);
        self
    }

    /// What the model's metadata says.
    pub fn info(&self) -> &ModelInfo {
        &self.info
    }

    fn infer(
        &mut self,
        frame: &UltrasoundFrame,
    ) -> Result<Detection, Box<dyn std::error::Error + Send + Sync>> {
        match &mut self.resize {
            Some(r) => r.apply(frame.pixels(), &mut self.input),
            None => {
                for (d, s) in self.input.iter_mut().zip(frame.pixels()) {
                    *d = f32::from(*s) / 255.0;
                }
            }
        }
        let (w, h) = (MODEL_FRAME.0 as usize, MODEL_FRAME.1 as usize);
        let shape = self.info.input_path.network_input_shape();
        let tensor = Tensor::from_shape(&shape, &self.input)?;
        let out = self.state.run(tvec!(tensor.into()))?;
        let heat = out.first().ok_or("no heatmap output")?.as_slice::<f32>()?;
        let n = self.info.heatmap_size;
        let (x, y, value) = heatmap_peak(heat, n).ok_or("heatmap is not finite")?;
        self.heatmap.clear();
        self.heatmap.extend_from_slice(heat);
        let region = match (&self.info.region_classes, out.get(1)) {
            (Some(classes), Some(t)) => {
                let logits = t.as_slice::<f32>()?;
                Some(softmax_in_core_order(logits, classes).ok_or("region logits not finite")?)
            }
            _ => None,
        };
        Ok(Detection {
            u_px: (x + 0.5) * w as f64 / n as f64 - 0.5,
            v_px: (y + 0.5) * h as f64 / n as f64 - 0.5,
            confidence: value.clamp(0.0, 1.0),
            region,
            latency_s: None,
        })
    }
}

/// The peak of a square heatmap (`n` x `n`, row-major) with sub-pixel refinement: a
/// parabola through the peak and its two neighbours on each axis (shift within half a
/// pixel). Returns (x, y, value) in heatmap pixels, or `None` if any value is not finite.
pub fn heatmap_peak(heat: &[f32], n: usize) -> Option<(f64, f64, f64)> {
    if heat.len() != n * n || heat.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let (i, _) = heat.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1))?;
    let (py, px) = (i / n, i % n);
    let at = |x: usize, y: usize| f64::from(heat[y * n + x]);
    let v = at(px, py);
    let refine = |a: f64, c: f64| {
        let d = a - 2.0 * v + c;
        if d >= 0.0 {
            0.0
        } else {
            (0.5 * (a - c) / d).clamp(-0.5, 0.5)
        }
    };
    let dx = if px > 0 && px + 1 < n {
        refine(at(px - 1, py), at(px + 1, py))
    } else {
        0.0
    };
    let dy = if py > 0 && py + 1 < n {
        refine(at(px, py - 1), at(px, py + 1))
    } else {
        0.0
    };
    Some((px as f64 + dx, py as f64 + dy, v))
}

/// Softmax of the logits, reordered from the model's class order to the core's.
fn softmax_in_core_order(logits: &[f32], classes: &[RegionClass]) -> Option<RegionProbabilities> {
    if logits.len() != classes.len() || logits.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let max = logits.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let exp: Vec<f64> = logits.iter().map(|l| f64::from(l - max).exp()).collect();
    let sum: f64 = exp.iter().sum();
    let mut p = [0.0; 4];
    for (c, e) in classes.iter().zip(&exp) {
        let k = RegionClass::ALL.iter().position(|k| k == c)?;
        p[k] = e / sum;
    }
    Some(RegionProbabilities(p))
}

impl Localizer for OnnxLocalizer {
    fn name(&self) -> &str {
        &self.name
    }

    fn localize(&mut self, frame: &UltrasoundFrame) -> Result<Detection, LocalizeError> {
        if (frame.width(), frame.height()) != MODEL_FRAME {
            return Err(LocalizeError::BadFrame {
                localizer: self.name.clone(),
                width: frame.width(),
                height: frame.height(),
                detail: "the model takes 640x480 frames".into(),
            });
        }
        let t0 = self.clock.map(|c| c());
        let mut d = self
            .infer(frame)
            .map_err(|source| LocalizeError::Inference {
                localizer: self.name.clone(),
                source,
            })?;
        if let (Some(c), Some(t0)) = (self.clock, t0) {
            d.latency_s = Some(c() - t0);
        }
        Ok(d)
    }

    fn heatmap(&self) -> Option<Heatmap<'_>> {
        let size = self.info.heatmap_size;
        (self.heatmap.len() == size * size && size > 0).then_some(Heatmap {
            size,
            values: &self.heatmap,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_peak_is_refined_between_pixels() {
        let n = 8;
        let mut h = vec![0.0f32; n * n];
        // A Gaussian centred at (3.3, 4.6).
        for y in 0..n {
            for x in 0..n {
                let (dx, dy) = (x as f64 - 3.3, y as f64 - 4.6);
                h[y * n + x] = (-(dx * dx + dy * dy) / 2.0).exp() as f32;
            }
        }
        let (x, y, v) = heatmap_peak(&h, n).unwrap();
        assert!((x - 3.3).abs() < 0.1 && (y - 4.6).abs() < 0.1, "{x} {y}");
        assert!(v > 0.8);
        h[5] = f32::NAN;
        assert_eq!(heatmap_peak(&h, n), None);
        assert_eq!(heatmap_peak(&h[..10], n), None);
    }

    #[test]
    fn softmax_follows_the_model_class_order() {
        let classes = [
            RegionClass::Thoracic,
            RegionClass::Gap,
            RegionClass::Lumbar,
            RegionClass::Sacrum,
        ];
        let p = softmax_in_core_order(&[5.0, 0.0, 0.0, 0.0], &classes).unwrap();
        assert!(p.is_valid());
        assert_eq!(p.argmax().0, RegionClass::Thoracic);
        assert!(softmax_in_core_order(&[f32::NAN, 0.0, 0.0, 0.0], &classes).is_none());
    }

    #[test]
    fn bad_model_files_are_clear_errors() {
        let e = OnnxLocalizer::load(Path::new("no/such/model.onnx")).unwrap_err();
        assert!(matches!(e, ModelError::Read { .. }), "{e}");
        let e = OnnxLocalizer::from_bytes(b"not a model", "junk.onnx").unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.contains("junk.onnx") && msg.contains("localizer-v1"),
            "{msg}"
        );
    }
}
