//! AMASS readers and writer on small files written by numpy (tests/reference/amass_files.py).
#![allow(clippy::unwrap_used)]
// Each test is one scenario against the numpy-written files; kept whole for readability.
#![allow(clippy::too_many_lines)]

use lemo_io::{Dim, Npz};
use lemo_motion::amass::{Flavour, detect, read_amass, write_smplx_g};
use lemo_motion::{Gender, UpAxis};

#[test]
fn python_reads_both_flavours_and_rejects_bad_files() {
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    let ds = d.to_str().expect("utf8");
    lemo_testkit::run_py(&lemo_testkit::reference_script!("amass_files.py"), &[ds]);
    let exp = Npz::open(d.join("expected.npz")).expect("expected");
    let get = |k: &str| {
        exp.f64(k, &[Dim::Any, Dim::Any])
            .map(|x| x.1)
            .or_else(|_| exp.f64(k, &[Dim::Any]).map(|x| x.1))
            .expect(k)
    };
    let (ph, trans, betas) = (get("poses_h"), get("trans"), get("betas"));

    let h = read_amass(&d.join("smplh.npz")).expect("smplh");
    assert_eq!(
        detect(&Npz::open(d.join("smplh.npz")).expect("open")).expect("flavour"),
        Flavour::SmplhG
    );
    assert_eq!(
        (h.num_frames(), h.fps, h.gender, h.up),
        (9, 120.0, Gender::Female, UpAxis::Z)
    );
    assert_eq!(h.betas, betas);
    assert_eq!(h.transl, trans);
    for t in 0..9 {
        assert_eq!(
            &h.global_orient[3 * t..3 * t + 3],
            &ph[156 * t..156 * t + 3]
        );
        assert_eq!(
            &h.body_pose[63 * t..63 * t + 63],
            &ph[156 * t + 3..156 * t + 66]
        );
        assert_eq!(
            &h.left_hand_pose[45 * t..45 * t + 45],
            &ph[156 * t + 66..156 * t + 111]
        );
        assert_eq!(
            &h.right_hand_pose[45 * t..45 * t + 45],
            &ph[156 * t + 111..156 * t + 156]
        );
    }
    assert!(h.jaw_pose.iter().all(|&x| x == 0.0));
    assert_eq!(
        read_amass(&d.join("smplh_bytes.npz"))
            .expect("bytes")
            .gender,
        Gender::Male
    );

    let x = read_amass(&d.join("smplx.npz")).expect("smplx");
    assert_eq!((x.fps, x.gender), (30.0, Gender::Neutral));
    let (hand, eye, jaw, body, root) = (
        get("hand"),
        get("eye"),
        get("jaw"),
        get("body"),
        get("root"),
    );
    assert_eq!(x.global_orient, root);
    assert_eq!(x.body_pose, body);
    assert_eq!(x.jaw_pose, jaw);
    for t in 0..9 {
        assert_eq!(
            &x.left_hand_pose[45 * t..45 * t + 45],
            &hand[90 * t..90 * t + 45]
        );
        assert_eq!(
            &x.right_hand_pose[45 * t..45 * t + 45],
            &hand[90 * t + 45..90 * t + 90]
        );
        assert_eq!(&x.leye_pose[3 * t..3 * t + 3], &eye[6 * t..6 * t + 3]);
        assert_eq!(&x.reye_pose[3 * t..3 * t + 3], &eye[6 * t + 3..6 * t + 6]);
    }

    let err = |f: &str| read_amass(&d.join(f)).expect_err(f).to_string();
    let e = err("neither.npz");
    assert!(
        e.contains("neither.npz") && e.contains("keys found: foo, trans"),
        "{e}"
    );
    let e = err("fps0.npz");
    assert!(
        e.contains("fps0.npz") && e.contains("mocap_framerate") && e.contains("frame rate 0"),
        "{e}"
    );
    let e = err("fpsnan.npz");
    assert!(
        e.contains("fpsnan.npz") && e.contains("mocap_framerate") && e.contains("NaN"),
        "{e}"
    );
    let e = err("nan.npz");
    assert!(
        e.contains("nan.npz") && e.contains("`poses`") && e.contains("NaN"),
        "{e}"
    );
    // SMPL-X G without hands, jaw and eyes: they rest
    let body_only = read_amass(&d.join("missing.npz")).expect("body-only SMPL-X G");
    assert_eq!(body_only.body_pose, body);
    assert!(
        body_only
            .left_hand_pose
            .iter()
            .chain(&body_only.jaw_pose)
            .all(|&x| x == 0.0)
    );
    let e = err("shape.npz");
    assert!(e.contains("shape.npz") && e.contains("[9, 156]"), "{e}");
    let e = err("gender.npz");
    assert!(e.contains("gender.npz") && e.contains("robot"), "{e}");

    // writer: round trip through numpy
    let out = d.join("written.npz");
    write_smplx_g(&out, &x).expect("write");
    let back = read_amass(&out).expect("read back");
    assert_eq!(back, x);
    let o = lemo_testkit::run_py(
        &lemo_testkit::reference_script!("amass_files.py"),
        &[ds, out.to_str().expect("utf8")],
    );
    assert!(o.contains("written-ok neutral 30.0 9"), "{o}");
    let mut y = x.clone();
    y.up = UpAxis::Y;
    assert!(
        write_smplx_g(&d.join("y.npz"), &y)
            .expect_err("y-up")
            .to_string()
            .contains("Z-up")
    );
}
