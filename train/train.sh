#!/usr/bin/env bash
# Data, training and evaluation of the shipped localizer (synthetic images). Run from the
# repository root with the training environment's python first on PATH or in $PYTHON.
set -euo pipefail
cd "$(dirname "$0")/.."
PY="${PYTHON:-python3}"
OUT="${OUT:-out/train}"
BIN=target/release/spinetwin
cargo build --release
$BIN dataset --cohort 15 --cohort-seed 1 --out "$OUT/data/train" --step-mm 1.5
$BIN dataset --cohort 3 --cohort-seed 3 --out "$OUT/data/val" --step-mm 3
$BIN dataset --scenario scenarios/phantom.toml --scenario scenarios/mild.toml \
  --scenario scenarios/moderate.toml --scenario scenarios/severe.toml \
  --scenario scenarios/lordotic.toml --out "$OUT/data/test" --step-mm 1.5
cd train
PYTHONPATH=. "$PY" -m spinetwin_train.train --data "../$OUT/data/train" --val-data "../$OUT/data/val" \
  --preset cpu --epochs 20 --out "../$OUT/model.onnx"
PYTHONPATH=. "$PY" -m spinetwin_train.evaluate --model "../$OUT/model.onnx" --data "../$OUT/data/test" \
  --json "../$OUT/evaluation.json"
PYTHONPATH=. "$PY" -m spinetwin_train.bench --model "../$OUT/model.onnx" --data "../$OUT/data/test" \
  --spinetwin "../$BIN"
