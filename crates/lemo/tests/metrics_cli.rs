#![allow(clippy::unwrap_used)]
//! `lemo metrics pskl` and `lemo eval` end to end on small files: the printed/written numbers equal
//! the library's, AMASS SMPL-X parameters go through the body model, and bad input is reported.
// Scenario tests and benchmark drivers read top to bottom; their length is not split up.
#![allow(clippy::too_many_lines)]

use std::ffi::OsStr;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use lemo_io::{Array, NpzWriter};
use lemo_metrics as m;

fn lemo<S: AsRef<OsStr>>(args: &[S]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_lemo"))
        .env_clear()
        .env("PATH", "/usr/bin:/bin")
        .args(args)
        .output()
        .expect("run lemo")
}

fn fixture(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../fixtures")
        .join(rel)
}

fn wave(n: usize, t: usize, k: usize, seed: f64) -> Vec<f64> {
    let mut v = Vec::with_capacity(n * t * k * 3);
    for a in 0..n {
        for b in 0..t {
            for c in 0..k {
                for d in 0..3 {
                    let x =
                        (b as f64 * (0.11 + 0.03 * c as f64) + seed * (a + d) as f64).sin() * 0.2;
                    let jig = (((a * 7 + b * 13 + c * 17 + d * 19) as f64 * seed).sin()
                        * 43758.5453)
                        .fract()
                        * 0.004;
                    v.push(x + jig + if d == 2 { 0.9 } else { 0.0 });
                }
            }
        }
    }
    v
}

