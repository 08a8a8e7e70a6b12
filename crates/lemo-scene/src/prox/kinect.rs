//! The Kinect calibration files `calibration/IR.json` and `calibration/Color.json`, and OpenCV's
//! camera model (pinhole plus radial and tangential distortion) as `cv2.projectPoints` and
//! `cv2.undistortPoints` apply it.
//!
//! Keys of both files (PROX's names):
//!
//! | key | size | meaning |
//! |---|---|---|
//! | `camera_mtx` | 3×3 | intrinsics `[[fx, s, cx], [0, fy, cy], [0, 0, 1]]` (OpenCV ignores `s`, so does this module) |
//! | `k` | 5 (or 4) | OpenCV distortion `k1, k2, p1, p2, k3` |
//! | `view_mtx` | 3×4 | `[R | t]`: the common Kinect frame → this sensor's frame, `t` in metres |
//! | `R` | 3 | Rodrigues vector given to `cv2.projectPoints` (a 3×3 matrix is accepted too, as OpenCV does) |
//! | `T` | 3 | translation given to `cv2.projectPoints`, metres |
//! | `f`, `c` | 2, 2 | focal lengths and principal point |
//! | `width`, `height` | optional | image size; otherwise 512×424 (IR) or 1920×1080 (colour) |
//!
//! The common frame is the one the IR `view_mtx` leaves: PROX turns depth into points with the
//! inverse of the IR `view_mtx`, projects them into the colour image with the colour `R`, `T`,
//! and maps them into colour-camera coordinates with the colour `view_mtx` ([`crate::prox::scan`]).

use std::path::{Path, PathBuf};

use glam::DVec3;
use lemo_body::rotation::cpu::axis_angle_to_mat3;
use lemo_render::Pinhole;

use crate::prox::camera::{PROX_HEIGHT, PROX_WIDTH, num_array};
use crate::{Result, SceneError};

/// Kinect v2 depth (IR) image width, pixels.
pub const KINECT_IR_WIDTH: usize = 512;
/// Kinect v2 depth (IR) image height, pixels.
pub const KINECT_IR_HEIGHT: usize = 424;
/// The iterations `cv2.undistortPoints` runs when it is given no termination criteria.
pub const CV_UNDISTORT_ITERATIONS: usize = 5;

/// Which Kinect sensor a calibration file describes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Sensor {
    /// The time-of-flight depth camera (`IR.json`, 512×424).
    Ir,
    /// The colour camera (`Color.json`, 1920×1080), the fitting camera.
    Color,
}

impl Sensor {
    /// The file name under `calibration/`.
    pub fn file_name(self) -> &'static str {
        match self {
            Sensor::Ir => "IR.json",
            Sensor::Color => "Color.json",
        }
    }

    /// The image size when the file gives none: `(width, height)`.
    pub fn default_size(self) -> (usize, usize) {
        match self {
            Sensor::Ir => (KINECT_IR_WIDTH, KINECT_IR_HEIGHT),
            Sensor::Color => (PROX_WIDTH, PROX_HEIGHT),
        }
    }
}

/// OpenCV's five distortion coefficients: radial `k1, k2, k3`, tangential `p1, p2`.
///
/// On normalised coordinates `(x, y)` with `r² = x² + y²`:
/// `x_d = x·(1 + k1·r² + k2·r⁴ + k3·r⁶) + 2·p1·x·y + p2·(r² + 2x²)`,
/// `y_d = y·(1 + k1·r² + k2·r⁴ + k3·r⁶) + p1·(r² + 2y²) + 2·p2·x·y`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Distortion {
    pub k1: f64,
    pub k2: f64,
    pub p1: f64,
    pub p2: f64,
    pub k3: f64,
}

impl Distortion {
    /// No distortion.
    pub const ZERO: Distortion = Distortion {
        k1: 0.0,
        k2: 0.0,
        p1: 0.0,
        p2: 0.0,
        k3: 0.0,
    };

