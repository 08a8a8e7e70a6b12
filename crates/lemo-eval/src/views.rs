//! Rendered pictures of a fit: the body mesh, shaded, over the recording's own image (its colour
//! frame, else its depth image, else a plain backdrop) at the image's true aspect ratio; panels of
//! such pictures side by side with labels (fit beside ground truth, a strip of frames per stage);
//! and a rendered top view of the scene with the pelvis trajectories.
//!
//! Everything is drawn with [`lemo_render`] (z-buffer and headlight shading); labels use the
//! system's fonts through plotters and are left out, with [`PlotOutcome::without_text`] set, when
//! no font can be loaded.

use std::path::{Path, PathBuf};

use image::imageops::FilterType;
use plotters::prelude::*;

use lemo_render::{
    CameraPose, ColourMap, DepthFrame, DepthRange, DepthView, MeshRef, Pinhole, RenderOptions,
    RgbImage, ShadeStyle, depth_to_rgb, render_depth, shade,
};
use lemo_scene::prox::camera::CamToWorld;
use lemo_scene::prox::images::DepthImage;
use lemo_scene::prox::kinect::KinectCalibration;
use lemo_scene::prox::recording::ProxRecording;

use crate::plot::PlotOutcome;
use crate::{EvalError, PointArray, Result, input_err, invalid};

/// What is behind the body in a [`body_picture`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Backdrop {
    /// The recording's colour frame (`Color/<stem>.png` or `.jpg`), seen by the colour camera.
    Colour,
    /// The recording's depth image (`Depth/<stem>.png`, grey: near bright), seen by the IR camera.
    Depth,
    /// Neither exists for the frame: a plain backdrop in the colour camera.
    Plain,
}

impl Backdrop {
    /// A few words for captions.
    pub fn describe(self) -> &'static str {
        match self {
            Backdrop::Colour => "over the colour frame",
            Backdrop::Depth => "over the depth image (IR camera)",
            Backdrop::Plain => "on a plain backdrop (the recording has no image for the frame)",
        }
    }
}

/// Colours of the bodies in the pictures (RGB).
pub const BODY_COLOUR: [u8; 3] = [120, 170, 240];
/// The colour of ground-truth bodies.
pub const TRUTH_COLOUR: [u8; 3] = [240, 170, 90];
const PLAIN_BACKDROP: [u8; 3] = [236, 236, 236];
/// Opacity of the body over a photograph or depth image, so that the image stays readable.
const BODY_OPACITY: f32 = 0.85;
const BODY_ID: u32 = 1;

/// The camera a picture of one frame is taken with.
struct FrameCamera {
    pinhole: Pinhole,
    world_to_color: CamToWorld,
    /// The calibration, when the picture is taken by the IR camera.
    ir: Option<KinectCalibration>,
}

impl FrameCamera {
    fn to_camera(&self, p_world: [f64; 3]) -> [f64; 3] {
        let p_color = self.world_to_color.apply(p_world);
        match &self.ir {
            None => p_color,
            Some(k) => k.ir.sensor_from_common(k.color.common_from_sensor(p_color)),
        }
    }
}

/// A pinhole scaled so that its image is `width_px` wide (the height keeps the aspect ratio).
fn scaled(full: &Pinhole, width_px: usize) -> Result<Pinhole> {
    let s = width_px as f64 / full.width as f64;
    let height = ((full.height as f64 * s).round() as usize).max(1);
    Ok(Pinhole::new(
        full.fx * s,
        full.fy * s,
        (full.cx + 0.5) * s - 0.5,
        (full.cy + 0.5) * s - 0.5,
        width_px,
        height,
    )?)
}

fn resized(img: &RgbImage, width: usize, height: usize) -> Result<RgbImage> {
    let buf = image::RgbImage::from_raw(img.width as u32, img.height as u32, img.data.clone())
        .ok_or_else(|| invalid("picture", "buffer does not match its size"))?;
    let out = image::imageops::resize(&buf, width as u32, height as u32, FilterType::Triangle);
    Ok(RgbImage {
        width,
        height,
        data: out.into_raw(),
    })
}

