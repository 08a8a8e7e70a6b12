//! The rendered depth frame, its accessors, and vertex visibility against it.

use crate::camera::{Pinhole, check_image_size};
use crate::error::{RenderError, Result, non_negative};
use crate::mesh::NONE;

/// A rendered z-buffer, row-major with row 0 at the top: pixel `(i, j)` (column, row) is at
/// index `j · width + i` in every buffer.
///
/// Pixels with no surface have depth 0.0 and `u32::MAX` ([`crate::NONE`]) in `object`, `mesh`
/// and `triangle`.
#[derive(Clone, Debug, PartialEq)]
pub struct DepthFrame {
    /// Image width, pixels.
    pub width: usize,
    /// Image height, pixels.
    pub height: usize,
    /// Camera-z depth of the nearest surface, metres (a Kinect depth image's quantity); 0.0 where
    /// there is none.
    pub depth_m: Vec<f32>,
    /// Object id of the mesh seen at each pixel.
    pub object: Vec<u32>,
    /// Position, in the `meshes` slice passed to the render, of the mesh seen at each pixel.
    pub mesh: Vec<u32>,
    /// Face index, within its mesh, of the triangle seen at each pixel.
    pub triangle: Vec<u32>,
}

/// What a depth frame holds at one covered pixel.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    /// Camera-z depth, metres (positive).
    pub depth_m: f32,
    /// Object id.
    pub object: u32,
    /// Position of the mesh in the `meshes` slice.
    pub mesh: u32,
    /// Face index within the mesh.
    pub triangle: u32,
}

impl DepthFrame {
    /// A frame with no surface anywhere; fails unless both sides are between 1 and
    /// [`crate::MAX_IMAGE_SIDE`].
    pub fn empty(width: usize, height: usize) -> Result<DepthFrame> {
        check_image_size(width, height)?;
        let n = width * height;
        Ok(DepthFrame {
            width,
            height,
            depth_m: vec![0.0; n],
            object: vec![NONE; n],
            mesh: vec![NONE; n],
            triangle: vec![NONE; n],
        })
    }

    /// Fails unless every buffer holds `width × height` values.
    pub fn validate(&self) -> Result<()> {
        let expected = self.width.saturating_mul(self.height);
        let buffers = [
            ("depth frame depth_m", self.depth_m.len()),
            ("depth frame object", self.object.len()),
            ("depth frame mesh", self.mesh.len()),
            ("depth frame triangle", self.triangle.len()),
        ];
        match buffers.into_iter().find(|&(_, len)| len != expected) {
            Some((what, len)) => Err(RenderError::BufferLength {
                what,
                len,
                expected,
            }),
            None => Ok(()),
        }
    }

    /// Fails unless the frame is valid and has the camera's image size.
    pub fn check_matches(&self, camera: &Pinhole) -> Result<()> {
        self.validate()?;
        if (self.width, self.height) != (camera.width, camera.height) {
            return Err(RenderError::SizeMismatch {
                what: "depth frame vs camera",
                expected_width: camera.width,
                expected_height: camera.height,
                found_width: self.width,
                found_height: self.height,
            });
        }
        Ok(())
    }

    /// Row-major index of pixel `(i, j)`; `None` outside the image.
    pub fn index(&self, i: usize, j: usize) -> Option<usize> {
        if i < self.width && j < self.height {
            j.checked_mul(self.width)?.checked_add(i)
        } else {
            None
        }
    }

    /// Depth (metres) at pixel `(i, j)`; `None` outside the image or where there is no surface.
    pub fn depth_at(&self, i: usize, j: usize) -> Option<f32> {
        let d = *self.depth_m.get(self.index(i, j)?)?;
        (d > 0.0).then_some(d)
    }

    /// Object id at pixel `(i, j)`; `None` outside the image or where there is no surface.
    pub fn object_at(&self, i: usize, j: usize) -> Option<u32> {
        self.object
            .get(self.index(i, j)?)
            .copied()
            .filter(|&o| o != NONE)
    }

    /// Everything the frame holds at pixel `(i, j)`; `None` outside the image or where there is
    /// no surface.
    pub fn hit_at(&self, i: usize, j: usize) -> Option<Hit> {
        let p = self.index(i, j)?;
        let depth_m = *self.depth_m.get(p)?;
        let object = *self.object.get(p)?;
        (depth_m > 0.0 && object != NONE).then_some(Hit {
            depth_m,
            object,
            mesh: *self.mesh.get(p)?,
            triangle: *self.triangle.get(p)?,
        })
    }

    /// Number of pixels with a surface.
    pub fn covered_count(&self) -> usize {
        self.depth_m.iter().filter(|&&d| d > 0.0).count()
    }

    /// Row-major mask of the pixels where `object` is the nearest surface (a person mask when
    /// `object` is the body's id).
    pub fn object_mask(&self, object: u32) -> Vec<bool> {
        self.object
            .iter()
            .map(|&o| o == object && o != NONE)
            .collect()
    }

    /// The z-buffer depth (metres, 0.0 = no surface) at the pixel a camera-frame point projects
    /// into (`i = ⌊u + ½⌋`, `j = ⌊v + ½⌋`); `None` behind the camera or outside the image.
    ///
    /// For the marker occlusion rule, compare a marker's z with this value on a frame rendered
    /// from the scene mesh alone.
    pub fn depth_under(&self, camera: &Pinhole, p_cam: [f64; 3]) -> Option<f32> {
        let (i, j) = camera.pixel_of(p_cam)?;
        self.depth_m.get(self.index(i, j)?).copied()
    }
}

/// For each camera-frame vertex, whether it is visible in `frame`: it is in front of the camera
/// (`z > 0`), projects into the image, and its z is at most `tolerance_m` behind the z-buffer
/// depth at its pixel (`i = ⌊u + ½⌋`, `j = ⌊v + ½⌋`). A vertex over a pixel with no surface is
/// visible (nothing hides it); a non-finite vertex is not.
///
/// Render the mesh the vertices belong to (alone, or with its occluders) to get the frame. Fails
/// when the frame does not match the camera or `tolerance_m` is negative or not finite.
pub fn visible_vertices(
    frame: &DepthFrame,
    camera: &Pinhole,
    vertices_cam: &[[f64; 3]],
    tolerance_m: f64,
) -> Result<Vec<bool>> {
    frame.check_matches(camera)?;
    let tolerance_m = non_negative("tolerance_m", tolerance_m)?;
    let visible = |p: &[f64; 3]| -> bool {
        if p.iter().any(|c| !c.is_finite()) {
            return false;
        }
        match frame.depth_under(camera, *p) {
            None => false,
            Some(d) if d > 0.0 => p[2] <= f64::from(d) + tolerance_m,
            Some(_) => true,
        }
    };
    Ok(vertices_cam.iter().map(visible).collect())
}
