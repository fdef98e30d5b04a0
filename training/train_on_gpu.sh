#!/usr/bin/env bash
# Train both neural models on a CUDA machine and export them over the shipped ones (pipelines/models/).
#
#     bash training/train_on_gpu.sh [RUNS_DIR]        # RUNS_DIR (default runs/) keeps checkpoints and curves
#
# Re-running it resumes both runs from their last checkpoints. The data comes from ../shared/data (or
# IIW_SHARED_DATA_DIR). Compare the exports with benchmarks/neural.py before committing them, and update the
# model cards (pipelines/models/*.md) with the figures.
set -euo pipefail
cd "$(dirname "$0")/.."
RUNS=${1:-runs}
PY=.venv/bin/python
$PY -m pip install --quiet -e '.[train]'
$PY -m training.train_detector --device cuda --threads 8 --se --size 640 --epochs 100 --batch 32 --lr 2e-3 \
    --val-images 623 --checkpoint-every 200 --checkpoint-dir "$RUNS/skin_se_640" --resume \
    --out pipelines/models/skin_defects_se.onnx
$PY -m training.train_crackseg --device cuda --threads 8 --steps 40000 --batch 32 --crop 256 --flights 60 \
    --checkpoint-dir "$RUNS/crackseg" --resume --out pipelines/models/crackseg.onnx
