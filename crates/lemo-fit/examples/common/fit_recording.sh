# Sourced by the example scripts: `fit_recording REC CONFIG OUT [ARGS...]` runs
# target/release/lemo fit on the recording REC with the configuration CONFIG and the shipped
# priors (LEMO's smoothness prior, the shipped pose and infilling priors), writing OUT and its log
# OUT.log; ARGS go to `lemo fit` (e.g. --stages 2,3).
fit_recording() {
    local rec=$1 config=$2 out=$3
    shift 3
    local l=fixtures/lemo
    target/release/lemo fit --recording "$rec" --model fixtures/anny/anny_smplx55_tpose.npz \
        --config "$config" \
        --smooth-weights $l/smooth_prior/Enc_last_model.safetensors \
        --smooth-stats $l/preprocess_stats/preprocess_stats_smooth_withHand_global_markers.npz \
        --pose-prior fixtures/priors/pose_prior.safetensors \
        --infill-weights fixtures/priors/infill_prior.safetensors \
        --infill-stats fixtures/priors/infill_prior_stats.npz \
        "$@" --out "$out" > "$out.log" 2>&1
}
