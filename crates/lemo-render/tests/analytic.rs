//! Rendered depth against analytic ray casting: a box, a sphere, a room around the camera.
#![allow(clippy::unwrap_used)]

mod common;

use common::{ray_box_entry, ray_box_exit, ray_distance, ray_sphere, world_ray};
use lemo_render::{CameraPose, DepthFrame, Facing, Pinhole, RenderOptions, TriMesh, render_depth};

const TOL_M: f64 = 1e-3;

fn camera() -> Pinhole {
    Pinhole::new(525.0, 520.0, 319.5, 239.5, 640, 480).expect("valid camera")
}

fn render_world(camera: &Pinhole, pose: &CameraPose, mesh: &TriMesh) -> DepthFrame {
    let cam = TriMesh {
        vertices: pose.points_world_to_camera(&mesh.vertices),
        faces: mesh.faces.clone(),
    };
    let opts = RenderOptions {
        threads: 2,
        ..RenderOptions::default()
    };
    render_depth(camera, &[cam.as_mesh_ref(0)], &opts).expect("render")
}

#[test]
fn box_depth_matches_ray_casting() {
    let (lo, hi) = ([-0.4, -0.3, 0.0], [0.6, 0.5, 0.9]);
    let cube = TriMesh::cuboid(lo, hi, 2, Facing::Outward).expect("box");
    let eye = [1.6, -2.2, 1.5];
    let pose = CameraPose::look_at(eye, [0.1, 0.1, 0.45], [0.0, 0.0, 1.0]).expect("pose");
    let camera = camera();
    let frame = render_world(&camera, &pose, &cube);
    let hit = |i: usize, j: usize| ray_box_entry(eye, world_ray(&camera, &pose, i, j), lo, hi);
    let (mut inside, mut outside) = (0, 0);
    for j in (1..camera.height - 1).step_by(3) {
        for i in (1..camera.width - 1).step_by(3) {
            let around = [(i - 1, j), (i + 1, j), (i, j - 1), (i, j + 1)];
            let depth = frame.depth_at(i, j);
            match hit(i, j) {
                Some(t) if around.iter().all(|&(a, b)| hit(a, b).is_some()) => {
                    let d = f64::from(depth.expect("a surface inside the silhouette"));
                    assert!(
                        (d - t).abs() < TOL_M,
                        "pixel ({i}, {j}): {d} vs analytic {t}"
                    );
                    inside += 1;
                }
                None if around.iter().all(|&(a, b)| hit(a, b).is_none()) => {
                    assert_eq!(depth, None, "pixel ({i}, {j}) is outside the box");
                    outside += 1;
                }
                _ => {}
            }
        }
    }
    assert!(
        inside > 2000 && outside > 2000,
        "checked {inside} inside, {outside} outside"
    );
}

#[test]
fn sphere_depth_matches_ray_casting() {
    let (centre, radius) = ([0.12, -0.05, 2.0], 0.5);
    let sphere = TriMesh::icosphere(centre, radius, 6).expect("sphere");
    let chord_error = max_chord_error(&sphere, centre, radius);
    assert!(chord_error < 2e-4, "tessellation error {chord_error} m");
    let camera = camera();
    let frame =
        render_depth(&camera, &[sphere.as_mesh_ref(3)], &RenderOptions::default()).expect("render");
    let (mut inside, mut outside) = (0, 0);
    for j in 0..camera.height {
        for i in 0..camera.width {
            let d = camera.ray(i as f64, j as f64);
            let off_axis = ray_distance(d, centre) / radius;
            if off_axis < 0.97 {
                let t = ray_sphere(d, centre, radius).expect("the ray hits");
                let z = f64::from(frame.depth_at(i, j).expect("surface"));
                assert!(
                    (z - t).abs() < TOL_M,
                    "pixel ({i}, {j}): {z} vs analytic {t}"
                );
                assert_eq!(frame.object_at(i, j), Some(3));
                inside += 1;
            } else if off_axis > 1.02 {
                assert_eq!(frame.depth_m[j * camera.width + i], 0.0, "pixel ({i}, {j})");
                outside += 1;
            }
        }
    }
    assert!(
        inside > 10_000 && outside > 10_000,
        "checked {inside} inside, {outside} outside"
    );
}

/// The largest distance between the sphere and the planes of its faces.
fn max_chord_error(mesh: &TriMesh, centre: [f64; 3], radius: f64) -> f64 {
    let v = |k: u32| glam::DVec3::from(mesh.vertices[k as usize]) - glam::DVec3::from(centre);
    let plane_distance = |f: &[u32; 3]| {
        let (a, b, c) = (v(f[0]), v(f[1]), v(f[2]));
        let n = (b - a).cross(c - a).normalize();
        radius - n.dot(a).abs()
    };
    mesh.faces.iter().map(plane_distance).fold(0.0, f64::max)
}

/// The camera inside a room: every pixel sees a wall, at the analytic depth, although most wall
/// triangles cross the near plane.
#[test]
fn room_around_camera_is_clipped_at_the_near_plane() {
    let (lo, hi) = ([-2.0, -1.6, -0.5], [2.5, 3.0, 2.6]);
    let room = TriMesh::cuboid(lo, hi, 3, Facing::Inward).expect("room");
    let camera = Pinhole::new(180.0, 185.0, 160.3, 119.6, 320, 240).expect("wide camera");
    let poses = [
        CameraPose::identity(),
        CameraPose::look_at([0.3, 0.2, 0.1], [1.0, 2.0, -0.3], [0.0, 0.0, 1.0]).expect("pose"),
        CameraPose::look_at([-1.0, 0.5, 1.5], [-1.5, -1.0, 0.0], [0.2, 0.1, 1.0]).expect("pose"),
    ];
    for pose in poses {
        let frame = render_world(&camera, &pose, &room);
        assert_eq!(
            frame.covered_count(),
            camera.pixel_count(),
            "every pixel sees a wall"
        );
        for j in 0..camera.height {
            for i in 0..camera.width {
                let t = ray_box_exit(pose.t, world_ray(&camera, &pose, i, j), lo, hi);
                let z = f64::from(frame.depth_m[j * camera.width + i]);
                assert!(
                    (z - t).abs() < TOL_M,
                    "pose {pose:?} pixel ({i}, {j}): {z} vs {t}"
                );
            }
        }
    }
}

/// Geometry nearer than the near plane is cut away: a wall through the camera shows only its
/// part beyond `near_m`.
#[test]
fn triangles_behind_the_camera_are_dropped() {
    let wall = TriMesh {
        vertices: vec![[-1.0, -1.0, -2.0], [1.0, -1.0, -2.0], [0.0, 1.0, -1.0]],
        faces: vec![[0, 1, 2]],
    };
    let frame =
        render_depth(&camera(), &[wall.as_mesh_ref(0)], &RenderOptions::default()).expect("render");
    assert_eq!(frame.covered_count(), 0);
}
