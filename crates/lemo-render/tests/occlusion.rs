//! Object ids, vertex visibility, depth ties and thread-count determinism.
#![allow(clippy::unwrap_used)]

use lemo_render::{
    DepthFrame, Facing, MeshRef, NONE, Pinhole, RenderOptions, TriMesh, render_depth,
    visible_vertices,
};

fn camera() -> Pinhole {
    Pinhole::new(400.0, 400.0, 159.5, 119.5, 320, 240).expect("valid camera")
}

/// A big box (object 0) behind a small box (object 1) centred on the optical axis.
fn scene() -> (TriMesh, TriMesh) {
    let big =
        TriMesh::cuboid([-1.5, -1.2, 3.0], [1.5, 1.2, 4.0], 20, Facing::Outward).expect("big");
    let small =
        TriMesh::cuboid([-0.2, -0.15, 1.5], [0.2, 0.15, 1.8], 2, Facing::Outward).expect("small");
    (big, small)
}

fn render(meshes: &[MeshRef], threads: usize) -> DepthFrame {
    let opts = RenderOptions {
        threads,
        ..RenderOptions::default()
    };
    render_depth(&camera(), meshes, &opts).expect("render")
}

#[test]
fn nearer_object_wins() {
    let (big, small) = scene();
    let frame = render(&[big.as_mesh_ref(0), small.as_mesh_ref(1)], 2);
    assert_eq!(frame.object_at(160, 120), Some(1));
    assert!((frame.depth_at(160, 120).expect("surface") - 1.5).abs() < 1e-5);
    assert_eq!(frame.object_at(20, 20), Some(0));
    assert!((frame.depth_at(20, 20).expect("surface") - 3.0).abs() < 1e-5);
    let hit = frame.hit_at(160, 120).expect("hit");
    assert_eq!((hit.object, hit.mesh), (1, 1));
    assert!((hit.triangle as usize) < small.faces.len());
    // The small box's silhouette is the projection of its front face: x ∈ ±53.3, y ∈ ±40 px.
    let mask = frame.object_mask(1);
    let count = mask.iter().filter(|&&m| m).count();
    assert!(
        (count as f64 - 107.0 * 81.0).abs() < 300.0,
        "person-mask pixels: {count}"
    );
    // Rendering one object alone.
    let alone = render(&[small.as_mesh_ref(1)], 2);
    assert_eq!(alone.object_at(20, 20), None);
    assert_eq!(alone.object_mask(1), mask);
}

#[test]
fn visible_vertices_follow_the_z_buffer() {
    let (big, small) = scene();
    let camera = camera();
    let frame = render(&[big.as_mesh_ref(0), small.as_mesh_ref(1)], 2);
    let vis_small = visible_vertices(&frame, &camera, &small.vertices, 0.01).expect("visible");
    for (v, &seen) in small.vertices.iter().zip(&vis_small) {
        // Front-face vertices are visible, back-face ones hidden by the front face.
        assert_eq!(seen, v[2] < 1.6, "small-box vertex {v:?}");
    }
    let vis_big = visible_vertices(&frame, &camera, &big.vertices, 0.01).expect("visible");
    let (mut hidden_behind_small, mut checked) = (0, 0);
    for (v, &seen) in big.vertices.iter().zip(&vis_big) {
        if v[2] > 3.5 {
            assert!(
                !seen,
                "big-box back vertex {v:?} is hidden by its front face"
            );
            continue;
        }
        let Some([u, w]) = camera.project(*v) else {
            continue;
        };
        let (du, dw) = ((u - 159.5).abs(), (w - 119.5).abs());
        let (half_u, half_w) = (400.0 * 0.2 / 1.5, 400.0 * 0.15 / 1.5);
        let inside_image = u > -0.5 && w > -0.5 && u < 319.5 && w < 239.5;
        if (du - half_u).abs() < 2.0 || (dw - half_w).abs() < 2.0 || !inside_image {
            continue; // too near the small box's outline, or off-screen
        }
        let behind_small = du < half_u && dw < half_w;
        assert_eq!(
            seen, !behind_small,
            "big-box front vertex {v:?} at ({u}, {w})"
        );
        hidden_behind_small += usize::from(behind_small);
        checked += 1;
    }
    assert!(
        hidden_behind_small > 10 && checked > 150,
        "{hidden_behind_small} of {checked}"
    );
    // Out of the image, or behind the camera: not visible.
    let outside = [[10.0, 0.0, 1.0], [0.0, 0.0, -2.0]];
    let vis = visible_vertices(&frame, &camera, &outside, 0.01).expect("visible");
    assert_eq!(vis, vec![false, false]);
}

#[test]
fn frames_are_bit_identical_for_any_thread_count() {
    let (big, small) = scene();
    let sphere = TriMesh::icosphere([0.3, 0.1, 1.2], 0.25, 4).expect("sphere");
    let meshes = [
        big.as_mesh_ref(0),
        small.as_mesh_ref(1),
        sphere.as_mesh_ref(1),
    ];
    let reference = render(&meshes, 1);
    assert!(reference.covered_count() > 0);
    let bits = |f: &DepthFrame| f.depth_m.iter().map(|d| d.to_bits()).collect::<Vec<_>>();
    for threads in [2, 3, 4, 7, 0] {
        let frame = render(&meshes, threads);
        assert_eq!(bits(&frame), bits(&reference), "{threads} threads");
        assert_eq!(frame, reference, "{threads} threads");
    }
}

/// Two coincident quads: the lower object id wins, whatever the mesh order.
#[test]
fn depth_ties_go_to_the_lower_object() {
    let quad = TriMesh {
        vertices: vec![
            [-1.0, -1.0, 2.0],
            [1.0, -1.0, 2.0],
            [1.0, 1.0, 2.0],
            [-1.0, 1.0, 2.0],
        ],
        faces: vec![[0, 1, 2], [0, 2, 3]],
    };
    let a = render(&[quad.as_mesh_ref(5), quad.as_mesh_ref(3)], 2);
    let b = render(&[quad.as_mesh_ref(3), quad.as_mesh_ref(5)], 2);
    let covered: Vec<u32> = a.object.iter().copied().filter(|&o| o != NONE).collect();
    assert!(!covered.is_empty());
    assert!(covered.iter().all(|&o| o == 3));
    assert_eq!(a.object, b.object);
    assert_eq!(a.depth_m, b.depth_m);
}

/// Two triangles sharing a diagonal leave no pixel centre uncovered.
#[test]
fn shared_edges_are_watertight() {
    let camera = camera();
    for k in 0..200 {
        let s = k as f64 * 0.001_37;
        let quad = TriMesh {
            vertices: vec![
                [-2.0 + s, -1.7, 2.0],
                [2.1, -1.5 - s, 2.5],
                [1.9 - s, 1.6, 3.0 + s],
                [-2.2, 1.8 + s, 2.2],
            ],
            faces: vec![[0, 1, 2], [0, 2, 3]],
        };
        let frame = render(&[quad.as_mesh_ref(0)], 1);
        assert_eq!(frame.covered_count(), camera.pixel_count(), "shift {s}");
    }
}
