//! Renders a 512×424 Kinect-like depth frame of a body-sized icosphere (10,242 vertices, 20,480
//! faces) inside a room box (10,092 faces) with 2 threads; prints the median of 20 runs.
//!
//! `CARGO_TARGET_DIR=target/render cargo run --release -p lemo-render --example bench_render`

use std::time::Instant;

use lemo_render::{
    CameraPose, Facing, Pinhole, RenderOptions, Result, TriMesh, render_depth, visible_vertices,
};

const RUNS: usize = 20;

fn main() -> Result<()> {
    // Kinect v2 depth-camera intrinsics.
    let camera = Pinhole::new(365.5, 365.5, 254.9, 205.4, 512, 424)?;
    let pose = CameraPose::look_at([0.3, -1.2, 1.4], [1.0, 1.5, 0.9], [0.0, 0.0, 1.0])?;
    let room = TriMesh::cuboid([-2.0, -2.0, 0.0], [3.0, 4.0, 2.6], 29, Facing::Inward)?;
    let body = TriMesh::icosphere([0.9, 1.4, 0.9], 0.45, 5)?;
    let to_cam = |m: &TriMesh| TriMesh {
        vertices: pose.points_world_to_camera(&m.vertices),
        faces: m.faces.clone(),
    };
    let (room, body) = (to_cam(&room), to_cam(&body));
    let meshes = [room.as_mesh_ref(0), body.as_mesh_ref(1)];
    println!(
        "{}x{} frame; body {} vertices / {} faces; room {} faces",
        camera.width,
        camera.height,
        body.vertices.len(),
        body.faces.len(),
        room.faces.len()
    );
    for threads in [2, 1] {
        let opts = RenderOptions {
            threads,
            ..RenderOptions::default()
        };
        let frame = render_depth(&camera, &meshes, &opts)?;
        let mut times = Vec::with_capacity(RUNS);
        for _ in 0..RUNS {
            let start = Instant::now();
            let frame = render_depth(&camera, &meshes, &opts)?;
            times.push(start.elapsed().as_secs_f64() * 1e3);
            std::hint::black_box(frame);
        }
        times.sort_by(f64::total_cmp);
        let body_px = frame.object_mask(1).iter().filter(|&&m| m).count();
        let visible = visible_vertices(&frame, &camera, &body.vertices, 0.01)?;
        println!(
            "threads {threads}: median {:.2} ms (min {:.2}, max {:.2}); covered {} px, body {} px, \
             {} of {} body vertices visible",
            times[RUNS / 2],
            times[0],
            times[RUNS - 1],
            frame.covered_count(),
            body_px,
            visible.iter().filter(|&&v| v).count(),
            visible.len()
        );
    }
    Ok(())
}
