//! `lemo fit` end to end on two tiny synthetic recordings (a list, sharded), its outputs, and its
//! errors on bad arguments.
#![allow(clippy::unwrap_used)]

use std::path::PathBuf;
use std::process::Command;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn lemo_data() -> PathBuf {
    lemo_testkit::lemo_fixtures()
}

fn lemo(args: &[String]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_lemo"))
        .args(args)
        .output()
        .expect("run lemo")
}

fn s(x: impl AsRef<std::ffi::OsStr>) -> String {
    x.as_ref().to_string_lossy().into_owned()
}

fn base_args(out: &std::path::Path) -> Vec<String> {
    let l = lemo_data();
    vec![
        s("fit"),
        s("--model"),
        s(root().join("fixtures/anny/anny_smplx55_tpose.npz")),
        s("--smooth-weights"),
        s(l.join("smooth_prior/Enc_last_model.safetensors")),
        s("--smooth-stats"),
        s(l.join("preprocess_stats/preprocess_stats_smooth_withHand_global_markers.npz")),
        s("--pose-prior"),
        s(root().join("fixtures/priors/pose_prior.safetensors")),
        s("--out"),
        s(out),
        s("--quiet"),
    ]
}

#[test]
fn fit_a_sharded_list_of_recordings() {
    let dir = tempfile::tempdir().unwrap();
    let model = root().join("fixtures/anny/anny_smplx55_tpose.npz");
    let mut recs = Vec::new();
    for (i, name) in ["SynthA_00001_01", "SynthB_00001_01", "SynthC_00001_01"]
        .iter()
        .enumerate()
    {
        let o = lemo(&[
            s("synth"),
            s("--motion"),
            s(root().join("fixtures/motion/cmu_131_01_walk.npz")),
            s("--model"),
            s(&model),
            s("--scene"),
            s("floor"),
            s("--out"),
            s(dir.path().join("data")),
            s("--name"),
            s(name),
            s("--max-frames"),
            s("14"),
            s("--sdf-dim"),
            s("24"),
            s("--seed"),
            s(i.to_string()),
            s("--markers"),
            s(root().join("fixtures/anny/SSM2.json")),
            s("--initial-fits"),
            s("noisy"),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        recs.push(dir.path().join("data/recordings").join(name));
    }
    let list = dir.path().join("list.txt");
    std::fs::write(&list, format!("# three recordings\ndata/recordings/SynthA_00001_01\n{}\n\ndata/recordings/SynthC_00001_01\n", recs[1].display())).unwrap();
    let cfg_path = quick_config(dir.path());
    let out = dir.path().join("fits");
    let mut args = base_args(&out);
    args.extend([
        s("--recording-list"),
        s(&list),
        s("--shard"),
        s("1/2"),
        s("--config"),
        s(&cfg_path),
        s("--stages"),
        s("1,2"),
    ]);
    let o = lemo(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // shard 1 of 2 takes the second recording only
    assert!(!out.join("SynthA_00001_01").exists() && !out.join("SynthC_00001_01").exists());
    let r = out.join("SynthB_00001_01");
    for f in [
        "fit.npz",
        "metadata.json",
        "metrics.json",
        "report.md",
        "top_view.png",
        "stage1/losses.csv",
        "stage2/losses.csv",
        "stage2/losses.png",
        "stage2/windows/w0000.npz",
    ] {
        assert!(r.join(f).exists(), "missing {f}");
    }
    let fit = lemo_io::Npz::open(r.join("fit.npz")).unwrap();
    assert_eq!(fit.get("poses").unwrap().shape, vec![14, 165]);
    assert_eq!(fit.string("surface_model_type").unwrap(), "smplx");
    let metrics: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(r.join("metrics.json")).unwrap()).unwrap();
    let stages: Vec<&str> = metrics["stages"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x["name"].as_str().unwrap())
        .collect();
    assert_eq!(stages, ["input fits", "stage 1", "stage 2"]);
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(r.join("metadata.json")).unwrap()).unwrap();
    assert_eq!(meta["model"]["fnv1a64"].as_str().unwrap().len(), 16);
    // the metrics table is printed after each stage
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("| stage 1 |") && err.contains("| stage 2 |"),
        "{err}"
    );
}

/// A quick configuration: the demo preset with few iterations and 10-frame windows.
fn quick_config(dir: &std::path::Path) -> PathBuf {
    let cfg = lemo_fit::Preset::Demo
        .toml()
        .replacen("max_iter = 30\nsteps = 30", "max_iter = 5\nsteps = 1", 1)
        .replacen("max_iter = 20\nsteps = 3", "max_iter = 5\nsteps = 1", 1)
        .replace(
            "frames = 100\nstride = 70\nfrozen = 15",
            "frames = 10\nstride = 7\nfrozen = 1",
        )
        .replace("iterations = 60", "iterations = 5");
    assert!(
        cfg.matches("max_iter = 5\nsteps = 1").count() == 2
            && cfg.contains("iterations = 5")
            && cfg.contains("frames = 10"),
        "the demo preset changed: update this test"
    );
    let cfg_path = dir.join("quick.toml");
    std::fs::write(&cfg_path, cfg).unwrap();
    cfg_path
}

