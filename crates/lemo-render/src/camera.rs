//! The pinhole camera: OpenCV axes, pixel centres at integer coordinates.

use crate::error::{RenderError, Result};

/// The largest accepted image width or height, in pixels, so that sizes read from files never
/// allocate without bound.
pub const MAX_IMAGE_SIDE: usize = 16384;

/// Fails unless both sides are between 1 and [`MAX_IMAGE_SIDE`] pixels.
pub fn check_image_size(width: usize, height: usize) -> Result<()> {
    if width == 0 || height == 0 {
        return Err(RenderError::InvalidImageSize {
            width,
            height,
            reason: "zero size",
        });
    }
    if width > MAX_IMAGE_SIDE || height > MAX_IMAGE_SIDE {
        let reason = "a side exceeds MAX_IMAGE_SIDE (16384)";
        return Err(RenderError::InvalidImageSize {
            width,
            height,
            reason,
        });
    }
    Ok(())
}

/// A pinhole camera without distortion, on camera-frame points with OpenCV axes (x right, y down,
/// z forward): `u = fx·X/Z + cx`, `v = fy·Y/Z + cy`.
///
/// Pixel `(i, j)` (column `i`, row `j`, row 0 at the top) has its centre at `(u, v) = (i, j)`, so
/// the image spans `[-0.5, width - 0.5) × [-0.5, height - 0.5)` in continuous coordinates.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pinhole {
    /// Horizontal focal length, pixels.
    pub fx: f64,
    /// Vertical focal length, pixels.
    pub fy: f64,
    /// Principal point, column, pixels.
    pub cx: f64,
    /// Principal point, row, pixels.
    pub cy: f64,
    /// Image width, pixels.
    pub width: usize,
    /// Image height, pixels.
    pub height: usize,
}

impl Pinhole {
    /// A checked camera (see [`Pinhole::validate`]).
    pub fn new(fx: f64, fy: f64, cx: f64, cy: f64, width: usize, height: usize) -> Result<Pinhole> {
        let camera = Pinhole {
            fx,
            fy,
            cx,
            cy,
            width,
            height,
        };
        camera.validate()?;
        Ok(camera)
    }

    /// Fails unless the focal lengths are finite and positive, the principal point is finite, and
    /// the image size is between 1 and [`MAX_IMAGE_SIDE`] on each side.
    pub fn validate(&self) -> Result<()> {
        for (field, value) in [("fx", self.fx), ("fy", self.fy)] {
            if !(value.is_finite() && value > 0.0) {
                let reason = "focal lengths must be finite and positive";
                return Err(RenderError::InvalidCamera {
                    field,
                    value,
                    reason,
                });
            }
        }
        for (field, value) in [("cx", self.cx), ("cy", self.cy)] {
            if !value.is_finite() {
                let reason = "the principal point must be finite";
                return Err(RenderError::InvalidCamera {
                    field,
                    value,
                    reason,
                });
            }
        }
        check_image_size(self.width, self.height)
    }

    /// Number of pixels, `width × height`.
    pub fn pixel_count(&self) -> usize {
        self.width.saturating_mul(self.height)
    }

    /// Projects a camera-frame point to continuous pixel coordinates `[u, v]`; `None` unless the
    /// point is in front of the camera (`z > 0`) and projects to finite coordinates.
    pub fn project(&self, p_cam: [f64; 3]) -> Option<[f64; 2]> {
        let [x, y, z] = p_cam;
        if z.is_nan() || z <= 0.0 {
            return None;
        }
        let uv = [self.fx * x / z + self.cx, self.fy * y / z + self.cy];
        (uv[0].is_finite() && uv[1].is_finite()).then_some(uv)
    }

    /// The pixel `(i, j)` that continuous coordinates `[u, v]` fall in (`i = ⌊u + ½⌋`,
    /// `j = ⌊v + ½⌋`); `None` outside the image.
    pub fn pixel_of_uv(&self, uv: [f64; 2]) -> Option<(usize, usize)> {
        let i = (uv[0] + 0.5).floor();
        let j = (uv[1] + 0.5).floor();
        let inside = i >= 0.0 && j >= 0.0 && i < self.width as f64 && j < self.height as f64;
        inside.then_some((i as usize, j as usize))
    }

    /// The pixel a camera-frame point projects into; `None` behind the camera or outside the
    /// image.
    pub fn pixel_of(&self, p_cam: [f64; 3]) -> Option<(usize, usize)> {
        self.project(p_cam).and_then(|uv| self.pixel_of_uv(uv))
    }

    /// Direction of the ray through continuous pixel coordinates `(u, v)`, scaled so that its z
    /// component is 1: a point at depth `z` on the ray is `z · ray(u, v)`.
    pub fn ray(&self, u: f64, v: f64) -> [f64; 3] {
        [(u - self.cx) / self.fx, (v - self.cy) / self.fy, 1.0]
    }

    /// The camera-frame point at depth `depth_m` (camera z) on the ray through `(u, v)`.
    pub fn unproject(&self, u: f64, v: f64, depth_m: f64) -> [f64; 3] {
        let [x, y, z] = self.ray(u, v);
        [x * depth_m, y * depth_m, z * depth_m]
    }
}
