//! Point tracks `[T, K, D]` as flat row-major arrays (the owned counterpart of
//! `lemo_metrics::Track`).

use lemo_metrics::Track;
use tch::Tensor;

use crate::{Result, invalid};

/// `frames × points × dim` values, row-major (metres for 3-D points, pixels for 2-D ones).
#[derive(Clone, Debug, PartialEq)]
pub struct PointArray {
    pub frames: usize,
    pub points: usize,
    pub dim: usize,
    pub data: Vec<f64>,
}

impl PointArray {
    /// Checks that `data` holds `frames × points × dim` values.
    pub fn new(frames: usize, points: usize, dim: usize, data: Vec<f64>) -> Result<PointArray> {
        let want = frames.checked_mul(points).and_then(|x| x.checked_mul(dim));
        if want != Some(data.len()) {
            return Err(invalid(
                "point array",
                format!("{} values for [{frames}, {points}, {dim}]", data.len()),
            ));
        }
        Ok(PointArray {
            frames,
            points,
            dim,
            data,
        })
    }

    /// From `(shape, data)` as `lemo_io` reads a `[T, K, D]` array.
    pub fn from_shape(shape: &[usize], data: Vec<f64>) -> Result<PointArray> {
        let [t, k, d] = shape[..] else {
            return Err(invalid(
                "point array",
                format!("shape {shape:?}, expected [T, K, D]"),
            ));
        };
        PointArray::new(t, k, d, data)
    }

    /// A `[T, K, D]` tensor's values.
    pub fn from_tensor(t: &Tensor) -> Result<PointArray> {
        let s: Vec<usize> = t.size().iter().map(|&d| d as usize).collect();
        PointArray::from_shape(&s, lemo_motion::posed::tensor_f64(t)?)
    }

    pub fn shape(&self) -> [usize; 3] {
        [self.frames, self.points, self.dim]
    }

    /// Frame `t`'s values (`points × dim`).
    pub fn frame(&self, t: usize) -> &[f64] {
        let w = self.points * self.dim;
        &self.data[t * w..(t + 1) * w]
    }

    /// Frame `t`'s points as 3-vectors (3-D arrays only).
    pub fn frame_points(&self, t: usize) -> Vec<[f64; 3]> {
        self.frame(t)
            .chunks_exact(3)
            .map(|c| [c[0], c[1], c[2]])
            .collect()
    }

    /// The first `n` points of every frame (all of them when there are fewer).
    pub fn leading(&self, n: usize) -> PointArray {
        let n = n.min(self.points);
        let data = (0..self.frames)
            .flat_map(|t| self.frame(t)[..n * self.dim].iter().copied())
            .collect();
        PointArray {
            frames: self.frames,
            points: n,
            dim: self.dim,
            data,
        }
    }

    /// The listed points of every frame (indices checked by the caller against `points`).
    pub fn select(&self, ids: &[usize]) -> Result<PointArray> {
        if let Some(&bad) = ids.iter().find(|&&i| i >= self.points) {
            return Err(invalid(
                "point selection",
                format!("index {bad} for {} points", self.points),
            ));
        }
        let d = self.dim;
        let data = (0..self.frames)
            .flat_map(|t| {
                ids.iter()
                    .flat_map(move |&i| self.frame(t)[i * d..(i + 1) * d].iter().copied())
            })
            .collect();
        Ok(PointArray {
            frames: self.frames,
            points: ids.len(),
            dim: d,
            data,
        })
    }

    /// A checked `lemo_metrics` view named `name`.
    pub fn track<'a>(&'a self, name: &'a str) -> Result<Track<'a>> {
        Ok(Track::new(name, &self.data, &self.shape(), self.dim)?)
    }
}
