//! PROX pieces: projection and cam2world against references, the smplx vertex joints, OpenPose
//! files, PROX-D pickle conversion and the recording reader's errors.
#![allow(clippy::unwrap_used)]

use std::path::Path;

use lemo_io::{Array, Npz, read_npy, write_npy};
use lemo_scene::prox::joint_map::{
    JointMapper, SMPLX_EXTRA_VERTEX_IDS, keypoint_weights, openpose_to_smplx,
};
use lemo_scene::prox::openpose::{NUM_KEYPOINTS, read_keypoints, write_keypoints, write_no_person};
use lemo_scene::prox::{
    CamToWorld, Intrinsics, KeypointFrame, Keypoints, MarkerMask, ProxFit, ProxRecording,
};
use lemo_testkit::Rng;
use tch::{Kind, Tensor};

#[test]
fn python_projection_cam2world_and_smplx_ids_match_reference() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let mut r = Rng(5);
    let n = 50;
    let pts: Vec<f64> = (0..n)
        .flat_map(|_| {
            [
                r.uniform_in(-1.0, 1.0),
                r.uniform_in(-1.0, 1.0),
                r.uniform_in(0.5, 5.0),
            ]
        })
        .collect();
    let w: Vec<f64> = (0..2 * n).map(|_| r.uniform_in(-1.0, 1.0)).collect();
    write_npy(d.join("cam_pts.npy"), &Array::f64(&[n, 2 + 1], pts.clone())).unwrap();
    write_npy(d.join("uv_w.npy"), &Array::f64(&[n, 2], w.clone())).unwrap();
    let intr = Intrinsics::default();
    std::fs::write(
        d.join("intr.json"),
        serde_json::json!({"fx": intr.fx, "fy": intr.fy, "cx": intr.cx, "cy": intr.cy}).to_string(),
    )
    .unwrap();
    let c2w = CamToWorld::look_at([0.3, -3.0, 1.4], [0.0, 0.5, 0.8]).unwrap();
    c2w.save(&d.join("c2w.json")).unwrap();
    lemo_testkit::run_py_paths(&lemo_testkit::reference_script!("prox_ref.py"), &[d]);

    let want = read_npy(d.join("uv.npy")).unwrap().to_f64().unwrap();
    let want_g = read_npy(d.join("uv_grad.npy")).unwrap().to_f64().unwrap();
    let p = Tensor::from_slice(&pts)
        .reshape([n as i64, 3])
        .set_requires_grad(true);
    let uv = intr.project_tensor(&p).unwrap();
    (&uv * Tensor::from_slice(&w).reshape([n as i64, 2]))
        .sum(Kind::Double)
        .backward();
    let got: Vec<f64> = Vec::try_from(&uv.reshape([-1])).unwrap();
    let got_g: Vec<f64> = Vec::try_from(&p.grad().reshape([-1])).unwrap();
    for i in 0..2 * n {
        assert!((got[i] - want[i]).abs() < 1e-9, "uv {i}");
    }
    for i in 0..3 * n {
        assert!((got_g[i] - want_g[i]).abs() < 1e-9, "grad {i}");
    }
    for i in 0..n {
        let uv = intr
            .project([pts[3 * i], pts[3 * i + 1], pts[3 * i + 2]])
            .unwrap();
        assert!((uv[0] - want[2 * i]).abs() < 1e-9 && (uv[1] - want[2 * i + 1]).abs() < 1e-9);
    }
    assert!(intr.project([0.0, 0.0, -1.0]).is_none());

    let world = read_npy(d.join("world.npy")).unwrap().to_f64().unwrap();
    let c2w_read = CamToWorld::load(&d.join("c2w.json")).unwrap();
    let wt: Vec<f64> = Vec::try_from(
        &c2w_read
            .apply_tensor(&Tensor::from_slice(&pts).reshape([n as i64, 3]))
            .unwrap()
            .reshape([-1]),
    )
    .unwrap();
    for i in 0..n {
        let q = c2w_read.apply([pts[3 * i], pts[3 * i + 1], pts[3 * i + 2]]);
        let back = c2w_read.inverse().apply(q);
        for a in 0..3 {
            assert!(
                (q[a] - world[3 * i + a]).abs() < 1e-9
                    && (wt[3 * i + a] - world[3 * i + a]).abs() < 1e-9
            );
            assert!((back[a] - pts[3 * i + a]).abs() < 1e-9);
        }
    }
    // The camera looks at the target: it projects to the principal point.
    let tgt = c2w.inverse().apply([0.0, 0.5, 0.8]);
    let uv = intr.project(tgt).unwrap();
    assert!((uv[0] - intr.cx).abs() < 1e-6 && (uv[1] - intr.cy).abs() < 1e-6);
    // World up (+z) is image up (−v).
    let up = intr.project(c2w.inverse().apply([0.0, 0.5, 1.3])).unwrap();
    assert!(up[1] < intr.cy);

    let extra: Vec<i64> =
        serde_json::from_str(&std::fs::read_to_string(d.join("extra_ids.json")).unwrap()).unwrap();
    assert_eq!(
        extra,
        SMPLX_EXTRA_VERTEX_IDS.to_vec(),
        "smplx VertexJointSelector order"
    );

    // Converted PROX-D pickle.
    lemo_testkit::run_py_paths(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("py/convert_prox.py"),
        &[&d.join("proxd")],
    );
    let fit =
        ProxFit::load(&d.join("proxd/results/s001_frame_00001__00.00.00.033/000.npz")).unwrap();
    let exp = Npz::open(d.join("fit_expected.npz")).unwrap();
    let get = |k: &str| exp.get(k).unwrap().to_f64().unwrap();
    assert_eq!(fit.transl.to_vec(), get("transl"));
    assert_eq!(fit.body_pose, get("body_pose"));
    assert_eq!(fit.betas, get("betas"));
    assert_eq!(fit.pose_embedding.clone().unwrap(), get("pose_embedding"));
    assert_eq!(fit.left_hand_pose, get("left_hand_pose"));
    assert_eq!(fit.expression, get("expression"));
    assert_eq!(fit.jaw_pose.to_vec(), get("jaw_pose"));
}