/// The colour frame of `stem` (PNG as `lemo synth` writes it, else PROX's JPG), un-mirrored.
fn colour_frame(rec: &ProxRecording, stem: &str) -> Result<Option<(PathBuf, RgbImage)>> {
    let png = rec.layout.color_png(stem);
    let jpg = rec.layout.color_dir().join(format!("{stem}.jpg"));
    let Some(path) = [png, jpg].into_iter().find(|p| p.is_file()) else {
        return Ok(None);
    };
    let decoded = image::open(&path)
        .map_err(|e| input_err(&path, format!("not a readable colour image: {e}")))?;
    let rgb = image::imageops::flip_horizontal(&decoded.to_rgb8());
    let (w, h) = (rgb.width() as usize, rgb.height() as usize);
    let (iw, ih) = (rec.intrinsics.width, rec.intrinsics.height);
    if (w, h) != (iw, ih) {
        return Err(input_err(
            &path,
            format!(
                "colour frame is {w}x{h} pixels, the colour camera's calibration says {iw}x{ih}"
            ),
        ));
    }
    let img = RgbImage {
        width: w,
        height: h,
        data: rgb.into_raw(),
    };
    Ok(Some((path, img)))
}

/// The depth image of frame `t` as a grey picture (near bright), when the frame has one.
fn depth_frame_picture(rec: &ProxRecording, t: usize) -> Result<Option<RgbImage>> {
    let Some(depth) = rec
        .depth
        .as_ref()
        .filter(|d| d.available.get(t) == Some(&true))
    else {
        return Ok(None);
    };
    let ir = &depth.calibration().ir;
    let path = rec.layout.depth_file(&rec.frames[t]);
    let img = DepthImage::read(&path, ir.width, ir.height)?;
    let mut frame = DepthFrame::empty(ir.width, ir.height)?;
    for (i, d) in frame.depth_m.iter_mut().enumerate() {
        *d = img.depth_m(i) as f32;
    }
    let view = DepthView {
        map: ColourMap::Grey,
        range: DepthRange::Auto,
    };
    Ok(Some(depth_to_rgb(&frame, &view)?))
}

/// The camera and backdrop of frame `t`, `width_px` wide.
fn frame_backdrop(
    rec: &ProxRecording,
    t: usize,
    width_px: usize,
) -> Result<(FrameCamera, RgbImage, Backdrop)> {
    if t >= rec.frames.len() {
        return Err(invalid(
            "picture frame",
            format!("frame {t} of a {}-frame recording", rec.frames.len()),
        ));
    }
    let world_to_color = rec.cam2world.inverse();
    let color = rec.intrinsics.pinhole()?;
    if let Some((_, img)) = colour_frame(rec, &rec.frames[t])? {
        let pinhole = scaled(&color, width_px)?;
        let bg = resized(&img, pinhole.width, pinhole.height)?;
        let cam = FrameCamera {
            pinhole,
            world_to_color,
            ir: None,
        };
        return Ok((cam, bg, Backdrop::Colour));
    }
    if let (Some(img), Some(depth)) = (depth_frame_picture(rec, t)?, rec.depth.as_ref()) {
        let pinhole = scaled(&depth.calibration().ir.pinhole()?, width_px)?;
        let bg = resized(&img, pinhole.width, pinhole.height)?;
        let cam = FrameCamera {
            pinhole,
            world_to_color,
            ir: Some(depth.calibration().clone()),
        };
        return Ok((cam, bg, Backdrop::Depth));
    }
    let pinhole = scaled(&color, width_px)?;
    let bg = RgbImage::filled(pinhole.width, pinhole.height, PLAIN_BACKDROP)?;
    let cam = FrameCamera {
        pinhole,
        world_to_color,
        ir: None,
    };
    Ok((cam, bg, Backdrop::Plain))
}

