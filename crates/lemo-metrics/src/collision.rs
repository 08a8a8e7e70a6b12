//! The non-collision score (docs/method.md §8.3, after PLACE's evaluation).
//!
//! Per frame, the scene SDF (metres, negative inside geometry) is sampled at every body vertex by the
//! caller (the scene crate). The frame scores 1 if no vertex has SDF < 0, else the fraction of
//! vertices with SDF ≥ 0. The score is the mean over frames; 1 means no penetration at all.
//! The companion contact ratio is the fraction of frames with at least one vertex at SDF < 0.

use serde::{Deserialize, Serialize};

use crate::error::{MetricsError, Result, check_finite, check_len};

/// The result over all frames.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NonCollision {
    /// Mean of the per-frame scores, in `[0, 1]`.
    pub score: f64,
    /// Fraction of frames with at least one vertex at SDF < 0.
    pub penetrating_frame_ratio: f64,
    /// The per-frame scores.
    pub per_frame: Vec<f64>,
}

/// Accumulates per-frame scores, so SDF values can be sampled and scored one frame at a time.
#[derive(Debug, Clone)]
pub struct NonCollisionAccumulator {
    input: String,
    vertices: Option<usize>,
    per_frame: Vec<f64>,
    penetrating: usize,
}

impl NonCollisionAccumulator {
    /// `input` names the data in error messages.
    pub fn new(input: &str) -> Self {
        NonCollisionAccumulator {
            input: input.to_string(),
            vertices: None,
            per_frame: Vec::new(),
            penetrating: 0,
        }
    }

    /// Scores one frame from the SDF values at its vertices; every frame needs the same vertex count.
    pub fn push_frame(&mut self, sdf: &[f64]) -> Result<f64> {
        let frame = self.per_frame.len();
        let name = format!("{} (frame {frame})", self.input);
        if sdf.is_empty() {
            return Err(MetricsError::Empty {
                input: name,
                what: "no SDF values".into(),
            });
        }
        if let Some(v) = self.vertices
            && v != sdf.len()
        {
            return Err(MetricsError::ShapeMismatch {
                input: name,
                expected: format!("{v} SDF values (as in frame 0)"),
                found: vec![sdf.len()],
            });
        }
        check_finite(&name, sdf)?;
        self.vertices = Some(sdf.len());
        let outside = sdf.iter().filter(|&&d| d >= 0.0).count();
        let score = if outside == sdf.len() {
            1.0
        } else {
            self.penetrating += 1;
            outside as f64 / sdf.len() as f64
        };
        self.per_frame.push(score);
        Ok(score)
    }

    pub fn finish(self) -> Result<NonCollision> {
        if self.per_frame.is_empty() {
            return Err(MetricsError::Empty {
                input: self.input,
                what: "no frames".into(),
            });
        }
        let n = self.per_frame.len() as f64;
        Ok(NonCollision {
            score: self.per_frame.iter().sum::<f64>() / n,
            penetrating_frame_ratio: self.penetrating as f64 / n,
            per_frame: self.per_frame,
        })
    }
}

/// Non-collision from SDF values `[T, V]` row-major.
pub fn non_collision(
    input: &str,
    sdf: &[f64],
    frames: usize,
    vertices: usize,
) -> Result<NonCollision> {
    check_len(input, sdf.len(), &[frames, vertices])?;
    let mut acc = NonCollisionAccumulator::new(input);
    if vertices == 0 {
        return Err(MetricsError::Empty {
            input: input.to_string(),
            what: "zero vertices".into(),
        });
    }
    for row in sdf.chunks_exact(vertices) {
        acc.push_frame(row)?;
    }
    acc.finish()
}

/// Non-collision with the SDF sampled on demand: `sample(t, out)` fills `out` (length `vertices`) with
/// the SDF at frame `t`'s vertices, or returns an error that is passed on unchanged.
pub fn non_collision_with<E, F>(
    input: &str,
    frames: usize,
    vertices: usize,
    mut sample: F,
) -> std::result::Result<NonCollision, E>
where
    E: From<MetricsError>,
    F: FnMut(usize, &mut [f64]) -> std::result::Result<(), E>,
{
    if vertices == 0 {
        return Err(MetricsError::Empty {
            input: input.to_string(),
            what: "zero vertices".into(),
        }
        .into());
    }
    let mut acc = NonCollisionAccumulator::new(input);
    let mut buf = vec![0.0; vertices];
    for t in 0..frames {
        sample(t, &mut buf)?;
        acc.push_frame(&buf)?;
    }
    Ok(acc.finish()?)
}
