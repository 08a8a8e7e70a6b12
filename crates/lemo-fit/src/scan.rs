//! PROX-D's depth terms (docs/method.md §5.2): the person's depth points of a frame against the
//! body's camera-visible vertices.
//!
//! * **Scan-to-mesh** `λ_s2m · Σ_p G_ρ(d(p, visible V))`: every scan point to its nearest visible
//!   vertex (PROX: ρ = 0.2 m);
//! * **mesh-to-scan** `λ_m2s · Σ_v G_ρ(d(v, scan))`: every visible vertex outside the head to its
//!   nearest scan point (PROX: ρ = 0.5 m),
//!
//! with `G_ρ(d) = ρ²·d²/(d² + ρ²)` (GMoF on the Euclidean distance) and the weights not squared,
//! as in PROX. Nearest neighbours are exact (k-d trees over the detached positions); the
//! distances are then recomputed on the tensors, so the gradient is that of the brute-force
//! minimum; each query starts from the previous evaluation's answer, which only speeds it up. A
//! vertex is *visible* when the body does not hide it from the camera centre (self-occlusion
//! only, as PROX's `visibility_compute`), decided on a full-resolution z-buffer of the body
//! (cropped to the body's image box): the vertex projects into the image and either the triangle
//! seen at its pixel is one of its own, or no surface lies more than [`VISIBILITY_TOLERANCE_M`] in
//! front of it there.
//!
//! A scan larger than the configured cap is thinned to an evenly strided subsample for the
//! scan-to-mesh sum, which is then scaled by `total / kept`, so that the term keeps PROX's scale;
//! mesh-to-scan always searches the full scan.

use glam::DVec3;
use lemo_render::{MeshRef, Pinhole, RenderOptions, render_depth};
use lemo_scene::kdtree::KdTree;
use lemo_scene::prox::Intrinsics;
use tch::{Device, Tensor};

use crate::error::Result;
use crate::params::flat_f64;

/// A vertex at most this far behind the body's rendered surface counts as visible, metres.
pub const VISIBILITY_TOLERANCE_M: f64 = 0.002;

/// Whether a frame has depth points.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DepthAvailability {
    Present,
    Absent,
}

/// The person's depth points of one frame, ready for the depth terms.
#[derive(Debug)]
pub struct FrameScan {
    /// All points, colour-camera frame, metres.
    points: Vec<DVec3>,
    /// Over all points (mesh-to-scan).
    tree: KdTree,
    /// The scan-to-mesh points `[N, 3]` (f64, on the fitting device; cast to the vertices' kind).
    sample: Tensor,
    sample_points: Vec<DVec3>,
    /// `points.len() / N`.
    sample_scale: f64,
    /// The last answers: per sample point its nearest vertex, per vertex its nearest scan point.
    hints: std::sync::Mutex<Hints>,
}

/// Last nearest-neighbour answers, used to start the next queries (`u32::MAX`: none).
#[derive(Debug, Default)]
struct Hints {
    s2m_vertex: Vec<u32>,
    m2s_point: Vec<u32>,
}

