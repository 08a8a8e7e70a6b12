//! PLY / OBJ readers and writers, errors and manifold warnings.
#![allow(clippy::unwrap_used)]

use lemo_scene::scenes::{SolidBox, uv_sphere};
use lemo_scene::{SceneError, TriMesh};

fn same(a: &TriMesh, b: &TriMesh, tol: f64) {
    assert_eq!(a.faces, b.faces);
    assert_eq!(a.vertices.len(), b.vertices.len());
    for (p, q) in a.vertices.iter().zip(&b.vertices) {
        assert!((*p - *q).length() < tol, "{p} vs {q}");
    }
}

#[test]
fn ply_and_obj_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let mesh = uv_sphere([0.1, 0.2, 0.3], 0.5, 6, 8);
    mesh.write_ply(&dir.path().join("a.ply")).unwrap();
    mesh.write_ply_ascii(&dir.path().join("b.ply")).unwrap();
    mesh.write_obj(&dir.path().join("c.obj")).unwrap();
    let (a, ra) = TriMesh::load(&dir.path().join("a.ply")).unwrap();
    same(&a, &mesh, 1e-6);
    assert!(ra.warnings.is_empty(), "{ra:?}");
    let (b, _) = TriMesh::load(&dir.path().join("b.ply")).unwrap();
    same(&b, &mesh, 1e-12);
    let (c, _) = TriMesh::load(&dir.path().join("c.obj")).unwrap();
    same(&c, &mesh, 1e-12);
}

#[test]
fn ply_with_extra_properties_quads_and_big_endian() {
    let dir = tempfile::tempdir().unwrap();
    // ascii: extra vertex properties, an extra element, a quad
    let ascii = "ply\nformat ascii 1.0\ncomment test\nelement vertex 4\nproperty float x\nproperty float nx\nproperty float y\nproperty float z\nproperty uchar red\nelement face 1\nproperty list uchar int vertex_indices\nproperty int flags\nelement edge 1\nproperty int a\nproperty int b\nend_header\n0 9 0 0 255\n1 9 0 0 255\n1 9 1 0 255\n0 9 1 0 255\n4 0 1 2 3 7\n0 1\n";
    std::fs::write(dir.path().join("q.ply"), ascii).unwrap();
    let (m, report) = TriMesh::load(&dir.path().join("q.ply")).unwrap();
    assert_eq!(m.faces, vec![[0, 1, 2], [0, 2, 3]]);
    assert_eq!(m.vertices[2].to_array(), [1.0, 1.0, 0.0]);
    assert_eq!(report.boundary_edges, 4);
    assert!(report.warnings.iter().any(|w| w.contains("open mesh")));
    // binary big endian, double coordinates, ushort list count, uint indices
    let mut b = b"ply\nformat binary_big_endian 1.0\nelement vertex 3\nproperty double x\nproperty double y\nproperty double z\nelement face 1\nproperty list ushort uint vertex_index\nend_header\n".to_vec();
    for v in [[0.0f64, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.5]] {
        for c in v {
            b.extend_from_slice(&c.to_be_bytes());
        }
    }
    b.extend_from_slice(&3u16.to_be_bytes());
    for i in [0u32, 1, 2] {
        b.extend_from_slice(&i.to_be_bytes());
    }
    std::fs::write(dir.path().join("be.ply"), &b).unwrap();
    let (m, _) = TriMesh::load(&dir.path().join("be.ply")).unwrap();
    assert_eq!(m.faces, vec![[0, 1, 2]]);
    assert_eq!(m.vertices[2].to_array(), [0.0, 1.0, 0.5]);
    // truncated binary -> error, no panic
    std::fs::write(dir.path().join("cut.ply"), &b[..b.len() - 3]).unwrap();
    let e = TriMesh::load(&dir.path().join("cut.ply"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("cut.ply") && e.contains("ends early"), "{e}");
}

#[test]
fn errors_name_file_and_line() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("bad.obj");
    std::fs::write(&p, "v 0 0 0\nv 1 0 0\nv 0 1 x\n").unwrap();
    match TriMesh::load(&p).unwrap_err() {
        SceneError::Parse {
            path,
            line,
            message,
        } => {
            assert_eq!(path, p);
            assert_eq!(line, 3);
            assert!(message.contains("`x`"), "{message}");
        }
        e => panic!("unexpected {e}"),
    }
    std::fs::write(&p, "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n").unwrap();
    let e = TriMesh::load(&p).unwrap_err().to_string();
    assert!(e.contains("bad.obj:4") && e.contains("out of range"), "{e}");
    let p = dir.path().join("bad.ply");
    std::fs::write(&p, "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 9\n").unwrap();
    let e = TriMesh::load(&p).unwrap_err().to_string();
    assert!(
        e.contains("bad.ply:13") && e.contains("out of range"),
        "{e}"
    );
    std::fs::write(&p, "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nend_header\n0 0\n").unwrap();
    assert!(TriMesh::load(&p).unwrap_err().to_string().contains("`z`"));
    std::fs::write(&p, "not a mesh").unwrap();
    assert!(
        TriMesh::load(&p)
            .unwrap_err()
            .to_string()
            .contains("bad.ply:1")
    );
    assert!(TriMesh::load(&dir.path().join("x.stl")).is_err());
}

#[test]
fn non_manifold_mesh_is_a_warning() {
    let dir = tempfile::tempdir().unwrap();
    let mut m = SolidBox::new([0.0; 3], [1.0; 3]).mesh();
    // A fin sharing the edge (0,1) with two box faces: three faces on one edge.
    m.vertices.push(glam::DVec3::new(0.5, -1.0, 0.0));
    m.faces.push([0, 1, 8]);
    let p = dir.path().join("fin.obj");
    m.write_obj(&p).unwrap();
    let (read, report) = TriMesh::load(&p).unwrap();
    assert_eq!(read.faces.len(), 13);
    assert_eq!(report.non_manifold_edges, 1);
    assert!(!report.is_closed_manifold());
    assert!(
        report.warnings.iter().any(|w| w.contains("non-manifold")),
        "{report:?}"
    );
    // A closed box has no warnings.
    assert!(
        SolidBox::new([0.0; 3], [1.0; 3])
            .mesh()
            .check()
            .warnings
            .is_empty()
    );
}
