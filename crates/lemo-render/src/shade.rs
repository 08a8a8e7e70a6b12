//! Pictures: Lambertian headlight shading of a depth frame, and colour-mapped depth images.

use glam::DVec3;

use crate::camera::{Pinhole, check_image_size};
use crate::error::{RenderError, Result};
use crate::frame::{DepthFrame, Hit};
use crate::mesh::MeshRef;

/// An 8-bit RGB image, row-major with row 0 at the top, three bytes per pixel.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RgbImage {
    /// Width, pixels.
    pub width: usize,
    /// Height, pixels.
    pub height: usize,
    /// `width × height × 3` bytes, RGB per pixel.
    pub data: Vec<u8>,
}

impl RgbImage {
    /// An image filled with `colour`; fails unless both sides are between 1 and
    /// [`crate::MAX_IMAGE_SIDE`].
    pub fn filled(width: usize, height: usize, colour: [u8; 3]) -> Result<RgbImage> {
        check_image_size(width, height)?;
        Ok(RgbImage {
            width,
            height,
            data: colour.repeat(width * height),
        })
    }

    /// Fails unless `data` holds `width × height × 3` bytes.
    pub fn validate(&self) -> Result<()> {
        let expected = self
            .width
            .checked_mul(self.height)
            .and_then(|n| n.checked_mul(3));
        let expected = expected.unwrap_or(usize::MAX);
        if self.data.len() != expected {
            let len = self.data.len();
            return Err(RenderError::BufferLength {
                what: "RGB image data",
                len,
                expected,
            });
        }
        Ok(())
    }

    /// The colour of pixel `(i, j)`; `None` outside the image.
    pub fn pixel(&self, i: usize, j: usize) -> Option<[u8; 3]> {
        if i >= self.width || j >= self.height {
            return None;
        }
        let p = j.checked_mul(self.width)?.checked_add(i)?.checked_mul(3)?;
        Some([
            *self.data.get(p)?,
            *self.data.get(p + 1)?,
            *self.data.get(p + 2)?,
        ])
    }

    /// The image as a binary PPM (`P6`) file, viewable without any image library.
    pub fn to_ppm(&self) -> Vec<u8> {
        let mut out = format!("P6\n{} {}\n255\n", self.width, self.height).into_bytes();
        out.extend_from_slice(&self.data);
        out
    }
}

/// Which normals [`shade`] lights.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Normals {
    /// One normal per face (faceted look).
    Face,
    /// Area-weighted vertex normals interpolated across the face (falls back to the face normal
    /// where they cancel, as with inconsistent winding).
    #[default]
    Smooth,
}

/// How [`shade`] colours surfaces: `colour = base · (ambient + diffuse · |cos θ|)` with a light
/// at the camera (θ between the normal and the viewing ray), blended with `opacity` over the
/// background.
#[derive(Clone, Debug, PartialEq)]
pub struct ShadeStyle {
    /// Base colour per object id: object `k` gets `palette[k % len]` (grey when empty).
    pub palette: Vec<[u8; 3]>,
    /// Ambient term, in `[0, 1]`.
    pub ambient: f32,
    /// Diffuse weight, in `[0, 1]`.
    pub diffuse: f32,
    /// Face or smooth normals.
    pub normals: Normals,
    /// Colour of pixels with no surface when no background image is given.
    pub background: [u8; 3],
    /// Surface opacity over the background, in `[0, 1]`.
    pub opacity: f32,
}

impl Default for ShadeStyle {
    fn default() -> Self {
        ShadeStyle {
            palette: vec![
                [200, 200, 190],
                [90, 150, 230],
                [230, 120, 80],
                [120, 200, 120],
            ],
            ambient: 0.2,
            diffuse: 0.8,
            normals: Normals::Smooth,
            background: [0, 0, 0],
            opacity: 1.0,
        }
    }
}

impl ShadeStyle {
    fn validate(&self) -> Result<()> {
        for (name, value) in [
            ("ambient", self.ambient),
            ("diffuse", self.diffuse),
            ("opacity", self.opacity),
        ] {
            if !(0.0..=1.0).contains(&value) {
                let (value, reason) = (f64::from(value), "must be in [0, 1]");
                return Err(RenderError::InvalidParameter {
                    name,
                    value,
                    reason,
                });
            }
        }
        Ok(())
    }

    fn base_colour(&self, object: u32) -> [u8; 3] {
        match self.palette.len() {
            0 => [180, 180, 180],
            n => self
                .palette
                .get(object as usize % n)
                .copied()
                .unwrap_or([180, 180, 180]),
        }
    }
}

