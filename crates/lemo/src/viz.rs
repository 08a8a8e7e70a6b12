//! A rerun recording (`.rrd`) of a fit (cargo feature `viz`): the scene mesh, the last stage's
//! body mesh per frame, every stage's SSM2 markers, the ground-truth markers, the foot markers
//! coloured by Stage 3's predicted contacts, and the OpenPose keypoints in the image plane.
//! Open it with the rerun viewer (`rerun fit.rrd`).

use std::path::Path;

use anyhow::Context;
use lemo_fit::Problem;
use lemo_fit::pipeline::StageResult;
use tch::{Kind, Tensor};

fn rows3(t: &Tensor) -> anyhow::Result<Vec<[f32; 3]>> {
    let v: Vec<f32> = Vec::try_from(&t.to_kind(Kind::Float).reshape([-1]))?;
    Ok(v.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect())
}

/// Writes `path`. `contacts` are Stage 3's per-frame labels (left heel, right heel, left toe, right toe).
pub fn write_rrd(
    path: &Path,
    problem: &Problem,
    results: &[StageResult],
    contacts: Option<&[[bool; 4]]>,
) -> anyhow::Result<()> {
    let rec = rerun::RecordingStreamBuilder::new("lemo_fit")
        .save(path)
        .with_context(|| format!("creating {}", path.display()))?;
    let (mesh, _) = problem.rec.scene_mesh()?;
    let verts: Vec<[f32; 3]> = mesh
        .vertices
        .iter()
        .map(|v| [v.x as f32, v.y as f32, v.z as f32])
        .collect();
    let tris: Vec<[u32; 3]> = mesh.faces.clone();
    rec.log_static(
        "world/scene",
        &rerun::Mesh3D::new(verts)
            .with_triangle_indices(tris)
            .with_albedo_factor(rerun::datatypes::Rgba32::from_rgb(180, 180, 190)),
    )?;
    let faces: Vec<i64> = Vec::try_from(&problem.body.model.faces().reshape([-1]))?;
    let body_faces: Vec<[u32; 3]> = faces
        .chunks_exact(3)
        .map(|c| [c[0] as u32, c[1] as u32, c[2] as u32])
        .collect();
    let foot_markers = [
        lemo_motion::repr::LHEE,
        lemo_motion::repr::RHEE,
        lemo_motion::repr::LTOE,
        lemo_motion::repr::RTOE,
    ];
    for (si, r) in results.iter().enumerate() {
        let last = si + 1 == results.len();
        let posed = tch::no_grad(|| lemo_fit::objective::pose(problem, &r.params))?;
        let markers = posed
            .vertices_world
            .index_select(1, &problem.body.markers67);
        for t in 0..problem.frames {
            rec.set_time_sequence("frame", t as i64);
            let m = rows3(&markers.get(t as i64))?;
            rec.log(
                format!("world/stage{}/markers", r.stage),
                &rerun::Points3D::new(m.clone()).with_radii([0.012f32]),
            )?;
            if last {
                let v = rows3(&posed.vertices_world.get(t as i64))?;
                rec.log(
                    "world/body",
                    &rerun::Mesh3D::new(v).with_triangle_indices(body_faces.clone()),
                )?;
                if let Some(c) = contacts.and_then(|c| c.get(t)) {
                    let pts: Vec<[f32; 3]> = foot_markers.iter().map(|&k| m[k]).collect();
                    let colors: Vec<rerun::Color> = c
                        .iter()
                        .map(|&on| {
                            if on {
                                rerun::Color::from_rgb(230, 40, 40)
                            } else {
                                rerun::Color::from_rgb(60, 60, 230)
                            }
                        })
                        .collect();
                    rec.log(
                        "world/contacts",
                        &rerun::Points3D::new(pts)
                            .with_colors(colors)
                            .with_radii([0.03f32]),
                    )?;
                }
            }
        }
    }
    for (t, k) in problem.rec.keypoints.iter().enumerate() {
        rec.set_time_sequence("frame", t as i64);
        if let Some(k) = k.keypoints() {
            let pts: Vec<[f32; 2]> = k
                .points
                .iter()
                .filter(|p| p[2] > 0.0)
                .map(|p| [p[0] as f32, p[1] as f32])
                .collect();
            rec.log(
                "camera/keypoints",
                &rerun::Points2D::new(pts).with_radii([4.0f32]),
            )?;
        }
    }
    Ok(())
}
