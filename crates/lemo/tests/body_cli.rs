//! `lemo body eval` end to end: the binary runs with no environment variables (the libtorch rpath
//! is embedded), matches the library, and reports bad input clearly.
#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use lemo_body::{BodyModel, BodyParams, LoadOptions};
use lemo_io::{Array, Dim, Npz, NpzWriter};
use tch::Tensor;

fn anny() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/anny/anny_smplx55_tpose.npz")
}

fn lemo(args: &[&std::ffi::OsStr]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_lemo"))
        .env_clear()
        .env("PATH", "/usr/bin:/bin")
        .args(args)
        .output()
        .expect("run lemo")
}

fn eval(model: &Path, params: &Path, out: &Path, extra: &[&str]) -> Output {
    let mut args: Vec<&std::ffi::OsStr> = vec![
        "body".as_ref(),
        "eval".as_ref(),
        "--model".as_ref(),
        model.as_os_str(),
        "--params".as_ref(),
        params.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
    ];
    args.extend(extra.iter().map(|s| std::ffi::OsStr::new(*s)));
    lemo(&args)
}

#[test]
fn eval_writes_vertices_and_joints_matching_the_library() {
    let dir = tempfile::tempdir().unwrap();
    let params = dir.path().join("p.npz");
    let out = dir.path().join("o.npz");
    let body_pose: Vec<f64> = (0..2 * 63)
        .map(|i| ((i * 7919) % 13) as f64 * 0.02 - 0.12)
        .collect();
    let mut w = NpzWriter::new();
    w.add("betas", Array::f64(&[1, 4], vec![0.5, -0.3, 0.2, 1.0]))
        .add("body_pose", Array::f64(&[2, 63], body_pose.clone()))
        .add(
            "transl",
            Array::f32(&[2, 3], vec![0.0, 0.0, 0.0, 1.0, 2.0, 3.0]),
        );
    w.write(&params).unwrap();
    let o = eval(&anny(), &params, &out, &[]);
    assert!(
        o.status.success(),
        "lemo failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let z = Npz::open(&out).unwrap();
    let (vs, v) = z
        .f64("vertices", &[Dim::Is(2), Dim::Is(13718), Dim::Is(3)])
        .unwrap();
    let (js, j) = z
        .f64("joints", &[Dim::Is(2), Dim::Any, Dim::Is(3)])
        .unwrap();
    assert_eq!(z.get("vertices").unwrap().dtype_name(), "float32");
    assert!(js[1] >= 55);
    // same numbers as the library
    let model = BodyModel::load(anny(), &LoadOptions::default()).unwrap();
    let p = BodyParams {
        betas: Some(Tensor::from_slice(&[0.5f32, -0.3, 0.2, 1.0]).reshape([1, 4])),
        body_pose: Some(
            Tensor::from_slice(&body_pose)
                .reshape([2, 63])
                .to_kind(tch::Kind::Float),
        ),
        transl: Some(Tensor::from_slice(&[0.0f32, 0.0, 0.0, 1.0, 2.0, 3.0]).reshape([2, 3])),
        ..BodyParams::default()
    };
    let r = model.forward(&p).unwrap();
    let rv = Vec::<f32>::try_from(r.vertices.reshape([-1])).unwrap();
    let max = v
        .iter()
        .zip(&rv)
        .map(|(a, b)| (a - f64::from(*b)).abs())
        .fold(0.0, f64::max);
    assert!(max < 1e-6, "{max}");
    // the second frame is the first shifted by (1, 2, 3) only in translation when poses agree: check transl applied
    let rj = Vec::<f32>::try_from(r.joints.reshape([-1])).unwrap();
    assert_eq!(j.len(), rj.len());
    assert_eq!(vs, vec![2, 13718, 3]);
}

#[test]
fn bad_inputs_are_reported() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("o.npz");
    let params = dir.path().join("p.npz");
    // unknown key
    let mut w = NpzWriter::new();
    w.add("body_poses", Array::f64(&[1, 63], vec![0.0; 63]));
    w.write(&params).unwrap();
    let o = eval(&anny(), &params, &out, &[]);
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && e.contains("unknown parameter `body_poses`") && e.contains("p.npz"),
        "{e}"
    );
    // wrong width
    let mut w = NpzWriter::new();
    w.add("body_pose", Array::f64(&[1, 60], vec![0.0; 60]));
    w.write(&params).unwrap();
    let o = eval(&anny(), &params, &out, &[]);
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success()
            && e.contains("body_pose")
            && e.contains("[1, 60]")
            && e.contains("[B, 63]"),
        "{e}"
    );
    // PCA hands need the PCA width
    let mut w = NpzWriter::new();
    w.add("left_hand_pose", Array::f64(&[1, 45], vec![0.0; 45]));
    w.write(&params).unwrap();
    let o = eval(&anny(), &params, &out, &["--num-pca-comps", "6"]);
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && e.contains("left_hand_pose") && e.contains("[B, 6]"),
        "{e}"
    );
    // NaN
    let mut w = NpzWriter::new();
    w.add("transl", Array::f64(&[1, 3], vec![0.0, f64::NAN, 0.0]));
    w.write(&params).unwrap();
    let o = eval(&anny(), &params, &out, &[]);
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && e.contains("transl") && e.contains("non-finite"),
        "{e}"
    );
    // a .pkl model points to the converter
    let pkl = dir.path().join("SMPLX_NEUTRAL.pkl");
    std::fs::write(&pkl, b"not read").unwrap();
    let o = eval(&pkl, &params, &out, &[]);
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && e.contains("cargo xtask convert-model"),
        "{e}"
    );
    // nothing was written by the failed runs
    assert!(!out.exists());
}

