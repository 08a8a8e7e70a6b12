//! The BVH and ASF/AMC readers on the real CMU files vendored in `fixtures/cmu/`.
#![allow(clippy::unwrap_used)]

use lemo_motion::asf::{AmcOptions, read_amc, read_asf};
use lemo_motion::bvh::{BvhOptions, read_bvh};

#[test]
fn reads_cmu_bvh() {
    let p = lemo_testkit::fixtures().join("cmu/131_01.bvh");
    let b = read_bvh(&p, &BvhOptions::default()).expect("bvh");
    let m = &b.motion;
    assert_eq!(m.num_frames(), 994);
    assert_eq!(m.skeleton.len(), 31);
    assert!((m.fps - 120.0).abs() < 0.01, "{}", m.fps);
    // rest skeleton: head end above the feet by a human height
    let rest = m.skeleton.rest_positions_m();
    let head = m.skeleton.index_of("Head").expect("Head");
    let toe = m.skeleton.index_of("LeftToe").expect("LeftToe");
    let h = rest[head].y - rest[toe].y;
    assert!((1.2..1.9).contains(&h), "head-to-toe height {h} m");
    // posed: hips mostly 0.8–1.0 m above the lowest toe point of the clip (a crouch mid-clip)
    let mut hips: Vec<f64> = (0..m.num_frames())
        .step_by(50)
        .map(|t| m.pose(t).positions_m[0].y)
        .collect();
    let feet: f64 = (0..m.num_frames())
        .step_by(10)
        .map(|t| m.pose(t).positions_m[toe].y)
        .fold(f64::INFINITY, f64::min);
    hips.sort_by(f64::total_cmp);
    let median = hips[hips.len() / 2] - feet;
    assert!((0.8..1.0).contains(&median), "median hip height {median}");
    assert!(
        hips.iter().all(|y| (0.4..1.2).contains(&(y - feet))),
        "{hips:?}"
    );
}

#[test]
fn reads_cmu_asf_amc() {
    let dir = lemo_testkit::fixtures().join("cmu/01_playground");
    let asf = read_asf(&dir.join("test.asf")).expect("asf");
    assert_eq!(asf.bones.len(), 30);
    assert!((asf.metres_per_unit - 0.056444).abs() < 1e-5);
    let m = read_amc(&dir.join("test.amc"), &asf, &AmcOptions::default()).expect("amc");
    assert_eq!(m.num_frames(), 2751);
    assert_eq!(m.skeleton.len(), 31);
    let sk = &m.skeleton;
    let rest = sk.rest_positions_m();
    let head = sk.index_of("head").expect("head");
    let toes = sk.index_of("ltoes").expect("ltoes");
    let h = rest[head].y - rest[toes].y;
    assert!((1.2..1.9).contains(&h), "{h}");
    // bone lengths are preserved by FK in every frame
    let femur = sk.index_of("lfemur").expect("lfemur");
    let tibia = sk.index_of("ltibia").expect("ltibia");
    let l0 = (rest[tibia] - rest[femur]).length();
    for t in (0..m.num_frames()).step_by(97) {
        let p = m.pose(t);
        assert!(((p.positions_m[tibia] - p.positions_m[femur]).length() - l0).abs() < 1e-9);
    }
}