impl FrameScan {
    /// `None` for an empty scan. `max_points` ≥ 1 caps the scan-to-mesh subsample.
    pub fn new(points_cam: &[[f64; 3]], max_points: usize, device: Device) -> Option<FrameScan> {
        if points_cam.is_empty() {
            return None;
        }
        let points: Vec<DVec3> = points_cam.iter().map(|p| DVec3::from_array(*p)).collect();
        let stride = points.len().div_ceil(max_points.max(1));
        let sample_points: Vec<DVec3> = points.iter().step_by(stride).copied().collect();
        let flat: Vec<f64> = sample_points.iter().flat_map(|p| p.to_array()).collect();
        let sample = Tensor::from_slice(&flat)
            .reshape([sample_points.len() as i64, 3])
            .to_device(device);
        Some(FrameScan {
            tree: KdTree::build(&points),
            sample_scale: points.len() as f64 / sample_points.len() as f64,
            hints: std::sync::Mutex::new(Hints {
                s2m_vertex: vec![u32::MAX; sample_points.len()],
                m2s_point: Vec::new(),
            }),
            points,
            sample,
            sample_points,
        })
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Always false (an empty scan is `None`).
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// The mean of the points (PROX-D's initial translation).
    pub fn mean_m(&self) -> [f64; 3] {
        let s: DVec3 = self.points.iter().copied().sum();
        (s / self.points.len() as f64).to_array()
    }

    /// All points (mesh-to-scan searches these).
    pub fn points(&self) -> &[DVec3] {
        &self.points
    }

    /// The points used by the scan-to-mesh term, and the factor its sum is scaled by.
    pub fn scan_to_mesh_points(&self) -> (&[DVec3], f64) {
        (&self.sample_points, self.sample_scale)
    }
}

/// The vertices the camera sees, and those of them outside the head.
#[derive(Clone, Debug, PartialEq)]
pub struct Visibility {
    pub visible: Vec<i64>,
    pub visible_body: Vec<i64>,
}

/// The colour camera cropped to the image box of `vertices_cam` (one pixel of margin), or `None`
/// when no vertex projects into the image.
fn cropped_camera(c: &Intrinsics, vertices_cam: &[[f64; 3]]) -> Result<Option<Pinhole>> {
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for p in vertices_cam.iter().filter(|p| p[2] > 0.0) {
        let uv = [c.fx * p[0] / p[2] + c.cx, c.fy * p[1] / p[2] + c.cy];
        for k in 0..2 {
            lo[k] = lo[k].min(uv[k]);
            hi[k] = hi[k].max(uv[k]);
        }
    }
    let clamp = |x: f64, n: usize| x.clamp(0.0, n as f64);
    let (u0, v0) = (
        (clamp(lo[0] - 1.0, c.width)).floor(),
        (clamp(lo[1] - 1.0, c.height)).floor(),
    );
    let (u1, v1) = (
        (clamp(hi[0] + 2.0, c.width)).ceil(),
        (clamp(hi[1] + 2.0, c.height)).ceil(),
    );
    if !(u1 > u0 && v1 > v0) {
        return Ok(None);
    }
    Ok(Some(Pinhole::new(
        c.fx,
        c.fy,
        c.cx - u0,
        c.cy - v0,
        (u1 - u0) as usize,
        (v1 - v0) as usize,
    )?))
}

/// Camera-visible vertices of a body (`vertices_cam` `[V]`, faces of the model) in the colour
/// camera `c`; `head[v]` marks the vertices that mesh-to-scan leaves out.
pub fn visibility(
    vertices_cam: &[[f64; 3]],
    faces: &[[u32; 3]],
    head: &[bool],
    c: &Intrinsics,
) -> Result<Visibility> {
    let Some(camera) = cropped_camera(c, vertices_cam)? else {
        return Ok(Visibility {
            visible: Vec::new(),
            visible_body: Vec::new(),
        });
    };
    let opts = RenderOptions {
        threads: 1,
        ..RenderOptions::default()
    };
    let frame = render_depth(&camera, &[MeshRef::new(vertices_cam, faces, 0)], &opts)?;
    let seen = |v: usize| -> bool {
        let p = vertices_cam[v];
        let Some((i, j)) = camera.pixel_of(p) else {
            return false;
        };
        match frame.hit_at(i, j) {
            None => true,
            Some(hit) => {
                faces
                    .get(hit.triangle as usize)
                    .is_some_and(|f| f.contains(&(v as u32)))
                    || p[2] <= f64::from(hit.depth_m) + VISIBILITY_TOLERANCE_M
            }
        }
    };
    let visible: Vec<i64> = (0..vertices_cam.len())
        .filter(|&v| seen(v))
        .map(|v| v as i64)
        .collect();
    let visible_body = visible
        .iter()
        .copied()
        .filter(|&v| !head.get(v as usize).copied().unwrap_or(false))
        .collect();
    Ok(Visibility {
        visible,
        visible_body,
    })
}

/// Weights and robustness scales of the two terms.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DepthWeights {
    pub s2m: f64,
    pub s2m_rho_m: f64,
    pub m2s: f64,
    pub m2s_rho_m: f64,
}

