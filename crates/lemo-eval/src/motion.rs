//! Motions to evaluate, as files hold them: point arrays (`joints` `[T, J, 3]`, optionally
//! `vertices`, `markers`, `contact`, `joints_2d`, `keypoints`, `sdf`), or motion parameters in any
//! flavour `lemo_motion::amass` reads, posed on a body model by `lemo_motion::posed`.

use std::path::Path;

use lemo_body::{BodyModel, MarkerSet};
use lemo_io::{Dim, Npz};
use lemo_motion::amass::{FPS_KEYS, ReadOptions};

use crate::points::PointArray;
use crate::{Result, input_err};

/// What loading needs besides the file.
#[derive(Clone, Copy, Debug)]
pub struct LoadContext<'a> {
    /// The body model for files that hold parameters (loaded without hand PCA).
    pub model: Option<&'a BodyModel>,
    /// Markers read off the vertices of files without `markers`.
    pub markers: Option<&'a MarkerSet>,
    /// The frame rate of parameter files that store none.
    pub default_fps: Option<f64>,
    /// Contact scores above this count as contact (labels 0/1 pass unchanged; default 0.5).
    pub contact_threshold: f64,
}

impl Default for LoadContext<'_> {
    fn default() -> Self {
        LoadContext {
            model: None,
            markers: None,
            default_fps: None,
            contact_threshold: 0.5,
        }
    }
}

/// One motion's points (world frame, metres) and what else the file holds.
#[derive(Clone, Debug, PartialEq)]
pub struct EvalMotion {
    pub frames: usize,
    /// The file's frame rate, if it stores one.
    pub fps: Option<f64>,
    pub joints: PointArray,
    pub vertices: Option<PointArray>,
    pub markers: Option<PointArray>,
    /// `[T, K]` contact labels.
    pub contact: Option<(usize, Vec<bool>)>,
    /// Projected joints `[T, J, 2]` (pixels).
    pub joints_2d: Option<PointArray>,
    /// Detected keypoints `[T, J, 3]` (x, y, confidence).
    pub keypoints: Option<PointArray>,
    /// Scene SDF at every vertex `[T, V]`.
    pub sdf: Option<(usize, Vec<f64>)>,
}

const TXYZ: [Dim; 3] = [Dim::Any, Dim::Any, Dim::Is(3)];

impl EvalMotion {
    /// A motion from posed points (nothing else known).
    pub fn from_points(
        joints: PointArray,
        vertices: Option<PointArray>,
        markers: Option<PointArray>,
        fps: Option<f64>,
    ) -> EvalMotion {
        EvalMotion {
            frames: joints.frames,
            fps,
            joints,
            vertices,
            markers,
            contact: None,
            joints_2d: None,
            keypoints: None,
            sdf: None,
        }
    }

    /// Reads `path`: point arrays when it has `joints`, else parameters (posed on `ctx.model`).
    pub fn load(path: &Path, ctx: &LoadContext<'_>) -> Result<EvalMotion> {
        let npz = Npz::open(path)?;
        let fps = match FPS_KEYS.iter().find(|k| npz.contains(k)) {
            Some(k) => Some(npz.scalar(k)?),
            None => None,
        };
        let (joints, vertices) = if npz.contains("joints") {
            let j = read_points(&npz, "joints", &TXYZ)?;
            let v = npz
                .contains("vertices")
                .then(|| read_points(&npz, "vertices", &TXYZ))
                .transpose()?;
            (j, v)
        } else if lemo_motion::amass::detect(&npz).is_ok() {
            pose_parameters(&npz, path, ctx)?
        } else {
            let keys: Vec<&str> = npz.keys().collect();
            return Err(input_err(
                path,
                format!(
                    "expected `joints` [T, J, 3] or motion parameters (AMASS SMPL-X G, SMPL+H G or `poses` [T, 165] with `trans`); found keys {keys:?}"
                ),
            ));
        };
        let mut m = EvalMotion {
            frames: joints.frames,
            fps,
            joints,
            vertices,
            markers: None,
            contact: None,
            joints_2d: None,
            keypoints: None,
            sdf: None,
        };
        m.read_extras(&npz, path, ctx)?;
        Ok(m)
    }

