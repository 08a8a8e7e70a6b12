//! Retargeting of the CMU 31-joint mocap skeleton (BVH or ASF/AMC) to the SMPL-X body joints.
//!
//! Rule, per SMPL-X body joint j (pelvis … wrists, 22 joints):
//! * a **name map** gives the source bone (from joint A to joint B or to B's end site) that plays
//!   the role of SMPL-X bone j → child(j), the source joint `drv` whose global rotation carries its
//!   twist, and a world "secondary" axis `s` perpendicular-ish to the bone at rest (forward +Z for
//!   limbs and spine, up +Y for the pelvis and feet);
//! * with `F(a, s)` the orthonormal frame of (a, s) (Gram–Schmidt), the target global rotation is
//!   `G_j = F(a_src(t), G_drv(t)·s) · F(a_tgt_rest, s)ᵀ`: the target bone points exactly along the
//!   posed source bone, and the twist follows the source joint. At the source's rest pose this is
//!   the **rest-orientation correction** `F(a_src_rest, s)·F(a_tgt_rest, s)ᵀ` between the source
//!   rest pose (CMU: arms down, legs apart) and the model's T-pose;
//! * local rotations `L_j = G_parentᵀ·G_j`, written as axis-angle; hands, jaw and eyes stay zero.
//! * **Translation**: source lengths are converted to metres with the file's unit, then the hip
//!   mid-point trajectory is scaled by the leg-length ratio target/source and placed so that the
//!   target pelvis' hips follow it; finally a vertical shift puts the lowest foot joint of the clip
//!   at its rest height above the sole (the floor is y = 0).
//! * Both skeletons are Y-up, facing +Z, left = +X at rest (checked for the source); the result is
//!   converted to the **Z-up** AMASS world (`UpAxis::Z`).

use std::path::Path;

use glam::{DMat3, DVec3};
use lemo_io::{Dim, Npz};

use crate::sequence::{Gender, SmplxMotion, UpAxis};
use crate::skeleton::{Pose, Skeleton, SkeletonMotion};
use crate::{MotionError, Result, invalid};
use lemo_body::rotation::cpu::{axis_angle_to_mat3, frame, mat3_to_axis_angle};

/// SMPL-X body joint names (first 22 joints).
pub const SMPLX_BODY_JOINTS: [&str; 22] = [
    "pelvis",
    "left_hip",
    "right_hip",
    "spine1",
    "left_knee",
    "right_knee",
    "spine2",
    "left_ankle",
    "right_ankle",
    "spine3",
    "left_foot",
    "right_foot",
    "neck",
    "left_collar",
    "right_collar",
    "head",
    "left_shoulder",
    "right_shoulder",
    "left_elbow",
    "right_elbow",
    "left_wrist",
    "right_wrist",
];
/// SMPL-X parents of the 22 body joints.
pub const SMPLX_BODY_PARENTS: [i64; 22] = [
    -1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19,
];
/// SMPL-X left and right middle1 joints (targets of the wrist bones).
pub const LEFT_MIDDLE1: usize = 28;
pub const RIGHT_MIDDLE1: usize = 43;

/// The rest joints of a SMPL-X-layout body model (55 joints or more), Y-up model space.
#[derive(Clone, Debug)]
pub struct TargetSkeleton {
    /// Rest joint positions (metres).
    pub rest_joints: Vec<DVec3>,
    pub parents: Vec<i64>,
    /// Lowest rest vertex height (the sole), metres.
    pub sole_y: f64,
}