    /// From OpenCV's coefficient list: none (no distortion), 4 (`k1 k2 p1 p2`) or 5; `None` for
    /// other lengths (OpenCV's 8-, 12- and 14-coefficient models are not supported).
    pub fn from_coefficients(k: &[f64]) -> Option<Distortion> {
        match *k {
            [] => Some(Distortion::ZERO),
            [k1, k2, p1, p2] => Some(Distortion {
                k1,
                k2,
                p1,
                p2,
                k3: 0.0,
            }),
            [k1, k2, p1, p2, k3] => Some(Distortion { k1, k2, p1, p2, k3 }),
            _ => None,
        }
    }

    /// `[k1, k2, p1, p2, k3]`, OpenCV's order.
    pub fn coefficients(&self) -> [f64; 5] {
        [self.k1, self.k2, self.p1, self.p2, self.k3]
    }

    /// Distorts normalised coordinates (the model above, as `cv2.projectPoints` evaluates it).
    #[inline]
    pub fn distort(&self, xy: [f64; 2]) -> [f64; 2] {
        let [x, y] = xy;
        let r2 = x * x + y * y;
        let r4 = r2 * r2;
        let r6 = r4 * r2;
        let a1 = 2.0 * x * y;
        let a2 = r2 + 2.0 * x * x;
        let a3 = r2 + 2.0 * y * y;
        let cdist = 1.0 + self.k1 * r2 + self.k2 * r4 + self.k3 * r6;
        [
            x * cdist + self.p1 * a1 + self.p2 * a2,
            y * cdist + self.p1 * a3 + self.p2 * a1,
        ]
    }

    /// Inverts [`Distortion::distort`] by `cv2.undistortPoints`' fixed-point iteration, starting
    /// from the distorted coordinates: `x ← (x_d − Δx(x, y)) / (1 + k1·r² + k2·r⁴ + k3·r⁶)`, for
    /// `iterations` steps ([`CV_UNDISTORT_ITERATIONS`] is OpenCV's default). As in OpenCV, a
    /// negative radial factor stops the iteration and returns the distorted coordinates.
    pub fn undistort(&self, xy_distorted: [f64; 2], iterations: usize) -> [f64; 2] {
        let [x0, y0] = xy_distorted;
        let (mut x, mut y) = (x0, y0);
        for _ in 0..iterations {
            let r2 = x * x + y * y;
            let icdist = 1.0 / (1.0 + ((self.k3 * r2 + self.k2) * r2 + self.k1) * r2);
            if icdist < 0.0 {
                return [x0, y0];
            }
            let dx = 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x);
            let dy = self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y;
            x = (x0 - dx) * icdist;
            y = (y0 - dy) * icdist;
        }
        [x, y]
    }
}

/// A camera as `cv2.projectPoints` sees it: a rigid transform (row-major rotation, translation in
/// metres), then the pinhole with OpenCV distortion.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OpenCvCamera {
    /// Row-major rotation applied to the input points.
    pub rotation: [[f64; 3]; 3],
    /// Translation added after the rotation, metres.
    pub translation_m: [f64; 3],
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    pub k: Distortion,
}

impl OpenCvCamera {
    /// From a Rodrigues vector, a translation, a 3×3 camera matrix (row-major; skew ignored, as
    /// OpenCV does) and the distortion.
    pub fn new(
        rvec: [f64; 3],
        tvec_m: [f64; 3],
        camera_mtx: &[[f64; 3]; 3],
        k: Distortion,
    ) -> OpenCvCamera {
        OpenCvCamera {
            rotation: rodrigues(rvec),
            translation_m: tvec_m,
            fx: camera_mtx[0][0],
            fy: camera_mtx[1][1],
            cx: camera_mtx[0][2],
            cy: camera_mtx[1][2],
            k,
        }
    }

    /// `cv2.projectPoints` of one point: rotate and translate, divide by z (a point at z = 0 is
    /// divided by 1, as OpenCV does), distort, apply the intrinsics. Points behind the camera are
    /// projected too; callers filter by depth.
    #[inline]
    pub fn project(&self, p: [f64; 3]) -> [f64; 2] {
        let r = &self.rotation;
        let t = &self.translation_m;
        let x = r[0][0] * p[0] + r[0][1] * p[1] + r[0][2] * p[2] + t[0];
        let y = r[1][0] * p[0] + r[1][1] * p[1] + r[1][2] * p[2] + t[1];
        let z = r[2][0] * p[0] + r[2][1] * p[1] + r[2][2] * p[2] + t[2];
        let inv_z = if z != 0.0 { 1.0 / z } else { 1.0 };
        let [xd, yd] = self.k.distort([x * inv_z, y * inv_z]);
        [xd * self.fx + self.cx, yd * self.fy + self.cy]
    }

