//! Kinect images of a PROX recording: 16-bit depth (`recordings/<rec>/Depth/<stem>.png`) and the
//! person mask on the colour image (`recordings/<rec>/BodyIndexColor/<stem>.png`).
//!
//! PROX stores both mirrored left–right; the readers here flip them back and the writers flip
//! them again, so that in memory column `i` of row `j` is the pixel the calibration describes
//! (pixel centre at `(u, v) = (i, j)`), the frame the keypoints live in.
//!
//! * Depth: 16-bit greyscale, value = depth in millimetres × 8 ([`DEPTH_UNITS_PER_MM`]), 0 = no
//!   measurement; depth is camera z (not the ray length).
//! * Mask: 8-bit, 0 = person, anything else = not (PROX writes 255). Greyscale is read as it is;
//!   colour masks are converted to grey as OpenCV's `IMREAD_GRAYSCALE` does
//!   (`(4899·R + 9617·G + 1868·B + 8192) >> 14`), alpha is ignored.

use std::io::Cursor;
use std::path::Path;

use crate::{Result, SceneError};

/// PNG depth units per millimetre (PROX: the PNG stores millimetres × 8).
pub const DEPTH_UNITS_PER_MM: f64 = 8.0;
/// The largest depth a 16-bit depth PNG holds, metres (65535 / 8 mm).
pub const MAX_DEPTH_M: f64 = 65535.0 / DEPTH_UNITS_PER_MM * 1e-3;
/// Mask value of a person pixel.
pub const MASK_PERSON: u8 = 0;
/// Mask value written for other pixels.
pub const MASK_BACKGROUND: u8 = 255;

fn image_err(path: &Path, message: impl Into<String>) -> SceneError {
    SceneError::Image {
        path: path.to_path_buf(),
        message: message.into(),
    }
}

/// A depth image in PNG units (1/8 mm), row-major, not mirrored.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct DepthImage {
    pub width: usize,
    pub height: usize,
    /// Depth × 8 in millimetres per pixel (`j · width + i`); 0 = no measurement.
    pub eighth_mm: Vec<u16>,
}

impl DepthImage {
    /// Quantises camera-z depths in metres (row-major, `width × height`) to PNG units, rounding
    /// to the nearest 1/8 mm. Values ≤ 0, non-finite or beyond [`MAX_DEPTH_M`] become 0 (no
    /// measurement).
    pub fn from_depth_m(width: usize, height: usize, depth_m: &[f32]) -> Result<DepthImage> {
        lemo_render::check_image_size(width, height)?;
        if depth_m.len() != width * height {
            return Err(crate::invalid(
                "depth image",
                format!(
                    "{} depth values for a {width}x{height} image",
                    depth_m.len()
                ),
            ));
        }
        let eighth_mm = depth_m
            .iter()
            .map(|&d| {
                let units = (f64::from(d) * 1e3 * DEPTH_UNITS_PER_MM).round();
                if units.is_finite() && units > 0.0 && units <= 65535.0 {
                    units as u16
                } else {
                    0
                }
            })
            .collect();
        Ok(DepthImage {
            width,
            height,
            eighth_mm,
        })
    }

    /// Depth in metres at row-major index `index`, as PROX computes it: `value / 8 · 1e-3`
    /// (0 where there is no measurement or outside the image).
    #[inline]
    pub fn depth_m(&self, index: usize) -> f64 {
        self.eighth_mm
            .get(index)
            .map_or(0.0, |&v| f64::from(v) / DEPTH_UNITS_PER_MM * 1e-3)
    }

    /// Reads a 16-bit greyscale depth PNG of exactly `width × height` pixels and un-mirrors it.
    /// Errors name the file: wrong size, bit depth or colour type, broken PNG.
    pub fn read(path: &Path, width: usize, height: usize) -> Result<DepthImage> {
        let bytes = read_bytes(path)?;
        let img = decode(path, &bytes, (width, height), PngKind::Depth16)?;
        let mut eighth_mm: Vec<u16> = img
            .chunks_exact(2)
            .map(|b| u16::from_be_bytes([b[0], b[1]]))
            .collect();
        mirror_rows(&mut eighth_mm, width);
        Ok(DepthImage {
            width,
            height,
            eighth_mm,
        })
    }

    /// Writes the image mirrored, as PROX stores it (16-bit greyscale PNG, atomically).
    pub fn write(&self, path: &Path) -> Result<()> {
        self.check_len()?;
        let mut mirrored = self.eighth_mm.clone();
        mirror_rows(&mut mirrored, self.width);
        let data: Vec<u8> = mirrored.iter().flat_map(|v| v.to_be_bytes()).collect();
        write_png(path, self.width, self.height, PngKind::Depth16, &data)
    }