impl TargetSkeleton {
    /// From a SMPL-X `.npz` model file (`v_template`, `shapedirs`, `J_regressor`, `kintree_table`)
    /// with shape coefficients `betas` (missing ones are 0).
    pub fn from_smplx_npz(path: &Path, betas: &[f64]) -> Result<TargetSkeleton> {
        let npz = Npz::open(path)?;
        let (vs, mut v) = npz.f64("v_template", &[Dim::Any, Dim::Is(3)])?;
        let nv = vs[0];
        let (ss, sd) = npz.f64("shapedirs", &[Dim::Is(nv), Dim::Is(3), Dim::Any])?;
        let ns = ss[2];
        if betas.len() > ns {
            return Err(MotionError::BadValue {
                path: path.into(),
                key: "shapedirs".into(),
                message: format!("{ns} shape directions for {} betas", betas.len()),
            });
        }
        for i in 0..nv * 3 {
            for (b, beta) in betas.iter().enumerate() {
                v[i] += sd[i * ns + b] * beta;
            }
        }
        let (js, jr) = npz.f64("J_regressor", &[Dim::Any, Dim::Is(nv)])?;
        let nj = js[0];
        if nj < 55 {
            return Err(MotionError::BadValue {
                path: path.into(),
                key: "J_regressor".into(),
                message: format!("{nj} joints, a SMPL-X layout needs 55"),
            });
        }
        let (_, kt) = npz.i64("kintree_table", &[Dim::Is(2), Dim::Is(nj)])?;
        let mut parents: Vec<i64> = kt[..nj].to_vec();
        parents[0] = -1;
        for (j, &p) in parents.iter().enumerate().skip(1) {
            if p < 0 || p as usize >= j {
                return Err(MotionError::BadValue {
                    path: path.into(),
                    key: "kintree_table".into(),
                    message: format!("joint {j} has parent {p}"),
                });
            }
        }
        let rest_joints = (0..nj)
            .map(|j| {
                let mut acc = DVec3::ZERO;
                for k in 0..nv {
                    let w = jr[j * nv + k];
                    if w != 0.0 {
                        acc += w * DVec3::new(v[3 * k], v[3 * k + 1], v[3 * k + 2]);
                    }
                }
                acc
            })
            .collect();
        let sole_y = (0..nv).map(|k| v[3 * k + 1]).fold(f64::INFINITY, f64::min);
        Ok(TargetSkeleton {
            rest_joints,
            parents,
            sole_y,
        })
    }

    /// Forward kinematics of the 22 body joints for global rotations `g` and pelvis position.
    pub fn body_fk(&self, g: &[DMat3; 22], pelvis: DVec3) -> [DVec3; 22] {
        let mut p = [DVec3::ZERO; 22];
        p[0] = pelvis;
        for j in 1..22 {
            let q = SMPLX_BODY_PARENTS[j] as usize;
            p[j] = p[q] + g[q] * (self.rest_joints[j] - self.rest_joints[q]);
        }
        p
    }
}

/// A point of the source skeleton: a joint, or the end site of a joint.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SrcPoint {
    Joint(&'static str),
    End(&'static str),
}

/// What a target bone points at at rest: a target joint or a fixed direction.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum TgtPoint {
    Joint(usize),
    Dir(DVec3),
}

/// One entry of a name map.
#[derive(Clone, Copy, Debug)]
pub struct BoneMap {
    pub target: usize,
    pub target_from: usize,
    pub target_to: TgtPoint,
    pub src_from: SrcPoint,
    pub src_to: SrcPoint,
    pub drv: &'static str,
    pub secondary: DVec3,
}