    /// `cv2.undistortPoints` of one pixel (no rectification, no new camera matrix): the
    /// normalised coordinates `(x, y)` of the ray `(x, y, 1)` through pixel `(u, v)`.
    pub fn undistort_pixel(&self, uv: [f64; 2], iterations: usize) -> [f64; 2] {
        let xd = (uv[0] - self.cx) * (1.0 / self.fx);
        let yd = (uv[1] - self.cy) * (1.0 / self.fy);
        self.k.undistort([xd, yd], iterations)
    }
}

/// Rodrigues vector → row-major rotation matrix (identity at zero).
pub fn rodrigues(rvec: [f64; 3]) -> [[f64; 3]; 3] {
    axis_angle_to_mat3(DVec3::from_array(rvec))
        .transpose()
        .to_cols_array_2d()
}

/// `cv2.projectPoints(points, rvec, tvec, camera_mtx, k)`: pixel coordinates of `points`.
pub fn project_points(
    points: &[[f64; 3]],
    rvec: [f64; 3],
    tvec_m: [f64; 3],
    camera_mtx: &[[f64; 3]; 3],
    k: &Distortion,
) -> Vec<[f64; 2]> {
    let cam = OpenCvCamera::new(rvec, tvec_m, camera_mtx, *k);
    points.iter().map(|&p| cam.project(p)).collect()
}

/// `cv2.undistortPoints(pixels, camera_mtx, k)`: normalised coordinates of the rays through
/// `pixels`, with OpenCV's default [`CV_UNDISTORT_ITERATIONS`].
pub fn undistort_points(
    pixels: &[[f64; 2]],
    camera_mtx: &[[f64; 3]; 3],
    k: &Distortion,
) -> Vec<[f64; 2]> {
    let cam = OpenCvCamera::new([0.0; 3], [0.0; 3], camera_mtx, *k);
    pixels
        .iter()
        .map(|&uv| cam.undistort_pixel(uv, CV_UNDISTORT_ITERATIONS))
        .collect()
}

/// The rotation a calibration file gives `cv2.projectPoints` (its `R` key).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum CvRotation {
    /// A Rodrigues vector (PROX's files).
    Rodrigues([f64; 3]),
    /// A row-major 3×3 matrix (also accepted by OpenCV).
    Matrix([[f64; 3]; 3]),
}

impl CvRotation {
    /// The row-major rotation matrix.
    pub fn matrix(&self) -> [[f64; 3]; 3] {
        match *self {
            CvRotation::Rodrigues(r) => rodrigues(r),
            CvRotation::Matrix(m) => m,
        }
    }
}

/// One Kinect sensor's calibration file (see the module documentation for the keys).
#[derive(Clone, Debug, PartialEq)]
pub struct SensorCalibration {
    pub sensor: Sensor,
    /// Image size, pixels.
    pub width: usize,
    pub height: usize,
    /// `camera_mtx`, row-major.
    pub camera_mtx: [[f64; 3]; 3],
    /// `k`.
    pub k: Distortion,
    /// `view_mtx`, row-major `[R | t]`: common Kinect frame → this sensor's frame, `t` in metres.
    pub view_mtx: [[f64; 4]; 3],
    /// `R`: the rotation given to `cv2.projectPoints`.
    pub project_rotation: CvRotation,
    /// `T`: the translation given to `cv2.projectPoints`, metres.
    pub project_translation_m: [f64; 3],
    /// `f`: focal lengths, pixels.
    pub f: [f64; 2],
    /// `c`: principal point, pixels.
    pub c: [f64; 2],
}

/// A rigid transform given as a Rodrigues vector and a translation (metres), `p' = R·p + t`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RigidRodrigues {
    pub rvec: [f64; 3],
    pub t_m: [f64; 3],
}

