#!/bin/bash
# The temporal stages' depth anchor (docs/fitting.md, "Depth in the temporal stages"): Stage 1
# once with the `demo` preset on a recording of MOTION (default: the *training* motion CMU
# 131_02, as `cargo xtask fit` synthesises its recording: 150 frames, counter scene), then
# Stages 2-3 from that Stage 1 without the anchor (the control) and with it at each weight of
# WEIGHTS (rho 0.05 m). Prints each run's stage rows (MPJPE, depth error, depth-aligned MPJPE, ...)
# from its report.md. With PRESET=lemo (or lemo-fast) the temporal stages are that preset's and
# Stage 1 stays the `demo` preset's (as in lemo_vs_lemo_fast.sh). Writes
# out/depth-anchor/<motion>[-<preset>]/.
#
# usage (needs $LIBTORCH): cargo build --release -p lemo && \
#   [PRESET=lemo] crates/lemo-fit/examples/depth_anchor.sh [MOTION] [WEIGHTS...]
set -euo pipefail
cd "$(dirname "$0")/../../.."
export LD_LIBRARY_PATH="${LIBTORCH:?set LIBTORCH to the torch folder of the venv}/lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
MOTION=${1:-fixtures/motion/cmu_131_02_walk.npz}
shift || true
if [ $# -gt 0 ]; then WEIGHTS=("$@"); else WEIGHTS=(300 3000 30000); fi
B=target/release/lemo
PRESET=${PRESET:-demo}
NAME=$(basename "$MOTION" .npz)
W=out/depth-anchor/$NAME
[ "$PRESET" = demo ] || W=$W-$PRESET
mkdir -p "$W"
rm -rf "$W/rec"
"$B" synth --motion "$MOTION" --model fixtures/anny/anny_smplx55_tpose.npz \
    --scene counter --markers fixtures/anny/SSM2.json --max-frames 150 --keypoint-noise 4 \
    --color-images --out "$W/rec"
REC=$(ls -d "$W"/rec/recordings/*/ | head -1)
. crates/lemo-fit/examples/common/fit_recording.sh
# the preset, with demo's [stage1] tables (everything before its first [stage2...] table)
S1="$(sed '/^\[stage2/,$d' crates/lemo-fit/presets/demo.toml | grep -v '^#')"
printf 'extends = "%s"\n%s\n' "$PRESET" "$S1" > "$W/control.toml"
rm -rf "$W/control"
fit_recording "$REC" "$W/control.toml" "$W/control" --stages 1,2,3
for wt in "${WEIGHTS[@]}"; do
    c="$W/anchor-$wt"
    cp "$W/control.toml" "$c.toml"
    printf '[stage2.depth_anchor]\nweight = %s\nrho_m = 0.05\n[stage3.depth_anchor]\nweight = %s\nrho_m = 0.05\n' "$wt" "$wt" >> "$c.toml"
    rm -rf "$c"
    mkdir -p "$c"
    cp -r "$W/control/stage1" "$c/stage1"
    fit_recording "$REC" "$c.toml" "$c" --stages 2,3
done
for r in control "${WEIGHTS[@]/#/anchor-}"; do
    echo "== $r"
    grep "^| method\|^| stage" "$W/$r/report.md" | sort -u
done
