//! Finite-difference dynamics of point tracks: acceleration (m/s²), acceleration error, jitter (m/s³).
//!
//! * acceleration `a_t = (p_{t+2} − 2 p_{t+1} + p_t) · fps²`, t = 0 … T−3 (docs/method.md §8.4);
//! * acceleration error `mean_{t,j} ‖a^pred_{t,j} − a^gt_{t,j}‖`;
//! * jitter `mean_{t,j} ‖p_{t+3} − 3 p_{t+2} + 3 p_{t+1} − p_t‖ · fps³`, the mean jerk magnitude.

use serde::{Deserialize, Serialize};

use crate::array::Track;
use crate::error::{Result, check_positive};

/// A mean magnitude and its per-frame series (mean over points).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SeriesStat {
    /// Mean over all frames and points.
    pub mean: f64,
    /// Per difference frame, mean over points.
    pub per_frame: Vec<f64>,
    /// Per point, mean over frames.
    pub per_point: Vec<f64>,
}

fn stat(values: &[f64], frames: usize, points: usize) -> SeriesStat {
    let mut per_frame = vec![0.0; frames];
    let mut per_point = vec![0.0; points];
    for t in 0..frames {
        for j in 0..points {
            per_frame[t] += values[t * points + j];
            per_point[j] += values[t * points + j];
        }
    }
    let mean = per_frame.iter().sum::<f64>() / (frames * points) as f64;
    per_frame.iter_mut().for_each(|v| *v /= points as f64);
    per_point.iter_mut().for_each(|v| *v /= frames as f64);
    SeriesStat {
        mean,
        per_frame,
        per_point,
    }
}

/// Accelerations `[T−2, J, D]` in units per s² (m/s² for positions in metres). Needs T ≥ 3.
pub fn acceleration(track: &Track<'_>, fps: f64) -> Result<Vec<f64>> {
    check_positive("fps", fps)?;
    track.check_min_frames(3)?;
    let row = track.points() * track.dim();
    let x = track.data();
    let fps2 = fps * fps;
    let mut out = Vec::with_capacity((track.frames() - 2) * row);
    for t in 0..track.frames() - 2 {
        for i in 0..row {
            out.push((x[(t + 2) * row + i] - 2.0 * x[(t + 1) * row + i] + x[t * row + i]) * fps2);
        }
    }
    Ok(out)
}

fn norms(v: &[f64], dim: usize) -> Vec<f64> {
    v.chunks_exact(dim)
        .map(|c| c.iter().map(|x| x * x).sum::<f64>().sqrt())
        .collect()
}

/// Mean acceleration magnitude (m/s²).
pub fn mean_acceleration(track: &Track<'_>, fps: f64) -> Result<SeriesStat> {
    let a = acceleration(track, fps)?;
    Ok(stat(
        &norms(&a, track.dim()),
        track.frames() - 2,
        track.points(),
    ))
}

/// Acceleration error between prediction and ground truth (m/s²).
pub fn acceleration_error(pred: &Track<'_>, gt: &Track<'_>, fps: f64) -> Result<SeriesStat> {
    pred.check_same_shape(gt)?;
    let ap = acceleration(pred, fps)?;
    let ag = acceleration(gt, fps)?;
    let diff: Vec<f64> = ap.iter().zip(&ag).map(|(a, b)| a - b).collect();
    Ok(stat(
        &norms(&diff, pred.dim()),
        pred.frames() - 2,
        pred.points(),
    ))
}

/// Jitter: mean jerk magnitude (m/s³). Needs T ≥ 4.
pub fn jitter(track: &Track<'_>, fps: f64) -> Result<SeriesStat> {
    check_positive("fps", fps)?;
    track.check_min_frames(4)?;
    let row = track.points() * track.dim();
    let x = track.data();
    let fps3 = fps * fps * fps;
    let mut jerk = Vec::with_capacity((track.frames() - 3) * row);
    for t in 0..track.frames() - 3 {
        for i in 0..row {
            let v = x[(t + 3) * row + i] - 3.0 * x[(t + 2) * row + i] + 3.0 * x[(t + 1) * row + i]
                - x[t * row + i];
            jerk.push(v * fps3);
        }
    }
    Ok(stat(
        &norms(&jerk, track.dim()),
        track.frames() - 3,
        track.points(),
    ))
}