fn write(path: &Path, arrays: Vec<(&str, Array)>) {
    let mut w = NpzWriter::new();
    for (k, a) in arrays {
        w.add(k, a);
    }
    w.write(path).unwrap();
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn pskl_prints_both_directions_like_the_library() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a.npz"), dir.path().join("b.npz"));
    let da = wave(3, 40, 5, 0.7);
    let db = wave(2, 40, 5, 1.9);
    write(
        &a,
        vec![("positions", Array::f64(&[3, 40, 5, 3], da.clone()))],
    );
    // B as float32, a single [T, M, 3] sequence is also accepted, but here [N, T, M, 3].
    write(
        &b,
        vec![(
            "positions",
            Array::f32(&[2, 40, 5, 3], db.iter().map(|&x| x as f32).collect()),
        )],
    );
    let o = lemo(&[
        OsStr::new("metrics"),
        "pskl".as_ref(),
        "--a".as_ref(),
        a.as_os_str(),
        "--b".as_ref(),
        b.as_os_str(),
        "--fps".as_ref(),
        "25".as_ref(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let db32: Vec<f64> = db.iter().map(|&x| f64::from(x as f32)).collect();
    let want = m::pskl(
        &m::Sequences::new("a", &da, &[3, 40, 5, 3]).unwrap(),
        &m::Sequences::new("b", &db32, &[2, 40, 5, 3]).unwrap(),
        &m::PsklConfig {
            fps: 25.0,
            ..Default::default()
        },
    )
    .unwrap();
    assert!(
        (v["pskl_ab"].as_f64().unwrap() - want.pskl_ab).abs() < 1e-12 * want.pskl_ab.abs().max(1.0)
    );
    assert!(
        (v["pskl_ba"].as_f64().unwrap() - want.pskl_ba).abs() < 1e-12 * want.pskl_ba.abs().max(1.0)
    );
    assert!(want.pskl_ab > 0.0);

    // Identical datasets: 0 both ways; the spectrum plot is written.
    let plot = dir.path().join("ps.png");
    let o = lemo(&[
        OsStr::new("metrics"),
        "pskl".as_ref(),
        "--a".as_ref(),
        a.as_os_str(),
        "--b".as_ref(),
        a.as_os_str(),
        "--plot".as_ref(),
        plot.as_os_str(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(
        (v["pskl_ab"].as_f64(), v["pskl_ba"].as_f64()),
        (Some(0.0), Some(0.0))
    );
    assert!(std::fs::metadata(&plot).unwrap().len() > 1000);

    // Bad input: NaN, wrong shape, missing key, too few frames — each names the file.
    let mut bad = da.clone();
    bad[5] = f64::NAN;
    let nan = dir.path().join("nan.npz");
    write(&nan, vec![("positions", Array::f64(&[3, 40, 5, 3], bad))]);
    let shape = dir.path().join("shape.npz");
    write(
        &shape,
        vec![("positions", Array::f64(&[3, 40, 15], da.clone()))],
    );
    let key = dir.path().join("key.npz");
    write(
        &key,
        vec![("joints", Array::f64(&[3, 40, 5, 3], da.clone()))],
    );
    let short = dir.path().join("short.npz");
    write(
        &short,
        vec![("positions", Array::f64(&[2, 5, 3], da[..30].to_vec()))],
    );
    for (file, needle) in [
        (&nan, "nan.npz"),
        (&shape, "shape.npz"),
        (&key, "positions"),
        (&short, "short.npz"),
    ] {
        let o = lemo(&[
            OsStr::new("metrics"),
            "pskl".as_ref(),
            "--a".as_ref(),
            file.as_os_str(),
            "--b".as_ref(),
            file.as_os_str(),
        ]);
        assert!(!o.status.success(), "{} should fail", file.display());
        let e = stderr(&o);
        assert!(
            e.contains(needle) && !e.contains("panicked"),
            "{}: {e}",
            file.display()
        );
    }
    let o = lemo(&[
        OsStr::new("metrics"),
        "pskl".as_ref(),
        "--a".as_ref(),
        a.as_os_str(),
        "--b".as_ref(),
        b.as_os_str(),
        "--fps".as_ref(),
        "0".as_ref(),
    ]);
    assert!(
        !o.status.success() && stderr(&o).contains("fps"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn eval_joint_files_match_the_library() {
    let dir = tempfile::tempdir().unwrap();
    let (t, j, k) = (30, 24, 6);
    let gt = wave(1, t, j, 0.3);
    let pred: Vec<f64> = gt
        .iter()
        .enumerate()
        .map(|(i, x)| x + ((i as f64 * 0.37).sin()) * 0.01)
        .collect();
    let gm = wave(1, t, k, 0.5);
    let pm: Vec<f64> = gm.iter().map(|x| x + 0.02).collect();
    let (p, g) = (dir.path().join("pred.npz"), dir.path().join("gt.npz"));
    let contact_p: Vec<i64> = (0..t * 2).map(|i| (i % 3 == 0) as i64).collect();
    let contact_g: Vec<i64> = (0..t * 2).map(|i| (i % 2 == 0) as i64).collect();
    // 2DJE inputs: projected joints 3 px right of the keypoints; keypoint 0 never detected.
    let kp: Vec<f64> = (0..t * 25)
        .flat_map(|i| [100.0 + i as f64, 50.0, if i % 25 == 0 { 0.0 } else { 0.9 }])
        .collect();
    let j2d: Vec<f64> = (0..t * 25).flat_map(|i| [103.0 + i as f64, 50.0]).collect();
    // SDF: 10 vertices, one inside in every other frame.
    let sdf: Vec<f64> = (0..t * 10)
        .map(|i| if i % 20 == 0 { -0.01 } else { 0.05 })
        .collect();
    write(
        &p,
        vec![
            ("joints", Array::f64(&[t, j, 3], pred.clone())),
            ("markers", Array::f64(&[t, k, 3], pm)),
            ("contact", Array::i64(&[t, 2], contact_p)),
            ("joints_2d", Array::f64(&[t, 25, 2], j2d)),
            ("sdf", Array::f64(&[t, 10], sdf)),
        ],
    );
    write(
        &g,
        vec![
            ("joints", Array::f64(&[t, j, 3], gt.clone())),
            ("markers", Array::f64(&[t, k, 3], gm)),
            ("contact", Array::i64(&[t, 2], contact_g)),
            ("keypoints", Array::f64(&[t, 25, 3], kp)),
        ],
    );
    let mask = dir.path().join("mask.npy");
    lemo_io::write_npy(
        &mask,
        &Array::bool(&[k], vec![true, true, false, true, false, true]),
    )
    .unwrap();
    let out = dir.path().join("metrics.json");
    let report = dir.path().join("report");
    let o = lemo(&[
        OsStr::new("eval"),
        "--pred".as_ref(),
        p.as_os_str(),
        "--gt".as_ref(),
        g.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
        "--marker-mask".as_ref(),
        mask.as_os_str(),
        "--report".as_ref(),
        report.as_os_str(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    // The first 22 joints are evaluated.
    let cut = |d: &[f64]| -> Vec<f64> {
        (0..t)
            .flat_map(|f| d[f * j * 3..(f * j + 22) * 3].to_vec())
            .collect()
    };
    let (pc, gc) = (cut(&pred), cut(&gt));
    let pt = m::Track::new("p", &pc, &[t, 22, 3], 3).unwrap();
    let gt_t = m::Track::new("g", &gc, &[t, 22, 3], 3).unwrap();
    let close = |key: &serde_json::Value, want: f64| {
        let got = key.as_f64().unwrap();
        assert!(
            (got - want).abs() <= 1e-12 * want.abs().max(1e-9),
            "{got} vs {want}"
        );
    };
    // one schema (lemo_eval::Metrics): positions in mm
    close(
        &v["joints"]["mpjpe_mm"],
        m::mpjpe(&pt, &gt_t).unwrap().mean_m * 1e3,
    );
    close(
        &v["joints"]["pa_mpjpe_mm"],
        m::pa_mpjpe(&pt, &gt_t).unwrap().mean_m * 1e3,
    );
    close(
        &v["joints"]["accel_error_mps2"],
        m::acceleration_error(&pt, &gt_t, 30.0).unwrap().mean,
    );
    close(&v["markers"]["mpjpe_mm"], 0.02 * 3f64.sqrt() * 1e3);
    assert_eq!(
        v["markers"]["split"]["occluded_count"].as_u64(),
        Some(2 * t as u64)
    );
    assert!(v["skating"]["pred"]["ratio"].is_number() && v["skating"]["gt"]["ratio"].is_number());
    assert!(v["contact"]["precision"].is_number());
    close(&v["joint_error_2d"]["mean_px"], 3.0);
    // 25 keypoints less the undetected one and the three ignored ones (1, 9, 12), every frame.
    assert_eq!(v["joint_error_2d"]["valid"].as_u64(), Some(21 * t as u64));
    close(&v["non_collision"]["score"], (1.0 + 0.9) / 2.0);
    for f in [
        "metrics.md",
        "per_joint_error.png",
        "acceleration.png",
        "power_spectra_joints.png",
        "power_spectra_markers.png",
    ] {
        assert!(report.join(f).exists(), "report file {f}");
    }

    // Mismatched frame counts are refused with both names.
    let short = dir.path().join("short.npz");
    write(
        &short,
        vec![(
            "joints",
            Array::f64(&[t - 1, j, 3], pred[..(t - 1) * j * 3].to_vec()),
        )],
    );
    let o = lemo(&[
        OsStr::new("eval"),
        "--pred".as_ref(),
        short.as_os_str(),
        "--gt".as_ref(),
        g.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
    ]);
    assert!(
        !o.status.success() && stderr(&o).contains("short.npz"),
        "{}",
        stderr(&o)
    );
    // AMASS parameters without --model.
    let amass = dir.path().join("amass.npz");
    write(
        &amass,
        vec![
            ("poses", Array::f64(&[t, 165], vec![0.0; t * 165])),
            ("trans", Array::f64(&[t, 3], vec![0.0; t * 3])),
        ],
    );
    let o = lemo(&[
        OsStr::new("eval"),
        "--pred".as_ref(),
        amass.as_os_str(),
        "--gt".as_ref(),
        g.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
    ]);
    assert!(
        !o.status.success() && stderr(&o).contains("--model"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn eval_amass_parameters_through_the_body_model() {
    let dir = tempfile::tempdir().unwrap();
    let t = 8;
    let poses: Vec<f64> = (0..t * 165)
        .map(|i| ((i * 7919) % 17) as f64 * 0.01 - 0.08)
        .collect();
    let trans: Vec<f64> = (0..t * 3)
        .map(|i| (i / 3) as f64 * 0.05 * ((i % 3 == 0) as i64 as f64))
        .collect();
    let g = dir.path().join("gt_amass.npz");
    write(
        &g,
        vec![
            ("poses", Array::f64(&[t, 165], poses.clone())),
            ("trans", Array::f64(&[t, 3], trans.clone())),
            ("betas", Array::f64(&[16], vec![0.1; 16])),
            ("mocap_frame_rate", Array::scalar(30.0)),
        ],
    );
    let mut shifted = trans.clone();
    shifted.iter_mut().step_by(3).for_each(|x| *x += 0.1);
    let p = dir.path().join("pred_amass.npz");
    write(
        &p,
        vec![
            ("poses", Array::f64(&[t, 165], poses)),
            ("trans", Array::f64(&[t, 3], shifted)),
            ("betas", Array::f64(&[16], vec![0.1; 16])),
        ],
    );
    let out = dir.path().join("m.json");
    let model = fixture("anny/anny_smplx55_tpose.npz");
    let markers = fixture("anny/SSM2.json");
    let o = lemo(&[
        OsStr::new("eval"),
        "--pred".as_ref(),
        p.as_os_str(),
        "--gt".as_ref(),
        g.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
        "--model".as_ref(),
        model.as_os_str(),
        "--markers".as_ref(),
        markers.as_os_str(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    // The same poses shifted by 0.1 m: every joint and marker is 0.1 m off; PA-MPJPE and the
    // acceleration error are ~0 (float32 model).
    let e = v["joints"]["mpjpe_mm"].as_f64().unwrap();
    assert!((e - 100.0).abs() < 1e-2, "{e}");
    assert!(v["joints"]["pa_mpjpe_mm"].as_f64().unwrap() < 1e-2);
    assert!(v["joints"]["accel_error_mps2"].as_f64().unwrap() < 1e-2);
    assert_eq!(v["markers"]["count"].as_u64(), Some(67));
    assert!((v["markers"]["mpjpe_mm"].as_f64().unwrap() - 100.0).abs() < 1e-2);
    assert_eq!(v["fps"].as_f64(), Some(30.0));
}

/// Issue 12: `--skating rohm` counts the steps where both feet skate (ankle below 0.15 m), the
/// default any-foot definition those where one does; inputs far outside metres give a named
/// error, not `null` metrics with exit 0.
#[test]
fn eval_skating_definitions_and_absurd_inputs() {
    let dir = tempfile::tempdir().unwrap();
    let (p, g, out) = (
        dir.path().join("p.npz"),
        dir.path().join("g.npz"),
        dir.path().join("m.json"),
    );
    // the left foot (7, 10) slides at 1 m/s on the floor, the right one stands
    let (t, j) = (12, 22);
    let mut joints = Vec::new();
    for f in 0..t {
        for k in 0..j {
            let x = if k == 7 || k == 10 {
                f as f64 / 30.0
            } else {
                0.0
            };
            let z = if [7, 8, 10, 11].contains(&k) {
                0.02
            } else {
                0.9
            };
            joints.extend([x, 0.1 * k as f64, z]);
        }
    }
    write(&p, vec![("joints", Array::f64(&[t, j, 3], joints.clone()))]);
    write(&g, vec![("joints", Array::f64(&[t, j, 3], joints.clone()))]);
    let eval = |extra: &[&str]| {
        let mut args: Vec<&OsStr> = vec![
            "eval".as_ref(),
            "--pred".as_ref(),
            p.as_os_str(),
            "--gt".as_ref(),
            g.as_os_str(),
            "--out".as_ref(),
            out.as_os_str(),
        ];
        args.extend(extra.iter().map(OsStr::new));
        lemo(&args)
    };
    let o = eval(&[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&out).unwrap()).unwrap();
    assert_eq!(v["skating"]["pred"]["definition"], "any-foot");
    assert_eq!(v["skating"]["pred"]["ratio"].as_f64(), Some(1.0));
    let o = eval(&["--skating", "rohm"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&out).unwrap()).unwrap();
    assert_eq!(v["skating"]["pred"]["definition"], "rohm");
    assert_eq!(v["skating"]["pred"]["ratio"].as_f64(), Some(0.0));
    assert_eq!(v["skating"]["pred"]["ankle_height_m"].as_f64(), Some(0.15));
    let o = eval(&["--skating", "rohm", "--skating-ankle-m", "0.01"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&out).unwrap()).unwrap();
    assert_eq!(v["skating"]["pred"]["left_ratio"].as_f64(), Some(0.0));
    // every coordinate times 1e300: finite inputs, overflowing metrics
    let huge: Vec<f64> = joints.iter().map(|x| x * 1e300).collect();
    write(&p, vec![("joints", Array::f64(&[t, j, 3], huge))]);
    std::fs::remove_file(&out).unwrap();
    let o = eval(&[]);
    let e = stderr(&o);
    assert!(
        !o.status.success() && e.contains("is not finite") && e.contains("p.npz"),
        "{e}"
    );
    assert!(!out.exists());
}
