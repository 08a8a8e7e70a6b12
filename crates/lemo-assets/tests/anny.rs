//! The Anny marker sets, foot sets and contact segments: LEMO's names and order, anatomical
//! placement checks, and the shipped fixtures equal the generator's output.
#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};

use glam::DVec3;
use lemo_assets::anny::{
    MARKER_NAMES_81, MeshBody, Segment, contact_assets, marker_defs, marker_json, place_markers,
};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn model() -> PathBuf {
    repo().join("fixtures/anny/anny_smplx55_tpose.npz")
}

/// Marker names of a LEMO/SOMA marker JSON, in file order.
fn names_in_order(text: &str) -> Vec<String> {
    let start = text.find("\"indices\"").expect("indices");
    let open = start + text[start..].find('{').expect("{") + 1;
    let body = &text[open..open + text[open..].find('}').expect("}")];
    body.split(',')
        .filter_map(|p| p.split('"').nth(1).map(str::to_string))
        .collect()
}

#[test]
fn markers_have_lemo_names_and_sit_where_the_names_say() {
    let lemo = lemo_testkit::lemo_fixtures();
    let l67 = names_in_order(&std::fs::read_to_string(lemo.join("SSM2.json")).expect("SSM2"));
    let l81 = names_in_order(
        &std::fs::read_to_string(lemo.join("SSM2_withhand.json")).expect("SSM2_withhand"),
    );
    assert_eq!(l81, MARKER_NAMES_81.to_vec());
    assert_eq!(l67, MARKER_NAMES_81[..67].to_vec());
    let body = MeshBody::from_smplx_npz(&model()).expect("anny");
    assert_eq!(body.vertices.len(), 13718);
    let m = place_markers(&body, &marker_defs()).expect("place");
    assert_eq!(
        m.iter().map(|x| x.0.as_str()).collect::<Vec<_>>(),
        MARKER_NAMES_81.to_vec()
    );
    let mut ids: Vec<usize> = m.iter().map(|x| x.1).collect();
    ids.sort_unstable();
    ids.dedup();
    assert_eq!(ids.len(), 81, "no vertex used twice");
    let p = |n: &str| body.vertices[m.iter().find(|x| x.0 == n).expect(n).1];
    let jt = &body.joints;
    for (name, _) in &m {
        let x = p(name).x;
        let side = if name.starts_with('L') {
            1.0
        } else if name.starts_with('R') {
            -1.0
        } else {
            0.0
        };
        match side {
            s if s != 0.0 => assert!(x * s > 0.02, "{name} on its side (x = {x})"),
            _ if !name.starts_with("CHN") && !name.starts_with("MTH") => {
                assert!(x.abs() < 0.01, "{name} on the midline")
            }
            _ => {}
        }
        // mirror twins
        if let Some(rest) = name.strip_prefix('L') {
            let twin = format!("R{rest}");
            if MARKER_NAMES_81.contains(&twin.as_str()) {
                let a = p(name);
                let b = p(&twin);
                assert!(
                    (DVec3::new(-a.x, a.y, a.z) - b).length() < 0.01,
                    "{name}/{twin} mirror"
                );
            }
        }
    }
    // anatomical order along the body
    assert!(
        p("LHEE").z < jt[7].z && p("LHEE").y < jt[7].y,
        "heel behind and below the ankle"
    );
    assert!(p("LTOE").z > jt[7].z + 0.08, "toe in front");
    assert!(
        p("LANK").x > jt[7].x && p("LKNE").x > jt[4].x && p("LKNI").x < jt[4].x,
        "lateral/medial"
    );
    assert!(
        p("LFHD").y > jt[15].y && p("LFHD").z > p("LBHD").z,
        "front/back head"
    );
    assert!(p("CLAV").z > p("C7").z && p("STRN").z > p("T8").z && p("MBLLY").z > 0.05);
    assert!(p("LSHO").y > jt[16].y && p("LELB").y > p("LELBIN").y);
    assert!(
        p("LIWR").z > p("LOWR").z,
        "thumb side in front with palms down"
    );
    assert!(
        p("LMID3").x > p("LFIN").x && p("LFIN").x > p("LIWR").x,
        "hand chain"
    );
    assert!(p("LBUM").z < jt[0].z && p("LFWT").z > jt[0].z && p("LBWT").z < jt[0].z);
    assert!(p("RBUSTLO").y < p("LBUST").y - 0.03);
    assert!(
        p("LTHI").y < jt[1].y
            && p("LTHI").y > jt[4].y
            && p("LTIB").y < jt[4].y
            && p("LTIB").y > jt[7].y
    );
}

