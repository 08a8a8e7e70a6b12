//! `lemo prior dataset`: training data from motions on the Anny body, in the layouts that
//! `lemo prior train` reads; and its errors.
#![allow(clippy::unwrap_used)]

use std::path::PathBuf;
use std::process::Command;

use lemo_io::{Dim, Npz};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn lemo(args: &[String]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_lemo"))
        .args(args)
        .output()
        .expect("run lemo")
}

fn args(kind: &str, markers: Option<&str>, motions: &[&str], out: &std::path::Path) -> Vec<String> {
    let mut a: Vec<String> = vec![
        "prior".into(),
        "dataset".into(),
        kind.into(),
        "--model".into(),
    ];
    a.push(
        root()
            .join("fixtures/anny/anny_smplx55_tpose.npz")
            .display()
            .to_string(),
    );
    if let Some(m) = markers {
        a.extend([
            "--markers".into(),
            root().join("fixtures/anny").join(m).display().to_string(),
        ]);
    }
    a.extend(["--out".into(), out.display().to_string(), "--motion".into()]);
    a.extend(
        motions
            .iter()
            .map(|m| root().join("fixtures/motion").join(m).display().to_string()),
    );
    a
}

#[test]
fn builds_smooth_infill_and_pose_data() {
    let dir = tempfile::tempdir().unwrap();
    let walk = ["cmu_131_01_walk.npz"]; // 249 frames at 30 fps: 2 clips
    let out = dir.path().join("smooth.npz");
    let o = lemo(&args("smooth", Some("SSM2_withhand.json"), &walk, &out));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let z = Npz::open(&out).unwrap();
    let (_, train) = z
        .f64(
            "train",
            &[Dim::Is(1), Dim::Is(1), Dim::Is(243), Dim::Is(120)],
        )
        .unwrap();
    z.check_shape(
        "test",
        &[Dim::Is(1), Dim::Is(1), Dim::Is(243), Dim::Is(120)],
    )
    .unwrap();
    // normalised with the training clip's own statistics: zero mean per row over its frames
    let row_mean = train[..120].iter().sum::<f64>() / 120.0;
    assert!(row_mean.abs() < 1e-4, "{row_mean}");
    let stats =
        lemo_motion::repr::GlobalMarkerStats::load(&dir.path().join("smooth_stats.npz")).unwrap();
    assert_eq!(stats.dims(), 243);

    let out = dir.path().join("infill.npz");
    let o = lemo(&args("infill", Some("SSM2.json"), &walk, &out));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let z = Npz::open(&out).unwrap();
    let (_, img) = z
        .f64(
            "train",
            &[Dim::Is(1), Dim::Is(4), Dim::Is(208), Dim::Is(119)],
        )
        .unwrap();
    // contact rows 204..208 of channel 0 hold 0/1 labels (mean 0, std 1 in the statistics)
    assert!(
        img[204 * 119..208 * 119]
            .iter()
            .all(|&x| x == 0.0 || x == 1.0)
    );
    lemo_motion::repr::LocalMarkerStats::load(&dir.path().join("infill_stats.npz")).unwrap();

    let out = dir.path().join("pose.npz");
    let o = lemo(&args(
        "pose",
        None,
        &["cmu_131_01_walk.npz", "cmu_131_02_walk.npz"],
        &out,
    ));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let z = Npz::open(&out).unwrap();
    assert_eq!(z.get("train").unwrap().shape, vec![249, 63]);
    assert_eq!(z.get("test").unwrap().shape[1], 63);
}