impl SensorCalibration {
    /// A consistent calibration: intrinsics `fx, fy, cx, cy`, distortion `k`, and the transform
    /// from the common frame into this sensor, written both as `view_mtx` and as `R`/`T`.
    pub fn new(
        sensor: Sensor,
        size: (usize, usize),
        fx_fy_cx_cy: [f64; 4],
        k: Distortion,
        sensor_from_common: RigidRodrigues,
    ) -> SensorCalibration {
        let [fx, fy, cx, cy] = fx_fy_cx_cy;
        let r = rodrigues(sensor_from_common.rvec);
        let t = sensor_from_common.t_m;
        SensorCalibration {
            sensor,
            width: size.0,
            height: size.1,
            camera_mtx: [[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]],
            k,
            view_mtx: std::array::from_fn(|i| [r[i][0], r[i][1], r[i][2], t[i]]),
            project_rotation: CvRotation::Rodrigues(sensor_from_common.rvec),
            project_translation_m: t,
            f: [fx, fy],
            c: [cx, cy],
        }
    }

    /// Reads `IR.json` or `Color.json`; every key but `width`/`height` is required. Errors name
    /// the file and the key.
    pub fn load(path: &Path, sensor: Sensor) -> Result<SensorCalibration> {
        let json = crate::read_json(path)?;
        let numbers = |key: &str, what: &str, lens: &[usize]| -> Result<Vec<f64>> {
            let bad = |message: String| SceneError::Field {
                path: path.to_path_buf(),
                field: key.into(),
                message,
            };
            let v = json
                .get(key)
                .ok_or_else(|| bad(format!("missing (expected {what})")))?;
            let x = num_array(path, v, key)?;
            if !lens.contains(&x.len()) {
                return Err(bad(format!("expected {what}, got {} numbers", x.len())));
            }
            Ok(x)
        };
        let m = numbers("camera_mtx", "a 3x3 matrix", &[9])?;
        let camera_mtx = [[m[0], m[1], m[2]], [m[3], m[4], m[5]], [m[6], m[7], m[8]]];
        check_focal(path, &camera_mtx)?;
        let k = numbers("k", "4 or 5 distortion coefficients", &[0, 4, 5])?;
        let k = Distortion::from_coefficients(&k).unwrap_or_default();
        let v = numbers("view_mtx", "a 3x4 matrix [R | t]", &[12])?;
        let view_mtx = std::array::from_fn(|i| std::array::from_fn(|j| v[4 * i + j]));
        let r = numbers("R", "a Rodrigues 3-vector or a 3x3 matrix", &[3, 9])?;
        let project_rotation = match *r.as_slice() {
            [a, b, c] => CvRotation::Rodrigues([a, b, c]),
            _ => CvRotation::Matrix(std::array::from_fn(|i| {
                std::array::from_fn(|j| r[3 * i + j])
            })),
        };
        let t = numbers("T", "a translation 3-vector", &[3])?;
        let f = numbers("f", "2 focal lengths", &[2])?;
        let c = numbers("c", "a 2-vector principal point", &[2])?;
        let (width, height) = image_size(path, &json, sensor.default_size())?;
        Ok(SensorCalibration {
            sensor,
            width,
            height,
            camera_mtx,
            k,
            view_mtx,
            project_rotation,
            project_translation_m: [t[0], t[1], t[2]],
            f: [f[0], f[1]],
            c: [c[0], c[1]],
        })
    }

    /// Writes the file with PROX's keys plus `width`/`height` (atomically).
    pub fn save(&self, path: &Path) -> Result<()> {
        let r = match self.project_rotation {
            CvRotation::Rodrigues(r) => serde_json::json!(r),
            CvRotation::Matrix(m) => serde_json::json!(m),
        };
        let v = serde_json::json!({
            "camera_mtx": self.camera_mtx,
            "k": self.k.coefficients(),
            "view_mtx": self.view_mtx,
            "R": r,
            "T": self.project_translation_m,
            "f": self.f,
            "c": self.c,
            "width": self.width,
            "height": self.height,
        });
        crate::write_json(path, &v)
    }

    /// The camera `cv2.projectPoints` gets from this file: `R`, `T`, `camera_mtx`, `k`.
    pub fn projection(&self) -> OpenCvCamera {
        OpenCvCamera {
            rotation: self.project_rotation.matrix(),
            translation_m: self.project_translation_m,
            fx: self.camera_mtx[0][0],
            fy: self.camera_mtx[1][1],
            cx: self.camera_mtx[0][2],
            cy: self.camera_mtx[1][2],
            k: self.k,
        }
    }

