//! Pictures of a motion in its recording: a top view of the scene with pelvis trajectories, the
//! camera view of the body joints over the keypoints, and a timeline of foot contacts.

use std::path::Path;

use lemo_scene::prox::joint_map::JointMapper;
use lemo_scene::prox::recording::ProxRecording;

use crate::Result;
use crate::plot::{PlotSpec, Series, plot_lines};
use crate::points::PointArray;

/// The convex outline (x–y) of the scene's geometry more than 10 cm above the lowest point of
/// `joints` (world; the floor itself is left out), or `None` without such geometry.
pub fn scene_footprint(rec: &ProxRecording, joints: &PointArray) -> Option<Series> {
    let (mesh, _) = rec.scene_mesh().ok()?;
    let floor = joints
        .data
        .chunks_exact(3)
        .map(|c| c[2])
        .fold(f64::INFINITY, f64::min);
    let mut pts: Vec<(f64, f64)> = mesh
        .vertices
        .iter()
        .filter(|v| v.z > floor + 0.1)
        .map(|v| (v.x, v.y))
        .collect();
    if pts.len() < 3 {
        return None;
    }
    pts.sort_by(|a, b| a.partial_cmp(b).unwrap_or(std::cmp::Ordering::Equal));
    pts.dedup();
    let hull = convex_hull(&pts);
    Some(Series {
        name: "scene (outline above the floor)".into(),
        x: hull.iter().map(|p| p.0).collect(),
        y: hull.iter().map(|p| p.1).collect(),
    })
}

/// Andrew's monotone chain over sorted points; the outline is closed (first point repeated).
fn convex_hull(pts: &[(f64, f64)]) -> Vec<(f64, f64)> {
    let cross = |o: (f64, f64), a: (f64, f64), b: (f64, f64)| {
        (a.0 - o.0) * (b.1 - o.1) - (a.1 - o.1) * (b.0 - o.0)
    };
    let mut hull: Vec<(f64, f64)> = Vec::new();
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &(f64, f64)>> = if pass == 0 {
            Box::new(pts.iter())
        } else {
            Box::new(pts.iter().rev())
        };
        for &p in iter {
            while hull.len() >= start + 2
                && cross(hull[hull.len() - 2], hull[hull.len() - 1], p) <= 0.0
            {
                hull.pop();
            }
            hull.push(p);
        }
        hull.pop();
    }
    if let Some(&first) = hull.first() {
        hull.push(first);
    }
    hull
}

/// The pelvis (joint 0) trajectory in the x–y plane.
pub fn pelvis_xy(name: &str, joints: &PointArray) -> Series {
    Series {
        name: name.into(),
        x: (0..joints.frames).map(|t| joints.frame(t)[0]).collect(),
        y: (0..joints.frames).map(|t| joints.frame(t)[1]).collect(),
    }
}

/// Writes the top view of the scene and the named pelvis trajectories.
pub fn top_view(
    path: &Path,
    rec: &ProxRecording,
    floor_joints: &PointArray,
    tracks: &[(String, &PointArray)],
) -> Result<()> {
    let mut series: Vec<Series> = scene_footprint(rec, floor_joints).into_iter().collect();
    series.extend(tracks.iter().map(|(name, j)| pelvis_xy(name, j)));
    plot_lines(
        path,
        &PlotSpec::new(
            "Top view: scene footprint and pelvis trajectories (world x–y)",
            "x (m)",
            "y (m)",
        ),
        &series,
    )?;
    Ok(())
}

/// Three frames spread over a recording of `n` frames.
pub fn sample_frames(n: usize) -> Vec<usize> {
    let mut v = vec![n / 6, n / 2, 5 * n / 6];
    v.dedup();
    v
}

/// OpenPose limbs as three polylines (legs, arms + shoulders, head–neck–hip).
const LIMBS: [&[usize]; 3] = [
    &[11, 10, 9, 8, 12, 13, 14],
    &[4, 3, 2, 1, 5, 6, 7],
    &[0, 1, 8],
];

/// The camera view of frame `frame`: the recording's keypoints and `label`'s joints projected.
/// Returns false (and writes nothing) for a frame without keypoints.
pub fn camera_view(
    path: &Path,
    rec: &ProxRecording,
    joints: &PointArray,
    frame: usize,
    label: &str,
) -> Result<bool> {
    let Some(kp) = rec.keypoints[frame].keypoints() else {
        return Ok(false);
    };
    let mapped = JointMapper::default().map_frame(&joints.frame_points(frame));
    let w2c = rec.cam2world.inverse();
    let mut series = Vec::new();
    for (li, limb) in LIMBS.iter().enumerate() {
        let obs: Vec<[f64; 2]> = limb
            .iter()
            .filter(|&&k| kp.points[k][2] > 0.0)
            .map(|&k| [kp.points[k][0], kp.points[k][1]])
            .collect();
        let fit: Vec<[f64; 2]> = limb
            .iter()
            .filter_map(|&k| mapped[k].and_then(|p| rec.intrinsics.project(w2c.apply(p))))
            .collect();
        let part = ["legs", "arms", "spine"][li];
        for (who, pts) in [("keypoints".to_string(), obs), (label.to_string(), fit)] {
            if pts.len() >= 2 {
                series.push(Series {
                    name: format!("{who} {part}"),
                    x: pts.iter().map(|p| p[0]).collect(),
                    y: pts.iter().map(|p| -p[1]).collect(),
                });
            }
        }
    }
    if series.is_empty() {
        return Ok(false);
    }
    let title = format!("Frame {frame} in the camera (pixels, y up = image up)");
    plot_lines(path, &PlotSpec::new(&title, "u (px)", "−v (px)"), &series)?;
    Ok(true)
}

/// The timeline of four foot contacts per frame (left heel, right heel, left toe, right toe).
pub fn contact_timeline(path: &Path, contacts: &[[bool; 4]]) -> Result<()> {
    let names = ["left heel", "right heel", "left toe", "right toe"];
    let series: Vec<Series> = (0..4)
        .map(|k| Series {
            name: names[k].into(),
            x: (0..contacts.len()).map(|t| t as f64).collect(),
            y: contacts
                .iter()
                .map(|l| {
                    if l[k] {
                        1.0 + 1.5 * k as f64
                    } else {
                        1.5 * k as f64
                    }
                })
                .collect(),
        })
        .collect();
    plot_lines(
        path,
        &PlotSpec::new(
            "Stage 3: predicted foot contacts (high = contact)",
            "frame",
            "part",
        ),
        &series,
    )?;
    Ok(())
}
