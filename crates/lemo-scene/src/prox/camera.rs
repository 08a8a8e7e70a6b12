//! The PROX colour camera (pinhole, no distortion in the fitting) and the cam2world transform.

use std::path::Path;

use tch::Tensor;

use crate::{Result, SceneError};

/// PROX/LEMO intrinsics (both LEMO configs): fx, fy, cx, cy.
pub const PROX_FX: f64 = 1060.53;
pub const PROX_FY: f64 = 1060.38;
pub const PROX_CX: f64 = 951.30;
pub const PROX_CY: f64 = 536.77;
/// Kinect colour image size (pixels).
pub const PROX_WIDTH: usize = 1920;
pub const PROX_HEIGHT: usize = 1080;
/// The largest image width or height a calibration may state (renderers allocate images of it).
pub const MAX_IMAGE_SIDE: u64 = 16384;

/// Pinhole intrinsics: `u = fx·X/Z + cx`, `v = fy·Y/Z + cy` on colour-camera points (OpenCV frame:
/// x right, y down, z forward).
#[derive(Clone, Debug, PartialEq)]
pub struct Intrinsics {
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    pub width: usize,
    pub height: usize,
    /// Distortion coefficients from the calibration file (unused by the fitting, kept for I/O).
    pub k: Vec<f64>,
}

impl Default for Intrinsics {
    fn default() -> Self {
        Intrinsics {
            fx: PROX_FX,
            fy: PROX_FY,
            cx: PROX_CX,
            cy: PROX_CY,
            width: PROX_WIDTH,
            height: PROX_HEIGHT,
            k: vec![0.0; 5],
        }
    }
}

pub(crate) fn num_array(path: &Path, v: &serde_json::Value, field: &str) -> Result<Vec<f64>> {
    let bad = |m: String| SceneError::Field {
        path: path.to_path_buf(),
        field: field.into(),
        message: m,
    };
    let arr = v
        .as_array()
        .ok_or_else(|| bad(format!("expected an array, got {v}")))?;
    let mut out = Vec::new();
    for x in arr {
        match x.as_array() {
            Some(row) => {
                for y in row {
                    out.push(
                        y.as_f64()
                            .filter(|y| y.is_finite())
                            .ok_or_else(|| bad(format!("not a finite number: {y}")))?,
                    );
                }
            }
            None => out.push(
                x.as_f64()
                    .filter(|y| y.is_finite())
                    .ok_or_else(|| bad(format!("not a finite number: {x}")))?,
            ),
        }
    }
    Ok(out)
}

impl Intrinsics {
    /// Reads `calibration/Color.json` (`camera_mtx` 3×3 required; `k` optional). The image size is
    /// PROX's 1920×1080 unless the file has `width`/`height`.
    pub fn load(path: &Path) -> Result<Intrinsics> {
        let json = crate::read_json(path)?;
        let field = |f: &str, m: String| SceneError::Field {
            path: path.to_path_buf(),
            field: f.into(),
            message: m,
        };
        let m = json
            .get("camera_mtx")
            .ok_or_else(|| field("camera_mtx", "missing (expected a 3x3 matrix)".into()))?;
        let m = num_array(path, m, "camera_mtx")?;
        if m.len() != 9 {
            return Err(field(
                "camera_mtx",
                format!("expected 3x3 = 9 numbers, got {}", m.len()),
            ));
        }
        let (fx, fy, cx, cy) = (m[0], m[4], m[2], m[5]);
        if fx <= 0.0 || fy <= 0.0 {
            return Err(field(
                "camera_mtx",
                format!("focal lengths must be positive, got fx {fx} fy {fy}"),
            ));
        }
        let k = match json.get("k") {
            Some(k) => num_array(path, k, "k")?,
            None => Vec::new(),
        };
        let size = |key: &str, default: usize| -> Result<usize> {
            match json.get(key) {
                None => Ok(default),
                Some(v) => v
                    .as_u64()
                    .filter(|&n| n > 0 && n <= MAX_IMAGE_SIDE)
                    .map(|n| n as usize)
                    .ok_or_else(|| {
                        field(
                            key,
                            format!("expected an image size in 1..={MAX_IMAGE_SIDE}, got {v}"),
                        )
                    }),
            }
        };
        Ok(Intrinsics {
            fx,
            fy,
            cx,
            cy,
            width: size("width", PROX_WIDTH)?,
            height: size("height", PROX_HEIGHT)?,
            k,
        })
    }

