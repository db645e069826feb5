#!/usr/bin/env bash
# Regenerates everything under results/ from the shipped checkpoints (no training).
set -euo pipefail
cd "$(dirname "$0")/.."
bin=target/release/adr-eval
[ -x "$bin" ] || cargo build --release --locked
ck="checkpoints/nominal checkpoints/randomized checkpoints/objectwise-nominal checkpoints/objectwise-randomized"
# the study's comparison, plus the object-wise policies and MCTS with greedy rollouts
$bin $ck --planners mcts,mcts-greedy,greedy-ratio,rollout --scenarios nominal,time,fuel --cases 100 --seed 1000 --out results
# one case per scenario with a step trace, for the mission-timeline figures
$bin $ck --planners mcts,greedy-ratio,rollout --scenarios nominal,time,fuel --cases 1 --seed 1000 --out results/timeline --trace results/timeline/trace.csv
# object-wise policies on fields of 20 and 100 debris
for n in 20 100; do
    $bin checkpoints/objectwise-nominal checkpoints/objectwise-randomized --planners greedy-ratio,rollout --debris $n --cases 100 --seed 1000 --out results/debris-$n
done
# learning curves, MLP against object-wise at equal steps
$bin curves checkpoints/nominal checkpoints/objectwise-nominal --out results --name learning_curves_nominal
$bin curves checkpoints/randomized checkpoints/objectwise-randomized --out results --name learning_curves_randomized