    /// `view_mtx · [p; 1]`: a common-frame point in this sensor's frame.
    #[inline]
    pub fn sensor_from_common(&self, p_common: [f64; 3]) -> [f64; 3] {
        let m = &self.view_mtx;
        std::array::from_fn(|i| {
            m[i][0] * p_common[0] + m[i][1] * p_common[1] + m[i][2] * p_common[2] + m[i][3]
        })
    }

    /// The inverse of `view_mtx` as PROX applies it, `(p − t)·R` (= `Rᵀ·(p − t)`): a point of
    /// this sensor's frame in the common frame.
    #[inline]
    pub fn common_from_sensor(&self, p_sensor: [f64; 3]) -> [f64; 3] {
        let m = &self.view_mtx;
        let d = [
            p_sensor[0] - m[0][3],
            p_sensor[1] - m[1][3],
            p_sensor[2] - m[2][3],
        ];
        std::array::from_fn(|j| d[0] * m[0][j] + d[1] * m[1][j] + d[2] * m[2][j])
    }

    /// The distortion-free pinhole of `camera_mtx` at the image size, for rendering.
    pub fn pinhole(&self) -> Result<Pinhole> {
        let m = &self.camera_mtx;
        Ok(Pinhole::new(
            m[0][0],
            m[1][1],
            m[0][2],
            m[1][2],
            self.width,
            self.height,
        )?)
    }
}

fn check_focal(path: &Path, m: &[[f64; 3]; 3]) -> Result<()> {
    let (fx, fy) = (m[0][0], m[1][1]);
    if fx > 0.0 && fy > 0.0 {
        return Ok(());
    }
    Err(SceneError::Field {
        path: path.to_path_buf(),
        field: "camera_mtx".into(),
        message: format!("focal lengths must be positive, got fx {fx} fy {fy}"),
    })
}

/// `width`/`height` when present (positive, at most `lemo_render::MAX_IMAGE_SIDE`), else the
/// sensor's size.
fn image_size(
    path: &Path,
    json: &serde_json::Value,
    default: (usize, usize),
) -> Result<(usize, usize)> {
    let side = |key: &str, default: usize| -> Result<usize> {
        match json.get(key) {
            None => Ok(default),
            Some(v) => v
                .as_u64()
                .filter(|&n| n > 0 && n as usize <= lemo_render::MAX_IMAGE_SIDE)
                .map(|n| n as usize)
                .ok_or_else(|| SceneError::Field {
                    path: path.to_path_buf(),
                    field: key.into(),
                    message: format!(
                        "expected a positive integer up to {}, got {v}",
                        lemo_render::MAX_IMAGE_SIDE
                    ),
                }),
        }
    };
    Ok((side("width", default.0)?, side("height", default.1)?))
}

/// Both calibration files of a Kinect recording.
#[derive(Clone, Debug, PartialEq)]
pub struct KinectCalibration {
    pub ir: SensorCalibration,
    pub color: SensorCalibration,
}

impl KinectCalibration {
    /// `<dir>/IR.json` and `<dir>/Color.json`.
    pub fn paths(dir: &Path) -> (PathBuf, PathBuf) {
        (
            dir.join(Sensor::Ir.file_name()),
            dir.join(Sensor::Color.file_name()),
        )
    }

    /// Reads both files of `calibration/`; a missing file is an error naming it.
    pub fn load(dir: &Path) -> Result<KinectCalibration> {
        let (ir, color) = Self::paths(dir);
        for (p, what) in [(&ir, "IR (depth) camera"), (&color, "colour camera")] {
            if !p.exists() {
                return Err(SceneError::Missing {
                    path: p.clone(),
                    what: format!("Kinect calibration of the {what}"),
                });
            }
        }
        Ok(KinectCalibration {
            ir: SensorCalibration::load(&ir, Sensor::Ir)?,
            color: SensorCalibration::load(&color, Sensor::Color)?,
        })
    }

    /// Writes `IR.json` and `Color.json` into `dir` (atomically each).
    pub fn save(&self, dir: &Path) -> Result<()> {
        let (ir, color) = Self::paths(dir);
        self.ir.save(&ir)?;
        self.color.save(&color)
    }
}
