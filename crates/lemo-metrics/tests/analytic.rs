#![allow(clippy::unwrap_used)]
//! Analytic checks (known answers) and bad-input errors.
// Scenario tests and benchmark drivers read top to bottom; their length is not split up.
#![allow(clippy::too_many_lines)]

use std::f64::consts::PI;

use lemo_metrics::*;

fn seq_data(
    n: usize,
    t: usize,
    m: usize,
    f: impl Fn(usize, usize, usize, usize) -> f64,
) -> Vec<f64> {
    let mut v = Vec::with_capacity(n * t * m * 3);
    for a in 0..n {
        for b in 0..t {
            for c in 0..m {
                for d in 0..3 {
                    v.push(f(a, b, c, d));
                }
            }
        }
    }
    v
}

fn pseudo_random(i: usize) -> f64 {
    // A fixed, deterministic scramble in [-1, 1).
    let x = (i as u64)
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    ((x >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
}

#[test]
fn identical_datasets_have_zero_pskl() {
    let one = seq_data(1, 30, 4, |_, t, m, c| pseudo_random(t * 31 + m * 7 + c));
    let two: Vec<f64> = one.iter().chain(one.iter()).copied().collect();
    let a = Sequences::new("a", &one, &[1, 30, 4, 3]).unwrap();
    let b = Sequences::new("b", &two, &[2, 30, 4, 3]).unwrap();
    let r = pskl(&a, &b, &PsklConfig::default()).unwrap();
    assert!(r.pskl_ab.abs() < 1e-14 && r.pskl_ba.abs() < 1e-14, "{r:?}");
    let r = pskl(&a, &a, &PsklConfig::default()).unwrap();
    assert_eq!((r.pskl_ab, r.pskl_ba), (0.0, 0.0));
}

#[test]
fn f32_input_equals_f64_of_the_same_values() {
    let a32: Vec<f32> = seq_data(2, 25, 3, |n, t, m, c| {
        pseudo_random(n * 999 + t * 31 + m * 7 + c)
    })
    .iter()
    .map(|&x| x as f32)
    .collect();
    let b64 = seq_data(3, 25, 3, |n, t, m, c| {
        (0.2 * t as f64 + (n + m + c) as f64).cos()
    });
    let a64: Vec<f64> = a32.iter().map(|&x| f64::from(x)).collect();
    let cfg = PsklConfig::default();
    let b = Sequences::new("b", &b64, &[3, 25, 3, 3]).unwrap();
    let r32 = pskl(
        &Sequences::new("a32", &a32, &[2, 25, 3, 3]).unwrap(),
        &b,
        &cfg,
    )
    .unwrap();
    let r64 = pskl(
        &Sequences::new("a64", &a64, &[2, 25, 3, 3]).unwrap(),
        &b,
        &cfg,
    )
    .unwrap();
    assert_eq!(r32, r64);
    let bad = [f32::NAN; 9];
    assert!(matches!(
        Sequences::new("nan32", &bad, &[3, 1, 3]),
        Err(MetricsError::NonFinite { index: 0, .. })
    ));
}

#[test]
fn different_datasets_have_positive_pskl() {
    let a = seq_data(3, 30, 2, |n, t, m, c| {
        pseudo_random(n * 1000 + t * 31 + m * 7 + c)
    });
    let b = seq_data(3, 30, 2, |n, t, m, c| {
        (t as f64 * 0.3 + n as f64 + m as f64 + c as f64).sin()
    });
    let a = Sequences::new("a", &a, &[3, 30, 2, 3]).unwrap();
    let b = Sequences::new("b", &b, &[3, 30, 2, 3]).unwrap();
    let r = pskl(&a, &b, &PsklConfig::default()).unwrap();
    assert!(r.pskl_ab > 0.1 && r.pskl_ba > 0.1, "{r:?}");
    assert!(
        (r.pskl_ab - r.pskl_ba).abs() > 1e-6,
        "KL is asymmetric: {r:?}"
    );
}

#[test]
fn sinusoid_spectrum_peaks_at_its_bin() {
    let (t, k, fps) = (66usize, 5usize, 30.0);
    let l = t - 2;
    // x_t = sin(2π k t / L): its second difference is a pure tone of bin k over the L samples.
    let x = seq_data(1, t, 1, |_, ti, _, c| {
        if c == 0 {
            (2.0 * PI * k as f64 * ti as f64 / l as f64).sin()
        } else {
            0.0
        }
    });
    let s = Sequences::new("sine", &x, &[t, 1, 3]).unwrap();
    let ps = mean_power_spectrum(
        &s,
        &PsklConfig {
            fps,
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(ps.bins(), l);
    let f0 = ps.feature(0);
    let peak = (0..=l / 2)
        .max_by(|&a, &b| f0[a].total_cmp(&f0[b]))
        .unwrap();
    assert_eq!(peak, k);
    assert!((ps.frequencies_hz()[k] - k as f64 * fps / l as f64).abs() < 1e-12);
    // Parseval: |X_k|² = (L/2 · amplitude)², amplitude = 4 sin²(πk/L) fps².
    let amp = 4.0 * (PI * k as f64 / l as f64).sin().powi(2) * fps * fps;
    let expected = (l as f64 / 2.0 * amp).powi(2);
    assert!(
        (f0[k] - expected).abs() < 1e-9 * expected,
        "{} vs {expected}",
        f0[k]
    );
    assert!((f0[l - k] - expected).abs() < 1e-9 * expected);
    let leak: f64 = (0..l)
        .filter(|&e| e != k && e != l - k)
        .map(|e| f0[e])
        .sum();
    assert!(leak < 1e-12 * expected, "leakage {leak}");
    // The static y and z features normalise to the uniform distribution (ε only).
    let p = ps.normalised(DEFAULT_PSKL_EPS).unwrap();
    assert!(
        p.feature(1)
            .iter()
            .all(|&v| (v - 1.0 / l as f64).abs() < 1e-15)
    );
    assert!((p.feature(0).iter().sum::<f64>() - 1.0).abs() < 1e-12);
}

#[test]
fn non_collision_known_fractions() {
    let lifted = vec![0.3; 4 * 10];
    assert_eq!(non_collision("lifted", &lifted, 4, 10).unwrap().score, 1.0);
    // Half the vertices below the surface in every frame; a zero counts as outside.
    let mut half = vec![0.0; 4 * 10];
    for t in 0..4 {
        for v in 0..5 {
            half[t * 10 + v] = -0.2;
        }
    }
    let r = non_collision("half", &half, 4, 10).unwrap();
    assert_eq!(r.score, 0.5);
    assert_eq!(r.penetrating_frame_ratio, 1.0);
    // Frames 0 and 1 clean, frame 2 with one vertex in: (1 + 1 + 0.9) / 3.
    let mut acc = NonCollisionAccumulator::new("stream");
    acc.push_frame(&[0.1; 10]).unwrap();
    acc.push_frame(&[0.0; 10]).unwrap();
    let mut f = [0.1; 10];
    f[3] = -1e-9;
    acc.push_frame(&f).unwrap();
    let r = acc.finish().unwrap();
    assert!((r.score - 2.9 / 3.0).abs() < 1e-15);
    // The closure form passes the sampler's own error through.
    let r: std::result::Result<_, MetricsError> = non_collision_with("fn", 3, 4, |t, out| {
        out.iter_mut()
            .enumerate()
            .for_each(|(i, o)| *o = if t == 1 && i == 0 { -1.0 } else { 1.0 });
        Ok(())
    });
    assert!((r.unwrap().score - (1.0 + 0.75 + 1.0) / 3.0).abs() < 1e-15);
}

#[test]
fn procrustes_recovers_similarity_and_rejects_reflection() {
    let pts: Vec<f64> = (0..3 * 9).map(|i| pseudo_random(i + 5)).collect();
    let (c, s) = (0.3f64.cos(), 0.3f64.sin());
    // Rotation about x by 0.3 rad, scale 0.8, shift.
    let moved: Vec<f64> = pts
        .chunks(3)
        .flat_map(|p| {
            [
                0.8 * p[0] + 1.0,
                0.8 * (c * p[1] - s * p[2]) - 2.0,
                0.8 * (s * p[1] + c * p[2]) + 0.5,
            ]
        })
        .collect();
    let sim = procrustes(&pts, &moved);
    assert!((sim.scale - 0.8).abs() < 1e-12, "{sim:?}");
    assert!((sim.rotation[1][2] + s).abs() < 1e-12 && (sim.rotation[2][1] - s).abs() < 1e-12);
    let a = Track::new("pred", &pts, &[1, 9, 3], 3).unwrap();
    let b = Track::new("gt", &moved, &[1, 9, 3], 3).unwrap();
    assert!(pa_mpjpe(&a, &b).unwrap().mean_m < 1e-12);
    // A degenerate prediction (all points equal) gives scale 0 and a finite error.
    let flat = vec![0.5; 27];
    let f = Track::new("flat", &flat, &[1, 9, 3], 3).unwrap();
    assert!(pa_mpjpe(&f, &b).unwrap().mean_m.is_finite());
}

#[test]
fn dynamics_known_values() {
    let fps = 30.0;
    // z = 0.5 g t²: acceleration g everywhere, jerk 0; a constant velocity adds nothing.
    let g = 9.81;
    let x = seq_data(1, 20, 2, |_, t, _, c| {
        let s = t as f64 / fps;
        [0.7 * s, 0.0, 0.5 * g * s * s][c]
    });
    let tr = Track::new("fall", &x, &[20, 2, 3], 3).unwrap();
    let a = mean_acceleration(&tr, fps).unwrap();
    assert!((a.mean - g).abs() < 1e-9, "{}", a.mean);
    assert!(jitter(&tr, fps).unwrap().mean < 1e-6);
    let still = vec![0.0; 20 * 2 * 3];
    let st = Track::new("still", &still, &[20, 2, 3], 3).unwrap();
    assert!((acceleration_error(&tr, &st, fps).unwrap().mean - g).abs() < 1e-9);
}

fn feet_track(t: usize, f: impl Fn(usize) -> [f64; 3]) -> Vec<f64> {
    let mut v = Vec::new();
    for ti in 0..t {
        for _ in 0..22 {
            v.extend_from_slice(&f(ti));
        }
    }
    v
}

#[test]
fn skating_and_ground_known_values() {
    let cfg = SkatingConfig::default();
    // Feet on the floor sliding at 1 m/s: every step skates; standing still or lifted: never.
    let slide = feet_track(10, |t| [t as f64 / 30.0, 0.0, 0.02]);
    let still = feet_track(10, |_| [0.0, 0.0, 0.02]);
    let lifted = feet_track(10, |t| [t as f64 / 30.0, 0.0, 0.5]);
    let tr = |d: &[f64]| {
        Track::new("joints", d, &[10, 22, 3], 3)
            .unwrap()
            .data()
            .to_vec()
    };
    let (s, st, l) = (tr(&slide), tr(&still), tr(&lifted));
    let slide_t = Track::new("slide", &s, &[10, 22, 3], 3).unwrap();
    let still_t = Track::new("still", &st, &[10, 22, 3], 3).unwrap();
    let lift_t = Track::new("lifted", &l, &[10, 22, 3], 3).unwrap();
    assert_eq!(foot_skating(&slide_t, &cfg).unwrap().ratio, 1.0);
    assert_eq!(foot_skating(&slide_t, &cfg).unwrap().both_ratio, 1.0);
    let cmp = foot_skating_vs_gt(&lift_t, &still_t, &cfg).unwrap();
    assert_eq!((cmp.pred.ratio, cmp.gt.ratio), (0.0, 0.0));
    // Sunk 0.05 m below a floor at 0.03.
    let sunk = feet_track(4, |_| [0.0, -0.02, 0.0]);
    let sunk_t = Track::new("sunk", &sunk, &[4, 22, 3], 3).unwrap();
    let g = ground_penetration(&sunk_t, UpAxis::Y, 0.03, 0.0).unwrap();
    assert_eq!(g.frequency, 1.0);
    assert!((g.mean_depth_m - 0.05).abs() < 1e-15);
    assert_eq!(
        ground_penetration(&lift_t, UpAxis::Z, 0.0, 0.0)
            .unwrap()
            .frequency,
        0.0
    );
}

// ---------------------------------------------------------------- bad input

fn msg<T: std::fmt::Debug>(r: Result<T>) -> String {
    r.unwrap_err().to_string()
}

#[test]
fn bad_input_gives_named_errors() {
    let good = seq_data(2, 10, 3, |n, t, m, c| {
        pseudo_random(n * 100 + t * 10 + m * 3 + c)
    });
    // Shape and length problems.
    assert!(
        msg(Sequences::new("A.npz:positions", &good, &[2, 10, 3, 2])).contains("A.npz:positions")
    );
    assert!(
        msg(Sequences::new(
            "A.npz:positions",
            &good[1..],
            &[2, 10, 3, 3]
        ))
        .contains("A.npz:positions")
    );
    let a = Sequences::new("a", &good, &[2, 10, 3, 3]).unwrap();
    let other = seq_data(1, 10, 2, |_, t, m, c| (t + m + c) as f64);
    let b = Sequences::new("b", &other, &[1, 10, 2, 3]).unwrap();
    let e = pskl(&a, &b, &PsklConfig::default()).unwrap_err();
    assert!(
        matches!(&e, MetricsError::ShapeMismatch { input, .. } if input == "b"),
        "{e}"
    );
    // Fewer than 3 frames.
    let short = seq_data(1, 2, 3, |_, _, _, _| 0.0);
    let s = Sequences::new("short", &short, &[1, 2, 3, 3]).unwrap();
    let e = mean_power_spectrum(&s, &PsklConfig::default()).unwrap_err();
    assert_eq!(
        e,
        MetricsError::TooFewFrames {
            input: "short".into(),
            frames: 2,
            min: 3
        }
    );
    let st = Track::new("short joints", &short, &[2, 3, 3], 3).unwrap();
    assert!(matches!(
        mean_acceleration(&st, 30.0),
        Err(MetricsError::TooFewFrames { .. })
    ));
    // NaN.
    let mut nan = good.clone();
    nan[17] = f64::NAN;
    let e = Sequences::new("B.npz:positions", &nan, &[2, 10, 3, 3]).unwrap_err();
    assert!(
        matches!(&e, MetricsError::NonFinite { input, index: 17, .. } if input == "B.npz:positions"),
        "{e}"
    );
    assert!(matches!(
        Track::new("pred", &nan[..90], &[10, 3, 3], 3),
        Err(MetricsError::NonFinite { .. })
    ));
    assert!(matches!(
        non_collision("sdf", &[0.1, f64::NAN], 1, 2),
        Err(MetricsError::NonFinite { .. })
    ));
    // Parameters.
    assert!(matches!(
        pskl(
            &a,
            &a,
            &PsklConfig {
                fps: 0.0,
                ..Default::default()
            }
        ),
        Err(MetricsError::InvalidParameter { .. })
    ));
    assert!(matches!(
        pskl(
            &a,
            &a,
            &PsklConfig {
                eps: 0.0,
                ..Default::default()
            }
        ),
        Err(MetricsError::InvalidParameter { .. })
    ));
    // Mismatched pairs.
    let p = Track::new("pred", &good[..90], &[10, 3, 3], 3).unwrap();
    let g = Track::new("gt", &good[..60], &[10, 2, 3], 3).unwrap();
    assert!(msg(mpjpe(&p, &g)).contains("gt"));
    assert!(msg(split_position_error(&p, &p, &[true; 4], "mask.npy")).contains("mask.npy"));
    assert!(matches!(
        foot_skating(&g, &SkatingConfig::default()),
        Err(MetricsError::IndexOutOfRange { .. })
    ));
    assert!(matches!(
        contact_scores(&[true], &[true, false]),
        Err(MetricsError::ShapeMismatch { .. })
    ));
    assert!(matches!(
        non_collision("sdf", &[0.1; 5], 2, 3),
        Err(MetricsError::LengthMismatch { .. })
    ));
    let mut acc = NonCollisionAccumulator::new("sdf");
    acc.push_frame(&[0.1; 3]).unwrap();
    assert!(msg(acc.push_frame(&[0.1; 4])).contains("frame 1"));
    let kp = Track::new("kp", &good[..40], &[10, 2, 2], 2).unwrap();
    let cfg = JointError2dConfig {
        ignore: vec![],
        confidence_threshold: 0.0,
    };
    assert!(msg(joint_error_2d(&kp, &kp, &[1.0; 19], &cfg)).contains("confidence"));
    assert!(matches!(
        joint_error_2d(&kp, &kp, &[1.0; 20], &JointError2dConfig::default()),
        Err(MetricsError::IndexOutOfRange { .. })
    ));
    assert!(matches!(
        select_points(&kp, &[0, 2]),
        Err(MetricsError::IndexOutOfRange { .. })
    ));
    assert!("w".parse::<UpAxis>().is_err());
    assert!(matches!(
        Track::new("empty", &[], &[0, 3, 3], 3),
        Err(MetricsError::Empty { .. })
    ));
}

/// RoHM's definition counts the steps where both feet skate, with a 0.15 m ankle threshold; the
/// any-foot definition counts the steps where one does, with 0.10 m.
#[test]
fn skating_definitions_differ_as_documented() {
    // the left foot (joints 7, 10) slides at 1 m/s with the ankle 0.12 m up; the right stands
    let mut v = Vec::new();
    for t in 0..10 {
        for j in 0..22 {
            let x = if j == 7 || j == 10 {
                t as f64 / 30.0
            } else {
                0.0
            };
            let z = if j == 7 { 0.12 } else { 0.02 };
            v.extend_from_slice(&[x, 0.0, z]);
        }
    }
    let one = Track::new("one foot", &v, &[10, 22, 3], 3).unwrap();
    let rohm = foot_skating(&one, &SkatingConfig::rohm()).unwrap();
    assert_eq!(rohm.definition, SkatingDefinition::Rohm);
    assert_eq!(
        (rohm.ratio, rohm.left_ratio, rohm.any_ratio),
        (0.0, 1.0, 1.0)
    );
    assert_eq!(rohm.ankle_height_m, 0.15);
    // with the any-foot definition's 0.10 m ankle threshold the raised ankle is off the floor
    let any = foot_skating(&one, &SkatingConfig::default()).unwrap();
    assert_eq!((any.ratio, any.left_ratio), (0.0, 0.0));
    let any15 = SkatingConfig {
        ankle_height_m: 0.15,
        ..SkatingConfig::default()
    };
    assert_eq!(foot_skating(&one, &any15).unwrap().ratio, 1.0);
    // both feet sliding: both definitions count every step
    let both = feet_track(10, |t| [t as f64 / 30.0, 0.0, 0.02]);
    let both = Track::new("both", &both, &[10, 22, 3], 3).unwrap();
    assert_eq!(
        foot_skating(&both, &SkatingConfig::rohm()).unwrap().ratio,
        1.0
    );
}

#[test]
fn camera_axis_error_splits_depth_from_the_image_plane() {
    // A camera looking along world +y (z-up world): camera x = world x, camera y = world -z,
    // camera z = world y.
    let r = [[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]];
    // two frames, two points; frame 0: both 5 cm farther (world +y); frame 1: point 0 3 cm to
    // the camera's right (world +x) and point 1 4 cm nearer (world -y).
    let gt = [0.0, 1.0, 1.0, 0.2, 1.0, 1.5, 0.0, 1.1, 1.0, 0.2, 1.1, 1.5];
    let mut pred = gt;
    pred[1] += 0.05;
    pred[4] += 0.05;
    pred[6] += 0.03;
    pred[10] -= 0.04;
    let shape = [2, 2, 3];
    let e = camera_axis_error(
        &Track::new("pred", &pred, &shape, 3).unwrap(),
        &Track::new("gt", &gt, &shape, 3).unwrap(),
        &r,
    )
    .unwrap();
    assert!((e.depth_m - (0.05 + 0.05 + 0.0 + 0.04) / 4.0).abs() < 1e-12);
    assert!((e.image_plane_m - 0.03 / 4.0).abs() < 1e-12);
    assert!((e.per_frame_depth_signed_m[0] - 0.05).abs() < 1e-12);
    assert!((e.per_frame_depth_signed_m[1] + 0.02).abs() < 1e-12);
    assert!((e.depth_signed_m - 0.015).abs() < 1e-12);
    // frame 0 is a pure depth shift (no error left); frame 1: the mean Δz is −2 cm, leaving
    // (3, 0, 2) cm and (0, 0, −2) cm
    let want = ((0.03f64.powi(2) + 0.02f64.powi(2)).sqrt() + 0.02) / 4.0;
    assert!((e.mpjpe_depth_aligned_m - want).abs() < 1e-12);
    // a scaled matrix is refused by name
    let scaled = [[2.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]];
    let err = camera_axis_error(
        &Track::new("pred", &pred, &shape, 3).unwrap(),
        &Track::new("gt", &gt, &shape, 3).unwrap(),
        &scaled,
    )
    .unwrap_err();
    assert!(err.to_string().contains("cam_from_world"), "{err}");
}
