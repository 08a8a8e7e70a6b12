//! Retargeting CMU mocap onto the open Anny body (SMPL-X layout), checked against the source
//! skeleton.
#![allow(clippy::unwrap_used)]

use std::path::PathBuf;

use glam::{DMat3, DVec3};
use lemo_motion::bvh::{BvhOptions, parse_bvh, read_bvh};
use lemo_motion::retarget::{
    ImportOptions, NameMap, TargetSkeleton, body_globals, import_cmu, posed_body_joints, retarget,
};
use lemo_motion::skeleton::SkeletonMotion;
use lemo_motion::{MotionError, UpAxis};

fn anny() -> PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../fixtures/anny/anny_smplx55_tpose.npz")
}

fn shipped(stem: &str) -> lemo_motion::SmplxMotion {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join(format!("../../fixtures/motion/{stem}.npz"));
    lemo_motion::amass::read_amass(&p).unwrap_or_else(|e| panic!("{e}"))
}

/// The shipped fixture equals a fresh import (regenerate with the command in docs/motion.md).
fn assert_same(a: &lemo_motion::SmplxMotion, b: &lemo_motion::SmplxMotion, what: &str) {
    assert_eq!(a.num_frames(), b.num_frames(), "{what}");
    for ((n, x, _), (_, y, _)) in a.groups().iter().zip(b.groups().iter()) {
        let d = x
            .iter()
            .zip(y.iter())
            .map(|(p, q)| (p - q).abs())
            .fold(0.0, f64::max);
        assert!(d < 1e-9, "{what}: {n} differs by {d}");
    }
}

/// Mean angle (degrees) between source bones and the bones of the posed body, over frames
/// sampled every `step` source frames (= every output frame).
fn mean_bone_error_deg(
    src: &SkeletonMotion,
    map: &NameMap,
    m: &lemo_motion::SmplxMotion,
    target: &TargetSkeleton,
    step: usize,
) -> f64 {
    let zup = lemo_motion::sequence::from_y_up(UpAxis::Z);
    let sk = &src.skeleton;
    let (mut sum, mut n) = (0.0, 0usize);
    for t in 0..m.num_frames() {
        let pose = src.pose(t * step);
        let joints = posed_body_joints(m, target, t);
        let g = body_globals(m, t);
        for b in &map.bones {
            let p = |q: lemo_motion::retarget::SrcPoint| match q {
                lemo_motion::retarget::SrcPoint::Joint(name) => {
                    pose.positions_m[sk.index_of(name).expect("joint")]
                }
                lemo_motion::retarget::SrcPoint::End(name) => {
                    let j = sk.index_of(name).expect("joint");
                    src.end_site_m(&pose, j).expect("end site")
                }
            };
            let a = (zup * (p(b.src_to) - p(b.src_from))).normalize();
            let tb = match b.target_to {
                lemo_motion::retarget::TgtPoint::Joint(c) if c < 22 => {
                    joints[c] - joints[b.target_from]
                }
                lemo_motion::retarget::TgtPoint::Joint(c) => {
                    g[b.target_from] * (target.rest_joints[c] - target.rest_joints[b.target_from])
                }
                lemo_motion::retarget::TgtPoint::Dir(d) => g[b.target_from] * d,
            };
            sum += a.dot(tb.normalize()).clamp(-1.0, 1.0).acos().to_degrees();
            n += 1;
        }
    }
    sum / n as f64
}