    fn check_len(&self) -> Result<()> {
        if self.eighth_mm.len() != self.width * self.height {
            return Err(crate::invalid(
                "depth image",
                format!(
                    "{} values for a {}x{} image",
                    self.eighth_mm.len(),
                    self.width,
                    self.height
                ),
            ));
        }
        Ok(())
    }
}

/// A person mask on the colour image, row-major, not mirrored: 0 = person.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PersonMask {
    pub width: usize,
    pub height: usize,
    /// One byte per pixel (`j · width + i`); [`MASK_PERSON`] marks the person.
    pub values: Vec<u8>,
}

impl PersonMask {
    /// From a row-major person/not-person map (`true` → [`MASK_PERSON`], else
    /// [`MASK_BACKGROUND`]).
    pub fn from_person_pixels(width: usize, height: usize, person: &[bool]) -> Result<PersonMask> {
        lemo_render::check_image_size(width, height)?;
        if person.len() != width * height {
            return Err(crate::invalid(
                "person mask",
                format!("{} pixels for a {width}x{height} image", person.len()),
            ));
        }
        let values = person
            .iter()
            .map(|&p| if p { MASK_PERSON } else { MASK_BACKGROUND })
            .collect();
        Ok(PersonMask {
            width,
            height,
            values,
        })
    }

    /// Whether pixel `(i, j)` is person; `false` outside the image.
    #[inline]
    pub fn is_person(&self, i: usize, j: usize) -> bool {
        i < self.width
            && j < self.height
            && self.values.get(j * self.width + i) == Some(&MASK_PERSON)
    }

    /// Number of person pixels.
    pub fn person_count(&self) -> usize {
        self.values.iter().filter(|&&v| v == MASK_PERSON).count()
    }

    /// Reads an 8-bit mask PNG that must be `width × height` (the colour camera's size) and
    /// un-mirrors it. Errors name the file: a size that does not match the colour camera, a
    /// bit depth other than 8, a broken PNG.
    pub fn read(path: &Path, width: usize, height: usize) -> Result<PersonMask> {
        let bytes = read_bytes(path)?;
        let mut values = decode(path, &bytes, (width, height), PngKind::Mask8)?;
        mirror_rows(&mut values, width);
        Ok(PersonMask {
            width,
            height,
            values,
        })
    }

    /// Writes the mask mirrored, as PROX stores it (8-bit greyscale PNG, atomically).
    pub fn write(&self, path: &Path) -> Result<()> {
        if self.values.len() != self.width * self.height {
            return Err(crate::invalid(
                "person mask",
                format!(
                    "{} values for a {}x{} image",
                    self.values.len(),
                    self.width,
                    self.height
                ),
            ));
        }
        let mut mirrored = self.values.clone();
        mirror_rows(&mut mirrored, self.width);
        write_png(path, self.width, self.height, PngKind::Mask8, &mirrored)
    }
}

/// Writes an 8-bit RGB picture (`width × height × 3` bytes, row-major) mirrored, as PROX stores
/// its colour frames, as a PNG (atomically).
pub fn write_color_png(path: &Path, width: usize, height: usize, rgb: &[u8]) -> Result<()> {
    if rgb.len() != width * height * 3 {
        return Err(crate::invalid(
            "colour image",
            format!("{} bytes for a {width}x{height} RGB image", rgb.len()),
        ));
    }
    let mut pixels: Vec<[u8; 3]> = rgb.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
    mirror_rows(&mut pixels, width);
    let data: Vec<u8> = pixels.into_iter().flatten().collect();
    write_png(path, width, height, PngKind::Rgb8, &data)
}

