//! Helper shapes, the camera pose, culling and camera helpers.
#![allow(clippy::unwrap_used)]

use glam::DVec3;
use lemo_render::{
    CameraPose, Cull, Facing, Pinhole, RenderOptions, TriMesh, render_depth, visible_vertices,
};

/// Sum of face normals dotted with (face centroid − centre): positive for every face when the
/// mesh points outward.
fn facing_signs(mesh: &TriMesh, centre: [f64; 3]) -> (usize, usize) {
    let (mut out, mut inward) = (0, 0);
    for f in &mesh.faces {
        let [a, b, c] = f.map(|k| DVec3::from(mesh.vertices[k as usize]));
        let n = (b - a).cross(c - a);
        if n.dot((a + b + c) / 3.0 - DVec3::from(centre)) > 0.0 {
            out += 1
        } else {
            inward += 1
        }
    }
    (out, inward)
}

#[test]
fn icosphere_counts_and_orientation() {
    for level in 0..=4u32 {
        let s = TriMesh::icosphere([1.0, 2.0, 3.0], 0.7, level).expect("sphere");
        assert_eq!(s.faces.len(), 20 * 4usize.pow(level));
        assert_eq!(s.vertices.len(), 10 * 4usize.pow(level) + 2);
        assert_eq!(facing_signs(&s, [1.0, 2.0, 3.0]), (s.faces.len(), 0));
        for v in &s.vertices {
            let r = (DVec3::from(*v) - DVec3::new(1.0, 2.0, 3.0)).length();
            assert!((r - 0.7).abs() < 1e-12);
        }
    }
}

#[test]
fn cuboid_counts_and_orientation() {
    let (lo, hi) = ([-1.0, 0.0, 2.0], [1.0, 0.5, 4.0]);
    let centre = [0.0, 0.25, 3.0];
    for n in [1, 3, 29] {
        let out = TriMesh::cuboid(lo, hi, n, Facing::Outward).expect("box");
        assert_eq!(out.faces.len(), 12 * n * n);
        assert_eq!(facing_signs(&out, centre), (12 * n * n, 0));
        let inward = TriMesh::cuboid(lo, hi, n, Facing::Inward).expect("room");
        assert_eq!(facing_signs(&inward, centre), (0, 12 * n * n));
    }
}

#[test]
fn culling_keeps_the_requested_side() {
    let camera = Pinhole::new(200.0, 200.0, 63.5, 47.5, 128, 96).expect("camera");
    let sphere = TriMesh::icosphere([0.0, 0.0, 3.0], 0.5, 3).expect("sphere");
    let render = |cull| {
        let opts = RenderOptions {
            cull,
            ..RenderOptions::default()
        };
        render_depth(&camera, &[sphere.as_mesh_ref(0)], &opts).expect("render")
    };
    let (both, back, front) = (render(Cull::None), render(Cull::Back), render(Cull::Front));
    assert_eq!(
        both, back,
        "the nearest surface of a closed outward mesh is front-facing"
    );
    let (d_front, d_back) = (
        back.depth_at(64, 48).expect("front"),
        front.depth_at(64, 48),
    );
    assert!((d_front - 2.5).abs() < 0.01);
    assert!((d_back.expect("the far side") - 3.5).abs() < 0.01);
}

#[test]
fn pose_maps_world_to_camera_and_back() {
    let pose =
        CameraPose::look_at([1.0, -2.0, 1.5], [0.0, 0.0, 1.0], [0.0, 0.0, 1.0]).expect("pose");
    let target = pose.world_to_camera([0.0, 0.0, 1.0]);
    assert!(target[0].abs() < 1e-12 && target[1].abs() < 1e-12 && target[2] > 0.0);
    // z-up world: a point above the target appears above it in the image (smaller v, y < 0).
    assert!(pose.world_to_camera([0.0, 0.0, 2.0])[1] < 0.0);
    let p = [0.3, -0.7, 2.2];
    let back = pose.camera_to_world(pose.world_to_camera(p));
    assert!(p.iter().zip(back).all(|(a, b)| (a - b).abs() < 1e-12));
    let many = pose.points_world_to_camera(&[p, [0.0, 0.0, 1.0]]);
    assert_eq!(many[0], pose.world_to_camera(p));
    let checked = CameraPose::new(pose.r, pose.t).expect("a rotation");
    assert_eq!(checked, pose);
}

#[test]
fn camera_projection_and_pixel_rounding() {
    let camera = Pinhole::new(100.0, 100.0, 9.5, 4.5, 20, 10).expect("camera");
    assert_eq!(camera.project([0.0, 0.0, 0.0]), None);
    assert_eq!(camera.project([0.0, 0.0, 2.0]), Some([9.5, 4.5]));
    assert_eq!(camera.pixel_of_uv([9.5, 4.5]), Some((10, 5)));
    assert_eq!(camera.pixel_of_uv([9.49, 4.49]), Some((9, 4)));
    assert_eq!(camera.pixel_of_uv([-0.5, -0.5]), Some((0, 0)));
    assert_eq!(camera.pixel_of_uv([-0.51, 0.0]), None);
    assert_eq!(camera.pixel_of_uv([19.49, 9.49]), Some((19, 9)));
    assert_eq!(camera.pixel_of_uv([19.5, 0.0]), None);
    let p = camera.unproject(3.0, 7.0, 2.5);
    let uv = camera.project(p).expect("in front");
    assert!((uv[0] - 3.0).abs() < 1e-12 && (uv[1] - 7.0).abs() < 1e-12 && p[2] == 2.5);
}

/// The marker occlusion rule from two single-object renders.
#[test]
fn marker_occlusion_from_separate_renders() {
    let camera = Pinhole::new(200.0, 200.0, 63.5, 47.5, 128, 96).expect("camera");
    let wall =
        TriMesh::cuboid([-0.3, -2.0, 2.0], [2.0, 2.0, 2.2], 1, Facing::Outward).expect("wall");
    let scene =
        render_depth(&camera, &[wall.as_mesh_ref(0)], &RenderOptions::default()).expect("scene");
    let markers = [[-0.5, 0.0, 3.0], [0.5, 0.0, 3.0], [0.1, 0.0, 1.0]];
    let occluded: Vec<bool> = markers
        .iter()
        .map(|&m| match scene.depth_under(&camera, m) {
            Some(d) if d > 0.0 => m[2] - f64::from(d) > 0.1,
            _ => false,
        })
        .collect();
    assert_eq!(occluded, vec![false, true, false]);
    let vis = visible_vertices(&scene, &camera, &markers, 0.1).expect("visibility");
    assert_eq!(vis, vec![true, false, true]);
}