/// A shaded picture of `frame`: Lambertian headlight shading of the surface seen at each pixel,
/// in its object's base colour, blended over `background` (same size as the camera image) or
/// over the style's flat background colour. Pixels with no surface show the background.
///
/// `meshes` must be the slice the frame was rendered from. Fails when sizes disagree, a style
/// value is out of range, or the frame names a mesh or face the meshes do not have.
pub fn shade(
    frame: &DepthFrame,
    meshes: &[MeshRef],
    camera: &Pinhole,
    style: &ShadeStyle,
    background: Option<&RgbImage>,
) -> Result<RgbImage> {
    camera.validate()?;
    frame.check_matches(camera)?;
    style.validate()?;
    let mut out = background_image(camera, style, background)?;
    let normals = match style.normals {
        Normals::Face => Vec::new(),
        Normals::Smooth => vertex_normals(meshes)?,
    };
    for j in 0..frame.height {
        for i in 0..frame.width {
            let Some(hit) = frame.hit_at(i, j) else {
                continue;
            };
            let p = j * frame.width + i;
            let ray = camera.ray(i as f64, j as f64);
            let normal = surface_normal(meshes, &normals, hit, ray, p)?;
            let lit = lit_colour(style, hit.object, normal, ray);
            if let Some(px) = out.data.get_mut(3 * p..3 * p + 3) {
                blend(px, lit, style.opacity);
            }
        }
    }
    Ok(out)
}

fn background_image(
    camera: &Pinhole,
    style: &ShadeStyle,
    background: Option<&RgbImage>,
) -> Result<RgbImage> {
    let Some(image) = background else {
        return RgbImage::filled(camera.width, camera.height, style.background);
    };
    image.validate()?;
    if (image.width, image.height) != (camera.width, camera.height) {
        return Err(RenderError::SizeMismatch {
            what: "background image vs camera",
            expected_width: camera.width,
            expected_height: camera.height,
            found_width: image.width,
            found_height: image.height,
        });
    }
    Ok(image.clone())
}

/// Area-weighted vertex normals of every mesh (unnormalised sums of face cross products).
fn vertex_normals(meshes: &[MeshRef]) -> Result<Vec<Vec<DVec3>>> {
    let mut all = Vec::with_capacity(meshes.len());
    for (k, mesh) in meshes.iter().enumerate() {
        mesh.validate(k)?;
        let mut normals = vec![DVec3::ZERO; mesh.vertices_cam.len()];
        for face in 0..mesh.faces.len() {
            let (Some(f), Some(t)) = (mesh.faces.get(face), mesh.triangle(face)) else {
                continue;
            };
            let [a, b, c] = t.map(DVec3::from);
            let n = (b - a).cross(c - a);
            for &v in f {
                if let Some(acc) = normals.get_mut(v as usize) {
                    *acc += n;
                }
            }
        }
        all.push(normals);
    }
    Ok(all)
}

/// The unit normal at the pixel whose viewing ray is `ray`: the face normal, or the smooth one
/// when `vertex_normals` is not empty.
fn surface_normal(
    meshes: &[MeshRef],
    vertex_normals: &[Vec<DVec3>],
    hit: Hit,
    ray: [f64; 3],
    pixel: usize,
) -> Result<DVec3> {
    let mismatch = |reason: String| RenderError::FrameMeshMismatch { pixel, reason };
    let mesh = meshes.get(hit.mesh as usize).ok_or_else(|| {
        mismatch(format!(
            "mesh {} but {} meshes were given",
            hit.mesh,
            meshes.len()
        ))
    })?;
    let corners = mesh.triangle(hit.triangle as usize).ok_or_else(|| {
        mismatch(format!(
            "mesh {} has no valid face {}",
            hit.mesh, hit.triangle
        ))
    })?;
    let [a, b, c] = corners.map(DVec3::from);
    let face = (b - a).cross(c - a).normalize_or_zero();
    let smooth = vertex_normals.get(hit.mesh as usize).and_then(|normals| {
        let f = mesh.faces.get(hit.triangle as usize)?;
        let weights = barycentric_on_ray([a, b, c], DVec3::from(ray))?;
        let n = (0..3)
            .map(|k| Some(*normals.get(f[k] as usize)? * weights[k]))
            .sum::<Option<DVec3>>()?;
        // Fall back to the face normal where the vertex normals cancel.
        (n.length_squared() > 1e-24).then(|| n.normalize())
    });
    Ok(smooth.unwrap_or(face))
}

/// Barycentric weights (clamped to the triangle) of where the ray from the origin along `d`
/// meets the triangle's plane (Möller–Trumbore); `None` when the ray is parallel to it.
fn barycentric_on_ray(t: [DVec3; 3], d: DVec3) -> Option<[f64; 3]> {
    let (e1, e2) = (t[1] - t[0], t[2] - t[0]);
    let p = d.cross(e2);
    let det = e1.dot(p);
    if det.is_nan() || det.abs() <= 1e-300 {
        return None;
    }
    let s = -t[0];
    let u = s.dot(p) / det;
    let v = d.dot(s.cross(e1)) / det;
    let w = [(1.0 - u - v).max(0.0), u.max(0.0), v.max(0.0)];
    let sum = w[0] + w[1] + w[2];
    (sum > 0.0 && sum.is_finite()).then(|| w.map(|x| x / sum))
}

