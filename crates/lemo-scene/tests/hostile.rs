//! Hostile scene inputs (issue 12): sizes declared by a file are checked before anything is
//! allocated or looped over, and values outside their domain are errors naming the file.
#![allow(clippy::unwrap_used)]

use std::path::Path;

use lemo_scene::mesh::read_ply;
use lemo_scene::prox::Intrinsics;
use lemo_scene::prox::openpose::read_keypoints;
use lemo_scene::scenes::{Layout, SyntheticScene};
use lemo_scene::sdf::{MAX_SDF_SAMPLES, SdfGrid};

fn write(dir: &Path, name: &str, bytes: &[u8]) -> std::path::PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

const PLY_HEAD: &str = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n";

#[test]
fn ply_counts_are_checked_against_the_data() {
    let dir = tempfile::tempdir().unwrap();
    // an ascii list length of 10^18: refused from the line, no allocation of that size
    let p = write(
        dir.path(),
        "list.ply",
        format!("{PLY_HEAD}1000000000000000000 0 1 2\n").as_bytes(),
    );
    let e = read_ply(&p).unwrap_err().to_string();
    assert!(
        e.contains("list.ply") && e.contains("bad list length"),
        "{e}"
    );
    // binary: a vertex count of 10^18 for 12 bytes of data
    let mut b = b"ply\nformat binary_little_endian 1.0\nelement vertex 1000000000000000000\nproperty float x\nproperty float y\nproperty float z\nend_header\n".to_vec();
    b.extend([0u8; 12]);
    let p = write(dir.path(), "count.ply", &b);
    let e = read_ply(&p).unwrap_err().to_string();
    assert!(e.contains("count.ply") && e.contains("declares"), "{e}");
    // binary: an element without properties and a huge count would loop without reading
    let b = b"ply\nformat binary_little_endian 1.0\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\nelement junk 1000000000000000000\nend_header\n";
    let p = write(dir.path(), "junk.ply", b);
    let e = read_ply(&p).unwrap_err().to_string();
    assert!(e.contains("junk.ply") && e.contains("`junk`"), "{e}");
    // binary: a float list count of 1e300
    let mut b = b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list double int vertex_indices\nend_header\n".to_vec();
    b.extend([0u8; 36]);
    b.extend(1e300f64.to_le_bytes());
    b.extend([0u8; 12]);
    let p = write(dir.path(), "flist.ply", &b);
    let e = read_ply(&p).unwrap_err().to_string();
    assert!(e.contains("flist.ply"), "{e}");
}

#[test]
fn sdf_sizes_are_bounded_before_allocating() {
    let dir = tempfile::tempdir().unwrap();
    write(
        dir.path(),
        "s.json",
        br#"{"min": [0, 0, 0], "max": [1, 1, 1], "dim": 4294967296}"#,
    );
    write(dir.path(), "s_sdf.npy", b"");
    let e = SdfGrid::load_prox(dir.path(), "s").unwrap_err().to_string();
    assert!(e.contains("s.json") && e.contains("`dim`"), "{e}");
    write(
        dir.path(),
        "t.json",
        br#"{"min": [-1e308, 0, 0], "max": [1e308, 1, 1], "dim": 4}"#,
    );
    let e = SdfGrid::load_prox(dir.path(), "t").unwrap_err().to_string();
    assert!(e.contains("t.json") && e.contains("finite distance"), "{e}");
    // an option such as `--sdf-dim 100000`
    let scene = SyntheticScene::build("floor", &Layout::default()).unwrap();
    let e = scene.sdf_grid(100_000, 0.5).unwrap_err().to_string();
    assert!(e.contains(&MAX_SDF_SAMPLES.to_string()), "{e}");
}

#[test]
fn openpose_values_outside_their_domain_are_errors() {
    let dir = tempfile::tempdir().unwrap();
    let mut pose = vec![0.0f64; 75];
    pose[2] = -0.5; // a negative confidence
    let p = write(
        dir.path(),
        "neg_keypoints.json",
        serde_json::json!({"people": [{"pose_keypoints_2d": pose}]})
            .to_string()
            .as_bytes(),
    );
    let e = read_keypoints(&p).unwrap_err().to_string();
    assert!(
        e.contains("neg_keypoints.json") && e.contains("confidence -0.5"),
        "{e}"
    );
    let mut pose = vec![0.0f64; 75];
    pose[3] = 1e300;
    let p = write(
        dir.path(),
        "far_keypoints.json",
        serde_json::json!({"people": [{"pose_keypoints_2d": pose}]})
            .to_string()
            .as_bytes(),
    );
    let e = read_keypoints(&p).unwrap_err().to_string();
    assert!(
        e.contains("far_keypoints.json") && e.contains("point 1"),
        "{e}"
    );
}

#[test]
fn calibration_image_size_is_bounded() {
    let dir = tempfile::tempdir().unwrap();
    let p = write(
        dir.path(),
        "Color.json",
        br#"{"camera_mtx": [[1000, 0, 960], [0, 1000, 540], [0, 0, 1]], "width": 10000000000}"#,
    );
    let e = Intrinsics::load(&p).unwrap_err().to_string();
    assert!(e.contains("Color.json") && e.contains("`width`"), "{e}");
}
