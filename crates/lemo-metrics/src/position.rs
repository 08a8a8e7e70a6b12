//! 3D position errors in metres: MPJPE, PA-MPJPE (per-frame similarity Procrustes), and errors split
//! by a visibility mask (docs/method.md §8.4: marker and joint errors on visible and occluded points).

use serde::{Deserialize, Serialize};

use crate::array::Track;
use crate::error::{MetricsError, Result};

/// A mean Euclidean error with its per-point and per-frame means.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PositionError {
    /// Mean over all frames and points (m).
    pub mean_m: f64,
    /// Per point, mean over frames (m).
    pub per_point_m: Vec<f64>,
    /// Per frame, mean over points (m).
    pub per_frame_m: Vec<f64>,
}

fn check_pair(pred: &Track<'_>, gt: &Track<'_>) -> Result<()> {
    if pred.dim() != 3 {
        return Err(MetricsError::ShapeMismatch {
            input: pred.name().to_string(),
            expected: "[T, J, 3]".into(),
            found: pred.shape().to_vec(),
        });
    }
    pred.check_same_shape(gt)
}

fn dist(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y) * (x - y))
        .sum::<f64>()
        .sqrt()
}

fn summarise(errors: &[f64], frames: usize, points: usize) -> PositionError {
    let mut per_point = vec![0.0; points];
    let mut per_frame = vec![0.0; frames];
    for t in 0..frames {
        for j in 0..points {
            let e = errors[t * points + j];
            per_point[j] += e;
            per_frame[t] += e;
        }
    }
    let total: f64 = per_frame.iter().sum();
    per_point.iter_mut().for_each(|v| *v /= frames as f64);
    per_frame.iter_mut().for_each(|v| *v /= points as f64);
    PositionError {
        mean_m: total / (frames * points) as f64,
        per_point_m: per_point,
        per_frame_m: per_frame,
    }
}

/// Mean per-joint position error: `mean_{t,j} ‖pred − gt‖`.
pub fn mpjpe(pred: &Track<'_>, gt: &Track<'_>) -> Result<PositionError> {
    check_pair(pred, gt)?;
    let (t, j) = (pred.frames(), pred.points());
    let errors: Vec<f64> = (0..t * j)
        .map(|i| dist(pred.at(i / j, i % j), gt.at(i / j, i % j)))
        .collect();
    Ok(summarise(&errors, t, j))
}

/// The similarity transform `y ≈ scale · R x + translation` that best maps one point set onto another.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Similarity {
    pub scale: f64,
    /// Row-major proper rotation (det = +1).
    pub rotation: [[f64; 3]; 3],
    pub translation: [f64; 3],
}

impl Similarity {
    pub fn apply(&self, p: &[f64]) -> [f64; 3] {
        let r = &self.rotation;
        let mut out = [0.0; 3];
        for (a, o) in out.iter_mut().enumerate() {
            *o = self.scale * (r[a][0] * p[0] + r[a][1] * p[1] + r[a][2] * p[2])
                + self.translation[a];
        }
        out
    }
}

/// Least-squares similarity (Umeyama) aligning `src` onto `dst`, both `[K, 3]` flat: minimises
/// `Σ ‖s R src_k + t − dst_k‖²` over proper rotations R, scale s ≥ 0 and t. The rotation comes from
/// Horn's quaternion method (the top eigenvector of a symmetric 4×4 matrix, by Jacobi iteration),
/// which is the SVD solution with the reflection excluded. If `src` has no spread, s = 0.
pub fn procrustes(src: &[f64], dst: &[f64]) -> Similarity {
    let k = (src.len() / 3).min(dst.len() / 3).max(1);
    let mut ms = [0.0; 3];
    let mut md = [0.0; 3];
    for i in 0..k {
        for a in 0..3 {
            ms[a] += src[3 * i + a];
            md[a] += dst[3 * i + a];
        }
    }
    ms.iter_mut()
        .chain(md.iter_mut())
        .for_each(|v| *v /= k as f64);
    // Cross-covariance S[a][b] = Σ x_a y_b of the centred points, and the spread of src.
    let mut s = [[0.0; 3]; 3];
    let mut var = 0.0;
    for i in 0..k {
        let x = [
            src[3 * i] - ms[0],
            src[3 * i + 1] - ms[1],
            src[3 * i + 2] - ms[2],
        ];
        let y = [
            dst[3 * i] - md[0],
            dst[3 * i + 1] - md[1],
            dst[3 * i + 2] - md[2],
        ];
        for a in 0..3 {
            var += x[a] * x[a];
            for b in 0..3 {
                s[a][b] += x[a] * y[b];
            }
        }
    }
    let (sxx, sxy, sxz) = (s[0][0], s[0][1], s[0][2]);
    let (syx, syy, syz) = (s[1][0], s[1][1], s[1][2]);
    let (szx, szy, szz) = (s[2][0], s[2][1], s[2][2]);
    let n = [
        [sxx + syy + szz, syz - szy, szx - sxz, sxy - syx],
        [syz - szy, sxx - syy - szz, sxy + syx, szx + sxz],
        [szx - sxz, sxy + syx, -sxx + syy - szz, syz + szy],
        [sxy - syx, szx + sxz, syz + szy, -sxx - syy + szz],
    ];
    let (vals, vecs) = jacobi_eigen4(n);
    let mut best = 0;
    for i in 1..4 {
        if vals[i] > vals[best] {
            best = i;
        }
    }
    let q = [vecs[0][best], vecs[1][best], vecs[2][best], vecs[3][best]];
    let rotation = quat_to_matrix(q);
    // Σ y · R x equals the top eigenvalue; clamp tiny negative round-off.
    let scale = if var > 0.0 {
        (vals[best] / var).max(0.0)
    } else {
        0.0
    };
    let mut translation = [0.0; 3];
    for a in 0..3 {
        let rx = rotation[a][0] * ms[0] + rotation[a][1] * ms[1] + rotation[a][2] * ms[2];
        translation[a] = md[a] - scale * rx;
    }
    Similarity {
        scale,
        rotation,
        translation,
    }
}