fn lit_colour(style: &ShadeStyle, object: u32, normal: DVec3, ray: [f64; 3]) -> [f32; 3] {
    let view = DVec3::from(ray).normalize_or_zero();
    let cos = normal.dot(view).abs() as f32;
    let intensity = (style.ambient + style.diffuse * cos).clamp(0.0, 1.0);
    style.base_colour(object).map(|c| f32::from(c) * intensity)
}

fn blend(px: &mut [u8], colour: [f32; 3], opacity: f32) {
    for (dst, src) in px.iter_mut().zip(colour) {
        let mixed = opacity * src + (1.0 - opacity) * f32::from(*dst);
        *dst = mixed.round().clamp(0.0, 255.0) as u8;
    }
}

/// The depth range a [`DepthView`] maps onto its colours.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub enum DepthRange {
    /// From the nearest to the farthest covered pixel of the frame.
    #[default]
    Auto,
    /// A fixed range, metres; depths outside are clamped.
    Fixed {
        /// Depth shown brightest.
        near_m: f32,
        /// Depth shown darkest.
        far_m: f32,
    },
}

/// The colour map of a [`DepthView`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum ColourMap {
    /// Grey levels: near bright (255), far dark (40); no surface black.
    #[default]
    Grey,
    /// Google's Turbo map: near red, far blue; no surface black.
    Turbo,
}

/// How [`depth_to_rgb`] shows a depth frame.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct DepthView {
    /// Colour map.
    pub map: ColourMap,
    /// Depth range.
    pub range: DepthRange,
}

/// A viewable picture of the frame's depth: near bright, far dark, no surface black. Fails when
/// the frame's buffers do not match its size or a fixed range is not finite and increasing.
pub fn depth_to_rgb(frame: &DepthFrame, view: &DepthView) -> Result<RgbImage> {
    frame.validate()?;
    let mut out = RgbImage::filled(frame.width, frame.height, [0, 0, 0])?;
    let Some((near, far)) = depth_range(frame, view.range)? else {
        return Ok(out);
    };
    for (px, &d) in out.data.chunks_exact_mut(3).zip(&frame.depth_m) {
        if d > 0.0 {
            let t = if far > near {
                ((far - d) / (far - near)).clamp(0.0, 1.0)
            } else {
                1.0
            };
            px.copy_from_slice(&colour_map(view.map, t));
        }
    }
    Ok(out)
}

/// `(near, far)`; `None` for an automatic range over a frame with no surface.
fn depth_range(frame: &DepthFrame, range: DepthRange) -> Result<Option<(f32, f32)>> {
    match range {
        DepthRange::Fixed { near_m, far_m } => {
            if near_m.is_finite() && far_m.is_finite() && near_m < far_m {
                Ok(Some((near_m, far_m)))
            } else {
                let reason = "a fixed depth range needs finite near_m < far_m";
                let value = f64::from(near_m);
                Err(RenderError::InvalidParameter {
                    name: "DepthRange::Fixed",
                    value,
                    reason,
                })
            }
        }
        DepthRange::Auto => {
            let covered = frame.depth_m.iter().copied().filter(|&d| d > 0.0);
            let (lo, hi) = covered.fold((f32::INFINITY, 0.0f32), |(lo, hi), d| {
                (lo.min(d), hi.max(d))
            });
            Ok((hi > 0.0).then_some((lo, hi)))
        }
    }
}

/// The colour at `t` in `[0, 1]` (1 = near).
fn colour_map(map: ColourMap, t: f32) -> [u8; 3] {
    match map {
        ColourMap::Grey => [(40.0 + 215.0 * t).round() as u8; 3],
        ColourMap::Turbo => turbo(t),
    }
}

/// Google's polynomial approximation of the Turbo colour map.
fn turbo(t: f32) -> [u8; 3] {
    let t = f64::from(t.clamp(0.0, 1.0));
    let poly = |c: [f64; 6]| c.iter().rev().fold(0.0, |acc, &k| acc * t + k);
    let r = poly([
        0.13572138,
        4.6153926,
        -42.66032258,
        132.13108234,
        -152.94239396,
        59.28637943,
    ]);
    let g = poly([
        0.09140261,
        2.19418839,
        4.84296658,
        -14.18503333,
        4.27729857,
        2.82956604,
    ]);
    let b = poly([
        0.1066733,
        12.64194608,
        -60.58204836,
        110.36276771,
        -89.90310912,
        27.34824973,
    ]);
    [r, g, b].map(|c| (c.clamp(0.0, 1.0) * 255.0).round() as u8)
}
