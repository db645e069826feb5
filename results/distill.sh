#!/usr/bin/env bash
# Learning from search (issue 13): distil the one-step rollout planner into the study's MLP,
# then evaluate it beside the PPO-trained MLPs, greedy-ratio and the expert on the 100 test
# cases of each scenario. About 25 min of distillation and 1 min of evaluation on 2 cores.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --locked
bin=target/release
$bin/adr-train --config configs/mlp-distilled.toml --quiet --overwrite
mkdir -p checkpoints/mlp-distilled
cp runs/mlp-distilled/best/{model.bpk,meta.json} runs/mlp-distilled/metrics.csv checkpoints/mlp-distilled/
cp runs/mlp-distilled/config.toml checkpoints/mlp-distilled/train_config.toml
$bin/adr-eval curves checkpoints/mlp-distilled --out checkpoints/mlp-distilled --name learning_curve
rm -f checkpoints/mlp-distilled/learning_curve.svg
$bin/adr-eval checkpoints/mlp-distilled checkpoints/nominal checkpoints/randomized \
    --planners greedy-ratio,rollout --cases 100 --no-plots \
    --best-known results/best_known.csv --out results/distill