#[test]
fn joint_mapping_table() {
    let idx = openpose_to_smplx();
    assert_eq!(&idx[..5], &[55, 12, 17, 19, 21]);
    assert_eq!(idx[8], 0); // MidHip <- pelvis
    assert_eq!(&idx[19..25], &[60, 61, 62, 63, 64, 65]);
    assert_eq!(idx[25], 20); // left wrist
    assert_eq!(idx[46], 21); // right wrist
    assert_eq!(idx[67], 76);
    assert_eq!(idx[117], 126);
    let all = [true; NUM_KEYPOINTS];
    let w = keypoint_weights(2.0, 2.0, &[1, 9, 12], &all);
    assert_eq!(
        (w[0], w[1], w[9], w[12], w[30], w[100]),
        (1.0, 0.0, 0.0, 0.0, 2.0, 2.0)
    );
    let w = keypoint_weights(0.5, 3.0, &[1, 9, 12], &all);
    assert_eq!((w[75], w[76]), (0.5, 3.0)); // PROX's 25:76 / 76: slicing
    // A 55-joint model fills only the slots that map to skeleton joints.
    let m = JointMapper::default();
    let valid = m.valid(55);
    let w = keypoint_weights(1.0, 1.0, &[], &valid);
    assert!(w[0] == 0.0 && w[1] == 1.0); // no nose joint on a 55-joint model
    assert!(!valid[0] && valid[1] && valid[25] && !valid[29] && !valid[67]);
    let j = Tensor::arange(2 * 55 * 3, (Kind::Double, tch::Device::Cpu)).reshape([2, 55, 3]);
    let k = m.map(&j).unwrap();
    assert_eq!(k.size(), vec![2, NUM_KEYPOINTS as i64, 3]);
    assert_eq!(k.double_value(&[1, 1, 0]), j.double_value(&[1, 12, 0])); // neck <- 12
    assert_eq!(k.double_value(&[0, 0, 2]), 0.0); // nose missing -> 0
}