fn quat_to_matrix(q: [f64; 4]) -> [[f64; 3]; 3] {
    let norm = q.iter().map(|v| v * v).sum::<f64>().sqrt();
    let [w, x, y, z] = if norm > 0.0 {
        q.map(|v| v / norm)
    } else {
        [1.0, 0.0, 0.0, 0.0]
    };
    [
        [
            w * w + x * x - y * y - z * z,
            2.0 * (x * y - w * z),
            2.0 * (x * z + w * y),
        ],
        [
            2.0 * (x * y + w * z),
            w * w - x * x + y * y - z * z,
            2.0 * (y * z - w * x),
        ],
        [
            2.0 * (x * z - w * y),
            2.0 * (y * z + w * x),
            w * w - x * x - y * y + z * z,
        ],
    ]
}

/// Eigen-decomposition of a symmetric 4×4 matrix by cyclic Jacobi rotations: returns eigenvalues and
/// the matrix whose columns are the eigenvectors. Converges quadratically; 30 sweeps is far beyond need.
fn jacobi_eigen4(mut a: [[f64; 4]; 4]) -> ([f64; 4], [[f64; 4]; 4]) {
    let mut v = [[0.0; 4]; 4];
    for (i, row) in v.iter_mut().enumerate() {
        row[i] = 1.0;
    }
    let scale: f64 = a.iter().flatten().map(|x| x * x).sum::<f64>().sqrt();
    for _ in 0..30 {
        let off: f64 = (0..4)
            .flat_map(|p| ((p + 1)..4).map(move |q| (p, q)))
            .map(|(p, q)| a[p][q] * a[p][q])
            .sum();
        if off.sqrt() <= 1e-300_f64.max(scale * 1e-17) {
            break;
        }
        for p in 0..4 {
            for q in (p + 1)..4 {
                if a[p][q] == 0.0 {
                    continue;
                }
                let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
                let t = if theta.abs() > 1e150 {
                    0.5 / theta
                } else {
                    theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt())
                };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for row in a.iter_mut() {
                    let (akp, akq) = (row[p], row[q]);
                    row[p] = c * akp - s * akq;
                    row[q] = s * akp + c * akq;
                }
                let (rp, rq) = (a[p], a[q]);
                for k in 0..4 {
                    a[p][k] = c * rp[k] - s * rq[k];
                    a[q][k] = s * rp[k] + c * rq[k];
                }
                for row in v.iter_mut() {
                    let (vkp, vkq) = (row[p], row[q]);
                    row[p] = c * vkp - s * vkq;
                    row[q] = s * vkp + c * vkq;
                }
            }
        }
    }
    ([a[0][0], a[1][1], a[2][2], a[3][3]], v)
}

/// Procrustes-aligned MPJPE: each predicted frame is mapped onto its ground-truth frame by the best
/// similarity transform ([`procrustes`]) before the error is measured.
pub fn pa_mpjpe(pred: &Track<'_>, gt: &Track<'_>) -> Result<PositionError> {
    check_pair(pred, gt)?;
    let (t, j) = (pred.frames(), pred.points());
    let mut errors = Vec::with_capacity(t * j);
    for f in 0..t {
        let src = &pred.data()[f * j * 3..(f + 1) * j * 3];
        let dst = &gt.data()[f * j * 3..(f + 1) * j * 3];
        let sim = procrustes(src, dst);
        for k in 0..j {
            errors.push(dist(
                &sim.apply(&src[3 * k..3 * k + 3]),
                &dst[3 * k..3 * k + 3],
            ));
        }
    }
    Ok(summarise(&errors, t, j))
}

/// A position error split by a visibility mask.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SplitError {
    /// Mean over all (frame, point) pairs (m).
    pub all_m: f64,
    /// Mean over visible pairs (m); None if there are none.
    pub visible_m: Option<f64>,
    /// Mean over occluded pairs (m); None if there are none.
    pub occluded_m: Option<f64>,
    pub visible_count: usize,
    pub occluded_count: usize,
}

