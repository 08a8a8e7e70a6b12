//! The priors shipped in fixtures/priors (made by the commands in docs/priors.md) on the held-out
//! shipped clip: the infiller beats linear interpolation under real PROX occlusion masks, and the
//! smoothness prior gives lower E_smooth to real motion than to jittered motion, by a margin. The
//! datasets are rebuilt with the recipe's command, which must reproduce the shipped statistics.
//! Every assertion is also run on an untrained network of the same shape, which must fail it.
#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn lemo_data() -> PathBuf {
    lemo_testkit::lemo_fixtures()
}

fn lemo(args: &[String]) -> String {
    let o = Command::new(env!("CARGO_BIN_EXE_lemo"))
        .args(args)
        .output()
        .expect("run lemo");
    assert!(
        o.status.success(),
        "lemo {args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn s(x: impl AsRef<std::ffi::OsStr>) -> String {
    x.as_ref().to_string_lossy().into_owned()
}

/// The shipped motions in `fixtures/motion/split.txt`'s order for training: the training motions,
/// then the held-out test motion last (`lemo prior dataset` takes its test split from the last).
fn split_motions() -> Vec<PathBuf> {
    let dir = root().join("fixtures/motion");
    let text = std::fs::read_to_string(dir.join("split.txt")).unwrap();
    let side = |want: &str| -> Vec<PathBuf> {
        text.lines()
            .filter_map(|l| l.trim().strip_prefix(want))
            .map(|name| dir.join(name.trim()))
            .collect()
    };
    let mut motions = side("train ");
    let test = side("test ");
    assert_eq!(test.len(), 1, "one test motion");
    motions.extend(test);
    motions
}

/// `lemo prior dataset KIND` on the shipped clips, as `cargo xtask train` runs it: every clip of
/// the test motion (276 frames: 2 clips) held out.
fn dataset(kind: &str, markers: &str, out: &Path) {
    let mut a = vec![
        s("prior"),
        s("dataset"),
        s(kind),
        s("--model"),
        s(root().join("fixtures/anny/anny_smplx55_tpose.npz")),
        s("--markers"),
        s(root().join("fixtures/anny").join(markers)),
        s("--test-clips"),
        s("2"),
        s("--stride"),
        s("20"),
        s("--out"),
        s(out),
        s("--motion"),
    ];
    a.extend(split_motions().iter().map(s));
    lemo(&a);
}

fn same_stats(a: &Path, b: &Path) {
    let (a, b) = (
        lemo_io::Npz::open(a).unwrap(),
        lemo_io::Npz::open(b).unwrap(),
    );
    for (k, x) in &a.arrays {
        let y = b.get(k).unwrap_or_else(|e| panic!("{e}"));
        let (x, y) = (x.to_f64().unwrap(), y.to_f64().unwrap());
        let d = x
            .iter()
            .zip(&y)
            .map(|(p, q)| (p - q).abs())
            .fold(0.0, f64::max);
        assert!(
            x.len() == y.len() && d < 1e-6,
            "statistics `{k}` differ from the shipped ones by {d}"
        );
    }
}

#[test]
fn shipped_infiller_beats_linear_interpolation() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("infill.npz");
    dataset("infill", "SSM2.json", &data);
    let stats = dir.path().join("infill_stats.npz");
    same_stats(
        &stats,
        &root().join("fixtures/priors/infill_prior_stats.npz"),
    );
    let evaluate = |weights: &Path| -> (f64, f64, serde_json::Value) {
        let out = lemo(&[
            s("prior"),
            s("evaluate"),
            s("infill"),
            s("--weights"),
            s(weights),
            s("--data"),
            s(&data),
            s("--stats"),
            s(&stats),
            s("--masks"),
            s(lemo_data().join("mask_markers.npz")),
            s("--draws"),
            s("16"),
        ]);
        let v: serde_json::Value = serde_json::from_str(&out).unwrap();
        let (net, lin) = (
            v["infill_m"].as_f64().unwrap(),
            v["linear_m"].as_f64().unwrap(),
        );
        assert!(v["occluded"].as_u64().unwrap() > 1000, "{v}");
        (net, lin, v)
    };
    // balanced accuracy (mean of the true-positive and true-negative rates) of the contacts that
    // the masks hide: 0.5 for a constant or random guess
    let balanced = |v: &serde_json::Value| -> f64 {
        let c = &v["contact_hidden"];
        let n = |k: &str| c[k].as_f64().unwrap();
        let (tp, fp, fneg, tn) = (
            n("true_positive"),
            n("false_positive"),
            n("false_negative"),
            n("true_negative"),
        );
        assert!(tp + fneg > 100.0 && tn + fp > 100.0, "{v}");
        0.5 * (tp / (tp + fneg) + tn / (tn + fp))
    };
    let (net, lin, v) = evaluate(&root().join("fixtures/priors/infill_prior.safetensors"));
    // measured 2026-12-15: 0.1716 m against 0.1960 m (12.4 % better), hidden contacts balanced
    // accuracy 0.605 (docs/priors.md)
    assert!(
        net < 0.95 * lin,
        "infilling {net} m is not 5 % better than linear interpolation {lin} m: {v}"
    );
    assert!(
        balanced(&v) > 0.55,
        "hidden contacts: balanced accuracy {} <= 0.55: {v}",
        balanced(&v)
    );
    // the assertions can fail: an untrained network of the same shape passes neither
    let random = untrained("infill", &data, "5", &dir.path().join("untrained"));
    let (net, lin, v) = evaluate(&random);
    assert!(
        net >= 0.95 * lin,
        "an untrained infilling network passes the marker assertion: {v}"
    );
    assert!(
        balanced(&v) <= 0.55,
        "an untrained infilling network passes the contact assertion: {v}"
    );
}