fn kp(seed: u64) -> Keypoints {
    let mut r = Rng(seed);
    Keypoints {
        points: (0..NUM_KEYPOINTS)
            .map(|_| {
                [
                    r.uniform_in(0.0, 1920.0),
                    r.uniform_in(0.0, 1080.0),
                    r.uniform_in(0.0, 1.0),
                ]
            })
            .collect(),
    }
}

#[test]
fn openpose_files() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("a_keypoints.json");
    let k = kp(1);
    write_keypoints(&p, &k).unwrap();
    assert_eq!(
        read_keypoints(&p).unwrap(),
        KeypointFrame::Observed(k.clone())
    );
    // The file holds the full OpenPose arrays (70 face points).
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
    assert_eq!(
        json["people"][0]["face_keypoints_2d"]
            .as_array()
            .unwrap()
            .len(),
        210
    );
    assert_eq!(
        json["people"][0]["pose_keypoints_2d"]
            .as_array()
            .unwrap()
            .len(),
        75
    );
    // Only the first person is used.
    let two = serde_json::json!({"people": [json["people"][0].clone(), {"pose_keypoints_2d": vec![0.0; 75]}]});
    std::fs::write(&p, two.to_string()).unwrap();
    assert_eq!(
        read_keypoints(&p).unwrap(),
        KeypointFrame::Observed(k.clone())
    );
    // No person / NaN (Python writes a bare NaN) / missing file -> unobserved, no error.
    write_no_person(&p).unwrap();
    assert!(
        matches!(read_keypoints(&p).unwrap(), KeypointFrame::Unobserved(w) if w.contains("no person"))
    );
    let mut body = vec!["1.0".to_string(); 75];
    body[4] = "NaN".into();
    std::fs::write(
        &p,
        format!(
            "{{\"people\": [{{\"pose_keypoints_2d\": [{}]}}]}}",
            body.join(", ")
        ),
    )
    .unwrap();
    assert!(
        matches!(read_keypoints(&p).unwrap(), KeypointFrame::Unobserved(w) if w.contains("NaN"))
    );
    assert!(
        read_keypoints(&dir.path().join("none.json"))
            .unwrap()
            .keypoints()
            .is_none()
    );
    // Without hands/face arrays: zeros there.
    std::fs::write(
        &p,
        serde_json::json!({"people": [{"pose_keypoints_2d": vec![2.0; 75]}]}).to_string(),
    )
    .unwrap();
    let got = read_keypoints(&p).unwrap();
    let got = got.keypoints().unwrap();
    assert_eq!(got.points[24], [2.0; 3]);
    assert_eq!(got.points[25], [0.0; 3]);
    // Wrong count and broken JSON -> errors naming the file.
    std::fs::write(
        &p,
        serde_json::json!({"people": [{"pose_keypoints_2d": vec![2.0; 74]}]}).to_string(),
    )
    .unwrap();
    let e = read_keypoints(&p).unwrap_err().to_string();
    assert!(
        e.contains("a_keypoints.json") && e.contains("pose_keypoints_2d"),
        "{e}"
    );
    std::fs::write(&p, "{\"people\": [").unwrap();
    assert!(
        read_keypoints(&p)
            .unwrap_err()
            .to_string()
            .contains("a_keypoints.json")
    );
}

#[test]
fn calibration_and_cam2world_errors() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("Color.json");
    std::fs::write(&p, r#"{"k": [0,0,0,0,0]}"#).unwrap();
    assert!(
        Intrinsics::load(&p)
            .unwrap_err()
            .to_string()
            .contains("camera_mtx")
    );
    std::fs::write(
        &p,
        r#"{"camera_mtx": [[1060.5, 0, 951.3], [0, 1060.4, 536.8], [0, 0, 1]]}"#,
    )
    .unwrap();
    let k = Intrinsics::load(&p).unwrap();
    assert_eq!(
        (k.fx, k.fy, k.cx, k.cy, k.width),
        (1060.5, 1060.4, 951.3, 536.8, 1920)
    );
    let c = dir.path().join("c2w.json");
    std::fs::write(&c, "[[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,1,1]]").unwrap();
    assert!(
        CamToWorld::load(&c)
            .unwrap_err()
            .to_string()
            .contains("last row")
    );
    std::fs::write(&c, "[[2,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]").unwrap();
    assert!(
        CamToWorld::load(&c)
            .unwrap_err()
            .to_string()
            .contains("rotation")
    );
    std::fs::write(&c, "[[1,0,0],[0,1,0]]").unwrap();
    assert!(
        CamToWorld::load(&c)
            .unwrap_err()
            .to_string()
            .contains("4x4")
    );
}