/// A name map for one skeleton naming convention.
#[derive(Clone, Debug)]
pub struct NameMap {
    pub name: &'static str,
    pub bones: Vec<BoneMap>,
    /// Source joints for the rest-orientation check and the leg length: (left hip, right hip,
    /// left knee, left ankle, left toe).
    pub legs: [&'static str; 5],
}

fn bone(
    target: usize,
    target_from: usize,
    target_to: TgtPoint,
    src_from: SrcPoint,
    src_to: SrcPoint,
    drv: &'static str,
    secondary: DVec3,
) -> BoneMap {
    BoneMap {
        target,
        target_from,
        target_to,
        src_from,
        src_to,
        drv,
        secondary,
    }
}

/// The CMU BVH bones of SMPL-X joints 0–11 (pelvis, legs, feet and spine).
fn cmu_bvh_legs_and_spine() -> Vec<BoneMap> {
    use SrcPoint::{End, Joint as J};
    use TgtPoint::{Dir, Joint as T};
    let (y, z) = (DVec3::Y, DVec3::Z);
    vec![
        bone(0, 1, T(2), J("LeftHip"), J("RightHip"), "Hips", y),
        bone(1, 1, T(4), J("LeftHip"), J("LeftKnee"), "LeftHip", z),
        bone(2, 2, T(5), J("RightHip"), J("RightKnee"), "RightHip", z),
        bone(3, 3, T(6), J("Hips"), J("Chest"), "lowerback", z),
        bone(4, 4, T(7), J("LeftKnee"), J("LeftAnkle"), "LeftKnee", z),
        bone(5, 5, T(8), J("RightKnee"), J("RightAnkle"), "RightKnee", z),
        bone(6, 6, T(9), J("Chest"), J("Chest2"), "Chest", z),
        bone(7, 7, T(10), J("LeftAnkle"), J("LeftToe"), "LeftAnkle", y),
        bone(8, 8, T(11), J("RightAnkle"), J("RightToe"), "RightAnkle", y),
        bone(9, 9, T(12), J("Chest2"), J("Neck"), "lowerneck", z),
        bone(10, 10, Dir(z), J("LeftToe"), End("LeftToe"), "LeftToe", y),
        bone(
            11,
            11,
            Dir(z),
            J("RightToe"),
            End("RightToe"),
            "RightToe",
            y,
        ),
    ]
}

/// The CMU BVH bones of SMPL-X joints 12–21 (neck, head, collars and arms).
fn cmu_bvh_head_and_arms() -> Vec<BoneMap> {
    use SrcPoint::{End, Joint as J};
    use TgtPoint::{Dir, Joint as T};
    let (y, z) = (DVec3::Y, DVec3::Z);
    vec![
        bone(12, 12, T(15), J("Neck"), J("Head"), "Neck", z),
        bone(
            13,
            13,
            T(16),
            J("LeftCollar"),
            J("LeftShoulder"),
            "LeftCollar",
            z,
        ),
        bone(
            14,
            14,
            T(17),
            J("RightCollar"),
            J("RightShoulder"),
            "RightCollar",
            z,
        ),
        bone(15, 15, Dir(y), J("Head"), End("Head"), "Head", z),
        bone(
            16,
            16,
            T(18),
            J("LeftShoulder"),
            J("LeftElbow"),
            "LeftShoulder",
            z,
        ),
        bone(
            17,
            17,
            T(19),
            J("RightShoulder"),
            J("RightElbow"),
            "RightShoulder",
            z,
        ),
        bone(
            18,
            18,
            T(20),
            J("LeftElbow"),
            J("LeftWrist"),
            "LeftElbow",
            z,
        ),
        bone(
            19,
            19,
            T(21),
            J("RightElbow"),
            J("RightWrist"),
            "RightElbow",
            z,
        ),
        bone(
            20,
            20,
            T(LEFT_MIDDLE1),
            J("LeftWrist"),
            J("LFingers"),
            "lhand",
            z,
        ),
        bone(
            21,
            21,
            T(RIGHT_MIDDLE1),
            J("RightWrist"),
            J("RFingers"),
            "rhand",
            z,
        ),
    ]
}

impl NameMap {
    /// The CMU BVH naming (cgspeed conversion: Hips, LeftHip, …, LFingers).
    pub fn cmu_bvh() -> NameMap {
        let mut bones = cmu_bvh_legs_and_spine();
        bones.extend(cmu_bvh_head_and_arms());
        NameMap {
            name: "CMU BVH",
            legs: ["LeftHip", "RightHip", "LeftKnee", "LeftAnkle", "LeftToe"],
            bones,
        }
    }

    /// The CMU ASF naming (root, lfemur, …, lfingers); joints sit at the start of their bone.
    pub fn cmu_asf() -> NameMap {
        use SrcPoint::{End, Joint as J};
        use TgtPoint::{Dir, Joint as T};
        let (y, z) = (DVec3::Y, DVec3::Z);
        NameMap {
            name: "CMU ASF",
            legs: ["lfemur", "rfemur", "ltibia", "lfoot", "ltoes"],
            bones: vec![
                bone(0, 1, T(2), J("lfemur"), J("rfemur"), "root", y),
                bone(1, 1, T(4), J("lfemur"), J("ltibia"), "lfemur", z),
                bone(2, 2, T(5), J("rfemur"), J("rtibia"), "rfemur", z),
                bone(3, 3, T(6), J("lowerback"), J("upperback"), "lowerback", z),
                bone(4, 4, T(7), J("ltibia"), J("lfoot"), "ltibia", z),
                bone(5, 5, T(8), J("rtibia"), J("rfoot"), "rtibia", z),
                bone(6, 6, T(9), J("upperback"), J("thorax"), "upperback", z),
                bone(7, 7, T(10), J("lfoot"), J("ltoes"), "lfoot", y),
                bone(8, 8, T(11), J("rfoot"), J("rtoes"), "rfoot", y),
                bone(9, 9, T(12), J("thorax"), J("lowerneck"), "thorax", z),
                bone(10, 10, Dir(z), J("ltoes"), End("ltoes"), "ltoes", y),
                bone(11, 11, Dir(z), J("rtoes"), End("rtoes"), "rtoes", y),
                bone(12, 12, T(15), J("lowerneck"), J("head"), "upperneck", z),
                bone(13, 13, T(16), J("lclavicle"), J("lhumerus"), "lclavicle", z),
                bone(14, 14, T(17), J("rclavicle"), J("rhumerus"), "rclavicle", z),
                bone(15, 15, Dir(y), J("head"), End("head"), "head", z),
                bone(16, 16, T(18), J("lhumerus"), J("lradius"), "lhumerus", z),
                bone(17, 17, T(19), J("rhumerus"), J("rradius"), "rhumerus", z),
                bone(18, 18, T(20), J("lradius"), J("lwrist"), "lradius", z),
                bone(19, 19, T(21), J("rradius"), J("rwrist"), "rradius", z),
                bone(
                    20,
                    20,
                    T(LEFT_MIDDLE1),
                    J("lwrist"),
                    J("lfingers"),
                    "lhand",
                    z,
                ),
                bone(
                    21,
                    21,
                    T(RIGHT_MIDDLE1),
                    J("rwrist"),
                    J("rfingers"),
                    "rhand",
                    z,
                ),
            ],
        }
    }

