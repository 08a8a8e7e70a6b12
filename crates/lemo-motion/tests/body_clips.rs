//! The shipped clips on the Anny body through lemo-body: LEMO clips, both representations, and
//! the walking clip's foot contact labels (docs/method.md §3.5) alternating.
#![allow(clippy::unwrap_used)]

mod common_body;

use std::path::Path;

use lemo_motion::amass::read_amass;
use lemo_motion::clips::lemo_clips;
use lemo_motion::repr::{
    Facing, GlobalMarkerStats, LocalMarkerStats, Points, global_markers, local_markers_4chan,
};

#[test]
fn walking_clip_contact_labels_alternate_on_the_body() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let model = common_body::load_model(&root.join("fixtures/anny/anny_smplx55_tpose.npz"));
    let set = lemo_body::MarkerSet::load(
        root.join("fixtures/anny/SSM2_withhand.json"),
        model.num_vertices(),
    )
    .expect("markers");
    let stats = lemo_testkit::lemo_fixtures().join("preprocess_stats");
    let gs =
        GlobalMarkerStats::load(&stats.join("preprocess_stats_smooth_withHand_global_markers.npz"))
            .expect("g");
    let ls = LocalMarkerStats::load(&stats.join("preprocess_stats_infill_local_markers_4chan.npz"))
        .expect("l");
    let m = read_amass(&root.join("fixtures/motion/cmu_131_01_walk.npz")).expect("clip");
    let clips = lemo_clips(&m).expect("clips");
    assert_eq!(clips.len(), 2);
    let mut seq = String::new();
    for c in &clips {
        let b = common_body::clip_body(&model, &set, c);
        let g = global_markers(&b.markers, b.hips0[0], b.hips0[1], &gs).expect("global");
        assert_eq!(g.padded.shape(), [1, 245, 135]);
        let m67 = Points::new(
            120,
            67,
            (0..120)
                .flat_map(|t| b.markers.data[t * 243..t * 243 + 201].to_vec())
                .collect(),
            "m67",
        )
        .expect("m67");
        let l = local_markers_4chan(
            &b.pelvis,
            &m67,
            b.hips0[0],
            b.hips0[1],
            Facing::LEMO_TRAINING,
        )
        .expect("local");
        assert_eq!(l.padded(&ls).expect("pad").shape(), [4, 210, 135]);
        // the pelvis height above the floor is a standing person's
        let h = l.local[2 * l.cols()];
        assert!((0.6..1.1).contains(&h), "pelvis height {h}");
        for c in &l.contacts {
            let left = c[0] || c[2];
            let right = c[1] || c[3];
            let s = match (left, right) {
                (true, false) => 'L',
                (false, true) => 'R',
                _ => continue,
            };
            if !seq.ends_with(s) {
                seq.push(s);
            }
        }
    }
    eprintln!("single-support sequence (contact labels): {seq}");
    assert!(seq.len() >= 6, "feet alternate: {seq}");
}

/// Finite but absurd poses make the body model's output NaN: posing must refuse, naming the frame.
#[test]
fn huge_poses_are_an_error_not_nan_vertices() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let model = common_body::load_model(&root.join("fixtures/anny/anny_smplx55_tpose.npz"));
    let mut m = read_amass(&root.join("fixtures/motion/cmu_131_01_walk.npz")).expect("clip");
    m.body_pose[63 * 3 + 5] = 1e200;
    let e = lemo_motion::posed::forward_motion(&model, &m).expect_err("non-finite");
    assert!(
        e.to_string().contains("frame 3") && e.to_string().contains("non-finite"),
        "{e}"
    );
}
