#!/bin/bash
# The `lemo` and `lemo-fast` presets on one whole recording (docs/performance.md, "converge",
# 2026-12-24): the demo recording (the held-out test motion CMU 131_03, 150 frames, counter
# scene, as `cargo xtask fit` synthesises it), both fits with the `demo` preset's Stage 1 so that
# they differ only in Stages 2-3. Writes out/whole/ (fit-lemo/, fit-lemo-fast/: report.md,
# metrics.json; the logs with each stage's start time).
#
# usage (from anywhere; needs $LIBTORCH): cargo build --release -p lemo && crates/lemo-fit/examples/lemo_vs_lemo_fast.sh
set -euo pipefail
cd "$(dirname "$0")/../../.."
export LD_LIBRARY_PATH="${LIBTORCH:?set LIBTORCH to the torch folder of the venv}/lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
B=target/release/lemo
W=out/whole
mkdir -p "$W"
# demo's [stage1] tables: everything before its first [stage2...] table
S1="$(sed '/^\[stage2/,$d' crates/lemo-fit/presets/demo.toml | grep -v '^#')"
printf 'extends = "lemo"\n%s\n' "$S1" > "$W/lemo.toml"
printf 'extends = "lemo-fast"\n%s\n' "$S1" > "$W/lemo-fast.toml"
rm -rf "$W/rec"
"$B" synth --motion fixtures/motion/cmu_131_03_walk.npz --model fixtures/anny/anny_smplx55_tpose.npz \
    --scene counter --markers fixtures/anny/SSM2.json --max-frames 150 --keypoint-noise 4 \
    --color-images --out "$W/rec"
REC=$(ls -d "$W"/rec/recordings/*/ | head -1)
. crates/lemo-fit/examples/common/fit_recording.sh
for c in lemo-fast lemo; do
    rm -rf "$W/fit-$c"
    fit_recording "$REC" "$W/$c.toml" "$W/fit-$c"
    mv "$W/fit-$c.log" "$W/$c.log"
    echo "finished $(date -u +%FT%T.%NZ)" >> "$W/$c.log"
done
grep -h "running stage\|finished" "$W"/lemo-fast.log "$W"/lemo.log
