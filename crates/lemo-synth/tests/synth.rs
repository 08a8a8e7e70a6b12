//! A synthetic recording reads back through the PROX reader into exactly what was written.
#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};

use lemo_io::{Array, Npz, NpzWriter};
use lemo_scene::prox::{KeypointFrame, ProxRecording};
use lemo_synth::{SceneSource, SynthOptions, synthesize};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// A short walk along +y (z-up world), 60 fps, for the Anny body (y-up rest pose).
fn write_motion(path: &Path, frames: usize) {
    let mut root_orient = Vec::new();
    let mut pose_body = Vec::new();
    let mut trans = Vec::new();
    for t in 0..frames {
        let ph = t as f64 / 60.0 * 2.0 * std::f64::consts::PI;
        root_orient.extend_from_slice(&[std::f64::consts::FRAC_PI_2, 0.0, 0.0]);
        let mut body = vec![0.0; 63];
        body[0] = 0.4 * ph.sin(); // left hip flexion
        body[3] = -0.4 * ph.sin(); // right hip
        body[9] = 0.3 * (1.0 + ph.cos()); // left knee
        body[12] = 0.3 * (1.0 - ph.cos()); // right knee
        pose_body.extend(body);
        trans.extend_from_slice(&[0.1, -1.0 + 2.0 * t as f64 / frames as f64, 0.9]);
    }
    let mut w = NpzWriter::new();
    w.add("root_orient", Array::f64(&[frames, 3], root_orient))
        .add("pose_body", Array::f64(&[frames, 63], pose_body))
        .add("trans", Array::f64(&[frames, 3], trans))
        .add("betas", Array::f64(&[16], vec![0.0; 16]))
        .add("gender", Array::string("neutral"))
        .add("mocap_frame_rate", Array::scalar(60.0));
    w.write(path).unwrap();
}

fn options(dir: &Path, scene: &str) -> SynthOptions {
    let motion = dir.join("walk.npz");
    write_motion(&motion, 60);
    let mut o = SynthOptions::new(
        motion,
        root().join("fixtures/anny/anny_smplx55_tpose.npz"),
        SceneSource::parse(scene).unwrap(),
        dir.join("out"),
    );
    o.markers = Some(root().join("fixtures/anny/SSM2.json"));
    o.sdf_dim = 24;
    o.seed = 3;
    o.frame_dropout = 0.25;
    o
}