#[test]
fn shipped_cmu_clips_retarget_within_10_degrees() {
    let target = TargetSkeleton::from_smplx_npz(&anny(), &[]).expect("anny");
    let cmu = lemo_testkit::fixtures().join("cmu");
    let opts = ImportOptions::default();
    for (f, stem) in [
        ("131_01.bvh", "cmu_131_01_walk"),
        ("131_02.bvh", "cmu_131_02_walk"),
        ("131_03.bvh", "cmu_131_03_walk"),
    ] {
        let p = cmu.join(f);
        let r = import_cmu(&p, None, &anny(), &opts).expect("import");
        assert_same(&r.motion, &shipped(stem), stem);
        assert_eq!(r.motion.fps, 30.0);
        let src = read_bvh(&p, &BvhOptions::default()).expect("bvh").motion;
        let e = mean_bone_error_deg(&src, &NameMap::cmu_bvh(), &r.motion, &target, 4);
        eprintln!(
            "{f}: mean bone error {e:.3}°, frames {}",
            r.motion.num_frames()
        );
        assert!(e < 10.0, "{f}: {e}°");
    }
    let asf_path = cmu.join("01_playground/test.asf");
    let amc_path = cmu.join("01_playground/test.amc");
    let r = import_cmu(&asf_path, Some(&amc_path), &anny(), &opts).expect("asf import");
    assert_same(
        &r.motion,
        &shipped("cmu_01_playground"),
        "cmu_01_playground",
    );
    let asf = lemo_motion::asf::read_asf(&asf_path).expect("asf");
    let src = lemo_motion::asf::read_amc(&amc_path, &asf, &Default::default()).expect("amc");
    let e = mean_bone_error_deg(&src, &NameMap::cmu_asf(), &r.motion, &target, 4);
    eprintln!("asf: mean bone error {e:.3}°");
    assert!(e < 10.0, "asf: {e}°");
}

#[test]
fn walking_clip_foot_contacts_alternate() {
    let target = TargetSkeleton::from_smplx_npz(&anny(), &[]).expect("anny");
    let r = import_cmu(
        &lemo_testkit::fixtures().join("cmu/131_01.bvh"),
        None,
        &anny(),
        &ImportOptions::default(),
    )
    .expect("import");
    let m = &r.motion;
    let n = m.num_frames();
    let joints: Vec<[DVec3; 22]> = (0..n).map(|t| posed_body_joints(m, &target, t)).collect();
    let floor = joints
        .iter()
        .flat_map(|j| [j[7].z, j[8].z, j[10].z, j[11].z])
        .fold(f64::INFINITY, f64::min);
    // a foot is planted when its ankle and foot joints are slow (< 0.22 m/s) and low (< floor + 0.10 m)
    let planted = |t: usize, a: usize, f: usize| {
        let v = |j: usize| (joints[t + 1][j] - joints[t][j]).length() * 30.0;
        v(a) < 0.22 && v(f) < 0.22 && joints[t][f].z < floor + 0.10
    };
    let mut seq: Vec<char> = Vec::new();
    for t in 0..n - 1 {
        let (l, rr) = (planted(t, 7, 10), planted(t, 8, 11));
        let c = match (l, rr) {
            (true, false) => 'L',
            (false, true) => 'R',
            _ => continue,
        };
        if seq.last() != Some(&c) {
            seq.push(c);
        }
    }
    let s: String = seq.iter().collect();
    eprintln!("single-support sequence: {s}");
    assert!(
        seq.len() >= 4,
        "at least two steps with each foot alternating, got {s}"
    );
    let _ = DMat3::IDENTITY;
}

#[test]
fn unknown_joint_names_are_reported() {
    let text =
        std::fs::read_to_string(lemo_testkit::fixtures().join("cmu/131_01.bvh")).expect("read");
    let renamed = text.replace("JOINT LeftKnee", "JOINT LKnee");
    let m = parse_bvh(
        &renamed,
        std::path::Path::new("renamed.bvh"),
        &BvhOptions::default(),
    )
    .expect("parses")
    .motion;
    let e = NameMap::detect(&m, "renamed.bvh").expect_err("unknown");
    match &e {
        MotionError::UnknownJoints { missing, .. } => {
            assert_eq!(missing, &vec!["LeftKnee".to_string()])
        }
        other => panic!("{other}"),
    }
    assert!(e.to_string().contains("renamed.bvh") && e.to_string().contains("LKnee"));
    let target = TargetSkeleton::from_smplx_npz(&anny(), &[]).expect("anny");
    assert!(retarget(&m, &target, &NameMap::cmu_bvh(), "renamed.bvh").is_err());
    let e = import_cmu(
        std::path::Path::new("x.asf"),
        None,
        &anny(),
        &ImportOptions::default(),
    )
    .expect_err("no amc")
    .to_string();
    assert!(e.contains(".amc"), "{e}");
}
