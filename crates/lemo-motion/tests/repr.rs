//! LEMO clip representations against the independent numpy reference
//! (tests/reference/repr_ref.py), on random motions of a marker body; round trips; statistics;
//! occlusion masks (the real PROX masks).
#![allow(clippy::unwrap_used)]
// Each test is one end-to-end scenario against the numpy reference; kept whole for readability.
#![allow(clippy::too_many_lines)]

use glam::DVec3;
use lemo_body::MarkerMask;
use lemo_io::{Array, Data, Dim, Npz, NpzWriter};
use lemo_motion::repr::{
    CONTACT_ROW, ContactRows, Facing, GlobalMarkerStats, Image, LHEE, LOCAL_ROWS, LTOE,
    LocalMarkerStats, N_SSM2, Points, RTOE, decode_local_markers, global_markers,
    local_markers_4chan, mask_local_image,
};
use lemo_testkit::Rng;

fn stats_paths() -> (std::path::PathBuf, std::path::PathBuf) {
    let d = lemo_testkit::lemo_fixtures().join("preprocess_stats");
    (
        d.join("preprocess_stats_smooth_withHand_global_markers.npz"),
        d.join("preprocess_stats_infill_local_markers_4chan.npz"),
    )
}

/// A random motion of a marker body: LEMO's mean local marker layout (pelvis + 67 markers) plus
/// 14 hand/face markers, walking and turning with noise, stepping feet, in a random world pose.
#[derive(Debug)]
pub struct RandomClip {
    pub markers81: Points,
    pub pelvis: Vec<DVec3>,
    pub hips0: [DVec3; 2],
}

pub fn random_clip(rng: &mut Rng, t_n: usize, layout: &[f64]) -> RandomClip {
    let rest: Vec<DVec3> = (0..68)
        .map(|k| DVec3::new(layout[3 * k], layout[3 * k + 1], layout[3 * k + 2]))
        .collect();
    let mut extra: Vec<DVec3> = Vec::new();
    for i in 0..14 {
        // near the head (4) and the hands (10), as the SSM2_withhand extras
        let base = if i < 4 {
            rest[1 + 63]
        } else if i < 9 {
            rest[1 + 17]
        } else {
            rest[1 + 53]
        };
        extra.push(
            base + DVec3::new(
                rng.normal() * 0.03,
                rng.normal() * 0.03,
                rng.normal() * 0.03,
            ),
        );
    }
    let yaw0 = rng.uniform() * std::f64::consts::TAU;
    let world_t = DVec3::new(rng.normal(), rng.normal(), rng.normal() * 0.2);
    let speed = rng.uniform() * 0.8;
    let turn = rng.normal() * 0.02;
    let (f1, f2) = (rng.uniform() * 0.3 + 0.1, rng.uniform() * 0.3 + 0.1);
    let mut yaw = yaw0;
    let mut root = DVec3::ZERO;
    let mut m81 = Vec::with_capacity(t_n * 81 * 3);
    let mut pelvis = Vec::with_capacity(t_n);
    let mut hips0 = [DVec3::ZERO; 2];
    let noise = 0.002;
    for t in 0..t_n {
        let tt = t as f64;
        yaw += turn + 0.01 * (tt * f1).sin();
        let (s, c) = yaw.sin_cos();
        // body frame: x right, y forward; forward in the world = Rz(yaw)·(0,1)
        let rot = |p: DVec3| DVec3::new(c * p.x - s * p.y, s * p.x + c * p.y, p.z);
        root += rot(DVec3::new(0.0, speed / 30.0, 0.0));
        let bob = 0.02 * (tt * f2).sin();
        let place = |p: DVec3, rng: &mut Rng, stepping: f64| {
            let q = DVec3::new(p.x, p.y, p.z + bob * (1.0 - stepping))
                + DVec3::new(rng.normal(), rng.normal(), rng.normal()) * noise;
            rot(q) + root + world_t
        };
        for k in 0..81 {
            let p = if k < 67 { rest[k + 1] } else { extra[k - 67] };
            // lift one foot's markers in alternation (step phases)
            let foot_left = [2usize, 16, 20, 21, 25, 30].contains(&k);
            let foot_right = [32usize, 47, 50, 51, 55, 60].contains(&k);
            let phase = (tt * f2).sin();
            let lift = if foot_left {
                phase.max(0.0) * 0.08
            } else if foot_right {
                (-phase).max(0.0) * 0.08
            } else {
                0.0
            };
            let q = place(
                p + DVec3::new(0.0, 0.0, lift),
                rng,
                if lift > 0.0 { 1.0 } else { 0.0 },
            );
            m81.extend_from_slice(&q.to_array());
        }
        let pel = place(rest[0], rng, 0.0);
        pelvis.push(pel);
        if t == 0 {
            hips0 = [
                rot(rest[0] + DVec3::new(-0.09, 0.0, -0.08)) + root + world_t,
                rot(rest[0] + DVec3::new(0.09, 0.0, -0.08)) + root + world_t,
            ];
        }
    }
    RandomClip {
        markers81: Points::new(t_n, 81, m81, "random").expect("points"),
        pelvis,
        hips0,
    }
}