    fn read_extras(&mut self, npz: &Npz, path: &Path, ctx: &LoadContext<'_>) -> Result<()> {
        let n = self.frames;
        if let Some(v) = &self.vertices {
            check_frames(path, "vertices", v.frames, n)?;
        }
        self.markers = if npz.contains("markers") {
            let mk = read_points(npz, "markers", &TXYZ)?;
            check_frames(path, "markers", mk.frames, n)?;
            Some(mk)
        } else {
            match (ctx.markers, &self.vertices) {
                (Some(set), Some(v)) => Some(markers_from_vertices(set, v, path)?),
                _ => None,
            }
        };
        if npz.contains("contact") {
            let (s, c) = npz.f64("contact", &[Dim::Is(n), Dim::Any])?;
            self.contact = Some((
                s[1],
                c.into_iter().map(|v| v > ctx.contact_threshold).collect(),
            ));
        }
        if npz.contains("joints_2d") {
            self.joints_2d = Some(read_points(
                npz,
                "joints_2d",
                &[Dim::Is(n), Dim::Any, Dim::Is(2)],
            )?);
        }
        if npz.contains("keypoints") {
            let k = read_points(npz, "keypoints", &[Dim::Is(n), Dim::Any, Dim::Is(3)])?;
            if let Some(bad) = k.data.chunks_exact(3).map(|c| c[2]).find(|&c| c < 0.0) {
                return Err(input_err(
                    path,
                    format!("`keypoints`: negative confidence {bad}"),
                ));
            }
            self.keypoints = Some(k);
        }
        if npz.contains("sdf") {
            let (s, d) = npz.f64("sdf", &[Dim::Is(n), Dim::Any])?;
            self.sdf = Some((s[1], d));
        }
        Ok(())
    }

    /// The frame rate to evaluate at: `given`, else this file's, else 30.
    pub fn fps_or(&self, given: Option<f64>) -> f64 {
        given.or(self.fps).unwrap_or(30.0)
    }
}

fn read_points(npz: &Npz, key: &str, dims: &[Dim]) -> Result<PointArray> {
    let (s, d) = npz.f64(key, dims)?;
    PointArray::from_shape(&s, d)
}

fn check_frames(path: &Path, key: &str, frames: usize, want: usize) -> Result<()> {
    if frames != want {
        return Err(input_err(
            path,
            format!("`{key}` has {frames} frames but `joints` has {want}"),
        ));
    }
    Ok(())
}

/// Joints and vertices of a parameter file, posed on the context's model.
fn pose_parameters(
    npz: &Npz,
    path: &Path,
    ctx: &LoadContext<'_>,
) -> Result<(PointArray, Option<PointArray>)> {
    let Some(model) = ctx.model else {
        return Err(input_err(
            path,
            "holds motion parameters: pass the body model (--model)",
        ));
    };
    let opts = ReadOptions {
        default_fps: ctx.default_fps.or(Some(30.0)),
    };
    let motion = lemo_motion::amass::from_npz_with(npz, &opts)?;
    let out = lemo_motion::posed::forward_motion(model, &motion)?;
    let joints = PointArray::from_tensor(&out.joints)?;
    let vertices = PointArray::from_tensor(&out.vertices)?;
    check_finite(path, "posed vertices", &vertices.data)?;
    Ok((joints, Some(vertices)))
}

/// Refuses posed points that are not finite (finite but absurd poses can overflow the model).
fn check_finite(path: &Path, what: &str, v: &[f64]) -> Result<()> {
    if let Some(i) = v.iter().position(|x| !x.is_finite()) {
        return Err(input_err(
            path,
            format!("{what}: non-finite value at flat index {i} (are the poses sane?)"),
        ));
    }
    Ok(())
}

fn markers_from_vertices(set: &MarkerSet, v: &PointArray, path: &Path) -> Result<PointArray> {
    let ids: Vec<usize> = set.vertex_ids.iter().map(|&i| i as usize).collect();
    if let Some(&bad) = ids.iter().find(|&&i| i >= v.points) {
        return Err(input_err(
            path,
            format!(
                "marker vertex id {bad} is out of range for {} vertices",
                v.points
            ),
        ));
    }
    v.select(&ids)
}
