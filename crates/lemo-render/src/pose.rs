//! The camera pose (cam-to-world rigid transform) and mapping world points into the camera frame.

use glam::{DMat3, DVec3};

use crate::error::{RenderError, Result};

/// A camera pose as PROX stores it: `x_world = R·x_cam + t`, with `r` row-major and the camera
/// frame on OpenCV axes (x right, y down, z forward). Rendering needs the inverse,
/// [`CameraPose::world_to_camera`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CameraPose {
    /// Row-major rotation, camera axes to world axes (its columns are the camera axes in the
    /// world).
    pub r: [[f64; 3]; 3],
    /// Camera centre in the world, metres.
    pub t: [f64; 3],
}

impl CameraPose {
    /// The identity pose (camera frame = world frame).
    pub fn identity() -> CameraPose {
        CameraPose {
            r: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            t: [0.0; 3],
        }
    }

    /// A checked pose: `r` must be a rotation (orthonormal within 1e-6, determinant +1) and `t`
    /// finite.
    pub fn new(r: [[f64; 3]; 3], t: [f64; 3]) -> Result<CameraPose> {
        if r.iter().flatten().any(|c| !c.is_finite()) {
            let reason = "non-finite entries".to_string();
            return Err(RenderError::NotARotation {
                what: "camera pose R",
                reason,
            });
        }
        let m = rows_to_mat(r);
        let err = (m.transpose() * m - DMat3::IDENTITY).to_cols_array();
        let worst = err.iter().fold(0.0f64, |a, e| a.max(e.abs()));
        if worst >= 1e-6 {
            let reason = format!("|RᵀR − I| reaches {worst}");
            return Err(RenderError::NotARotation {
                what: "camera pose R",
                reason,
            });
        }
        if m.determinant() < 0.0 {
            let reason = "determinant −1 (a reflection)".to_string();
            return Err(RenderError::NotARotation {
                what: "camera pose R",
                reason,
            });
        }
        if let Some(&value) = t.iter().find(|c| !c.is_finite()) {
            let reason = "must be finite";
            return Err(RenderError::InvalidParameter {
                name: "camera pose t",
                value,
                reason,
            });
        }
        Ok(CameraPose { r, t })
    }

    /// A camera at `eye_m` looking at `target_m`, with `up` (world frame) pointing up in the
    /// picture; fails when the eye equals the target or the view is parallel to `up`.
    pub fn look_at(eye_m: [f64; 3], target_m: [f64; 3], up: [f64; 3]) -> Result<CameraPose> {
        let eye = DVec3::from_array(eye_m);
        let forward = (DVec3::from_array(target_m) - eye).normalize_or_zero();
        let right = forward.cross(DVec3::from_array(up)).normalize_or_zero();
        if forward == DVec3::ZERO || right == DVec3::ZERO {
            let reason = "eye equals target, or the view is parallel to up".to_string();
            return Err(RenderError::NotARotation {
                what: "look-at pose",
                reason,
            });
        }
        let down = forward.cross(right);
        let m = DMat3::from_cols(right, down, forward);
        CameraPose::new(mat_to_rows(m), eye_m)
    }

    /// Maps a world point into the camera frame: `x_cam = Rᵀ·(x_world − t)`.
    pub fn world_to_camera(&self, p_world: [f64; 3]) -> [f64; 3] {
        let d = DVec3::from_array(p_world) - DVec3::from_array(self.t);
        (rows_to_mat(self.r).transpose() * d).to_array()
    }

    /// Maps a camera-frame point into the world: `x_world = R·x_cam + t`.
    pub fn camera_to_world(&self, p_cam: [f64; 3]) -> [f64; 3] {
        (rows_to_mat(self.r) * DVec3::from_array(p_cam) + DVec3::from_array(self.t)).to_array()
    }

    /// Maps many world points into the camera frame.
    pub fn points_world_to_camera(&self, points_world: &[[f64; 3]]) -> Vec<[f64; 3]> {
        let rt = rows_to_mat(self.r).transpose();
        let t = DVec3::from_array(self.t);
        points_world
            .iter()
            .map(|&p| (rt * (DVec3::from_array(p) - t)).to_array())
            .collect()
    }
}

fn rows_to_mat(r: [[f64; 3]; 3]) -> DMat3 {
    DMat3::from_cols_array_2d(&r).transpose()
}

fn mat_to_rows(m: DMat3) -> [[f64; 3]; 3] {
    m.transpose().to_cols_array_2d()
}