#[test]
fn dataset_errors() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("d.npz");
    let o = lemo(&args(
        "smooth",
        Some("SSM2.json"),
        &["cmu_131_01_walk.npz"],
        &out,
    ));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success()
            && e.contains("SSM2.json")
            && e.contains("67 markers")
            && e.contains("81"),
        "{e}"
    );
    let o = lemo(&args("infill", None, &["cmu_131_01_walk.npz"], &out));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--markers is required"));
    // one clip cannot be split into train and test
    let short = dir.path().join("short.npz");
    let z = Npz::open(root().join("fixtures/motion/cmu_131_01_walk.npz")).unwrap();
    let mut w = lemo_io::NpzWriter::new();
    for (k, a) in &z.arrays {
        let a = if a.shape.first() == Some(&249) {
            let per: usize = a.shape[1..].iter().product();
            let mut shape = a.shape.clone();
            shape[0] = 130;
            lemo_io::Array::f64(&shape, a.to_f64().unwrap()[..130 * per].to_vec())
        } else {
            a.clone()
        };
        w.add(k, a);
    }
    w.write(&short).unwrap();
    let mut a = args("smooth", Some("SSM2_withhand.json"), &[], &out);
    a.push(short.display().to_string());
    let o = lemo(&a);
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && e.contains("1 clips") && e.contains("--test-clips"),
        "{e}"
    );
    assert!(!out.exists());
}

