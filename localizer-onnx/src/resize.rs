//! The model's fixed input resize, applied in Rust from the model's own matrices.
//!
//! The exported localizers begin with `rows @ frame @ cols` (two matrix products with
//! constant matrices: a 480 -> S and a 640 -> S triangle filter). tract runs them as
//! dense products over the whole frame, and packs the frame first: 2.5 ms of a 6.5 ms
//! frame on the development machine, although each output pixel reads only about 8 x 9
//! inputs. [`split_leading_resize`] takes the two products out of the graph (the network
//! then takes the resized image as its input) and [`SeparableResize`] applies them,
//! reading only each row's nonzero band. Same matrices, so the same arithmetic to float
//! rounding (a test compares it with the whole graph run by tract).

use tract_onnx::data_resolver::FopenDataResolver;
use tract_onnx::pb::{
    GraphProto, TensorShapeProto, TypeProto, ValueInfoProto,
    tensor_shape_proto::{Dimension, dimension::Value as Dim},
    type_proto,
};
use tract_onnx::prelude::*;

/// The rows of a constant matrix, each kept as its nonzero band.
#[derive(Clone, Debug)]
struct Banded {
    /// First column of each row's band.
    start: Vec<usize>,
    /// Each row's band, from `start`.
    weights: Vec<Vec<f32>>,
}

impl Banded {
    /// `m` is `n_rows x n_cols`, row-major.
    fn from_dense(m: &[f32], n_rows: usize, n_cols: usize) -> Self {
        let mut start = Vec::with_capacity(n_rows);
        let mut weights = Vec::with_capacity(n_rows);
        for row in m.chunks_exact(n_cols).take(n_rows) {
            let first = row.iter().position(|w| *w != 0.0).unwrap_or(0);
            let end = row.iter().rposition(|w| *w != 0.0).map_or(first, |l| l + 1);
            start.push(first);
            weights.push(row[first..end].to_vec());
        }
        Self { start, weights }
    }

    fn len(&self) -> usize {
        self.start.len()
    }
}

/// `out = rows @ (frame / 255) @ cols` with both matrices banded.
#[derive(Clone, Debug)]
pub struct SeparableResize {
    /// `out_h x in_h`.
    rows: Banded,
    /// `cols` transposed: `out_w x in_w`, each output column's band over input columns.
    cols_t: Banded,
    in_w: usize,
    in_h: usize,
    /// The width-resized frame, `in_h x out_w`.
    scratch: Vec<f32>,
}

impl SeparableResize {
    /// Output (network input) height and width.
    pub fn output_size(&self) -> (usize, usize) {
        (self.rows.len(), self.cols_t.len())
    }

    /// Resize the `in_w x in_h` 8-bit frame (scaled by 1/255 as the contract says) into
    /// `out` (`out_h x out_w`, row-major).
    pub fn apply(&mut self, pixels: &[u8], out: &mut [f32]) {
        let (out_h, out_w) = self.output_size();
        debug_assert_eq!(pixels.len(), self.in_w * self.in_h);
        debug_assert_eq!(out.len(), out_h * out_w);
        self.scratch.resize(self.in_h * out_w, 0.0);
        for (src, dst) in pixels
            .chunks_exact(self.in_w)
            .zip(self.scratch.chunks_exact_mut(out_w))
        {
            for ((d, s), w) in dst
                .iter_mut()
                .zip(&self.cols_t.start)
                .zip(&self.cols_t.weights)
            {
                *d = src[*s..*s + w.len()]
                    .iter()
                    .zip(w)
                    .map(|(p, w)| f32::from(*p) * w)
                    .sum::<f32>()
                    / 255.0;
            }
        }
        for (dst, (s, w)) in out
            .chunks_exact_mut(out_w)
            .zip(self.rows.start.iter().zip(&self.rows.weights))
        {
            dst.fill(0.0);
            for (k, wk) in w.iter().enumerate() {
                let src = &self.scratch[(s + k) * out_w..(s + k + 1) * out_w];
                for (d, v) in dst.iter_mut().zip(src) {
                    *d += wk * v;
                }
            }
        }
    }
}

fn initializer(graph: &GraphProto, name: &str) -> Option<Tensor> {
    let t = graph.initializer.iter().find(|t| t.name == name)?;
    tract_onnx::tensor::load_tensor(&FopenDataResolver, t, None).ok()
}

fn matrix(graph: &GraphProto, name: &str) -> Option<(Vec<f32>, usize, usize)> {
    let t = initializer(graph, name)?;
    match t.shape() {
        [r, c] => Some((t.as_slice::<f32>().ok()?.to_vec(), *r, *c)),
        _ => None,
    }
}