fn minimal_recording(base: &Path, rec: &str, frames: &[&str]) {
    Intrinsics::default()
        .save(&base.join("calibration/Color.json"))
        .unwrap();
    CamToWorld::identity()
        .save(&base.join(format!("cam2world/{}.json", rec.split('_').next().unwrap())))
        .unwrap();
    std::fs::create_dir_all(base.join("recordings").join(rec).join("Color")).unwrap();
    for f in frames {
        std::fs::write(
            base.join("recordings")
                .join(rec)
                .join("Color")
                .join(format!("{f}.jpg")),
            b"not really a jpeg",
        )
        .unwrap();
    }
}

#[test]
fn recording_reader_layout_and_errors() {
    let dir = tempfile::tempdir().unwrap();
    let base = dir.path();
    let rec = "Lab_00001_01";
    let frames = ["s001_frame_00002", "s001_frame_00001", "s001_frame_00003"];
    minimal_recording(base, rec, &frames);
    let k = kp(2);
    write_keypoints(
        &base.join(format!("keypoints/{rec}/s001_frame_00001_keypoints.json")),
        &k,
    )
    .unwrap();
    write_no_person(&base.join(format!("keypoints/{rec}/s001_frame_00003_keypoints.json")))
        .unwrap();
    let r = ProxRecording::open(&base.join("recordings").join(rec)).unwrap();
    assert_eq!(r.layout.scene, "Lab");
    assert_eq!(
        r.frames,
        vec!["s001_frame_00001", "s001_frame_00002", "s001_frame_00003"]
    );
    assert_eq!(r.keypoints[0], KeypointFrame::Observed(k));
    assert!(r.keypoints[1].keypoints().is_none() && r.keypoints[2].keypoints().is_none());
    assert!(
        r.warnings.iter().any(|w| w.contains("no person")),
        "{:?}",
        r.warnings
    );
    assert!(r.fits.iter().all(Option::is_none));
    assert!(r.scene_mesh().unwrap_err().to_string().contains("Lab.ply"));
    assert!(r.scene_sdf().unwrap_err().to_string().contains("Lab.json"));

    // Mask rows must match the frames.
    let mask = MarkerMask {
        frames: 2,
        markers: 67,
        visible: vec![true; 134],
    };
    mask.save(&base.join(format!("mask_markers/{rec}/mask_markers.npy")))
        .unwrap();
    let e = ProxRecording::open(&base.join("recordings").join(rec))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("mask_markers.npy") && e.contains("[3, 67]"),
        "{e}"
    );
    std::fs::remove_file(base.join(format!("mask_markers/{rec}/mask_markers.npy"))).unwrap();
    // A fit present only as a pickle asks for the conversion.
    let fit_dir = base.join(format!("PROXD/{rec}/results/s001_frame_00002"));
    std::fs::create_dir_all(&fit_dir).unwrap();
    std::fs::write(fit_dir.join("000.pkl"), b"x").unwrap();
    let e = ProxRecording::open(&base.join("recordings").join(rec))
        .unwrap_err()
        .to_string();
    assert!(e.contains("convert-prox"), "{e}");
    std::fs::remove_file(fit_dir.join("000.pkl")).unwrap();
    // Missing calibration.
    std::fs::remove_file(base.join("calibration/Color.json")).unwrap();
    let e = ProxRecording::open(&base.join("recordings").join(rec))
        .unwrap_err()
        .to_string();
    assert!(e.contains("calibration") && e.contains("Color.json"), "{e}");
    // Not a recordings/<rec> path.
    assert!(ProxRecording::open(base).is_err());
}
