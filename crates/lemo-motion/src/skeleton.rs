//! A joint hierarchy with per-frame local rotations (the common form of BVH and ASF/AMC motion)
//! and its forward kinematics in f64.
//!
//! Conventions: a joint's `offset` is its rest position relative to its parent joint, in the rest
//! axes of the source file (rest rotations are identity, so rest axes = world axes at rest), in
//! source length units. A frame gives each joint a local rotation `L_j` and a local translation
//! `t_j` (= offset, plus position channels where the file has them). Forward kinematics:
//! `G_j = G_parent · L_j`, `p_j = p_parent + G_parent · t_j` (column vectors).

use glam::{DMat3, DVec3};

use crate::{Result, invalid};

/// One joint of a [`Skeleton`].
#[derive(Clone, Debug, PartialEq)]
pub struct Joint {
    pub name: String,
    /// Index of the parent joint (`None` for the root). Parents always precede children.
    pub parent: Option<usize>,
    /// Rest offset from the parent joint (source units, rest axes).
    pub offset: DVec3,
    /// Rest offset of the end of a leaf bone (BVH `End Site`, ASF leaf bone tip), if any.
    pub end_site: Option<DVec3>,
}

/// A joint hierarchy in source units.
#[derive(Clone, Debug, PartialEq)]
pub struct Skeleton {
    pub joints: Vec<Joint>,
    /// Metres per source length unit (e.g. 0.056444 for CMU: 1/0.45 inch).
    pub metres_per_unit: f64,
}

impl Skeleton {
    pub fn len(&self) -> usize {
        self.joints.len()
    }
    pub fn is_empty(&self) -> bool {
        self.joints.is_empty()
    }
    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.name == name)
    }
    /// Indices of the children of joint `j`.
    pub fn children(&self, j: usize) -> Vec<usize> {
        self.joints
            .iter()
            .enumerate()
            .filter(|(_, c)| c.parent == Some(j))
            .map(|(i, _)| i)
            .collect()
    }
    /// Checks that parents precede children and values are finite.
    pub fn validate(&self, what: &str) -> Result<()> {
        if self.joints.is_empty() {
            return Err(invalid(what, "skeleton has no joints"));
        }
        if !(self.metres_per_unit.is_finite() && self.metres_per_unit > 0.0) {
            return Err(invalid(
                what,
                format!("metres per unit {} must be positive", self.metres_per_unit),
            ));
        }
        for (i, j) in self.joints.iter().enumerate() {
            if let Some(p) = j.parent {
                if p >= i {
                    return Err(invalid(
                        what,
                        format!("joint `{}` comes before its parent", j.name),
                    ));
                }
            } else if i != 0 {
                return Err(invalid(
                    what,
                    format!(
                        "joint `{}` has no parent but is not the first joint",
                        j.name
                    ),
                ));
            }
            if !j.offset.is_finite() {
                return Err(invalid(
                    what,
                    format!("joint `{}` has a non-finite offset", j.name),
                ));
            }
        }
        Ok(())
    }

    /// Rest joint positions in metres (all rotations identity, root at the origin + its offset).
    pub fn rest_positions_m(&self) -> Vec<DVec3> {
        let mut p = vec![DVec3::ZERO; self.len()];
        for (i, j) in self.joints.iter().enumerate() {
            p[i] = j.parent.map_or(DVec3::ZERO, |q| p[q]) + j.offset * self.metres_per_unit;
        }
        p
    }
}

/// A skeleton animated over frames.
#[derive(Clone, Debug)]
pub struct SkeletonMotion {
    pub skeleton: Skeleton,
    pub fps: f64,
    /// Local rotations, frame-major: `[frame * J + joint]`.
    pub local_rotations: Vec<DMat3>,
    /// Local translations (source units), frame-major; equal to the offsets for joints without
    /// position channels.
    pub local_translations: Vec<DVec3>,
}

/// Posed joints of one frame.
#[derive(Clone, Debug)]
pub struct Pose {
    /// Joint positions in metres (source axes).
    pub positions_m: Vec<DVec3>,
    /// Global joint rotations (source axes).
    pub rotations: Vec<DMat3>,
}

impl SkeletonMotion {
    /// Builds a motion, checking the sizes.
    pub fn new(
        skeleton: Skeleton,
        fps: f64,
        local_rotations: Vec<DMat3>,
        local_translations: Vec<DVec3>,
        what: &str,
    ) -> Result<Self> {
        skeleton.validate(what)?;
        crate::amass::check_fps(what, fps)?;
        let j = skeleton.len();
        if !local_rotations.len().is_multiple_of(j)
            || local_rotations.len() != local_translations.len()
            || local_rotations.is_empty()
        {
            return Err(invalid(
                what,
                format!(
                    "{} rotations and {} translations do not make whole frames of {j} joints",
                    local_rotations.len(),
                    local_translations.len()
                ),
            ));
        }
        let m = SkeletonMotion {
            skeleton,
            fps,
            local_rotations,
            local_translations,
        };
        // finite offsets and angles can still overflow in the kinematics (lengths of 1e308)
        if let Some(t) = (0..m.num_frames()).find(|&t| {
            let p = m.pose(t);
            !(p.positions_m.iter().all(|x| x.is_finite())
                && p.rotations.iter().all(|r| r.is_finite()))
        }) {
            return Err(invalid(
                what,
                format!(
                    "frame {t}: the joint positions are not finite (offsets or translations too large)"
                ),
            ));
        }
        Ok(m)
    }