/// `ρ²·d²/(d² + ρ²)` summed over squared distances `d2`.
fn gmof_sum(d2: &Tensor, rho_m: f64) -> Tensor {
    let rho2 = rho_m * rho_m;
    (d2 * rho2 / (d2 + rho2)).sum(d2.kind())
}

fn index_tensor(ids: &[i64], device: Device) -> Tensor {
    Tensor::from_slice(ids).to_device(device)
}

fn positions(flat: &[f64], ids: &[i64]) -> Vec<DVec3> {
    ids.iter()
        .map(|&v| {
            let k = v as usize * 3;
            DVec3::new(flat[k], flat[k + 1], flat[k + 2])
        })
        .collect()
}

/// Scan-to-mesh of one frame's vertices `[V, 3]` (camera frame).
pub fn scan_to_mesh(
    vertices: &Tensor,
    scan: &FrameScan,
    vis: &Visibility,
    w: &DepthWeights,
) -> Result<Option<Tensor>> {
    if w.s2m <= 0.0 || vis.visible.is_empty() {
        return Ok(None);
    }
    let flat = flat_f64(vertices)?;
    let tree = KdTree::build(&positions(&flat, &vis.visible));
    // the visible list's position of every vertex, for the hints
    let mut slot = vec![u32::MAX; flat.len() / 3];
    for (k, &v) in vis.visible.iter().enumerate() {
        slot[v as usize] = k as u32;
    }
    let mut hints = scan
        .hints
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    let nearest: Vec<i64> = scan
        .sample_points
        .iter()
        .zip(hints.s2m_vertex.iter_mut())
        .map(|(p, hint)| {
            let guess = slot.get(*hint as usize).copied().unwrap_or(u32::MAX) as usize;
            let v = tree
                .nearest_with_hint(*p, guess)
                .map_or(0, |(k, _)| vis.visible[k]);
            *hint = v as u32;
            v
        })
        .collect();
    drop(hints);
    let v = vertices.index_select(0, &index_tensor(&nearest, vertices.device()));
    let d2 = (v - scan.sample.to_kind(vertices.kind()))
        .square()
        .sum_dim_intlist(1, false, vertices.kind());
    Ok(Some(
        gmof_sum(&d2, w.s2m_rho_m) * (w.s2m * scan.sample_scale),
    ))
}

/// Mesh-to-scan of one frame's vertices `[V, 3]` (camera frame).
pub fn mesh_to_scan(
    vertices: &Tensor,
    scan: &FrameScan,
    vis: &Visibility,
    w: &DepthWeights,
) -> Result<Option<Tensor>> {
    if w.m2s <= 0.0 || vis.visible_body.is_empty() {
        return Ok(None);
    }
    let flat = flat_f64(vertices)?;
    let mut hints = scan
        .hints
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    if hints.m2s_point.len() != flat.len() / 3 {
        hints.m2s_point = vec![u32::MAX; flat.len() / 3];
    }
    let mut targets: Vec<f64> = Vec::with_capacity(vis.visible_body.len() * 3);
    for (&v, p) in vis
        .visible_body
        .iter()
        .zip(positions(&flat, &vis.visible_body))
    {
        let hint = &mut hints.m2s_point[v as usize];
        let q = match scan.tree.nearest_with_hint(p, *hint as usize) {
            Some((k, _)) => {
                *hint = k as u32;
                scan.points[k]
            }
            None => p,
        };
        targets.extend(q.to_array());
    }
    drop(hints);
    let dev = vertices.device();
    let targets = Tensor::from_slice(&targets)
        .reshape([vis.visible_body.len() as i64, 3])
        .to_kind(vertices.kind())
        .to_device(dev);
    let v = vertices.index_select(0, &index_tensor(&vis.visible_body, dev));
    let d2 = (v - targets)
        .square()
        .sum_dim_intlist(1, false, vertices.kind());
    Ok(Some(gmof_sum(&d2, w.m2s_rho_m) * w.m2s))
}
