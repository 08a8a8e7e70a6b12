//! `lemo eval --recording`: 2DJE against a PROX-layout recording's keypoints and non-collision in
//! its scene, on a recording written by `lemo synth` with noise-free keypoints.
#![allow(clippy::unwrap_used)]
// Scenario tests and benchmark drivers read top to bottom; their length is not split up.
#![allow(clippy::too_many_lines)]

use std::path::{Path, PathBuf};
use std::process::Command;

use lemo_io::{Array, Data, Npz, NpzWriter};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn lemo(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_lemo"))
        .args(args)
        .output()
        .expect("run lemo")
}

fn ok(o: &std::process::Output) {
    assert!(
        o.status.success(),
        "lemo failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

fn eval(pred: &Path, gt: &Path, rec: &Path, out: &Path) -> serde_json::Value {
    let model = root().join("fixtures/anny/anny_smplx55_tpose.npz");
    ok(&lemo(&[
        "eval",
        "--pred",
        pred.to_str().unwrap(),
        "--gt",
        gt.to_str().unwrap(),
        "--model",
        model.to_str().unwrap(),
        "--recording",
        rec.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]));
    serde_json::from_str(&std::fs::read_to_string(out).unwrap()).unwrap()
}

#[test]
fn eval_against_a_synthetic_recording() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("synth");
    let motion = root().join("fixtures/motion/cmu_131_01_walk.npz");
    let model = root().join("fixtures/anny/anny_smplx55_tpose.npz");
    ok(&lemo(&[
        "synth",
        "--motion",
        motion.to_str().unwrap(),
        "--model",
        model.to_str().unwrap(),
        "--scene",
        "floor",
        "--out",
        out.to_str().unwrap(),
        "--keypoint-noise",
        "0",
        "--keypoint-dropout",
        "0",
        "--frame-dropout",
        "0",
        "--max-frames",
        "20",
        "--sdf-dim",
        "32",
        "--seed",
        "3",
    ]));
    let name = std::fs::read_dir(out.join("recordings"))
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .file_name();
    let rec = out.join("recordings").join(&name);
    let gt = out.join("ground_truth").join(&name).join("motion.npz");
    // the ground truth projects onto its own noise-free keypoints
    let m = eval(&gt, &gt, &rec, &dir.path().join("m.json"));
    let e = m["joint_error_2d"]["mean_px"]
        .as_f64()
        .unwrap_or_else(|| panic!("no 2DJE in {m}"));
    assert!(e < 1e-3, "2DJE of the ground truth: {e} px ({m})");
    let nc = m["non_collision"]["score"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&nc) && nc > 0.9, "non-collision {nc}");
    // moving the body 10 cm sideways costs pixels; sinking it 30 cm costs non-collision
    let z = Npz::open(&gt).unwrap();
    for (name, axis, shift) in [("side.npz", 0usize, 0.1f64), ("sunk.npz", 2, -0.3)] {
        let mut w = NpzWriter::new();
        for (k, arr) in &z.arrays {
            let mut arr = arr.clone();
            if k == "trans" {
                if let Data::F64(v) = &mut arr.data {
                    v.iter_mut().skip(axis).step_by(3).for_each(|x| *x += shift);
                } else if let Data::F32(v) = &mut arr.data {
                    v.iter_mut()
                        .skip(axis)
                        .step_by(3)
                        .for_each(|x| *x += shift as f32);
                }
            }
            w.add(k, arr);
        }
        w.add("unused_marker", Array::scalar(0.0));
        let p = dir.path().join(name);
        w.write(&p).unwrap();
        let m2 = eval(&p, &gt, &rec, &dir.path().join("m2.json"));
        if axis == 0 {
            assert!(
                m2["joint_error_2d"]["mean_px"].as_f64().unwrap() > 5.0,
                "{m2}"
            );
        } else {
            // the floor is a slab: the sunk feet and shins are inside it in every frame
            assert!(
                m2["non_collision"]["score"].as_f64().unwrap() < nc - 0.01,
                "{m2}"
            );
            assert_eq!(
                m2["non_collision"]["penetrating_frame_ratio"]
                    .as_f64()
                    .unwrap(),
                1.0,
                "{m2}"
            );
        }
    }
    // a recording of another length is refused
    let short = dir.path().join("short.npz");
    let mut w = NpzWriter::new();
    for (k, arr) in &z.arrays {
        let arr = if arr.shape.first() == Some(&20) && arr.shape.len() == 2 {
            let per = arr.shape[1];
            let v = arr.to_f64().unwrap()[..10 * per].to_vec();
            Array::f64(&[10, per], v)
        } else {
            arr.clone()
        };
        w.add(k, arr);
    }
    w.write(&short).unwrap();
    let o = lemo(&[
        "eval",
        "--pred",
        short.to_str().unwrap(),
        "--gt",
        short.to_str().unwrap(),
        "--model",
        model.to_str().unwrap(),
        "--recording",
        rec.to_str().unwrap(),
        "--out",
        dir.path().join("x.json").to_str().unwrap(),
    ]);
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && e.contains("20 frames") && e.contains("short.npz"),
        "{e}"
    );
}