fn f64s(npz: &Npz, key: &str) -> Vec<f64> {
    npz.get(key).expect(key).to_f64().expect(key)
}

fn max_abs(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

#[test]
fn python_representations_match_the_numpy_reference_and_round_trip() {
    let (gp, lp) = stats_paths();
    let gs = GlobalMarkerStats::load(&gp).expect("shipped global stats load");
    let ls = LocalMarkerStats::load(&lp).expect("shipped local stats load");
    assert_eq!(gs.dims(), 243);
    assert!((gs.xstd[0] - 0.670524).abs() < 1e-6);
    assert!((ls.xmean_local[2] - 0.91336).abs() < 1e-4 && ls.xstd_local[207] == 1.0);
    let mut rng = Rng(2021);
    let clips: Vec<RandomClip> = [120usize, 120, 47, 120]
        .iter()
        .map(|&t| random_clip(&mut rng, t, &ls.xmean_local))
        .collect();
    let dir = tempfile::tempdir().expect("tempdir");
    let inp = dir.path().join("in.npz");
    let outp = dir.path().join("out.npz");
    let mut w = NpzWriter::new();
    w.add("count", Array::i64(&[], vec![clips.len() as i64]));
    for (i, c) in clips.iter().enumerate() {
        w.add(
            &format!("markers81_{i}"),
            Array::f64(&[c.markers81.frames, 81, 3], c.markers81.data.clone()),
        );
        w.add(
            &format!("pelvis_{i}"),
            Array::f64(
                &[c.pelvis.len(), 3],
                c.pelvis.iter().flat_map(|p| p.to_array()).collect(),
            ),
        );
        w.add(
            &format!("hips0_{i}"),
            Array::f64(&[2, 3], c.hips0.iter().flat_map(|p| p.to_array()).collect()),
        );
    }
    w.write(&inp).expect("write inputs");
    lemo_testkit::run_py(
        &lemo_testkit::reference_script!("repr_ref.py"),
        &[
            inp.to_str().expect("utf8"),
            outp.to_str().expect("utf8"),
            gp.to_str().expect("utf8"),
            lp.to_str().expect("utf8"),
        ],
    );
    let r = Npz::open(&outp).expect("reference output");
    let (mut n_contact, mut n_free) = (0, 0);
    for (i, c) in clips.iter().enumerate() {
        let t_n = c.markers81.frames;
        let g = global_markers(&c.markers81, c.hips0[0], c.hips0[1], &gs).expect("global");
        assert!(max_abs(&g.canonical.data, &f64s(&r, &format!("g_can_{i}"))) < 1e-9);
        assert!(max_abs(&g.velocity().data, &f64s(&r, &format!("g_vel_{i}"))) < 1e-9);
        assert_eq!(g.velocity().reflect_pad(8, 8, 1, 1).expect("pad"), g.padded);
        let nrm = g.normalised(&gs);
        assert!((nrm[5] - (g.canonical.data[5] - gs.xmean[5]) / gs.xstd[5]).abs() < 1e-15);
        assert_eq!(g.padded.shape(), [1, 245, t_n - 1 + 16]);
        assert!(max_abs(&g.padded.data, &f64s(&r, &format!("g_pad_{i}"))) < 1e-9);
        let m67 = Points::new(
            t_n,
            67,
            (0..t_n)
                .flat_map(|t| c.markers81.data[t * 243..t * 243 + 201].to_vec())
                .collect(),
            "m67",
        )
        .expect("m67");
        for (tag, facing) in [
            ("smooth", Facing::LEMO_TRAINING),
            ("raw", Facing::Unsmoothed),
        ] {
            let l = local_markers_4chan(&c.pelvis, &m67, c.hips0[0], c.hips0[1], facing)
                .expect("local");
            let key = |k: &str| format!("l_{tag}_{k}_{i}");
            assert_eq!(l.raw_image().shape(), [4, 208, t_n - 1]);
            let d_raw = max_abs(&l.raw_image().data, &f64s(&r, &key("raw")));
            let d_nrm = max_abs(&l.normalised(&ls).data, &f64s(&r, &key("nrm")));
            assert!(
                d_raw < 1e-5 && d_nrm < 1e-5,
                "clip {i} {tag}: raw {d_raw} nrm {d_nrm}"
            );
            let pad = l.padded(&ls).expect("pad");
            assert_eq!(
                pad,
                l.normalised(&ls).reflect_pad(8, 8, 1, 1).expect("pad2"),
                "one-pass padding = pad of the normalised image"
            );
            assert_eq!(pad.shape(), [4, 210, t_n - 1 + 16]);
            assert!(max_abs(&pad.data, &f64s(&r, &key("pad"))) < 1e-5);
            let rc = r.get(&key("contact")).expect("contact");
            let Data::Bool(rc) = &rc.data else {
                panic!("contact dtype")
            };
            let ours: Vec<bool> = l.contacts.iter().flatten().copied().collect();
            assert_eq!(&ours, rc, "contacts of clip {i} {tag}");
            n_contact += ours.iter().filter(|x| **x).count();
            n_free += ours.iter().filter(|x| !**x).count();
            assert!((l.rot_0_pivot - r.scalar(&key("psi0")).expect("psi0")).abs() < 1e-9);
            assert!((l.z_transl - r.scalar(&key("ztransl")).expect("z")).abs() < 1e-12);
            // decoder against the reference decoder, and the round trip to the input markers
            let dec =
                decode_local_markers(&l.normalised(&ls), l.rot_0_pivot, &ls, ContactRows::Labels)
                    .expect("decode");
            assert!(max_abs(&dec.points.data, &f64s(&r, &key("decoded"))) < 1e-5);
            assert_eq!(dec.contacts, l.contacts, "decoded contact labels are exact");
            let world = dec.to_world(&l.frame, l.z_transl);
            let mut err: f64 = 0.0;
            for t in 0..t_n - 1 {
                err = err.max((world.get(t, 0) - c.pelvis[t]).length());
                for k in 0..67 {
                    err = err.max((world.get(t, k + 1) - c.markers81.get(t, k)).length());
                }
            }
            assert!(err < 1e-5, "round trip error {err} m");
            assert!(max_abs(&world.data, &f64s(&r, &key("decoded_world"))) < 1e-5);
        }
    }
    assert!(
        n_contact > 50 && n_free > 50,
        "the random motions exercise both labels ({n_contact} / {n_free})"
    );
    // smoothing matters (the ⚠ quirk is real on these motions)
    let c = &clips[0];
    let m67 = Points::new(
        120,
        67,
        (0..120)
            .flat_map(|t| c.markers81.data[t * 243..t * 243 + 201].to_vec())
            .collect(),
        "m67",
    )
    .expect("m67");
    let a = local_markers_4chan(
        &c.pelvis,
        &m67,
        c.hips0[0],
        c.hips0[1],
        Facing::LEMO_TRAINING,
    )
    .expect("a");
    let b = local_markers_4chan(&c.pelvis, &m67, c.hips0[0], c.hips0[1], Facing::Unsmoothed)
        .expect("b");
    assert!(max_abs(&a.local, &b.local) > 1e-3);
}

#[test]
fn gaussian_filter_matches_scipy_semantics() {
    use lemo_motion::repr::gaussian_filter1d_nearest;
    // a constant stays constant ('nearest' edges), a step is symmetric about its centre
    let c = gaussian_filter1d_nearest(&[2.0; 30], 20.0);
    assert!(c.iter().all(|x| (x - 2.0).abs() < 1e-12));
    let step: Vec<f64> = (0..200).map(|i| if i < 100 { 0.0 } else { 1.0 }).collect();
    let s = gaussian_filter1d_nearest(&step, 5.0);
    for i in 0..100 {
        assert!((s[i] + s[199 - i] - 1.0).abs() < 1e-12);
    }
    // sigma 1 impulse: weights exp(-k²/2)/Σ over radius int(4.5) = 4
    let mut imp = vec![0.0; 21];
    imp[10] = 1.0;
    let g = gaussian_filter1d_nearest(&imp, 1.0);
    let z: f64 = (-4i32..=4).map(|k| (-0.5 * f64::from(k * k)).exp()).sum();
    assert!(
        (g[10] - 1.0 / z).abs() < 1e-15
            && (g[14] - (-8.0f64).exp() / z).abs() < 1e-15
            && g[15] == 0.0
    );
}

#[test]
fn statistics_compute_save_load_with_lemo_keys() {
    let (_, lp) = stats_paths();
    let ls = LocalMarkerStats::load(&lp).expect("local stats");
    let (gp, _) = stats_paths();
    let gs0 = GlobalMarkerStats::load(&gp).expect("global");
    let mut rng = Rng(5);
    let clips: Vec<RandomClip> = (0..3)
        .map(|_| random_clip(&mut rng, 60, &ls.xmean_local))
        .collect();
    let globals: Vec<_> = clips
        .iter()
        .map(|c| global_markers(&c.markers81, c.hips0[0], c.hips0[1], &gs0).expect("g"))
        .collect();
    let gs = GlobalMarkerStats::compute(&globals).expect("compute");
    // independent check: per-dimension mean, one pooled std
    let all: Vec<f64> = globals
        .iter()
        .flat_map(|g| g.canonical.data.iter().copied())
        .collect();
    let mean0: f64 = globals
        .iter()
        .flat_map(|g| g.canonical.data.chunks(243).map(|r| r[0]))
        .sum::<f64>()
        / 180.0;
    assert!((gs.xmean[0] - mean0).abs() < 1e-12);
    let mu = all.iter().sum::<f64>() / all.len() as f64;
    let sd = (all.iter().map(|x| (x - mu) * (x - mu)).sum::<f64>() / all.len() as f64).sqrt();
    assert!(gs.xstd.iter().all(|s| (s - sd).abs() < 1e-12));
    let dir = tempfile::tempdir().expect("tmp");
    let p = dir.path().join("g.npz");
    gs.save(&p).expect("save");
    let npz = Npz::open(&p).expect("open");
    assert_eq!(
        npz.check_shape("Xmean", &[Dim::Is(1), Dim::Is(1), Dim::Is(243)])
            .expect("Xmean")
            .shape,
        vec![1, 1, 243]
    );
    assert_eq!(GlobalMarkerStats::load(&p).expect("load"), gs);

    let locals: Vec<_> = clips
        .iter()
        .map(|c| {
            let m67 = Points::new(
                60,
                67,
                (0..60)
                    .flat_map(|t| c.markers81.data[t * 243..t * 243 + 201].to_vec())
                    .collect(),
                "m67",
            )
            .expect("m67");
            local_markers_4chan(
                &c.pelvis,
                &m67,
                c.hips0[0],
                c.hips0[1],
                Facing::LEMO_TRAINING,
            )
            .expect("l")
        })
        .collect();
    let reprs: Vec<_> = locals.iter().collect();
    let s = LocalMarkerStats::compute(&reprs).expect("compute local");
    assert_eq!(&s.xmean_local[CONTACT_ROW..], &[0.0; 4]);
    assert_eq!(&s.xstd_local[CONTACT_ROW..], &[1.0; 4]);
    // independently from the images: channel 0 of the raw image, all values pooled
    let raws: Vec<Image> = locals.iter().map(|l| l.raw_image()).collect();
    let vals: Vec<f64> = raws
        .iter()
        .flat_map(|im| im.data[..LOCAL_ROWS * im.cols].iter().copied())
        .collect();
    let mu = vals.iter().sum::<f64>() / vals.len() as f64;
    let sd = (vals.iter().map(|x| (x - mu) * (x - mu)).sum::<f64>() / vals.len() as f64).sqrt();
    assert!((s.xstd_local[0] - sd).abs() < 1e-12);
    let m5: f64 = raws
        .iter()
        .flat_map(|im| (0..im.cols).map(|w| im.at(0, 5, w)))
        .sum::<f64>()
        / raws.iter().map(|im| im.cols).sum::<usize>() as f64;
    assert!((s.xmean_local[5] - m5).abs() < 1e-12);
    let r: Vec<f64> = raws
        .iter()
        .flat_map(|im| (0..im.cols).map(|w| im.at(3, 100, w)))
        .collect();
    assert!((s.xmean_global_r - r.iter().sum::<f64>() / r.len() as f64).abs() < 1e-15);
    let xy: Vec<f64> = raws
        .iter()
        .flat_map(|im| (0..im.cols).flat_map(|w| [im.at(1, 7, w), im.at(2, 7, w)]))
        .collect();
    let mxy = xy.iter().sum::<f64>() / xy.len() as f64;
    let sxy = (xy.iter().map(|x| (x - mxy) * (x - mxy)).sum::<f64>() / xy.len() as f64).sqrt();
    assert!((s.xmean_global_xy - mxy).abs() < 1e-15 && (s.xstd_global_xy - sxy).abs() < 1e-15);
    let p = dir.path().join("l.npz");
    s.save(&p).expect("save");
    let npz = Npz::open(&p).expect("open");
    for k in [
        "Xmean_local",
        "Xstd_local",
        "Xmean_global_xy",
        "Xstd_global_xy",
        "Xmean_global_r",
        "Xstd_global_r",
    ] {
        assert!(npz.contains(k), "{k}");
    }
    assert_eq!(LocalMarkerStats::load(&p).expect("reload"), s);
    // a broken stats file names the key
    NpzWriter::new()
        .add("Xmean", Array::f64(&[1, 1, 3], vec![0.0; 3]))
        .write(dir.path().join("bad.npz"))
        .expect("w");
    let e = GlobalMarkerStats::load(&dir.path().join("bad.npz"))
        .expect_err("bad")
        .to_string();
    assert!(e.contains("Xstd") && e.contains("bad.npz"), "{e}");
}

#[test]
fn prox_masks_load_and_mask_the_image_as_lemo() {
    let archive = lemo_testkit::lemo_fixtures().join("mask_markers.npz");
    let seqs = MarkerMask::load_archive(&archive).expect("mask archive loads");
    assert_eq!(seqs.len(), 48);
    let (mut frames, mut windows, mut kept) = (0, 0, 0);
    for (_, m) in &seqs {
        frames += m.frames;
        windows += m.frames / 120;
        kept += m.windows(120, 0.05).len();
    }
    // the counts docs/method.md §2.8 gives for LEMO's masks
    assert_eq!((frames, windows, kept), (76229, 612, 305));

    // masking rule on a small image
    let mut img = Image {
        channels: 4,
        rows: LOCAL_ROWS,
        cols: 3,
        data: vec![1.0; 4 * LOCAL_ROWS * 3],
    };
    let mut mask = MarkerMask::all_visible(3, N_SSM2);
    mask.visible[N_SSM2 + LTOE] = false; // frame 1: left toe occluded
    mask.visible[2 * N_SSM2 + 5] = false; // frame 2: marker 5
    mask_local_image(&mask, &mut img).expect("apply");
    assert_eq!(img.at(0, 3 + 3 * LTOE, 1), 0.0);
    assert_eq!(img.at(0, 3 + 3 * LTOE + 2, 1), 0.0);
    assert_eq!(img.at(0, 3 + 3 * LTOE, 0), 1.0);
    assert_eq!(
        (img.at(0, CONTACT_ROW, 1), img.at(0, CONTACT_ROW + 2, 1)),
        (0.0, 0.0),
        "left contact rows"
    );
    assert_eq!(
        (img.at(0, CONTACT_ROW + 1, 1), img.at(0, CONTACT_ROW + 3, 1)),
        (1.0, 1.0),
        "right contact rows"
    );
    assert_eq!(img.at(0, 3 + 15, 2), 0.0);
    assert_eq!(img.at(0, CONTACT_ROW, 2), 1.0);
    assert!(
        (0..3).all(|r| img.at(0, r, 1) == 1.0),
        "pelvis rows are never masked"
    );
    assert!(
        img.data[LOCAL_ROWS * 3..].iter().all(|&x| x == 1.0),
        "global channels are never masked"
    );
    let random = MarkerMask::occluding(3, N_SSM2, &[LHEE, RTOE]).expect("random");
    let mut img2 = Image {
        channels: 4,
        rows: LOCAL_ROWS,
        cols: 3,
        data: vec![1.0; 4 * LOCAL_ROWS * 3],
    };
    mask_local_image(&random, &mut img2).expect("apply");
    assert!((0..4).all(|j| (0..3).all(|t| img2.at(0, CONTACT_ROW + j, t) == 0.0)));
    assert!(MarkerMask::occluding(3, N_SSM2, &[67]).is_err());
    let short = MarkerMask::all_visible(2, N_SSM2);
    assert!(mask_local_image(&short, &mut img2).is_err());
}
