#!/usr/bin/env bash
# Regenerates everything under results/ from the shipped checkpoints (no training). The search
# planners' parameters are those of configs/planners.toml, chosen there on held-out fields.
set -euo pipefail
cd "$(dirname "$0")/.."
bin=target/release/adr-eval
cargo build --release --locked  # a no-op when up to date; never a stale binary
ck="checkpoints/nominal checkpoints/randomized checkpoints/objectwise-nominal checkpoints/objectwise-randomized"
ow=checkpoints/objectwise-randomized
# the best-known reference, an offline budget (about 50 min on 2 cores): a wide beam over greedy
# completions, a beam over network completions and a long PUCT search
$bin --planners "beam:width=256,top_k=8,beam:policy=$ow,width=32,top_k=4,puct:policy=$ow,sims=4000,c=0.5,batch=16" \
    --scenarios nominal,time,fuel --cases 100 --seed 1000 --out results/best-known-search
# the table's two-start row with 5 M replayed plans per case instead of 700 000 (about 13-16 s per
# case, about 40 min on 2 cores shared with builds; run as two runs, kept as two directories)
long="beam:width=4,top_k=4,policy=$ow,polish=5000000,near=5,greedy_width=8"
$bin --planners "$long" --scenarios time --cases 100 --seed 1000 --no-plots --out results/best-known-long/time
$bin --planners "$long" --scenarios nominal,fuel --cases 100 --seed 1000 --no-plots --out results/best-known-long/nominal-fuel
# restarts of the all-round row, 2 M replayed plans each, kicks seeded by `seed` = 1...16 (the
# plain row's seed is 0): reduced time 8 restarts (11 min on 2 cores), nominal and reduced fuel
# 16 in four runs of 4 (about 18 min each)
rs="beam:width=4,top_k=4,policy=$ow,polish=2000000,near=5,greedy_width=8,refuel_pairs=true"
restarts() { local p="" s; for s in "$@"; do p="$p${p:+,}$rs,seed=$s"; done; echo "$p"; }
$bin --planners "$(restarts 1 2 3 4 5 6 7 8)" --scenarios time --cases 100 --seed 1000 --no-plots --out results/best-known-restarts/time
$bin --planners "$(restarts 1 2 3 4)" --scenarios nominal,fuel --cases 100 --seed 1000 --no-plots --out results/best-known-restarts/nominal-fuel
$bin --planners "$(restarts 5 6 7 8)" --scenarios nominal,fuel --cases 100 --seed 1000 --no-plots --out results/best-known-restarts/nominal-fuel-2
$bin --planners "$(restarts 9 10 11 12)" --scenarios nominal,fuel --cases 100 --seed 1000 --no-plots --out results/best-known-restarts/nominal-fuel-3
$bin --planners "$(restarts 13 14 15 16)" --scenarios nominal,fuel --cases 100 --seed 1000 --no-plots --out results/best-known-restarts/nominal-fuel-4
# very wide greedy beams on reduced time, 16x and 64x the widest above (about 4 and 26 min on 2
# cores): a check of the reduced-time reference by a search unlike the local search that set it
$bin --planners "beam:width=4096,top_k=8,beam:width=16384,top_k=16" --scenarios time --cases 100 --seed 1000 \
    --no-plots --out results/best-known-wide/time
# the study's comparison, the object-wise policies, MCTS with greedy rollouts, and the search
# planners (12-27 min on 2 cores with this version, by the day and the hour; 12 min on 2026-12-22)
$bin $ck --planners mcts,mcts-greedy,greedy-ratio,rollout --planners-file configs/planners.toml \
    --scenarios nominal,time,fuel --cases 100 --seed 1000 --out results
# search with the distilled MLP as base policy, prior and value, against the same searches with
# the PPO-trained MLP (nominal, about 2 min); the distilled stages' table is results/distill.sh's
m3=checkpoints/mlp-distilled-3
$bin --planners "policy-rollout:top_k=8,policy=$m3,policy-rollout:top_k=8,policy=checkpoints/nominal,puct:policy=$m3,c=0.5,batch=16,puct:policy=checkpoints/nominal,c=0.5,batch=16" \
    --scenarios nominal --cases 100 --seed 1000 --no-plots --out results/distill/search
# per case, the best plan found by any of them or kept in the committed reference (so the
# reference only ever improves; drop `--include` to rebuild it from these runs alone), improved
# by a long local search (2 M replayed plans per case, about 5 min on 2 cores, 20 before; each plan
# replayed and checked), then the tables again with the gap to it
offline="results/best-known-long/time results/best-known-long/nominal-fuel
    results/best-known-restarts/time results/best-known-restarts/nominal-fuel
    results/best-known-restarts/nominal-fuel-2 results/best-known-restarts/nominal-fuel-3
    results/best-known-restarts/nominal-fuel-4 results/best-known-wide/time"
$bin best-known results results/best-known-search results/distill/search $offline --seed 1000 \
    --include results/best_known.csv --polish 2000000 --out results/best_known.csv
for d in results results/best-known-search; do
    $bin merge $d --out $d --best-known results/best_known.csv
done
for d in results/distill results/distill/search results/distill/objectwise \
    results/distill/objectwise-search $offline; do
    $bin merge $d --out $d --best-known results/best_known.csv --no-plots
done
# the 3 M-plan row with a deadline: its local search stops 0.9 s after the search began, so its
# seconds are bounded and its plans depend on the machine's speed (not part of the reference,
# about 1.5 min on 2 cores)
dl="beam:width=4,top_k=4,policy=$ow,polish=3000000,near=5,greedy_width=8,refuel_pairs=true,alt_starts=1,relink=1200000,deadline=0.9"
$bin --planners "$dl" --best-known results/best_known.csv --scenarios nominal,time,fuel --cases 100 --seed 1000 \
    --threads 2 --no-plots --out results/deadline
# one case per scenario with a step trace, for the mission-timeline figures
$bin $ck --planners mcts,greedy-ratio,rollout,beam:top_k=8 --scenarios nominal,time,fuel --cases 1 --seed 1000 --out results/timeline --trace results/timeline/trace.csv
# object-wise policies on fields of 20 and 100 debris
for n in 20 100; do
    $bin checkpoints/objectwise-nominal checkpoints/objectwise-randomized --planners greedy-ratio,rollout --debris $n --cases 100 --seed 1000 --out results/debris-$n
done
# learning curves, MLP against object-wise at equal steps
$bin curves checkpoints/nominal checkpoints/objectwise-nominal --out results --name learning_curves_nominal
$bin curves checkpoints/randomized checkpoints/objectwise-randomized --out results --name learning_curves_randomized