#[test]
fn foot_sets_and_segments_are_anatomical() {
    let body = MeshBody::from_smplx_npz(&model()).expect("anny");
    let c = contact_assets(&body);
    let floor = body
        .vertices
        .iter()
        .map(|v| v.y)
        .fold(f64::INFINITY, f64::min);
    for (side, heel, toe, leg) in [
        (1.0, &c.left_heel, &c.left_toe, &c.segments[0].1),
        (-1.0, &c.right_heel, &c.right_toe, &c.segments[1].1),
    ] {
        assert!(
            heel.len() >= 15 && toe.len() >= 30,
            "{} / {}",
            heel.len(),
            toe.len()
        );
        assert!(
            heel.iter().all(|h| !toe.contains(h)),
            "heel and toe disjoint"
        );
        assert!(
            heel.iter()
                .chain(toe.iter())
                .all(|v| leg.verts_ind.contains(v)),
            "both inside the sole"
        );
        assert!(
            leg.verts_ind.len() > heel.len() + toe.len(),
            "an arch in neither set, as LEMO"
        );
        for &v in leg.verts_ind.iter() {
            let p = body.vertices[v];
            assert!(p.x * side > 0.0 && p.y < floor + 0.02);
        }
        let mz = |s: &[usize]| s.iter().map(|&v| body.vertices[v].z).sum::<f64>() / s.len() as f64;
        assert!(mz(heel) + 0.1 < mz(toe));
    }
    let seg = |n: &str| &c.segments.iter().find(|s| s.0 == n).expect(n).1;
    let my = |s: &Segment| {
        s.verts_ind.iter().map(|&v| body.vertices[v].y).sum::<f64>() / s.verts_ind.len() as f64
    };
    assert!(my(seg("back")) > my(seg("gluteus")) && my(seg("gluteus")) > my(seg("thighs")));
    for n in ["gluteus", "thighs", "back"] {
        let s = seg(n);
        assert!(s.verts_ind.len() > 50 && !s.faces_ind.is_empty(), "{n}");
        assert!(
            s.verts_ind
                .iter()
                .all(|&v| body.vertices[v].z < body.joints[0].z + 0.02),
            "{n} on the back side"
        );
        for &f in &s.faces_ind {
            assert!(
                body.faces[f]
                    .iter()
                    .all(|v| s.verts_ind.binary_search(v).is_ok())
            );
        }
    }
}

#[test]
fn shipped_anny_fixtures_equal_the_generator_output() {
    let body = MeshBody::from_smplx_npz(&model()).expect("anny");
    let m = place_markers(&body, &marker_defs()).expect("place");
    let dir = repo().join("fixtures/anny");
    let read =
        |p: &str| std::fs::read_to_string(dir.join(p)).unwrap_or_else(|e| panic!("{p}: {e}"));
    assert_eq!(
        read("SSM2.json"),
        marker_json(&m[..67]),
        "regenerate with the command in docs/motion.md"
    );
    assert_eq!(read("SSM2_withhand.json"), marker_json(&m));
    let c = contact_assets(&body);
    for (name, s) in &c.segments {
        let loaded =
            Segment::load(&dir.join(format!("body_segments/{name}.json"))).expect("segment");
        assert_eq!(&loaded, s, "{name}");
    }
    let left_heel = Segment::load(&dir.join("foot_verts/left_heel.json")).expect("heel");
    assert_eq!(left_heel.verts_ind, c.left_heel);
    let mask = lemo_io::read_npy(dir.join("foot_verts_id/left_toe_verts_id.npy")).expect("mask");
    let lemo_io::Data::Bool(b) = &mask.data else {
        panic!("bool mask")
    };
    let from_mask: Vec<usize> = c.segments[0]
        .1
        .verts_ind
        .iter()
        .zip(b)
        .filter(|(_, k)| **k)
        .map(|(v, _)| *v)
        .collect();
    assert_eq!(from_mask, c.left_toe);
    let e = Segment::load(&dir.join("missing.json"))
        .expect_err("missing")
        .to_string();
    assert!(e.contains("missing.json"), "{e}");
}