    /// Writes a PROX-style `Color.json` (camera_mtx, k, f, c, identity view_mtx/R, zero T, size).
    pub fn save(&self, path: &Path) -> Result<()> {
        let k = if self.k.is_empty() {
            vec![0.0; 5]
        } else {
            self.k.clone()
        };
        let v = serde_json::json!({
            "camera_mtx": [[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]],
            "k": k,
            "f": [self.fx, self.fy],
            "c": [self.cx, self.cy],
            "view_mtx": [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]],
            "R": [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            "T": [0.0, 0.0, 0.0],
            "width": self.width,
            "height": self.height,
        });
        crate::write_json(path, &v)
    }

    /// The same camera for rendering (`lemo_render`'s pinhole: no distortion).
    pub fn pinhole(&self) -> Result<lemo_render::Pinhole> {
        Ok(lemo_render::Pinhole::new(
            self.fx,
            self.fy,
            self.cx,
            self.cy,
            self.width,
            self.height,
        )?)
    }

    /// Projects a camera-frame point; `None` when it is not in front of the camera (z ≤ 1e-6).
    pub fn project(&self, p: [f64; 3]) -> Option<[f64; 2]> {
        (p[2] > 1e-6).then(|| {
            [
                self.fx * p[0] / p[2] + self.cx,
                self.fy * p[1] / p[2] + self.cy,
            ]
        })
    }

    /// Whether pixel (u, v) lies in the image.
    pub fn in_image(&self, uv: [f64; 2]) -> bool {
        uv[0] >= 0.0 && uv[1] >= 0.0 && uv[0] < self.width as f64 && uv[1] < self.height as f64
    }

    /// Differentiable projection of camera-frame points [..., 3] to pixels [..., 2].
    pub fn project_tensor(&self, points: &Tensor) -> Result<Tensor> {
        let s = points.size();
        if s.last() != Some(&3) {
            return Err(SceneError::Shape {
                what: "points to project".into(),
                expected: "[..., 3]".into(),
                found: s,
            });
        }
        let z = points.narrow(-1, 2, 1);
        let x = points.narrow(-1, 0, 1) / &z * self.fx + self.cx;
        let y = points.narrow(-1, 1, 1) / &z * self.fy + self.cy;
        Ok(Tensor::cat(&[x, y], -1))
    }
}

/// `x_world = R·x_cam + t` (`cam2world/<Scene>.json`, a 4×4 list with last row 0 0 0 1).
#[derive(Clone, Debug, PartialEq)]
pub struct CamToWorld {
    /// Row-major rotation.
    pub r: [[f64; 3]; 3],
    pub t: [f64; 3],
}

impl CamToWorld {
    pub fn identity() -> CamToWorld {
        CamToWorld {
            r: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            t: [0.0; 3],
        }
    }

    /// Checks that `r` is a rotation (orthonormal, det +1, tolerance 1e-4).
    pub fn new(r: [[f64; 3]; 3], t: [f64; 3], what: &str) -> Result<CamToWorld> {
        for i in 0..3 {
            for j in 0..3 {
                let d: f64 = (0..3).map(|k| r[k][i] * r[k][j]).sum();
                let want = if i == j { 1.0 } else { 0.0 };
                if (d - want).abs() >= 1e-4 || d.is_nan() {
                    return Err(crate::invalid(
                        what,
                        format!("the 3x3 block is not a rotation (RᵀR[{i}][{j}] = {d})"),
                    ));
                }
            }
        }
        let det = r[0][0] * (r[1][1] * r[2][2] - r[1][2] * r[2][1])
            - r[0][1] * (r[1][0] * r[2][2] - r[1][2] * r[2][0])
            + r[0][2] * (r[1][0] * r[2][1] - r[1][1] * r[2][0]);
        if det < 0.0 {
            return Err(crate::invalid(
                what,
                "the 3x3 block is a reflection (det < 0)",
            ));
        }
        if t.iter().any(|x| !x.is_finite()) {
            return Err(crate::invalid(what, "non-finite translation"));
        }
        Ok(CamToWorld { r, t })
    }