/// When the graph begins with `rows @ input @ cols` (constant matrices, the input
/// `input` of `in_h x in_w` used by nothing else, the first product's result used only
/// by the second), remove the two products from `graph`, make their result the graph's
/// input (`1x1xout_hxout_w` float) and return the resize. Otherwise leave `graph` as it
/// is and return `None`.
pub fn split_leading_resize(
    graph: &mut GraphProto,
    input: &str,
    in_h: usize,
    in_w: usize,
) -> Option<SeparableResize> {
    let uses = |g: &GraphProto, name: &str| {
        g.node
            .iter()
            .filter(|n| n.input.iter().any(|i| i == name))
            .count()
            + g.output.iter().filter(|o| o.name == name).count()
    };
    let first = graph
        .node
        .iter()
        .position(|n| n.op_type == "MatMul" && n.input.len() == 2 && n.input[1] == input)?;
    let mid = graph.node[first].output.first()?.clone();
    let second = graph
        .node
        .iter()
        .position(|n| n.op_type == "MatMul" && n.input.len() == 2 && n.input[0] == mid)?;
    if uses(graph, input) != 1 || uses(graph, &mid) != 1 {
        return None;
    }
    let (rows, out_h, rows_in) = matrix(graph, &graph.node[first].input[0])?;
    let (cols, cols_in, out_w) = matrix(graph, &graph.node[second].input[1])?;
    if rows_in != in_h || cols_in != in_w {
        return None;
    }
    let mut cols_t = vec![0.0; out_w * in_w];
    for i in 0..in_w {
        for j in 0..out_w {
            cols_t[j * in_w + i] = cols[i * out_w + j];
        }
    }
    let resized = graph.node[second].output.first()?.clone();
    let (rows_name, cols_name) = (
        graph.node[first].input[0].clone(),
        graph.node[second].input[1].clone(),
    );
    graph
        .node
        .retain(|n| n.output.first() != Some(&mid) && n.output.first() != Some(&resized));
    for name in [rows_name, cols_name] {
        if uses(graph, &name) == 0 {
            graph.initializer.retain(|t| t.name != name);
        }
    }
    let dim = |v: usize| Dimension {
        value: Some(Dim::DimValue(v as i64)),
        ..Default::default()
    };
    let info = ValueInfoProto {
        name: resized,
        r#type: Some(TypeProto {
            value: Some(type_proto::Value::TensorType(type_proto::Tensor {
                elem_type: 1,
                shape: Some(TensorShapeProto {
                    dim: vec![dim(1), dim(1), dim(out_h), dim(out_w)],
                }),
            })),
            ..Default::default()
        }),
        ..Default::default()
    };
    graph.input.retain(|i| i.name != input);
    graph.input.insert(0, info);
    Some(SeparableResize {
        rows: Banded::from_dense(&rows, out_h, in_h),
        cols_t: Banded::from_dense(&cols_t, out_w, in_w),
        in_w,
        in_h,
        scratch: Vec::new(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_banded_product_equals_the_dense_one() {
        // A 6x4 frame to 3x2 with arbitrary banded and one dense row.
        let (in_h, in_w, out_h, out_w) = (6, 4, 3, 2);
        let rows = [
            0.5, 0.5, 0.0, 0.0, 0.0, 0.0, //
            0.0, 0.2, 0.3, 0.5, 0.0, 0.0, //
            0.1, 0.1, 0.1, 0.2, 0.2, 0.3,
        ];
        let cols = [0.7, 0.0, 0.3, 0.25, 0.0, 0.5, 0.0, 0.25]; // in_w x out_w
        let mut cols_t = vec![0.0; out_w * in_w];
        for i in 0..in_w {
            for j in 0..out_w {
                cols_t[j * in_w + i] = cols[i * out_w + j];
            }
        }
        let mut r = SeparableResize {
            rows: Banded::from_dense(&rows, out_h, in_h),
            cols_t: Banded::from_dense(&cols_t, out_w, in_w),
            in_w,
            in_h,
            scratch: Vec::new(),
        };
        let px: Vec<u8> = (0..in_h * in_w).map(|i| (i * 37 % 256) as u8).collect();
        let mut out = vec![0.0; out_h * out_w];
        r.apply(&px, &mut out);
        for i in 0..out_h {
            for j in 0..out_w {
                let mut want = 0.0f64;
                for a in 0..in_h {
                    for b in 0..in_w {
                        want += f64::from(rows[i * in_h + a]) * f64::from(px[a * in_w + b]) / 255.0
                            * f64::from(cols[b * out_w + j]);
                    }
                }
                assert!(
                    (f64::from(out[i * out_w + j]) - want).abs() < 1e-6,
                    "({i},{j}): {} vs {want}",
                    out[i * out_w + j]
                );
            }
        }
        assert_eq!(r.rows.weights[0].len(), 2, "the band is the nonzero span");
    }
}
