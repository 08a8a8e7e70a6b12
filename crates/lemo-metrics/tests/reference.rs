#![allow(clippy::unwrap_used)]
//! Every metric against the independent numpy reference (tests/reference/metrics_ref.py) on random
//! data: equal within 1e-6 relative (or 1e-12 absolute for values near zero).
// Scenario tests and benchmark drivers read top to bottom; their length is not split up.
#![allow(clippy::too_many_lines)]

use std::path::Path;
use std::process::Command;

use lemo_io::Npz;
use lemo_metrics::*;

const REL: f64 = 1e-6;

fn cases() -> (tempfile::TempDir, Npz) {
    let py = lemo_testkit::python().expect("the project's Python (with numpy)");
    let dir = tempfile::tempdir().expect("tempdir");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/reference/metrics_ref.py");
    let st = Command::new(&py)
        .arg(&script)
        .arg(dir.path())
        .status()
        .expect("run the numpy reference");
    assert!(st.success(), "numpy reference failed: {st}");
    let npz = Npz::open(dir.path().join("cases.npz")).expect("read cases.npz");
    (dir, npz)
}

fn get(npz: &Npz, key: &str) -> (Vec<usize>, Vec<f64>) {
    let a = npz.get(key).expect(key);
    (a.shape.clone(), a.to_f64().expect(key))
}

fn val(npz: &Npz, key: &str) -> Vec<f64> {
    get(npz, key).1
}

fn close(name: &str, got: f64, want: f64) {
    let tol = REL * want.abs().max(1e-6);
    assert!(
        (got - want).abs() <= tol,
        "{name}: rust {got} vs numpy {want} (diff {:e})",
        (got - want).abs()
    );
}

fn close_all(name: &str, got: &[f64], want: &[f64]) {
    assert_eq!(got.len(), want.len(), "{name}: length");
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        close(&format!("{name}[{i}]"), *g, *w);
    }
}