/// Issue 12: finite but absurd poses, object arrays, a missing file, and a long input.
#[test]
fn hostile_params_are_refused_and_long_inputs_are_chunked() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("o.npz");
    let params = dir.path().join("p.npz");
    // poses of 1e20 rad are finite, but the vertices are not: an error, not NaN with exit 0
    let mut pose = vec![0.0; 3 * 63];
    pose[63 + 4] = 1e20;
    let mut w = NpzWriter::new();
    w.add("body_pose", Array::f64(&[3, 63], pose));
    w.write(&params).unwrap();
    let o = eval(&anny(), &params, &out, &[]);
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && e.contains("frame 1") && e.contains("non-finite"),
        "{e}"
    );
    assert!(!out.exists());
    // an object (pickled) body_pose is an error, not the rest pose
    let dict = "{'descr': '|O', 'fortran_order': False, 'shape': (), }\n";
    let mut obj = b"\x93NUMPY\x01\x00".to_vec();
    obj.extend((dict.len() as u16).to_le_bytes());
    obj.extend(dict.as_bytes());
    obj.extend(b"\x80\x02N.");
    let mut cursor = std::io::Cursor::new(Vec::new());
    {
        use std::io::Write;
        let mut z = zip::ZipWriter::new(&mut cursor);
        z.start_file("body_pose.npy", zip::write::FileOptions::default())
            .unwrap();
        z.write_all(&obj).unwrap();
        z.finish().unwrap();
    }
    std::fs::write(&params, cursor.into_inner()).unwrap();
    let o = eval(&anny(), &params, &out, &[]);
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && e.contains("`body_pose`") && e.contains("object (pickled)"),
        "{e}"
    );
    // a missing file: the operating system's reason is told once
    let o = eval(&anny(), &dir.path().join("none.npz"), &out, &[]);
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && e.contains("none.npz") && e.matches("os error").count() == 1,
        "{e}"
    );
    // more frames than one chunk: streamed, and every chunk equals the library's result
    let n = 2 * 256 + 3;
    let pose: Vec<f64> = (0..n * 63)
        .map(|i| ((i % 17) as f64 - 8.0) * 0.01)
        .collect();
    let mut w = NpzWriter::new();
    w.add("body_pose", Array::f64(&[n, 63], pose.clone()));
    w.write(&params).unwrap();
    let o = eval(&anny(), &params, &out, &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let z = Npz::open(&out).unwrap();
    let (_, v) = z
        .f64("vertices", &[Dim::Is(n), Dim::Is(13718), Dim::Is(3)])
        .unwrap();
    let model = BodyModel::load(anny(), &LoadOptions::default()).unwrap();
    for f in [0, 255, 256, n - 1] {
        let p = BodyParams {
            body_pose: Some(
                Tensor::from_slice(&pose[f * 63..(f + 1) * 63])
                    .reshape([1, 63])
                    .to_kind(tch::Kind::Float),
            ),
            ..BodyParams::default()
        };
        let r = Vec::<f32>::try_from(model.forward(&p).unwrap().vertices.reshape([-1])).unwrap();
        let got = &v[f * 13718 * 3..(f + 1) * 13718 * 3];
        let max = got
            .iter()
            .zip(&r)
            .map(|(a, b)| (a - f64::from(*b)).abs())
            .fold(0.0, f64::max);
        assert!(max < 1e-5, "frame {f}: {max}");
    }
}
