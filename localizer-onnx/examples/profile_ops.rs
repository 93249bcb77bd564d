//! Where tract spends a localizer's inference time, per operator kind and per node.
//!
//! `cargo run --release -p spinetwin-localizer-onnx --example profile_ops -- MODEL.onnx [RUNS [H W]]`
//! (a zero input of 1x1xHxW, 480x640 unless given, is fed: a lower bound, since frames
//! with structure take longer).

use std::collections::BTreeMap;
use std::time::Instant;
use tract_onnx::prelude::*;
use tract_onnx::tract_core;

fn main() -> TractResult<()> {
    let args: Vec<String> = std::env::args().collect();
    let path = args
        .get(1)
        .ok_or_else(|| anyhow::anyhow!("usage: profile_ops MODEL.onnx [RUNS]"))?;
    let runs: usize = args.get(2).and_then(|r| r.parse().ok()).unwrap_or(200);
    let model = tract_onnx::onnx().model_for_path(path)?;
    let side =
        |i: usize, default: usize| args.get(i).and_then(|v| v.parse().ok()).unwrap_or(default);
    let shape = vec![1, 1, side(3, 480), side(4, 640)];
    let model = model
        .with_input_fact(0, f32::fact(&shape).into())?
        .into_optimized()?;
    let plan = model.into_runnable()?;
    let mut state = SimpleState::new(&plan)?;
    let input = Tensor::zero::<f32>(&shape)?;
    let mut per_node: BTreeMap<usize, (String, String, f64)> = BTreeMap::new();
    let mut total = Vec::with_capacity(runs);
    for run in 0..runs + 10 {
        let t0 = Instant::now();
        state.run_plan_with_eval(
            tvec!(input.clone().into()),
            |session, op_state, node, inputs| {
                let t = Instant::now();
                let r = tract_core::plan::eval(session, op_state, node, inputs);
                if run >= 10 {
                    let e = per_node
                        .entry(node.id)
                        .or_insert_with(|| (node.op.name().to_string(), node.name.clone(), 0.0));
                    e.2 += t.elapsed().as_secs_f64();
                }
                r
            },
        )?;
        if run >= 10 {
            total.push(t0.elapsed().as_secs_f64());
        }
    }
    total.sort_by(f64::total_cmp);
    let n = runs as f64;
    println!(
        "median {:.3} ms per run over {runs} runs",
        1e3 * total[runs / 2]
    );
    let mut by_op: BTreeMap<String, f64> = BTreeMap::new();
    for (op, _, t) in per_node.values() {
        *by_op.entry(op.clone()).or_default() += t / n;
    }
    let mut ops: Vec<_> = by_op.into_iter().collect();
    ops.sort_by(|a, b| b.1.total_cmp(&a.1));
    for (op, t) in ops {
        println!("{:>8.3} ms  {op}", 1e3 * t);
    }
    let mut nodes: Vec<_> = per_node.into_iter().collect();
    nodes.sort_by(|a, b| b.1.2.total_cmp(&a.1.2));
    println!("top nodes:");
    for (id, (op, name, t)) in nodes.iter().take(25) {
        println!("{:>8.3} ms  #{id} {op} {name}", 1e3 * t / n);
    }
    Ok(())
}
