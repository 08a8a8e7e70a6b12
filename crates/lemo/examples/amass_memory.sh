#!/bin/bash
# Peak memory of the AMASS path against the corpus size (docs/priors.md, "Training on AMASS",
# measured 2026-12-25): AMASS-style trees of N copies of the three shipped training motions
# (symbolic links named *_stageii.npz under ACCAD/cN/, 41.6 s of motion per copy; 3460 copies are
# 40.0 hours) and the test motion under SFU/, then `lemo prior dataset --amass-root` and
# `lemo prior train --data FOLDER` under `/usr/bin/time -v` (its "Maximum resident set size").
# Pose samples (every frame's body pose) need no posing, so the 40-hour corpus is built in
# seconds; smooth samples are posed twice (statistics, then shards), about 3 s per clip here, so
# that kind is measured at 1 and 8 copies with small shards instead.
#
# usage (from anywhere; needs $LIBTORCH; writes under ${OUT:-/tmp/amass_memory}, about 2.3 GB):
#   cargo build --release -p lemo && crates/lemo/examples/amass_memory.sh
set -euo pipefail
R="$(cd "$(dirname "$0")/../../.." && pwd)"
export LD_LIBRARY_PATH="${LIBTORCH:?set LIBTORCH to the torch folder of the venv}/lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
B="$R/target/release/lemo"
ANNY="$R/fixtures/anny/anny_smplx55_tpose.npz"
W="${OUT:-/tmp/amass_memory}"
mkdir -p "$W"
cd "$W"

tree() { # tree N: N copies of the training motions, the test motion once
    local t="tree$1"
    rm -rf "$t"
    for k in $(seq 1 "$1"); do
        mkdir -p "$t/ACCAD/c$k"
        for f in cmu_01_playground cmu_131_01_walk cmu_131_02_walk; do
            ln -s "$R/fixtures/motion/$f.npz" "$t/ACCAD/c$k/${f}_stageii.npz"
        done
    done
    mkdir -p "$t/SFU/t"
    ln -s "$R/fixtures/motion/cmu_131_03_walk.npz" "$t/SFU/t/cmu_131_03_walk_stageii.npz"
}
measure() { # measure NAME COMMAND...: prints NAME, the command's JSON line, peak RSS and wall
    local name="$1"
    shift
    /usr/bin/time -v "$@" > "$name.json" 2> "$name.time"
    printf '%s\t%s\t%s\t%s\n' "$name" \
        "$(grep 'Maximum resident' "$name.time" | awk '{print $NF " kB"}')" \
        "$(grep 'Elapsed' "$name.time" | awk '{print $NF}')" "$(cut -c1-160 "$name.json")"
}

for n in 1 346 1730 3460; do
    tree "$n"
    rm -rf "pose$n"
    measure "pose$n" "$B" prior dataset pose --amass-root "tree$n" --model "$ANNY" --out "pose$n"
done
for n in 346 3460; do
    rm -rf "pose${n}s" "train$n"
    measure "pose${n}s" "$B" prior dataset pose --amass-root "tree$n" --model "$ANNY" \
        --shard-samples 20000 --out "pose${n}s"
    measure "train$n" "$B" prior train pose --data "pose${n}s" --out "train$n" --batch-size 128 \
        --max-steps 3000 --test-every 100000 --checkpoint-every 100000 --quiet
done
for n in 1 8; do
    tree "$n"
    rm -rf "smooth$n"
    measure "smooth$n" "$B" prior dataset smooth --amass-root "tree$n" --model "$ANNY" \
        --markers "$R/fixtures/anny/SSM2_withhand.json" --shard-samples 16 --out "smooth$n"
done