#[test]
fn augmentation_adds_mirrored_and_faster_copies_of_training_frames_only() {
    let dir = tempfile::tempdir().unwrap();
    let walk = ["cmu_131_01_walk.npz"]; // 249 frames: clip [0, 120) trains, [120, 240) is held out
    let plain = dir.path().join("plain.npz");
    let o = lemo(&args("infill", Some("SSM2.json"), &walk, &plain));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let aug = dir.path().join("aug.npz");
    let mut a = args("infill", Some("SSM2.json"), &walk, &aug);
    a.extend(["--mirror".into(), "--speeds".into(), "0.8,1.2".into()]);
    let o = lemo(&a);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (p, z) = (Npz::open(&plain).unwrap(), Npz::open(&aug).unwrap());
    let shape = |n| [Dim::Is(n), Dim::Is(4), Dim::Is(208), Dim::Is(119)];
    p.check_shape("train", &shape(1)).unwrap();
    // kept: the original, its mirror, and the 0.8x copy's first clip (source frames [0, 96)) with
    // its mirror; dropped: the 0.8x copy's second clip ([96, 192)) and the 1.2x copy's only clip
    // ([0, 144)), which cover held-out frames
    let (_, train) = z.f64("train", &shape(4)).unwrap();
    let (_, test) = z.f64("test", &shape(1)).unwrap();
    // the held-out clip is the same motion; only the normalisation (statistics of the larger
    // training split) differs, and its contact rows (0/1, not normalised) are identical
    let (_, test_plain) = p.f64("test", &shape(1)).unwrap();
    let plane = 208 * 119;
    let contacts =
        |img: &[f64], clip: usize| img[clip * 4 * plane..][204 * 119..208 * 119].to_vec();
    assert_eq!(contacts(&test, 0), contacts(&test_plain, 0));
    // the mirrored copy (clip 1) has the original's (clip 0) contacts with left and right swapped
    let (orig, mirrored) = (contacts(&train, 0), contacts(&train, 1));
    for (row, swapped) in [(0, 1), (1, 0), (2, 3), (3, 2)] {
        assert_eq!(
            orig[row * 119..(row + 1) * 119],
            mirrored[swapped * 119..(swapped + 1) * 119],
            "contact row {row}"
        );
    }
    // and the same forward root velocity (channel 2)
    let fwd = |clip: usize| &train[clip * 4 * plane + 2 * plane..][..119];
    let d = fwd(0)
        .iter()
        .zip(fwd(1))
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(d < 1e-4, "forward velocity differs by {d}");

    for (speeds, want) in [("1", "differ from 1"), ("3", "0.5..=2")] {
        let mut a = args(
            "infill",
            Some("SSM2.json"),
            &walk,
            &dir.path().join("bad.npz"),
        );
        a.extend(["--speeds".into(), speeds.into()]);
        let o = lemo(&a);
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(
            !o.status.success() && e.contains("augmentation speeds") && e.contains(want),
            "{e}"
        );
    }
    let mut a = args(
        "pose",
        None,
        &["cmu_131_01_walk.npz", "cmu_131_02_walk.npz"],
        &dir.path().join("pose.npz"),
    );
    a.extend(["--speeds".into(), "0.8".into()]);
    let o = lemo(&a);
    assert!(
        String::from_utf8_lossy(&o.stderr)
            .contains("speed augmentation applies to the smooth and infill"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    // a mirrored pose dataset doubles the training poses
    let out = dir.path().join("pose_m.npz");
    let mut a = args(
        "pose",
        None,
        &["cmu_131_01_walk.npz", "cmu_131_02_walk.npz"],
        &out,
    );
    a.push("--mirror".into());
    let o = lemo(&a);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(
        Npz::open(&out).unwrap().get("train").unwrap().shape,
        vec![498, 63]
    );
}

/// A shipped motion copied into an AMASS-style tree with the given gender.
fn place(name: &str, gender: lemo_motion::Gender, to: &std::path::Path) {
    let mut m = lemo_motion::amass::read_amass(&root().join("fixtures/motion").join(name)).unwrap();
    m.gender = gender;
    std::fs::create_dir_all(to.parent().unwrap()).unwrap();
    lemo_motion::amass::write_smplx_g(to, &m).unwrap();
}

#[test]
fn amass_root_builds_shards_that_train_reads() {
    use lemo_motion::Gender;
    let dir = tempfile::tempdir().unwrap();
    let tree = dir.path().join("amass");
    place(
        "cmu_131_01_walk.npz",
        Gender::Female,
        &tree.join("ACCAD/s1/a_poses.npz"),
    );
    place(
        "cmu_131_03_walk.npz",
        Gender::Male,
        &tree.join("SFU/s2/b_poses.npz"),
    );
    let anny = root().join("fixtures/anny/anny_smplx55_tpose.npz");
    let out = dir.path().join("shards");
    let s = |p: &std::path::Path| p.display().to_string();
    let mut a: Vec<String> = ["prior", "dataset", "smooth", "--amass-root"]
        .map(String::from)
        .to_vec();
    a.extend([
        s(&tree),
        "--model".into(),
        s(&anny),
        "--markers".into(),
        s(&root().join("fixtures/anny/SSM2_withhand.json")),
        "--out".into(),
        s(&out),
    ]);
    // LEMO's split: ACCAD trains, SFU tests; both genders fall back to the neutral --model
    let o = lemo(&a);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(
        (summary["train"].as_u64(), summary["test"].as_u64()),
        (Some(2), Some(2))
    );
    assert!(out.join("stats.npz").is_file() && out.join("manifest.json").is_file());
    // the same command again is refused: the folder holds the first build
    let o = lemo(&a);
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("is not empty"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    // --test-clips belongs to --motion
    let mut b = a.clone();
    b.extend(["--test-clips".into(), "1".into()]);
    assert!(!lemo(&b).status.success());

    let run = dir.path().join("run");
    let t: Vec<String> = [
        "prior",
        "train",
        "smooth",
        "--data",
        &s(&out),
        "--out",
        &s(&run),
        "--recipe",
        "lemo",
        "--batch-size",
        "2",
        "--max-steps",
        "1",
        "--quiet",
    ]
    .map(String::from)
    .to_vec();
    let o = lemo(&t);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(r["steps"], 1);
    assert!(
        r["test"]["loss"].as_f64().is_some_and(f64::is_finite),
        "{r}"
    );
    // the trained weights scored on the folder's test split, with the folder's statistics
    let ev: Vec<String> = [
        "prior",
        "evaluate",
        "smooth",
        "--weights",
        &s(&run.join("weights.safetensors")),
        "--data",
        &s(&out),
    ]
    .map(String::from)
    .to_vec();
    let o = lemo(&ev);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(v.is_object(), "{v}");
    // a shard folder of smooth samples is not infill data
    let mut t2 = t.clone();
    t2[2] = "infill".into();
    t2[6] = s(&dir.path().join("run2"));
    assert_eq!(t[5], "--out");
    let o = lemo(&t2);
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && e.contains("holds smooth samples"),
        "{e}"
    );
}