#[test]
fn python_all_metrics_match_numpy() {
    let (_dir, npz) = cases();

    // PSKL and the spectra.
    let (sa, a) = get(&npz, "pskl_a");
    let (sb, b) = get(&npz, "pskl_b");
    let a = Sequences::new("a", &a, &sa).unwrap();
    let b = Sequences::new("b", &b, &sb).unwrap();
    let cfg = PsklConfig {
        fps: 30.0,
        ..Default::default()
    };
    let r = pskl(&a, &b, &cfg).unwrap();
    close("pskl_ab", r.pskl_ab, val(&npz, "pskl_ab")[0]);
    close("pskl_ba", r.pskl_ba, val(&npz, "pskl_ba")[0]);
    // numpy stores [E, F]; ours is [F, E].
    let transpose = |ps: &PowerSpectrum| -> Vec<f64> {
        let mut v = Vec::new();
        for e in 0..ps.bins() {
            for f in 0..ps.features() {
                v.push(ps.feature(f)[e]);
            }
        }
        v
    };
    let psa = mean_power_spectrum(&a, &cfg).unwrap();
    close_all("ps_a", &transpose(&psa), &val(&npz, "pskl_ps_a"));
    let psb = mean_power_spectrum(&b, &cfg)
        .unwrap()
        .normalised(cfg.eps)
        .unwrap();
    close_all("ps_b_norm", &transpose(&psb), &val(&npz, "pskl_ps_b_norm"));
    // Odd feature count, a [T, M, 3] input, another fps, two threads.
    let (sc, c) = get(&npz, "pskl_c");
    let (sd, d) = get(&npz, "pskl_d");
    let c = Sequences::new("c", &c, &sc).unwrap();
    let d = Sequences::new("d", &d, &sd).unwrap();
    let r = pskl(
        &c,
        &d,
        &PsklConfig {
            fps: 25.0,
            threads: 2,
            ..Default::default()
        },
    )
    .unwrap();
    close_all("pskl_cd", &[r.pskl_ab, r.pskl_ba], &val(&npz, "pskl_cd"));

    // Non-collision.
    let (ss, sdf) = get(&npz, "nc_sdf");
    let nc = non_collision("sdf", &sdf, ss[0], ss[1]).unwrap();
    close("nc_score", nc.score, val(&npz, "nc_score")[0]);
    close(
        "nc_pen_ratio",
        nc.penetrating_frame_ratio,
        val(&npz, "nc_pen_ratio")[0],
    );
    close_all("nc_per_frame", &nc.per_frame, &val(&npz, "nc_per_frame"));

    // 2DJE via the SMPL-X -> BODY_25 selection.
    let (s2, j2) = get(&npz, "j2d_smplx");
    let smplx = Track::new("smplx 2d", &j2, &s2, 2).unwrap();
    let (bs, body) = select_points(&smplx, &SMPLX_TO_OPENPOSE_BODY25).unwrap();
    let proj = Track::new("projected", &body, &bs, 2).unwrap();
    let (sk, kp) = get(&npz, "j2d_kp");
    let kp = Track::new("keypoints", &kp, &sk, 2).unwrap();
    let conf = val(&npz, "j2d_conf");
    let cfg2 = JointError2dConfig {
        confidence_threshold: val(&npz, "j2d_thr")[0],
        ..Default::default()
    };
    let e2 = joint_error_2d(&proj, &kp, &conf, &cfg2).unwrap();
    close("j2d_mean", e2.mean_px.unwrap(), val(&npz, "j2d_mean")[0]);
    assert_eq!(e2.valid as f64, val(&npz, "j2d_valid")[0]);
    for (j, (got, want)) in e2
        .per_joint_px
        .iter()
        .zip(val(&npz, "j2d_per_joint"))
        .enumerate()
    {
        match got {
            Some(g) => close(&format!("j2d_per_joint[{j}]"), *g, want),
            None => assert!(want.is_nan(), "joint {j}: rust has no value, numpy {want}"),
        }
    }

    // 3D errors.
    let (sg, gt) = get(&npz, "p3_gt");
    let (sp, pred) = get(&npz, "p3_pred");
    let gt = Track::new("gt", &gt, &sg, 3).unwrap();
    let pred = Track::new("pred", &pred, &sp, 3).unwrap();
    let m = mpjpe(&pred, &gt).unwrap();
    close("mpjpe", m.mean_m, val(&npz, "mpjpe")[0]);
    close_all(
        "mpjpe_per_point",
        &m.per_point_m,
        &val(&npz, "mpjpe_per_point"),
    );
    close_all(
        "mpjpe_per_frame",
        &m.per_frame_m,
        &val(&npz, "mpjpe_per_frame"),
    );
    let pa = pa_mpjpe(&pred, &gt).unwrap();
    close("pa_mpjpe", pa.mean_m, val(&npz, "pa_mpjpe")[0]);
    close_all("pa_per_point", &pa.per_point_m, &val(&npz, "pa_per_point"));
    assert!(
        pa.per_frame_m[3] < 1e-9,
        "a similarity copy aligns exactly: {}",
        pa.per_frame_m[3]
    );
    let mask: Vec<bool> = val(&npz, "split_mask").iter().map(|&v| v != 0.0).collect();
    let s = split_position_error(&pred, &gt, &mask, "mask").unwrap();
    let want = val(&npz, "split");
    close_all(
        "split",
        &[s.all_m, s.visible_m.unwrap(), s.occluded_m.unwrap()],
        &want[..3],
    );
    assert_eq!(
        [s.visible_count as f64, s.occluded_count as f64],
        [want[3], want[4]]
    );
    let mask_j: Vec<bool> = val(&npz, "split_mask_j")
        .iter()
        .map(|&v| v != 0.0)
        .collect();
    let s = split_position_error(&pred, &gt, &mask_j, "mask_j").unwrap();
    close_all(
        "split_j",
        &[s.visible_m.unwrap(), s.occluded_m.unwrap()],
        &val(&npz, "split_j"),
    );

    // Dynamics.
    let acc = mean_acceleration(&pred, 30.0).unwrap();
    close("acc_mean", acc.mean, val(&npz, "acc_mean")[0]);
    close_all("acc_per_frame", &acc.per_frame, &val(&npz, "acc_per_frame"));
    let ae = acceleration_error(&pred, &gt, 30.0).unwrap();
    close("acc_err", ae.mean, val(&npz, "acc_err")[0]);
    close_all(
        "acc_err_per_frame",
        &ae.per_frame,
        &val(&npz, "acc_err_per_frame"),
    );
    close(
        "jitter",
        jitter(&pred, 30.0).unwrap().mean,
        val(&npz, "jitter")[0],
    );

    // Skating, z up and y up with a raised floor and a 0.15 m ankle threshold.
    let (sj, joints) = get(&npz, "sk_joints");
    let joints = Track::new("joints", &joints, &sj, 3).unwrap();
    let sk = foot_skating(&joints, &SkatingConfig::default()).unwrap();
    close_all(
        "sk_z",
        &[sk.ratio, sk.left_ratio, sk.right_ratio, sk.both_ratio],
        &val(&npz, "sk_z"),
    );
    assert!(
        sk.ratio > 0.0 && sk.ratio < 1.0,
        "the case must exercise both outcomes: {}",
        sk.ratio
    );
    let rohm = foot_skating(&joints, &SkatingConfig::rohm()).unwrap();
    close_all("sk_rohm", &[rohm.ratio], &val(&npz, "sk_rohm"));
    let (sy, jy) = get(&npz, "sk_joints_y");
    let jy = Track::new("joints_y", &jy, &sy, 3).unwrap();
    let cfg_y = SkatingConfig {
        up: UpAxis::Y,
        floor_height_m: 0.05,
        ankle_height_m: 0.15,
        ..Default::default()
    };
    let sk = foot_skating(&jy, &cfg_y).unwrap();
    close_all(
        "sk_y",
        &[sk.ratio, sk.left_ratio, sk.right_ratio, sk.both_ratio],
        &val(&npz, "sk_y"),
    );

    // Ground penetration.
    let g = ground_penetration(&joints, UpAxis::Z, 0.0, val(&npz, "gp_tol")[0]).unwrap();
    close_all(
        "gp",
        &[
            g.frequency,
            g.mean_depth_m,
            g.mean_depth_all_frames_m,
            g.max_depth_m,
        ],
        &val(&npz, "gp"),
    );
    assert!(g.frequency > 0.0, "the case must have penetrating frames");

    // Contact scores and labels.
    let cp: Vec<bool> = val(&npz, "ct_pred").iter().map(|&v| v != 0.0).collect();
    let cg: Vec<bool> = val(&npz, "ct_gt").iter().map(|&v| v != 0.0).collect();
    let c = contact_scores(&cp, &cg).unwrap();
    close_all(
        "ct",
        &[
            c.precision.unwrap(),
            c.recall.unwrap(),
            c.f1.unwrap(),
            c.accuracy,
        ],
        &val(&npz, "ct"),
    );
    let labels =
        contact_labels_from_motion(&joints, &[7, 10, 8, 11], 30.0, UpAxis::Z, 0.0, 0.1, 0.2)
            .unwrap();
    let want: Vec<bool> = val(&npz, "cl").iter().map(|&v| v != 0.0).collect();
    assert_eq!(labels, want, "contact labels");
}