#[test]
fn synthetic_recording_reads_back_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let opts = options(dir.path(), "counter");
    let rec = synthesize(&opts).unwrap();
    assert_eq!(rec.frames.len(), 30); // 1 s at 60 fps -> 30 fps (frames 0..=29.5 s·30)
    let back = ProxRecording::open(&rec.layout.recording_dir()).unwrap();
    assert_eq!(back.layout, rec.layout);
    assert_eq!(back.frames, rec.frames);
    assert_eq!(back.intrinsics, rec.intrinsics);
    assert_eq!(back.cam2world, rec.cam2world);
    assert_eq!(back.keypoints, rec.keypoints);
    assert_eq!(
        back.fits,
        rec.fits.iter().cloned().map(Some).collect::<Vec<_>>()
    );
    assert_eq!(back.marker_mask, rec.marker_mask);
    let (mesh, report) = back.scene_mesh().unwrap();
    assert_eq!(mesh, rec.scene_mesh);
    assert!(report.non_manifold_edges == 0);
    assert_eq!(back.scene_sdf().unwrap(), rec.sdf);
    let gt = Npz::open(back.ground_truth().unwrap()).unwrap();
    assert_eq!(gt.get("trans").unwrap().shape, vec![30, 3]);
    assert_eq!(gt.get("keypoints_gt").unwrap().shape, vec![30, 118, 3]);

    // Both kinds of dropped frames occur with this seed, and the rest are observed.
    let no_file = rec
        .keypoints
        .iter()
        .filter(|k| matches!(k, KeypointFrame::Unobserved(w) if w == "no keypoint file"))
        .count();
    let no_person = rec
        .keypoints
        .iter()
        .filter(|k| matches!(k, KeypointFrame::Unobserved(w) if w.contains("no person")))
        .count();
    assert!(
        no_file > 0 && no_person > 0 && no_file + no_person < 15,
        "{no_file} {no_person}"
    );
    // The counter hides the lower body part of the time; the upper body stays visible.
    assert!(
        rec.occluded_keypoint_fraction > 0.02 && rec.occluded_keypoint_fraction < 0.6,
        "{}",
        rec.occluded_keypoint_fraction
    );
    assert!(
        rec.frames_with_occluded_markers > 0.0,
        "{}",
        rec.frames_with_occluded_markers
    );
    let mask = rec.marker_mask.as_ref().unwrap();
    assert_eq!((mask.frames, mask.markers), (30, 67));
    let observed: Vec<_> = rec.keypoints.iter().filter_map(|k| k.keypoints()).collect();
    // OpenPose neck (1) and the shoulders (2, 5) come from FK joints: visible and inside the image.
    // (Random 2 % keypoint dropouts aside.)
    let mut detected = 0;
    for kp in &observed {
        for j in [1, 2, 5] {
            let [u, v, c] = kp.points[j];
            if c > 0.0 {
                detected += 1;
                assert!(
                    c > 0.5 && (0.0..1920.0).contains(&u) && (0.0..1080.0).contains(&v),
                    "{:?}",
                    kp.points[j]
                );
            }
        }
        // The Anny model has no face landmarks (joints 76+): those slots are never detected.
        assert!(kp.points[67..].iter().all(|p| p[2] == 0.0));
    }
    assert!(
        detected as f64 >= 0.9 * (3 * observed.len()) as f64,
        "{detected} of {}",
        3 * observed.len()
    );
    // Initial fits are in the camera frame, in front of the camera.
    assert!(rec.fits.iter().all(|f| f.transl[2] > 1.5));

    // Same seed, same recording.
    let again = synthesize(&opts).unwrap();
    assert_eq!(again.keypoints, rec.keypoints);
    assert_eq!(again.fits, rec.fits);
}

#[test]
fn synth_from_a_scene_folder_and_bad_inputs() {
    let dir = tempfile::tempdir().unwrap();
    let mut opts = options(dir.path(), "floor");
    opts.max_frames = Some(4);
    // A scene folder with one mesh (the SDF is computed from it).
    let sdir = dir.path().join("myscene");
    std::fs::create_dir_all(&sdir).unwrap();
    let scene = lemo_scene::scenes::SyntheticScene::build("chair", &Default::default()).unwrap();
    scene.mesh().write_ply(&sdir.join("Office.ply")).unwrap();
    opts.scene = SceneSource::parse(sdir.to_str().unwrap()).unwrap();
    let rec = synthesize(&opts).unwrap();
    assert_eq!(rec.layout.scene, "SynthOffice");
    assert_eq!(rec.frames.len(), 4);
    assert!(rec.sdf.dims == [24; 3]);
    let back = ProxRecording::open(&rec.layout.recording_dir()).unwrap();
    assert_eq!(back.keypoints, rec.keypoints);

    assert!(SceneSource::parse("no_such_scene_or_dir").is_err());
    let mut bad = opts.clone();
    bad.keypoint_dropout = 1.5;
    assert!(
        synthesize(&bad)
            .unwrap_err()
            .to_string()
            .contains("keypoint_dropout")
    );
    let mut bad = opts.clone();
    bad.motion = dir.path().join("missing.npz");
    assert!(
        synthesize(&bad)
            .unwrap_err()
            .to_string()
            .contains("missing.npz")
    );
    let mut bad = opts.clone();
    bad.name = Some("bad/name".into());
    assert!(synthesize(&bad).is_err());
}