    /// The map whose joint names the skeleton has (BVH first, then ASF).
    pub fn detect(motion: &SkeletonMotion, what: &str) -> Result<NameMap> {
        let maps = [NameMap::cmu_bvh(), NameMap::cmu_asf()];
        let mut best: Option<(usize, &NameMap, Vec<String>)> = None;
        for m in &maps {
            let missing = m.missing(motion);
            if missing.is_empty() {
                return Ok(m.clone());
            }
            if best.as_ref().is_none_or(|b| missing.len() < b.0) {
                best = Some((missing.len(), m, missing));
            }
        }
        let (_, m, missing) = best.ok_or_else(|| invalid(what, "no name map"))?;
        Err(unknown_joints(what, m, missing, motion))
    }

    fn missing(&self, motion: &SkeletonMotion) -> Vec<String> {
        let sk = &motion.skeleton;
        let mut names: Vec<&str> = self.legs.to_vec();
        for b in &self.bones {
            for p in [b.src_from, b.src_to] {
                names.push(match p {
                    SrcPoint::Joint(n) | SrcPoint::End(n) => n,
                });
            }
            names.push(b.drv);
        }
        let mut missing: Vec<String> = Vec::new();
        for n in names {
            if sk.index_of(n).is_none() && !missing.iter().any(|m| m == n) {
                missing.push(n.to_string());
            }
        }
        for b in &self.bones {
            if let SrcPoint::End(n) = b.src_to
                && let Some(i) = sk.index_of(n)
                && sk.joints[i].end_site.is_none()
            {
                missing.push(format!("{n} (end site)"));
            }
        }
        missing
    }
}

struct Resolved {
    map: BoneMap,
    from: usize,
    to: (usize, bool),
    drv: usize,
    correction_rest: DMat3, // F(a_tgt_rest, s)ᵀ
}

fn src_point(m: &SkeletonMotion, pose: &Pose, p: (usize, bool)) -> DVec3 {
    if p.1 {
        m.end_site_m(pose, p.0).unwrap_or(pose.positions_m[p.0])
    } else {
        pose.positions_m[p.0]
    }
}

/// Result of a retargeting: the SMPL-X motion (Z-up) and per-frame diagnostics.
#[derive(Clone, Debug)]
pub struct Retargeted {
    pub motion: SmplxMotion,
    /// Mean angle (radians) between source bones and posed target bones, per frame.
    pub bone_error_rad: Vec<f64>,
}

/// Retargets a CMU skeleton motion onto `target`. The output has the source frame rate.
pub fn retarget(
    src: &SkeletonMotion,
    target: &TargetSkeleton,
    map: &NameMap,
    what: &str,
) -> Result<Retargeted> {
    let missing = map.missing(src);
    if !missing.is_empty() {
        return Err(unknown_joints(what, map, missing, src));
    }
    let sk = &src.skeleton;
    let rest = sk.rest_positions_m();
    let legs = map.legs.map(|n| src_index(sk, n));
    check_rest_orientation(&rest, legs, what)?;
    let tj = &target.rest_joints;
    let resolved = resolve_bones(map, sk, tj);
    check_rest_lengths(&resolved, sk, &rest, what)?;
    let [lh, rh, lk, la, _] = legs;
    let scale = leg_scale(&rest, [lh, lk, la], tj);
    let (globals, pelvis, errors) = pose_frames(src, target, &resolved, [lh, rh], scale);
    let dy = floor_shift(target, &globals, &pelvis);
    let m = smplx_motion(&globals, &pelvis, dy, src.fps, tj);
    let motion = m.convert_up(UpAxis::Z, tj[0]);
    motion.validate(what)?;
    Ok(Retargeted {
        motion,
        bone_error_rad: errors,
    })
}

/// The error for source joints that `map` needs but `motion` lacks.
fn unknown_joints(
    what: &str,
    map: &NameMap,
    missing: Vec<String>,
    motion: &SkeletonMotion,
) -> MotionError {
    MotionError::UnknownJoints {
        what: what.into(),
        map: map.name.into(),
        missing,
        present: motion
            .skeleton
            .joints
            .iter()
            .map(|j| j.name.as_str())
            .collect::<Vec<_>>()
            .join(", "),
    }
}

/// The index of source joint `n` (0 if absent: the map was checked).
fn src_index(sk: &Skeleton, n: &str) -> usize {
    sk.index_of(n).unwrap_or(0)
}

/// A source point as (joint index, whether it is the joint's end site).
fn src_point_index(sk: &Skeleton, p: SrcPoint) -> (usize, bool) {
    match p {
        SrcPoint::Joint(n) => (src_index(sk, n), false),
        SrcPoint::End(n) => (src_index(sk, n), true),
    }
}

/// The rest position (metres) of a source point, given the rest joint positions `rest`.
fn rest_point(sk: &Skeleton, rest: &[DVec3], p: (usize, bool)) -> DVec3 {
    if p.1 {
        rest[p.0] + sk.joints[p.0].end_site.unwrap_or(DVec3::ZERO) * sk.metres_per_unit
    } else {
        rest[p.0]
    }
}

/// Checks that the source rest pose is Y-up, facing +Z with left = +X, from the leg joints
/// (left hip, right hip, left knee, left ankle, left toe).
fn check_rest_orientation(rest: &[DVec3], legs: [usize; 5], what: &str) -> Result<()> {
    let [lh, rh, lk, la, lt] = legs;
    if rest[lh].x <= rest[rh].x || rest[lk].y >= rest[lh].y || rest[lt].z <= rest[la].z {
        return Err(invalid(
            what,
            "source rest pose is not Y-up, facing +Z with left = +X (as CMU); not supported",
        ));
    }
    Ok(())
}

/// The map's bones with their source joints resolved and their rest correction `F(a_tgt_rest, s)ᵀ`.
fn resolve_bones(map: &NameMap, sk: &Skeleton, tj: &[DVec3]) -> Vec<Resolved> {
    map.bones
        .iter()
        .map(|b| {
            let a_t = match b.target_to {
                TgtPoint::Joint(c) => tj[c] - tj[b.target_from],
                TgtPoint::Dir(d) => d,
            };
            Resolved {
                map: *b,
                from: src_point_index(sk, b.src_from).0,
                to: src_point_index(sk, b.src_to),
                drv: src_index(sk, b.drv),
                correction_rest: frame(a_t, b.secondary).transpose(),
            }
        })
        .collect()
}

/// Checks that every source bone has a non-zero rest length.
fn check_rest_lengths(
    resolved: &[Resolved],
    sk: &Skeleton,
    rest: &[DVec3],
    what: &str,
) -> Result<()> {
    for r in resolved {
        let a = rest_point(sk, rest, r.to) - rest[r.from];
        if a.length() < 1e-6 {
            return Err(invalid(
                what,
                format!(
                    "source bone for SMPL-X `{}` has zero rest length",
                    SMPLX_BODY_JOINTS[r.map.target]
                ),
            ));
        }
    }
    Ok(())
}

/// The leg-length ratio target/source (hip–knee–ankle); `src_leg` is (left hip, knee, ankle).
fn leg_scale(rest: &[DVec3], src_leg: [usize; 3], tj: &[DVec3]) -> f64 {
    let [lh, lk, la] = src_leg;
    let src_leg = (rest[lk] - rest[lh]).length() + (rest[la] - rest[lk]).length();
    let tgt_leg = (tj[4] - tj[1]).length() + (tj[7] - tj[4]).length();
    tgt_leg / src_leg
}

/// Per frame: the target global rotations, the pelvis position (before the vertical shift) and
/// the mean bone error; `hips` are the source (left, right) hip joints.
fn pose_frames(
    src: &SkeletonMotion,
    target: &TargetSkeleton,
    resolved: &[Resolved],
    hips: [usize; 2],
    scale: f64,
) -> (Vec<[DMat3; 22]>, Vec<DVec3>, Vec<f64>) {
    let tj = &target.rest_joints;
    let [lh, rh] = hips;
    let n = src.num_frames();
    let mut globals: Vec<[DMat3; 22]> = Vec::with_capacity(n);
    let mut pelvis: Vec<DVec3> = Vec::with_capacity(n);
    let mut errors = Vec::with_capacity(n);
    let tgt_hipmid_rel = (tj[1] + tj[2]) * 0.5 - tj[0];
    for t in 0..n {
        let pose = src.pose(t);
        let g = frame_globals(src, &pose, resolved);
        let hipmid = (pose.positions_m[lh] + pose.positions_m[rh]) * 0.5 * scale;
        let p0 = hipmid - g[0] * tgt_hipmid_rel;
        let posed = target.body_fk(&g, p0);
        errors.push(mean_bone_error(src, &pose, resolved, &g, &posed, tj));
        globals.push(g);
        pelvis.push(p0);
    }
    (globals, pelvis, errors)
}

/// The target global rotations of one source pose: `G_j = F(a_src, G_drv·s) · F(a_tgt_rest, s)ᵀ`.
fn frame_globals(src: &SkeletonMotion, pose: &Pose, resolved: &[Resolved]) -> [DMat3; 22] {
    let mut g = [DMat3::IDENTITY; 22];
    for r in resolved {
        let a = src_point(src, pose, r.to) - pose.positions_m[r.from];
        let s = pose.rotations[r.drv] * r.map.secondary;
        g[r.map.target] = frame(a, s) * r.correction_rest;
    }
    g
}

/// The mean angle between the source bones of `pose` and the target bones posed by `g`.
fn mean_bone_error(
    src: &SkeletonMotion,
    pose: &Pose,
    resolved: &[Resolved],
    g: &[DMat3; 22],
    posed: &[DVec3; 22],
    tj: &[DVec3],
) -> f64 {
    let mut e = 0.0;
    for r in resolved {
        let a = (src_point(src, pose, r.to) - pose.positions_m[r.from]).normalize();
        let b = match r.map.target_to {
            TgtPoint::Joint(c) if c < 22 => (posed[c] - posed[r.map.target_from]).normalize(),
            TgtPoint::Joint(c) => {
                (g[r.map.target_from] * (tj[c] - tj[r.map.target_from])).normalize()
            }
            TgtPoint::Dir(d) => (g[r.map.target_from] * d).normalize(),
        };
        e += a.dot(b).clamp(-1.0, 1.0).acos();
    }
    e / resolved.len() as f64
}

/// The vertical shift that puts the lowest foot joint of the clip at its rest height above the
/// sole.
fn floor_shift(target: &TargetSkeleton, globals: &[[DMat3; 22]], pelvis: &[DVec3]) -> f64 {
    let tj = &target.rest_joints;
    let feet = [7usize, 8, 10, 11];
    let rest_foot = feet.iter().map(|&j| tj[j].y).fold(f64::INFINITY, f64::min) - target.sole_y;
    let mut lowest = f64::INFINITY;
    for (g, p) in globals.iter().zip(pelvis) {
        let posed = target.body_fk(g, *p);
        for &j in &feet {
            lowest = lowest.min(posed[j].y);
        }
    }
    rest_foot - lowest
}

/// The Y-up SMPL-X motion of the global rotations and pelvis positions, shifted up by `dy`.
fn smplx_motion(
    globals: &[[DMat3; 22]],
    pelvis: &[DVec3],
    dy: f64,
    fps: f64,
    tj: &[DVec3],
) -> SmplxMotion {
    let n = globals.len();
    let mut m = SmplxMotion::zeros(n, fps, Gender::Neutral, vec![0.0; 10], UpAxis::Y);
    for (t, g) in globals.iter().enumerate() {
        m.global_orient[3 * t..3 * t + 3].copy_from_slice(&mat3_to_axis_angle(g[0]).to_array());
        for j in 1..22 {
            let p = SMPLX_BODY_PARENTS[j] as usize;
            let l = g[p].transpose() * g[j];
            m.body_pose[63 * t + 3 * (j - 1)..63 * t + 3 * j]
                .copy_from_slice(&mat3_to_axis_angle(l).to_array());
        }
        let tr = pelvis[t] + DVec3::new(0.0, dy, 0.0) - tj[0];
        m.transl[3 * t..3 * t + 3].copy_from_slice(&tr.to_array());
    }
    m
}

/// Global rotations of the 22 body joints of frame `t` of a SMPL-X motion.
pub fn body_globals(m: &SmplxMotion, t: usize) -> [DMat3; 22] {
    let mut g = [DMat3::IDENTITY; 22];
    let go = &m.global_orient[3 * t..3 * t + 3];
    g[0] = axis_angle_to_mat3(DVec3::new(go[0], go[1], go[2]));
    for j in 1..22 {
        let b = &m.body_pose[63 * t + 3 * (j - 1)..63 * t + 3 * j];
        g[j] = g[SMPLX_BODY_PARENTS[j] as usize] * axis_angle_to_mat3(DVec3::new(b[0], b[1], b[2]));
    }
    g
}

/// Posed body joints `[22]` of frame `t` of a SMPL-X motion on `target` (in the motion's world).
pub fn posed_body_joints(m: &SmplxMotion, target: &TargetSkeleton, t: usize) -> [DVec3; 22] {
    let g = body_globals(m, t);
    let tr = DVec3::new(m.transl[3 * t], m.transl[3 * t + 1], m.transl[3 * t + 2]);
    target.body_fk(&g, target.rest_joints[0] + tr)
}

/// Options of [`import_cmu`].
#[derive(Clone, Copy, Debug)]
pub struct ImportOptions {
    /// Metres per BVH unit (ASF files state their own unit).
    pub bvh_metres_per_unit: f64,
    /// Frame rate of AMC files (they store none).
    pub amc_fps: f64,
    /// Output frame rate (`None`: the source rate).
    pub out_fps: Option<f64>,
}

impl Default for ImportOptions {
    fn default() -> Self {
        ImportOptions {
            bvh_metres_per_unit: crate::bvh::CMU_METRES_PER_UNIT,
            amc_fps: 120.0,
            out_fps: Some(30.0),
        }
    }
}

/// Reads a CMU BVH file, or an ASF skeleton with its AMC motion, and retargets it onto the body
/// model `model` (SMPL-X layout `.npz`, betas 0). Returns the Z-up SMPL-X motion at
/// `opts.out_fps` and the per-frame bone-direction error at the source rate.
pub fn import_cmu(
    from: &Path,
    amc: Option<&Path>,
    model: &Path,
    opts: &ImportOptions,
) -> Result<Retargeted> {
    let ext = from
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    let src = match (ext.as_deref(), amc) {
        (Some("bvh"), None) => {
            crate::bvh::read_bvh(
                from,
                &crate::bvh::BvhOptions {
                    metres_per_unit: opts.bvh_metres_per_unit,
                },
            )?
            .motion
        }
        (Some("bvh"), Some(_)) => {
            return Err(invalid(
                from.display().to_string(),
                "an AMC motion goes with an .asf skeleton, not a .bvh file",
            ));
        }
        (Some("asf"), Some(a)) => {
            let asf = crate::asf::read_asf(from)?;
            crate::asf::read_amc(a, &asf, &crate::asf::AmcOptions { fps: opts.amc_fps })?
        }
        (Some("asf"), None) => {
            return Err(invalid(
                from.display().to_string(),
                "an .asf skeleton needs its motion: pass the .amc file",
            ));
        }
        _ => {
            return Err(invalid(
                from.display().to_string(),
                "expected a .bvh or an .asf file",
            ));
        }
    };
    let what = from.display().to_string();
    let map = NameMap::detect(&src, &what)?;
    let target = TargetSkeleton::from_smplx_npz(model, &[])?;
    let mut r = retarget(&src, &target, &map, &what)?;
    if let Some(f) = opts.out_fps {
        r.motion = crate::clips::to_fps(&r.motion, f)?;
    }
    Ok(r)
}