/// A body to draw: its world-frame vertices at every frame, the mesh faces and a colour.
#[derive(Clone, Copy, Debug)]
pub struct BodyMesh<'a> {
    /// `[T, V, 3]` world-frame vertices, metres.
    pub vertices_world: &'a PointArray,
    pub faces: &'a [[u32; 3]],
    pub colour: [u8; 3],
}

impl BodyMesh<'_> {
    fn frame(&self, t: usize) -> Result<Vec<[f64; 3]>> {
        let [frames, points, dim] = self.vertices_world.shape();
        if t >= frames || dim != 3 {
            return Err(invalid(
                "body mesh",
                format!("frame {t} of vertices shaped [{frames}, {points}, {dim}]"),
            ));
        }
        if let Some(f) = self.faces.iter().flatten().find(|&&i| i as usize >= points) {
            return Err(invalid(
                "body mesh",
                format!("face names vertex {f}, the motion has {points} vertices"),
            ));
        }
        Ok(self.vertices_world.frame_points(t))
    }
}

/// The body of frame `t`, shaded, over the frame's backdrop, `width_px` wide.
pub fn body_picture(
    rec: &ProxRecording,
    body: &BodyMesh,
    t: usize,
    width_px: usize,
) -> Result<(RgbImage, Backdrop)> {
    let (camera, bg, backdrop) = frame_backdrop(rec, t, width_px)?;
    let vertices_cam: Vec<[f64; 3]> = body
        .frame(t)?
        .into_iter()
        .map(|p| camera.to_camera(p))
        .collect();
    let meshes = [MeshRef::new(&vertices_cam, body.faces, BODY_ID)];
    let frame = render_depth(&camera.pinhole, &meshes, &RenderOptions::default())?;
    let style = ShadeStyle {
        palette: vec![[128, 128, 128], body.colour],
        opacity: match backdrop {
            Backdrop::Plain => 1.0,
            _ => BODY_OPACITY,
        },
        ..ShadeStyle::default()
    };
    let img = shade(&frame, &meshes, &camera.pinhole, &style, Some(&bg))?;
    Ok((img, backdrop))
}

/// A labelled picture in a grid.
#[derive(Clone, Debug, PartialEq)]
pub struct Panel {
    pub label: String,
    pub image: RgbImage,
}

const LABEL_BAND_PX: usize = 26;
const GAP_PX: usize = 4;

/// Writes `rows` of panels as one PNG, each panel under a band with its label. Panels of a column
/// share the widest panel's width; rows the tallest panel's height.
pub fn write_panels(path: &Path, rows: &[Vec<Panel>]) -> Result<PlotOutcome> {
    let cols = rows.iter().map(Vec::len).max().unwrap_or(0);
    if cols == 0 {
        return Err(report_err(path, "no panels to draw"));
    }
    let col_w: Vec<usize> = (0..cols)
        .map(|c| {
            rows.iter()
                .filter_map(|r| r.get(c))
                .map(|p| p.image.width)
                .max()
                .unwrap_or(0)
        })
        .collect();
    let row_h: Vec<usize> = rows
        .iter()
        .map(|r| r.iter().map(|p| p.image.height).max().unwrap_or(0) + LABEL_BAND_PX)
        .collect();
    let width = col_w.iter().sum::<usize>() + GAP_PX * (cols + 1);
    let height = row_h.iter().sum::<usize>() + GAP_PX * (rows.len() + 1);
    let mut canvas = RgbImage::filled(width, height, [255, 255, 255])?;
    let mut labels = Vec::new();
    let mut y = GAP_PX;
    for (r, row) in rows.iter().enumerate() {
        let mut x = GAP_PX;
        for (c, panel) in row.iter().enumerate() {
            panel.image.validate()?;
            blit(&mut canvas, &panel.image, x, y + LABEL_BAND_PX);
            labels.push((panel.label.clone(), x + 4, y + 4));
            x += col_w[c] + GAP_PX;
        }
        y += row_h[r] + GAP_PX;
    }
    let without_text = draw_texts(&mut canvas, &labels, &[]).is_err();
    write_png(path, &canvas)?;
    Ok(PlotOutcome { without_text })
}

