//! Vertex sets: the Anny fixtures, and the built-in SMPL-X foot lists against LEMO's masks
//! (vendored in fixtures/lemo) resolved in CPython set order.
#![allow(clippy::unwrap_used)]

use lemo_scene::segments::{ContactVertexSets, SMPLX_FOOT_PARTS, load_segment};

#[test]
fn anny_fixture_sets() {
    let root = lemo_testkit::fixtures().join("anny");
    let s = ContactVertexSets::load(
        &root.join("body_segments"),
        Some(&root.join("foot_verts")),
        13718,
    )
    .unwrap();
    let legs = load_segment(&root.join("body_segments/L_Leg.json"), 13718)
        .unwrap()
        .len()
        + load_segment(&root.join("body_segments/R_Leg.json"), 13718)
            .unwrap()
            .len()
        + load_segment(&root.join("body_segments/gluteus.json"), 13718)
            .unwrap()
            .len();
    assert!(s.friction.len() <= legs && !s.friction.is_empty());
    assert!(s.friction.windows(2).all(|w| w[0] < w[1]));
    assert!(s.contact.len() >= s.friction.len());
    assert_eq!(s.foot_parts.len(), 4);
    assert!(s.foot_parts.iter().all(|p| !p.is_empty()));
    // Ids are checked against the model size; SMPL-X lists need a SMPL-X model.
    assert!(
        load_segment(&root.join("body_segments/L_Leg.json"), 100)
            .unwrap_err()
            .to_string()
            .contains("outside")
    );
    assert!(ContactVertexSets::load(&root.join("body_segments"), None, 13718).is_err());
}

#[test]
fn python_smplx_foot_lists_match_lemo_masks_in_cpython_set_order() {
    let lemo = lemo_testkit::lemo_fixtures();
    let python = lemo_testkit::python().unwrap();
    assert_eq!(SMPLX_FOOT_PARTS.map(|p| p.len()), [32, 34, 57, 49]);
    let code = r#"
import json, sys, numpy as np
d = sys.argv[1]
res = {}
for side, leg in (("left", "L_Leg"), ("right", "R_Leg")):
    s = np.asarray(list(set(json.load(open(f"{d}/body_segments/{leg}.json"))["verts_ind"])))
    for part in ("heel", "toe"):
        m = np.load(f"{d}/foot_verts_id/{side}_{part}_verts_id.npy")
        res[f"{side}_{part}"] = sorted(int(x) for x in s[m])
print(json.dumps([res["left_heel"], res["right_heel"], res["left_toe"], res["right_toe"]]))
"#;
    let out = std::process::Command::new(python)
        .arg("-c")
        .arg(code)
        .arg(&lemo)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let want: Vec<Vec<i64>> = serde_json::from_slice(&out.stdout).unwrap();
    for (k, w) in want.iter().enumerate() {
        assert_eq!(&SMPLX_FOOT_PARTS[k].to_vec(), w, "part {k}");
    }
    // And the friction set of the SMPL-X segments is LEMO's 307 vertices.
    let s = ContactVertexSets::load(&lemo.join("body_segments"), None, 10475).unwrap();
    assert_eq!(s.friction.len(), 307);
    assert_eq!(s.contact.len(), 1121);
}