/// `lemo prior train KIND --max-steps 0`: the untrained network of the same shape (PyTorch's
/// default initialisation, seeded), as a weights file.
fn untrained(kind: &str, data: &Path, batch: &str, out: &Path) -> PathBuf {
    lemo(&[
        s("prior"),
        s("train"),
        s(kind),
        s("--data"),
        s(data),
        s("--out"),
        s(out),
        s("--max-steps"),
        s("0"),
        s("--batch-size"),
        s(batch),
        s("--quiet"),
    ]);
    out.join("weights.safetensors")
}

#[test]
fn shipped_smoothness_prior_prefers_real_motion() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("smooth.npz");
    dataset("smooth", "SSM2_withhand.json", &data);
    let stats = dir.path().join("smooth_stats.npz");
    same_stats(
        &stats,
        &root().join("fixtures/priors/smooth_prior_stats.npz"),
    );
    // E_smooth(jittered) / E_smooth(real) − 1 must reach this, per jitter: half of what the
    // shipped prior measured on 2026-12-15 (4.9e-4 at 5 mm, 1.9e-3 at 1 cm; docs/priors.md), and
    // more than 5 times what untrained encoders of the same shape give (at most 3.6e-5 and
    // 1.2e-4 over seeds 0, 1, 2)
    let needed = [("0.005", 2.5e-4), ("0.01", 1e-3)];
    let excess = |weights: &Path, jitter: &str| -> (f64, serde_json::Value) {
        let out = lemo(&[
            s("prior"),
            s("evaluate"),
            s("smooth"),
            s("--weights"),
            s(weights),
            s("--data"),
            s(&data),
            s("--stats"),
            s(&stats),
            s("--jitter-m"),
            s(jitter),
        ]);
        let v: serde_json::Value = serde_json::from_str(&out).unwrap();
        let (real, jit) = (v["real"].as_f64().unwrap(), v["jittered"].as_f64().unwrap());
        (jit / real - 1.0, v)
    };
    let shipped = root().join("fixtures/priors/smooth_prior.safetensors");
    let random = untrained("smooth", &data, "10", &dir.path().join("untrained"));
    for (jitter, need) in needed {
        let (e, v) = excess(&shipped, jitter);
        assert!(
            e >= need,
            "jitter {jitter} m: E_smooth of jittered motion exceeds real motion's by {e}, less than {need}: {v}"
        );
        // the assertion can fail: an untrained encoder of the same shape does not pass it
        let (e, v) = excess(&random, jitter);
        assert!(
            e < need,
            "jitter {jitter} m: an untrained encoder passes the quality assertion ({e}): {v}"
        );
    }
}
