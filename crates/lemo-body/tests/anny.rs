//! The shipped Anny body: loads with its extra vertex joints (fixtures/anny/make_vertex_ids.py),
//! which sit where their names say in the rest pose (Y-up, facing +Z, left = +X).
#![allow(clippy::unwrap_used)]

use std::path::PathBuf;

use lemo_body::{BodyModel, BodyParams, LoadOptions, VERTEX_JOINT_NAMES};

#[test]
fn anny_extra_joints_are_anatomical() {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../fixtures/anny/anny_smplx55_tpose.npz");
    let model = BodyModel::load(
        &path,
        &LoadOptions {
            kind: tch::Kind::Double,
            ..LoadOptions::default()
        },
    )
    .unwrap();
    assert_eq!(model.num_vertices(), 13718);
    assert_eq!(model.num_output_joints(), 55 + 21);
    assert!(!model.has_pose_blend_shapes());
    let out = model.forward(&BodyParams::default()).unwrap();
    let j =
        |i: usize| -> [f64; 3] { [0, 1, 2].map(|c| out.joints.double_value(&[0, i as i64, c])) };
    let extra = |name: &str| j(55 + VERTEX_JOINT_NAMES.iter().position(|n| *n == name).unwrap());
    let (head, l_eye, l_wrist, l_foot) = (j(15), j(23), j(20), j(10));
    let nose = extra("nose");
    assert!(nose[2] > l_eye[2] && nose[0].abs() < 0.02, "nose {nose:?}");
    let le = extra("leye");
    assert!(
        (le[0] - l_eye[0]).abs() < 0.03 && (le[1] - l_eye[1]).abs() < 0.03,
        "left eye {le:?}"
    );
    assert!(extra("lear")[0] > 0.05 && extra("rear")[0] < -0.05);
    assert!((extra("lear")[1] - head[1]).abs() < 0.1);
    for side in ["L", "R"] {
        let s = if side == "L" { 1.0 } else { -1.0 };
        let (big, small, heel) = (
            extra(&format!("{side}BigToe")),
            extra(&format!("{side}SmallToe")),
            extra(&format!("{side}Heel")),
        );
        assert!(
            big[2] > heel[2] + 0.15 && small[2] > heel[2] + 0.15,
            "{side} toes in front of the heel"
        );
        assert!(s * big[0] < s * small[0], "{side} big toe is medial");
        assert!(heel[1] < l_foot[1] + 0.05, "{side} heel near the floor");
    }
    for f in ["thumb", "index", "middle", "ring", "pinky"] {
        let l = extra(&format!("l{f}"));
        let r = extra(&format!("r{f}"));
        assert!(
            l[0] > l_wrist[0] + 0.05 && r[0] < -l_wrist[0] - 0.05,
            "{f} tips beyond the wrists"
        );
    }
}