    pub fn num_frames(&self) -> usize {
        self.local_rotations.len() / self.skeleton.len()
    }

    /// Forward kinematics of frame `t` (panics if `t` is out of range: an internal index).
    pub fn pose(&self, t: usize) -> Pose {
        let nj = self.skeleton.len();
        let s = self.skeleton.metres_per_unit;
        let mut positions_m = vec![DVec3::ZERO; nj];
        let mut rotations = vec![DMat3::IDENTITY; nj];
        for (i, joint) in self.skeleton.joints.iter().enumerate() {
            let l = self.local_rotations[t * nj + i];
            let tr = self.local_translations[t * nj + i] * s;
            match joint.parent {
                None => {
                    rotations[i] = l;
                    positions_m[i] = tr;
                }
                Some(p) => {
                    rotations[i] = rotations[p] * l;
                    positions_m[i] = positions_m[p] + rotations[p] * tr;
                }
            }
        }
        Pose {
            positions_m,
            rotations,
        }
    }

    /// Joint positions (metres) of every frame, frame-major.
    pub fn positions_m(&self) -> Vec<DVec3> {
        (0..self.num_frames())
            .flat_map(|t| self.pose(t).positions_m)
            .collect()
    }

    /// End-site position (metres) of joint `j` in `pose`, if it has one.
    pub fn end_site_m(&self, pose: &Pose, j: usize) -> Option<DVec3> {
        let e = self.skeleton.joints[j].end_site?;
        Some(pose.positions_m[j] + pose.rotations[j] * e * self.skeleton.metres_per_unit)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fk_of_a_two_bone_chain() {
        let sk = Skeleton {
            joints: vec![
                Joint {
                    name: "root".into(),
                    parent: None,
                    offset: DVec3::ZERO,
                    end_site: None,
                },
                Joint {
                    name: "a".into(),
                    parent: Some(0),
                    offset: DVec3::new(0.0, 2.0, 0.0),
                    end_site: None,
                },
                Joint {
                    name: "b".into(),
                    parent: Some(1),
                    offset: DVec3::new(0.0, 2.0, 0.0),
                    end_site: Some(DVec3::new(1.0, 0.0, 0.0)),
                },
            ],
            metres_per_unit: 0.5,
        };
        let r90 = DMat3::from_rotation_z(std::f64::consts::FRAC_PI_2);
        let rots = vec![DMat3::IDENTITY, r90, DMat3::IDENTITY];
        let tr = vec![
            DVec3::new(2.0, 0.0, 0.0),
            DVec3::new(0.0, 2.0, 0.0),
            DVec3::new(0.0, 2.0, 0.0),
        ];
        let m = SkeletonMotion::new(sk, 30.0, rots, tr, "test").expect("valid");
        let p = m.pose(0);
        assert!((p.positions_m[1] - DVec3::new(1.0, 1.0, 0.0)).length() < 1e-12);
        // joint a rotated 90° about z: its child offset (0,2,0) → (-2,0,0) · 0.5
        assert!((p.positions_m[2] - DVec3::new(0.0, 1.0, 0.0)).length() < 1e-12);
        let e = m.end_site_m(&p, 2).expect("end site");
        assert!((e - DVec3::new(0.0, 1.5, 0.0)).length() < 1e-12);
    }

    #[test]
    fn bad_frame_counts_are_rejected() {
        let sk = Skeleton {
            joints: vec![Joint {
                name: "r".into(),
                parent: None,
                offset: DVec3::ZERO,
                end_site: None,
            }],
            metres_per_unit: 1.0,
        };
        assert!(
            SkeletonMotion::new(
                sk.clone(),
                0.0,
                vec![DMat3::IDENTITY],
                vec![DVec3::ZERO],
                "x"
            )
            .is_err()
        );
        assert!(SkeletonMotion::new(sk.clone(), 30.0, vec![DMat3::IDENTITY], vec![], "x").is_err());
        // finite translations whose sum overflows
        let two = Skeleton {
            joints: vec![
                sk.joints[0].clone(),
                Joint {
                    name: "c".into(),
                    parent: Some(0),
                    offset: DVec3::new(1e308, 0.0, 0.0),
                    end_site: None,
                },
            ],
            metres_per_unit: 10.0,
        };
        let e = SkeletonMotion::new(
            two,
            30.0,
            vec![DMat3::IDENTITY; 2],
            vec![DVec3::ZERO, DVec3::new(1e308, 0.0, 0.0)],
            "x.bvh",
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("x.bvh") && e.contains("frame 0"), "{e}");
    }
}