    pub fn load(path: &Path) -> Result<CamToWorld> {
        let json = crate::read_json(path)?;
        let m = num_array(path, &json, "matrix")?;
        let field = |m: String| SceneError::Field {
            path: path.to_path_buf(),
            field: "matrix".into(),
            message: m,
        };
        if m.len() != 16 {
            return Err(field(format!(
                "expected a 4x4 matrix (16 numbers), got {}",
                m.len()
            )));
        }
        if (m[12].abs() + m[13].abs() + m[14].abs() + (m[15] - 1.0).abs()) > 1e-6 {
            return Err(field(format!(
                "last row must be 0 0 0 1, got {:?}",
                &m[12..16]
            )));
        }
        let r = [[m[0], m[1], m[2]], [m[4], m[5], m[6]], [m[8], m[9], m[10]]];
        Self::new(r, [m[3], m[7], m[11]], &path.display().to_string())
    }

    pub fn save(&self, path: &Path) -> Result<()> {
        let r = &self.r;
        let v = serde_json::json!([
            [r[0][0], r[0][1], r[0][2], self.t[0]],
            [r[1][0], r[1][1], r[1][2], self.t[1]],
            [r[2][0], r[2][1], r[2][2], self.t[2]],
            [0.0, 0.0, 0.0, 1.0],
        ]);
        crate::write_json(path, &v)
    }

    pub fn apply(&self, p: [f64; 3]) -> [f64; 3] {
        std::array::from_fn(|i| {
            self.r[i][0] * p[0] + self.r[i][1] * p[1] + self.r[i][2] * p[2] + self.t[i]
        })
    }

    /// world → camera.
    pub fn inverse(&self) -> CamToWorld {
        let rt: [[f64; 3]; 3] = std::array::from_fn(|i| std::array::from_fn(|j| self.r[j][i]));
        let t = std::array::from_fn(|i| {
            -(rt[i][0] * self.t[0] + rt[i][1] * self.t[1] + rt[i][2] * self.t[2])
        });
        CamToWorld { r: rt, t }
    }

    /// Camera centre in the world.
    pub fn camera_center(&self) -> [f64; 3] {
        self.t
    }

    /// Applies the transform to points [..., 3] (differentiable).
    pub fn apply_tensor(&self, points: &Tensor) -> Result<Tensor> {
        let s = points.size();
        if s.last() != Some(&3) {
            return Err(SceneError::Shape {
                what: "points to transform".into(),
                expected: "[..., 3]".into(),
                found: s,
            });
        }
        let flat: Vec<f64> = self.r.iter().flatten().copied().collect();
        let r = Tensor::from_slice(&flat)
            .reshape([3, 3])
            .to_kind(points.kind())
            .to_device(points.device());
        let t = Tensor::from_slice(&self.t)
            .to_kind(points.kind())
            .to_device(points.device());
        Ok(points.matmul(&r.tr()) + t)
    }

    /// A camera at `eye` looking at `target` in a z-up world, as an OpenCV camera (x right,
    /// y down, z forward).
    pub fn look_at(eye: [f64; 3], target: [f64; 3]) -> Result<CamToWorld> {
        let e = glam::DVec3::from_array(eye);
        let f = (glam::DVec3::from_array(target) - e).normalize_or_zero();
        let right = f.cross(glam::DVec3::Z).normalize_or_zero();
        if f == glam::DVec3::ZERO || right == glam::DVec3::ZERO {
            return Err(crate::invalid(
                "camera look-at",
                "eye equals target or the view is vertical",
            ));
        }
        let down = f.cross(right);
        let r = [
            [right.x, down.x, f.x],
            [right.y, down.y, f.y],
            [right.z, down.z, f.z],
        ];
        CamToWorld::new(r, eye, "camera look-at")
    }
}