/// `lemo synth` of a short recording in `scene`; returns its folder.
fn synth_recording(base: &std::path::Path, name: &str, scene: &str, extra: &[&str]) -> PathBuf {
    let mut args = vec![
        s("synth"),
        s("--motion"),
        s(root().join("fixtures/motion/cmu_131_01_walk.npz")),
        s("--model"),
        s(root().join("fixtures/anny/anny_smplx55_tpose.npz")),
        s("--scene"),
        s(scene),
        s("--out"),
        s(base),
        s("--name"),
        s(name),
        s("--max-frames"),
        s("14"),
        s("--sdf-dim"),
        s("24"),
        s("--markers"),
        s(root().join("fixtures/anny/SSM2.json")),
    ];
    args.extend(extra.iter().map(s));
    let o = lemo(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    base.join("recordings").join(name)
}

/// A recording without marker masks gets them from Stage 1, with a log line; `lemo masks`
/// computes them from any stage's parameters and reports its agreement with the recording's.
#[test]
fn masks_are_computed_when_the_recording_has_none() {
    let dir = tempfile::tempdir().unwrap();
    let base = dir.path().join("data");
    let rec = synth_recording(
        &base,
        "SynthM_00001_01",
        "counter",
        &["--marker-masks", "recording"],
    );
    let shipped = base.join("mask_markers/SynthM_00001_01/mask_markers.npy");
    assert!(shipped.exists(), "lemo synth writes the masks");
    let kept = dir.path().join("synth_masks.npy");
    std::fs::rename(&shipped, &kept).unwrap();
    let out = dir.path().join("fit");
    let mut args = base_args(&out);
    args.extend([
        s("--recording"),
        s(&rec),
        s("--config"),
        s(quick_config(dir.path())),
        s("--infill-weights"),
        s(root().join("fixtures/priors/infill_prior.safetensors")),
        s("--infill-stats"),
        s(root().join("fixtures/priors/infill_prior_stats.npz")),
    ]);
    let o = lemo(&args);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains("no marker masks in the recording; computed them from Stage 1"),
        "{err}"
    );
    let computed =
        lemo_scene::prox::MarkerMask::load(&out.join("stage1/mask_markers.npy")).unwrap();
    assert_eq!((computed.frames, computed.markers), (14, 67));
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains("computed from the Stage 1 fit"), "{report}");
    for f in ["frames.png", "top_view.png", "stage3/losses.csv"] {
        assert!(out.join(f).exists(), "missing {f}");
    }

    // `lemo masks` against the recording's own masks (put back)
    std::fs::rename(&kept, &shipped).unwrap();
    let mask_out = dir.path().join("m.npy");
    let o = lemo(&[
        s("masks"),
        s("--recording"),
        s(&rec),
        s("--params"),
        s(out.join("stage1/params.npz")),
        s("--model"),
        s(root().join("fixtures/anny/anny_smplx55_tpose.npz")),
        s("--pose-prior"),
        s(root().join("fixtures/priors/pose_prior.safetensors")),
        s("--out"),
        s(&mask_out),
    ]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        stdout.contains("agreement with the recording's masks"),
        "{stdout}"
    );
    assert_eq!(
        lemo_scene::prox::MarkerMask::load(&mask_out).unwrap(),
        computed
    );
    // an existing output is not replaced without --overwrite
    let o = lemo(&[
        s("masks"),
        s("--recording"),
        s(&rec),
        s("--params"),
        s(out.join("stage1/params.npz")),
        s("--model"),
        s(root().join("fixtures/anny/anny_smplx55_tpose.npz")),
        s("--pose-prior"),
        s(root().join("fixtures/priors/pose_prior.safetensors")),
        s("--out"),
        s(&mask_out),
    ]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--overwrite"));
}

#[test]
fn bad_arguments_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("o");
    let run = |extra: &[&str]| -> String {
        let mut a = base_args(&out);
        a.extend(extra.iter().map(|x| x.to_string()));
        let o = lemo(&a);
        assert!(!o.status.success(), "expected a failure for {extra:?}");
        String::from_utf8_lossy(&o.stderr).into_owned()
    };
    assert!(run(&["--recording", "x", "--shard", "2/2"]).contains("0 <= I < N"));
    let e = run(&["--recording", "x", "--shard", "a/2"]);
    assert!(e.contains("--shard") && e.contains("a/2"), "{e}");
    let e = run(&["--recording", "x", "--stages", "1,4"]);
    assert!(e.contains("'4'") && e.contains("--stages"), "{e}");
    assert!(run(&["--recording", "x"]).contains("--infill-weights"));
    assert!(run(&["--stages", "1"]).contains("no recording"));
    let e = run(&["--recording", "x", "--stages", "1", "--preset", "fast"]);
    assert!(e.contains("'fast'") && e.contains("--preset"), "{e}");
    let e = run(&[
        "--recording",
        "/nonexistent/recordings/R_1_1",
        "--stages",
        "1",
    ]);
    assert!(e.contains("/nonexistent/recordings/R_1_1"), "{e}");
}