fn blit(canvas: &mut RgbImage, img: &RgbImage, x0: usize, y0: usize) {
    for j in 0..img.height.min(canvas.height.saturating_sub(y0)) {
        let w = img.width.min(canvas.width.saturating_sub(x0));
        let src = &img.data[3 * j * img.width..3 * (j * img.width + w)];
        let start = 3 * ((y0 + j) * canvas.width + x0);
        canvas.data[start..start + 3 * w].copy_from_slice(src);
    }
}

/// A polyline in pixels with its colour, for [`draw_texts`].
type Polyline = (Vec<(i32, i32)>, [u8; 3]);

/// Draws lines, then black labels at their pixel positions; fails (leaving the lines drawn) when
/// no font can be loaded.
fn draw_texts(
    canvas: &mut RgbImage,
    labels: &[(String, usize, usize)],
    lines: &[Polyline],
) -> std::result::Result<(), String> {
    let size = (canvas.width as u32, canvas.height as u32);
    let root = BitMapBackend::with_buffer(&mut canvas.data, size).into_drawing_area();
    for (points, [r, g, b]) in lines {
        let style = RGBColor(*r, *g, *b).stroke_width(3);
        root.draw(&PathElement::new(points.clone(), style))
            .map_err(|e| e.to_string())?;
        if let Some(&start) = points.first() {
            root.draw(&Circle::new(start, 4, RGBColor(*r, *g, *b).filled()))
                .map_err(|e| e.to_string())?;
        }
    }
    root.present().map_err(|e| e.to_string())?;
    for (text, x, y) in labels {
        let font = ("sans-serif", 18).into_font().color(&BLACK);
        root.draw(&Text::new(text.clone(), (*x as i32, *y as i32), font))
            .map_err(|e| e.to_string())?;
    }
    root.present().map_err(|e| e.to_string())
}

fn report_err(path: &Path, message: impl Into<String>) -> EvalError {
    EvalError::Report {
        path: path.to_path_buf(),
        message: message.into(),
    }
}

/// Encodes `img` as an 8-bit RGB PNG and writes it atomically.
pub fn write_png(path: &Path, img: &RgbImage) -> Result<()> {
    img.validate()?;
    let mut bytes = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut bytes, img.width as u32, img.height as u32);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut w = enc
            .write_header()
            .map_err(|e| report_err(path, e.to_string()))?;
        w.write_image_data(&img.data)
            .map_err(|e| report_err(path, e.to_string()))?;
    }
    Ok(lemo_io::write_atomic_bytes(path, &bytes)?)
}

/// A named pelvis trajectory for [`top_view`]: joint 0 of `[T, J, 3]` world-frame joints.
#[derive(Clone, Copy, Debug)]
pub struct Track<'a> {
    pub name: &'a str,
    pub joints_world: &'a PointArray,
}

/// Width of the rendered top view, pixels.
pub const TOP_VIEW_WIDTH_PX: usize = 900;
/// Scene geometry higher than this above the scene's lowest point is left out of the top view
/// (ceilings and lamps would hide the floor).
pub const TOP_VIEW_CUT_HEIGHT_M: f64 = 2.0;

const TRACK_COLOURS: [[u8; 3]; 6] = [
    TRUTH_COLOUR,
    [31, 119, 180],
    [44, 160, 44],
    [214, 39, 40],
    [148, 103, 189],
    [140, 86, 75],
];

/// Scene geometry at most this far above the scene's lowest point counts as floor: the top view
/// is framed on the rest and on the tracks, not on the whole floor.
const FLOOR_BAND_M: f64 = 0.05;
/// Margin around the framed box, metres.
const TOP_VIEW_MARGIN_M: f64 = 0.5;

