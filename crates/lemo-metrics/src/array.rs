//! Checked, borrowed views of the flat row-major arrays the metrics take.

use crate::error::{MetricsError, Result, check_finite, check_len};

/// A `[T, J, D]` array: `T` frames of `J` points with `D` coordinates each (D = 3 for 3D points in
/// metres, D = 2 for image points in pixels), row-major. Construction checks the shape and finiteness.
#[derive(Debug, Clone, Copy)]
pub struct Track<'a> {
    name: &'a str,
    data: &'a [f64],
    frames: usize,
    points: usize,
    dim: usize,
}

impl<'a> Track<'a> {
    /// `shape` must be `[T, J, dim]`.
    pub fn new(name: &'a str, data: &'a [f64], shape: &[usize], dim: usize) -> Result<Track<'a>> {
        if shape.len() != 3 || shape[2] != dim {
            return Err(MetricsError::ShapeMismatch {
                input: name.to_string(),
                expected: format!("[T, J, {dim}]"),
                found: shape.to_vec(),
            });
        }
        check_len(name, data.len(), shape)?;
        if shape[0] == 0 || shape[1] == 0 {
            return Err(MetricsError::Empty {
                input: name.to_string(),
                what: format!("shape {shape:?}"),
            });
        }
        check_finite(name, data)?;
        Ok(Track {
            name,
            data,
            frames: shape[0],
            points: shape[1],
            dim,
        })
    }

    pub fn name(&self) -> &'a str {
        self.name
    }
    pub fn data(&self) -> &'a [f64] {
        self.data
    }
    pub fn frames(&self) -> usize {
        self.frames
    }
    pub fn points(&self) -> usize {
        self.points
    }
    pub fn dim(&self) -> usize {
        self.dim
    }
    pub fn shape(&self) -> [usize; 3] {
        [self.frames, self.points, self.dim]
    }
    /// The coordinates of point `j` at frame `t` (indices must be in range).
    pub fn at(&self, t: usize, j: usize) -> &'a [f64] {
        let o = (t * self.points + j) * self.dim;
        &self.data[o..o + self.dim]
    }

    /// Fails unless `other` has the same shape as `self`.
    pub fn check_same_shape(&self, other: &Track<'_>) -> Result<()> {
        if self.shape() != other.shape() {
            return Err(MetricsError::ShapeMismatch {
                input: other.name.to_string(),
                expected: format!("{:?} (the shape of {})", self.shape(), self.name),
                found: other.shape().to_vec(),
            });
        }
        Ok(())
    }

    /// Fails unless there are at least `min` frames.
    pub fn check_min_frames(&self, min: usize) -> Result<()> {
        if self.frames < min {
            return Err(MetricsError::TooFewFrames {
                input: self.name.to_string(),
                frames: self.frames,
                min,
            });
        }
        Ok(())
    }
}

/// A value type the dataset views accept: `f64` or `f32` (read as f64; all arithmetic is f64).
pub trait Sample: Copy + Send + Sync + std::fmt::Debug + 'static {
    fn to_f64(self) -> f64;
}
impl Sample for f64 {
    #[inline]
    fn to_f64(self) -> f64 {
        self
    }
}
impl Sample for f32 {
    #[inline]
    fn to_f64(self) -> f64 {
        f64::from(self)
    }
}

/// A dataset of `N` equal-length motion sequences, `[N, T, M, 3]` row-major (a single `[T, M, 3]`
/// sequence is accepted as `N = 1`). Positions in metres, as `f64` (default) or `f32`.
#[derive(Debug, Clone, Copy)]
pub struct Sequences<'a, S: Sample = f64> {
    name: &'a str,
    data: &'a [S],
    n: usize,
    frames: usize,
    points: usize,
}

impl<'a, S: Sample> Sequences<'a, S> {
    /// `shape` is `[N, T, M, 3]` or `[T, M, 3]`.
    pub fn new(name: &'a str, data: &'a [S], shape: &[usize]) -> Result<Sequences<'a, S>> {
        let (n, frames, points) = match shape {
            [n, t, m, 3] => (*n, *t, *m),
            [t, m, 3] => (1, *t, *m),
            _ => {
                return Err(MetricsError::ShapeMismatch {
                    input: name.to_string(),
                    expected: "[N, T, M, 3] or [T, M, 3]".to_string(),
                    found: shape.to_vec(),
                });
            }
        };
        check_len(name, data.len(), shape)?;
        if n == 0 || points == 0 {
            return Err(MetricsError::Empty {
                input: name.to_string(),
                what: format!("shape {shape:?}"),
            });
        }
        if let Some(index) = data.iter().position(|v| !v.to_f64().is_finite()) {
            return Err(MetricsError::NonFinite {
                input: name.to_string(),
                index,
                value: data[index].to_f64(),
            });
        }
        Ok(Sequences {
            name,
            data,
            n,
            frames,
            points,
        })
    }

    pub fn name(&self) -> &'a str {
        self.name
    }
    pub fn data(&self) -> &'a [S] {
        self.data
    }
    pub fn num_sequences(&self) -> usize {
        self.n
    }
    pub fn frames(&self) -> usize {
        self.frames
    }
    pub fn points(&self) -> usize {
        self.points
    }
    /// F = 3M features per frame.
    pub fn features(&self) -> usize {
        self.points * 3
    }
    /// Sequence `i` as a `[T, 3M]` slice.
    pub fn sequence(&self, i: usize) -> &'a [S] {
        let len = self.frames * self.features();
        &self.data[i * len..(i + 1) * len]
    }
}