/// Mirrors every row of a row-major image in place (column `i` ↔ `width − 1 − i`).
fn mirror_rows<T>(pixels: &mut [T], width: usize) {
    if width == 0 {
        return;
    }
    for row in pixels.chunks_exact_mut(width) {
        row.reverse();
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum PngKind {
    /// 16-bit greyscale.
    Depth16,
    /// 8-bit; grey, or colour converted to grey.
    Mask8,
    /// 8-bit RGB (written only).
    Rgb8,
}

/// The largest image file read, bytes (an uncompressed 1920×1080 RGBA PNG is about 8 MiB).
const MAX_IMAGE_FILE_BYTES: u64 = 64 << 20;
/// The largest decoded pixel buffer, bytes.
const MAX_DECODED_BYTES: usize = 256 << 20;

fn read_bytes(path: &Path) -> Result<Vec<u8>> {
    let file_err = |source| SceneError::File {
        path: path.to_path_buf(),
        source,
    };
    let len = std::fs::metadata(path).map_err(file_err)?.len();
    if len > MAX_IMAGE_FILE_BYTES {
        return Err(image_err(
            path,
            format!("{len} bytes, more than any Kinect image ({MAX_IMAGE_FILE_BYTES} at most)"),
        ));
    }
    std::fs::read(path).map_err(file_err)
}

/// Decodes a PNG of the expected size and kind: 16-bit big-endian grey samples for depth, one
/// grey byte per pixel for masks. The size is checked before the pixel buffer is allocated.
fn decode(path: &Path, bytes: &[u8], size: (usize, usize), kind: PngKind) -> Result<Vec<u8>> {
    let broken = |e: png::DecodingError| image_err(path, format!("not a readable PNG: {e}"));
    let mut decoder = png::Decoder::new(Cursor::new(bytes));
    if kind == PngKind::Mask8 {
        decoder.set_transformations(png::Transformations::EXPAND);
    }
    let info = decoder.read_header_info().map_err(broken)?;
    let (w, h) = (info.width as usize, info.height as usize);
    let (color, depth) = (info.color_type, info.bit_depth);
    let what = match kind {
        PngKind::Depth16 => "depth image",
        _ => "person mask (BodyIndexColor; it must match the colour camera)",
    };
    if (w, h) != size {
        return Err(image_err(
            path,
            format!("{what} is {w}x{h} pixels, expected {}x{}", size.0, size.1),
        ));
    }
    match kind {
        PngKind::Depth16
            if color != png::ColorType::Grayscale || depth != png::BitDepth::Sixteen =>
        {
            return Err(image_err(
                path,
                format!("depth image must be 16-bit greyscale, found {depth:?}-bit {color:?}"),
            ));
        }
        PngKind::Mask8 if depth == png::BitDepth::Sixteen => {
            return Err(image_err(
                path,
                format!("person mask must have 8-bit samples, found 16-bit {color:?}"),
            ));
        }
        _ => {}
    }
    let mut reader = decoder.read_info().map_err(broken)?;
    let size = reader.output_buffer_size();
    if size > MAX_DECODED_BYTES {
        return Err(image_err(
            path,
            format!("{what} would decode to {size} bytes, more than {MAX_DECODED_BYTES}"),
        ));
    }
    let mut buf = vec![0u8; size];
    let out = reader.next_frame(&mut buf).map_err(broken)?;
    buf.truncate(out.buffer_size());
    match kind {
        PngKind::Mask8 => to_grey(path, &buf, out.color_type, w * h),
        _ => Ok(buf),
    }
}

/// One grey byte per pixel from expanded 8-bit samples (OpenCV's RGB → grey weights).
fn to_grey(path: &Path, buf: &[u8], color: png::ColorType, pixels: usize) -> Result<Vec<u8>> {
    let channels = match color {
        png::ColorType::Grayscale => 1,
        png::ColorType::GrayscaleAlpha => 2,
        png::ColorType::Rgb => 3,
        png::ColorType::Rgba => 4,
        png::ColorType::Indexed => {
            return Err(image_err(path, "person mask: palette not expanded"));
        }
    };
    if buf.len() != pixels * channels {
        return Err(image_err(
            path,
            format!("person mask: {} bytes for {pixels} pixels", buf.len()),
        ));
    }
    Ok(buf
        .chunks_exact(channels)
        .map(|p| match channels {
            1 | 2 => p[0],
            _ => {
                let y = 4899 * u32::from(p[0]) + 9617 * u32::from(p[1]) + 1868 * u32::from(p[2]);
                ((y + 8192) >> 14).min(255) as u8
            }
        })
        .collect())
}

fn write_png(path: &Path, width: usize, height: usize, kind: PngKind, data: &[u8]) -> Result<()> {
    let fail = |e: png::EncodingError| image_err(path, format!("PNG encoding failed: {e}"));
    let (w, h) = (
        u32::try_from(width).map_err(|_| image_err(path, "image too wide"))?,
        u32::try_from(height).map_err(|_| image_err(path, "image too tall"))?,
    );
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, w, h);
        let (color, depth) = match kind {
            PngKind::Depth16 => (png::ColorType::Grayscale, png::BitDepth::Sixteen),
            PngKind::Mask8 => (png::ColorType::Grayscale, png::BitDepth::Eight),
            PngKind::Rgb8 => (png::ColorType::Rgb, png::BitDepth::Eight),
        };
        enc.set_color(color);
        enc.set_depth(depth);
        enc.set_compression(png::Compression::Fast);
        let mut writer = enc.write_header().map_err(fail)?;
        writer.write_image_data(data).map_err(fail)?;
        writer.finish().map_err(fail)?;
    }
    Ok(lemo_io::write_atomic_bytes(path, &out)?)
}