/// The world x–y box of the scene above the floor and of the tracks, with a margin:
/// `(min, max)`.
fn top_extent(scene: &[[f64; 3]], floor_z: f64, tracks: &[Track]) -> ([f64; 2], [f64; 2]) {
    let mut lo = [f64::INFINITY; 2];
    let mut hi = [f64::NEG_INFINITY; 2];
    let pelvis = tracks
        .iter()
        .flat_map(|tr| (0..tr.joints_world.frames).map(|t| tr.joints_world.frame(t)));
    let above_floor = scene
        .iter()
        .filter(|p| p[2] > floor_z + FLOOR_BAND_M)
        .map(|p| &p[..]);
    for p in above_floor
        .chain(pelvis)
        .filter(|p| p.len() >= 3 && p.iter().all(|v| v.is_finite()))
    {
        for a in 0..2 {
            lo[a] = lo[a].min(p[a]);
            hi[a] = hi[a].max(p[a]);
        }
    }
    (
        [lo[0] - TOP_VIEW_MARGIN_M, lo[1] - TOP_VIEW_MARGIN_M],
        [hi[0] + TOP_VIEW_MARGIN_M, hi[1] + TOP_VIEW_MARGIN_M],
    )
}

/// A camera far above the box, looking down world −z with world +y up in the image, so that the
/// view is close to orthographic (x right, y up).
fn top_camera(lo: [f64; 2], hi: [f64; 2], top_z: f64) -> Result<(Pinhole, CameraPose)> {
    let (ex, ey) = (hi[0] - lo[0], hi[1] - lo[1]);
    if !(ex > 0.0 && ey > 0.0 && ex.is_finite() && ey.is_finite()) {
        return Err(invalid("top view", format!("empty extent {ex} x {ey} m")));
    }
    let px_per_m = TOP_VIEW_WIDTH_PX as f64 / ex;
    let height = ((ey * px_per_m).round() as usize).clamp(50, 4 * TOP_VIEW_WIDTH_PX);
    let dist = 50.0 * ex.max(ey);
    let f = px_per_m * dist;
    let pinhole = Pinhole::new(
        f,
        f,
        (TOP_VIEW_WIDTH_PX as f64 - 1.0) / 2.0,
        (height as f64 - 1.0) / 2.0,
        TOP_VIEW_WIDTH_PX,
        height,
    )?;
    let target = [(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0, top_z];
    let eye = [target[0], target[1], top_z + dist];
    let pose = CameraPose::look_at(eye, target, [0.0, 1.0, 0.0])?;
    Ok((pinhole, pose))
}

/// The floor's height: the lowest joint of the first track (the feet), else the scene's lowest
/// point (a floor slab's underside).
fn floor_height(scene: &[[f64; 3]], tracks: &[Track]) -> f64 {
    let lowest = |z: &mut dyn Iterator<Item = f64>| {
        z.filter(|v| v.is_finite()).fold(f64::INFINITY, f64::min)
    };
    let feet = tracks.first().map_or(f64::INFINITY, |tr| {
        let j = tr.joints_world;
        lowest(
            &mut j
                .data
                .chunks_exact(j.dim.max(1))
                .filter_map(|p| p.get(2).copied()),
        )
    });
    if feet.is_finite() {
        feet
    } else {
        lowest(&mut scene.iter().map(|p| p[2]))
    }
}

/// Writes a rendered top view of the recording's scene (grey by height: higher is brighter; the
/// part more than [`TOP_VIEW_CUT_HEIGHT_M`] above the floor left out), framed on the geometry above
/// the floor and the tracks, with each track's pelvis path drawn over it,
/// a dot at its first frame, and a legend.
pub fn top_view(path: &Path, rec: &ProxRecording, tracks: &[Track]) -> Result<PlotOutcome> {
    let (mesh, _) = rec.scene_mesh()?;
    let scene: Vec<[f64; 3]> = mesh.vertices.iter().map(|v| v.to_array()).collect();
    let floor_z = floor_height(&scene, tracks);
    let cut_z = floor_z + TOP_VIEW_CUT_HEIGHT_M;
    let faces: Vec<[u32; 3]> = mesh
        .faces
        .iter()
        .copied()
        .filter(|f| {
            f.iter()
                .all(|&i| scene.get(i as usize).is_some_and(|p| p[2] <= cut_z))
        })
        .collect();
    let (lo, hi) = top_extent(&scene, floor_z, tracks);
    let (camera, pose) = top_camera(lo, hi, cut_z)?;
    let scene_cam = pose.points_world_to_camera(&scene);
    let meshes = [MeshRef::new(&scene_cam, &faces, 0)];
    let frame = render_depth(&camera, &meshes, &RenderOptions::default())?;
    let view = DepthView {
        map: ColourMap::Grey,
        range: DepthRange::Auto,
    };
    let mut picture = depth_to_rgb(&frame, &view)?;
    for px in picture.data.chunks_exact_mut(3) {
        if px == [0, 0, 0] {
            px.copy_from_slice(&[255, 255, 255]);
        }
    }
    let mut lines: Vec<Polyline> = tracks
        .iter()
        .zip(TRACK_COLOURS.iter().cycle())
        .map(|(tr, &c)| (pelvis_pixels(&camera, &pose, tr.joints_world), c))
        .collect();
    // a legend band above the picture
    let band = LEGEND_LINE_PX * tracks.len() + 8;
    let mut canvas = RgbImage::filled(picture.width, picture.height + band, [255, 255, 255])?;
    blit(&mut canvas, &picture, 0, band);
    for (points, _) in &mut lines {
        for p in points.iter_mut() {
            p.1 += band as i32;
        }
    }
    let labels: Vec<(String, usize, usize)> = tracks
        .iter()
        .enumerate()
        .map(|(k, tr)| (tr.name.to_string(), 16, 4 + LEGEND_LINE_PX * k))
        .collect();
    let without_text = draw_texts(&mut canvas, &labels, &lines).is_err();
    colour_legend(&mut canvas, tracks.len());
    write_png(path, &canvas)?;
    Ok(PlotOutcome { without_text })
}

/// Height of a legend line, pixels.
const LEGEND_LINE_PX: usize = 22;

/// Paints a colour swatch before each legend line (so the legend reads without fonts too).
fn colour_legend(canvas: &mut RgbImage, tracks: usize) {
    for (k, c) in TRACK_COLOURS.iter().cycle().take(tracks).enumerate() {
        let top = 7 + LEGEND_LINE_PX * k;
        for j in top..top + 12 {
            for i in 0..10 {
                let p = 3 * (j * canvas.width + i);
                if let Some(px) = canvas.data.get_mut(p..p + 3) {
                    px.copy_from_slice(c);
                }
            }
        }
    }
}

fn pelvis_pixels(camera: &Pinhole, pose: &CameraPose, joints: &PointArray) -> Vec<(i32, i32)> {
    (0..joints.frames)
        .filter_map(|t| {
            let p = joints.frame(t);
            let uv = camera.project(pose.world_to_camera([p[0], p[1], p[2]]))?;
            Some((uv[0].round() as i32, uv[1].round() as i32))
        })
        .collect()
}

/// `n` frames spread evenly over a recording of `frames` frames (first and last included when
/// `n ≥ 2`), without repeats.
pub fn spread_frames(frames: usize, n: usize) -> Vec<usize> {
    let mut v: Vec<usize> = match (frames, n) {
        (0, _) | (_, 0) => Vec::new(),
        (_, 1) => vec![frames / 2],
        _ => (0..n).map(|k| k * (frames - 1) / (n - 1)).collect(),
    };
    v.dedup();
    v
}
