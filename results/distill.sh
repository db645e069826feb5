#!/usr/bin/env bash
# Learning from search (issue 13): distil search planners into the study's MLP in three
# stages, each starting from the last, then evaluate the stages beside the PPO-trained MLPs,
# greedy-ratio and the stage-1 expert on the 100 test cases of each scenario. (The searches that
# use the distilled MLP are evaluated by results/reproduce.sh, into results/distill/search.)
#   stage 1  configs/mlp-distilled.toml    expert rollout,                         ~25 min
#   stage 2  configs/mlp-distilled-2.toml  expert policy-rollout over the object-wise
#                                          DR policy,                              ~20 min
#   stage 3  configs/mlp-distilled-3.toml  the same, learning rate decayed,        ~15 min
# and the same MLP reading the debris rows cheapest first (policy.row_order = "cost"), in two
# stages from scratch:
#   stage 1  configs/mlp-sorted.toml       expert PUCT over the object-wise DR policy
#                                          (100 simulations), nominal missions,    ~12 min
#   stage 2  configs/mlp-sorted-2.toml     PUCT with 400 simulations, the three
#                                          missions in turn, learning rate decayed, ~13 min
# and an object-wise network with one self-attention block over the objects, from scratch:
#            configs/objectwise-attention.toml  expert PUCT over the object-wise DR policy
#                                          (100 simulations), the three missions,  ~50 min
# and the object-wise network without attention, its trunk twice as wide, from scratch:
#            configs/objectwise-distilled.toml  the same expert, 24 rounds,     ~25 min
# then where a student's disagreements with its teacher fall (examples/teacher_mixture.rs, into
# results/distill/teacher-mixture/; with try T1, configs/tries/objectwise-time-beam.toml, ~2 min).
# (2 cores, each alone; the evaluations take about 5 min.)
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --locked
bin=target/release
for name in mlp-distilled mlp-distilled-2 mlp-distilled-3 mlp-sorted mlp-sorted-2 \
    objectwise-attention objectwise-distilled; do
    $bin/adr-train --config configs/$name.toml --quiet --overwrite
    mkdir -p checkpoints/$name
    cp runs/$name/best/{model.bpk,meta.json} runs/$name/metrics.csv checkpoints/$name/
    cp runs/$name/config.toml checkpoints/$name/train_config.toml
    $bin/adr-eval curves checkpoints/$name --out checkpoints/$name --name learning_curve
    rm -f checkpoints/$name/learning_curve.svg
done
$bin/adr-eval checkpoints/mlp-sorted-2 checkpoints/mlp-sorted \
    checkpoints/mlp-distilled-3 checkpoints/mlp-distilled-2 checkpoints/mlp-distilled \
    checkpoints/nominal checkpoints/randomized \
    --planners greedy-ratio,rollout --cases 100 --no-plots \
    --best-known results/best_known.csv --out results/distill
# the object-wise networks acting alone
$bin/adr-eval checkpoints/objectwise-distilled checkpoints/objectwise-attention \
    checkpoints/objectwise-randomized \
    --cases 100 --no-plots --best-known results/best_known.csv --out results/distill/objectwise
# PUCT and policy-rollout with the distilled object-wise network, beside the same searches with
# the object-wise DR policy (the main table's rows, run again here for their seconds)
od=checkpoints/objectwise-distilled
ow=checkpoints/objectwise-randomized
$bin/adr-eval --planners "puct:policy=$od,c=0.5,batch=16,puct:policy=$ow,c=0.5,batch=16,policy-rollout:top_k=8,policy=$od,policy-rollout:top_k=8,policy=$ow" --cases 100 \
    --no-plots --best-known results/best_known.csv --out results/distill/objectwise-search
# where the students' disagreements with their teachers fall (held-out fields), each output
# headed by its command
cargo build --release --locked --example teacher_mixture
mix=target/release/examples/teacher_mixture
td=results/distill/teacher-mixture
mkdir -p $td
$bin/adr-train --config configs/tries/objectwise-time-beam.toml --quiet --overwrite
run() {
    local out=$1 note=$2
    shift 2
    { echo "# cargo run --release --example teacher_mixture -- $*$note"; $mix "$@"; } > $td/$out
}
run puct-dr.txt "   (defaults: teacher puct:policy=checkpoints/objectwise-randomized,c=0.5,batch=16, prior checkpoints/objectwise-randomized, student checkpoints/objectwise-distilled, fields 5000-5039)" \
    --p 0,0.5,0.88,1
run puct-dr-second.txt "" --p 1 \
    --second puct:policy=checkpoints/objectwise-randomized,sims=400,c=0.5,batch=16
run beam-w1.txt "" --teacher beam:top_k=8 --prior $od --student $od \
    --p 0,0.57,0.88,1 --seed 6000 --fields 40
run beam-w1-student-t1.txt "   (student: try T1's best/, not shipped)" --teacher beam:top_k=8 \
    --prior $od --student runs/objectwise-time-beam/best --p 0,1 --seed 6000 --fields 40