/// `‖pred − gt‖` averaged over all, visible and occluded points. `visible` is `[J]` (the same mask every
/// frame) or `[T, J]`, true = visible.
pub fn split_position_error(
    pred: &Track<'_>,
    gt: &Track<'_>,
    visible: &[bool],
    mask_name: &str,
) -> Result<SplitError> {
    check_pair(pred, gt)?;
    let (t, j) = (pred.frames(), pred.points());
    let per_frame_mask = if visible.len() == j {
        false
    } else if visible.len() == t * j {
        true
    } else {
        return Err(MetricsError::ShapeMismatch {
            input: mask_name.to_string(),
            expected: format!(
                "[{j}] or [{t}, {j}] (points, or frames × points, of {})",
                pred.name()
            ),
            found: vec![visible.len()],
        });
    };
    let (mut sv, mut so, mut nv, mut no) = (0.0, 0.0, 0usize, 0usize);
    for f in 0..t {
        for k in 0..j {
            let e = dist(pred.at(f, k), gt.at(f, k));
            let vis = if per_frame_mask {
                visible[f * j + k]
            } else {
                visible[k]
            };
            if vis {
                sv += e;
                nv += 1;
            } else {
                so += e;
                no += 1;
            }
        }
    }
    Ok(SplitError {
        all_m: (sv + so) / (nv + no) as f64,
        visible_m: (nv > 0).then(|| sv / nv as f64),
        occluded_m: (no > 0).then(|| so / no as f64),
        visible_count: nv,
        occluded_count: no,
    })
}

/// A position error split along a camera's optical axis: what a monocular fit cannot see (the
/// depth, camera z) apart from what it can (the image plane, camera x and y).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CameraAxisError {
    /// Mean over all (frame, point) pairs of `|Δz_cam|` (m).
    pub depth_m: f64,
    /// Mean of `Δz_cam` (m): positive when the prediction is farther from the camera.
    pub depth_signed_m: f64,
    /// Mean of `‖(Δx_cam, Δy_cam)‖` (m).
    pub image_plane_m: f64,
    /// MPJPE after each predicted frame is shifted along the optical axis by its mean `Δz_cam`
    /// (m): the error left if the whole body's depth per frame were right.
    pub mpjpe_depth_aligned_m: f64,
    /// Per frame, the mean `Δz_cam` over the points (m).
    pub per_frame_depth_signed_m: Vec<f64>,
}

/// `pred − gt` of one (frame, point) pair in camera axes, given the world-to-camera rotation
/// (rows are the camera's x, y, z axes in world coordinates).
fn camera_delta(a: &[f64], b: &[f64], cam_from_world: &[[f64; 3]; 3]) -> [f64; 3] {
    let d = [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
    cam_from_world.map(|r| r[0] * d[0] + r[1] * d[1] + r[2] * d[2])
}

/// Refuses a matrix that is not a rotation (to 1e-6), which would scale the error.
fn check_rotation(r: &[[f64; 3]; 3]) -> Result<()> {
    for a in 0..3 {
        for b in 0..3 {
            let dot: f64 = (0..3).map(|k| r[a][k] * r[b][k]).sum();
            let want = if a == b { 1.0 } else { 0.0 };
            if !dot.is_finite() || (dot - want).abs() > 1e-6 {
                return Err(MetricsError::InvalidParameter {
                    name: "cam_from_world".into(),
                    message: format!("not a rotation: rows {a} and {b} have dot product {dot}"),
                });
            }
        }
    }
    Ok(())
}

/// [`CameraAxisError`] of world-frame `pred` against `gt`, for a camera whose world-to-camera
/// rotation is `cam_from_world` (only the rotation matters: errors are differences).
pub fn camera_axis_error(
    pred: &Track<'_>,
    gt: &Track<'_>,
    cam_from_world: &[[f64; 3]; 3],
) -> Result<CameraAxisError> {
    check_pair(pred, gt)?;
    let (t, j) = (pred.frames(), pred.points());
    if t == 0 || j == 0 {
        return Err(MetricsError::Empty {
            input: pred.name().to_string(),
            what: "no frames or no points".into(),
        });
    }
    check_rotation(cam_from_world)?;
    let (mut depth, mut plane, mut aligned) = (0.0, 0.0, 0.0);
    let mut per_frame = Vec::with_capacity(t);
    for f in 0..t {
        let d: Vec<[f64; 3]> = (0..j)
            .map(|k| camera_delta(pred.at(f, k), gt.at(f, k), cam_from_world))
            .collect();
        let mean_z = d.iter().map(|v| v[2]).sum::<f64>() / j as f64;
        for v in &d {
            depth += v[2].abs();
            plane += v[0].hypot(v[1]);
            aligned += (v[0] * v[0] + v[1] * v[1] + (v[2] - mean_z).powi(2)).sqrt();
        }
        per_frame.push(mean_z);
    }
    let n = (t * j) as f64;
    Ok(CameraAxisError {
        depth_m: depth / n,
        depth_signed_m: per_frame.iter().sum::<f64>() / t as f64,
        image_plane_m: plane / n,
        mpjpe_depth_aligned_m: aligned / n,
        per_frame_depth_signed_m: per_frame,
    })
}
