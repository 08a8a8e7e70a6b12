//! Marker visibility over time: the one occlusion-mask type of the project (LEMO's
//! `mask_markers.npy`, the masks `lemo synth` and `lemo masks` write, the training masks of the
//! infilling prior). Layout `[T, K]`, 1 = visible, 0 = occluded (docs/method.md §2.8).

use std::path::Path;

use lemo_io::{Array, Npz};

use crate::error::{BodyError, Result};

/// Per-frame visibility of `markers` markers over `frames` frames (true = visible).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct MarkerMask {
    pub frames: usize,
    pub markers: usize,
    /// Row-major `[frames, markers]`.
    pub visible: Vec<bool>,
}

fn mask_err(path: &Path, key: &str, message: String) -> BodyError {
    BodyError::InvalidModel {
        path: path.to_path_buf(),
        key: key.to_string(),
        message,
    }
}

impl MarkerMask {
    /// Every marker visible in every frame.
    pub fn all_visible(frames: usize, markers: usize) -> MarkerMask {
        MarkerMask {
            frames,
            markers,
            visible: vec![true; frames * markers],
        }
    }

    /// The listed markers occluded in every frame (LEMO's random-marker training masks).
    pub fn occluding(frames: usize, markers: usize, occluded: &[usize]) -> Result<MarkerMask> {
        let mut m = MarkerMask::all_visible(frames, markers);
        for &k in occluded {
            if k >= markers {
                return Err(BodyError::Config {
                    what: "occlusion mask".into(),
                    message: format!("marker index {k} is not below {markers}"),
                });
            }
            for t in 0..frames {
                m.visible[t * markers + k] = false;
            }
        }
        Ok(m)
    }

    /// An array `[T, K]` of 0/1 values (float, integer or bool) read from `path`, key `key`.
    pub fn from_array(a: &Array, path: &Path, key: &str) -> Result<MarkerMask> {
        let [frames, markers] = a.shape[..] else {
            return Err(mask_err(
                path,
                key,
                format!("shape {:?}, expected [T, K]", a.shape),
            ));
        };
        let v = a.to_f64().ok_or_else(|| {
            mask_err(
                path,
                key,
                format!("dtype {}, expected numbers or bools", a.dtype_name()),
            )
        })?;
        let mut visible = Vec::with_capacity(v.len());
        for (i, &x) in v.iter().enumerate() {
            if x != 0.0 && x != 1.0 {
                let (t, k) = (i / markers.max(1), i % markers.max(1));
                return Err(mask_err(
                    path,
                    key,
                    format!("value {x} at frame {t}, marker {k} is not 0 or 1"),
                ));
            }
            visible.push(x == 1.0);
        }
        Ok(MarkerMask {
            frames,
            markers,
            visible,
        })
    }

    /// Reads a `.npy` mask `[T, K]` (LEMO's `mask_markers/<rec>/mask_markers.npy`).
    pub fn load(path: &Path) -> Result<MarkerMask> {
        let a = lemo_io::read_npy(path)?;
        Self::from_array(&a, path, "array")
    }

    /// [`MarkerMask::load`], also accepting a `[K]` mask (the same for every one of `frames`
    /// frames); a `[T, K]` mask must have `frames` rows.
    pub fn load_for_frames(path: &Path, frames: usize) -> Result<MarkerMask> {
        let a = lemo_io::read_npy(path)?;
        let m = if let [k] = a.shape[..] {
            let row = Self::from_array(
                &Array {
                    shape: vec![1, k],
                    data: a.data.clone(),
                },
                path,
                "array",
            )?;
            MarkerMask {
                frames,
                markers: k,
                visible: row.visible.repeat(frames),
            }
        } else {
            Self::from_array(&a, path, "array")?
        };
        if m.frames != frames {
            return Err(mask_err(
                path,
                "array",
                format!("{} frames, expected {frames}", m.frames),
            ));
        }
        Ok(m)
    }

    /// Every mask of an `.npz` archive (one key per recording, e.g.
    /// `fixtures/lemo/mask_markers.npz`), in key order.
    pub fn load_archive(path: &Path) -> Result<Vec<(String, MarkerMask)>> {
        let npz = Npz::open(path)?;
        let mut out = Vec::new();
        for key in npz.keys() {
            out.push((key.to_string(), Self::from_array(npz.get(key)?, path, key)?));
        }
        Ok(out)
    }

    /// Writes float64 0/1 (LEMO's layout), atomically.
    pub fn save(&self, path: &Path) -> Result<()> {
        let v = self
            .visible
            .iter()
            .map(|&b| if b { 1.0 } else { 0.0 })
            .collect();
        Ok(lemo_io::write_npy(
            path,
            &Array::f64(&[self.frames, self.markers], v),
        )?)
    }

    pub fn is_visible(&self, frame: usize, marker: usize) -> bool {
        self.visible[frame * self.markers + marker]
    }

    /// Fraction of occluded entries.
    pub fn occluded_fraction(&self) -> f64 {
        self.visible.iter().filter(|v| !**v).count() as f64 / self.visible.len().max(1) as f64
    }

    /// Frames with at least one occluded marker.
    pub fn occluded_frames(&self) -> Vec<bool> {
        (0..self.frames)
            .map(|t| (0..self.markers).any(|k| !self.is_visible(t, k)))
            .collect()
    }

    /// Frames `start..start + len` (clamped to the mask).
    pub fn rows(&self, start: usize, len: usize) -> MarkerMask {
        let start = start.min(self.frames);
        let end = (start + len).min(self.frames);
        MarkerMask {
            frames: end - start,
            markers: self.markers,
            visible: self.visible[start * self.markers..end * self.markers].to_vec(),
        }
    }

    /// Non-overlapping windows of `len` frames whose occluded fraction is ≥ `min_occluded`
    /// (LEMO's training masks: 120 frames, 0.05).
    pub fn windows(&self, len: usize, min_occluded: f64) -> Vec<MarkerMask> {
        if len == 0 {
            return Vec::new();
        }
        (0..self.frames / len)
            .map(|i| self.rows(i * len, len))
            .filter(|w| w.occluded_fraction() >= min_occluded)
            .collect()
    }

    /// The fraction of entries on which two masks of the same shape agree.
    pub fn agreement(&self, other: &MarkerMask) -> Result<f64> {
        if (self.frames, self.markers) != (other.frames, other.markers) {
            return Err(BodyError::Config {
                what: "mask agreement".into(),
                message: format!(
                    "masks of shapes [{}, {}] and [{}, {}]",
                    self.frames, self.markers, other.frames, other.markers
                ),
            });
        }
        let same = self
            .visible
            .iter()
            .zip(&other.visible)
            .filter(|(a, b)| a == b)
            .count();
        Ok(same as f64 / self.visible.len().max(1) as f64)
    }
}
