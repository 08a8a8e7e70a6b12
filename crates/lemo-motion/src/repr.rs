//! LEMO's clip representations (docs/method.md §3.2–§3.6, §4.4), in f64 on marker and joint
//! positions that the caller computes with a body model. Inputs are in a **Z-up** world (AMASS;
//! convert Y-up data first).
//!
//! * [`CanonicalFrame`]: the frame-0 canonical frame (x = right, y = forward, z = up).
//! * [`global_markers`]: the smoothness-prior input (81 markers, origin C7@t0, normalised,
//!   velocity image, reflect padding (8, 8, 1, 1)).
//! * [`local_markers_4chan`]: the infilling-prior input (floor shift, heading, pelvis + 67 local
//!   markers, root velocity and yaw channels, 4 contact labels) and [`decode_local_markers`], its
//!   inverse.
//! * [`GlobalMarkerStats`], [`LocalMarkerStats`]: normalisation statistics with LEMO's key names.
//! * [`MarkerMask`]: occlusion masks `[T, 67]` and their application to channel 0.

use std::path::Path;

use glam::{DMat3, DVec3};
use lemo_body::MarkerMask;
use lemo_io::{Array, Dim, Npz, NpzWriter};

use crate::{MotionError, Result, invalid};

/// Number of SSM2 markers and of SSM2 + hand/face markers.
pub const N_SSM2: usize = 67;
pub const N_SSM2_HAND: usize = 81;
/// Marker indices (into the 67-list) that LEMO hard-codes.
pub const LHEE: usize = 16;
pub const RHEE: usize = 47;
pub const LTOE: usize = 30;
pub const RTOE: usize = 60;
pub const LSHO: usize = 26;
pub const RSHO: usize = 56;
pub const LTHI: usize = 27;
pub const RTHI: usize = 57;
/// Contact label order: `[L-heel, R-heel, L-toe, R-toe]`.
pub const CONTACT_MARKERS: [usize; 4] = [LHEE, RHEE, LTOE, RTOE];
/// The 22 lower-body markers occluded in LEMO's AMASS experiment.
pub const AMASS_OCCLUDED: [usize; 22] = [
    14, 15, 18, 19, 29, 2, 20, 21, 30, 25, 16, 45, 46, 48, 49, 59, 32, 50, 51, 55, 60, 47,
];
/// Contact thresholds (docs/method.md §3.5).
pub const CONTACT_SPEED_M_S: f64 = 0.22;
pub const CONTACT_HEIGHT_M: f64 = 0.10;
/// Frame rate the representations assume.
pub const REPR_FPS: f64 = 30.0;
/// Padding (left, right, top, bottom) = (8, 8, 1, 1), reflect.
pub const PAD_TIME: usize = 8;
pub const PAD_ROWS: usize = 1;
/// Rows of the local 4-channel image: pelvis 3 + 67×3 markers + 4 contacts.
pub const LOCAL_ROWS: usize = 3 + 3 * N_SSM2 + 4;
/// First contact row of channel 0.
pub const CONTACT_ROW: usize = 3 + 3 * N_SSM2;

/// Points `[T, K, 3]`, frame-major.
#[derive(Clone, Debug, PartialEq)]
pub struct Points {
    pub frames: usize,
    pub count: usize,
    pub data: Vec<f64>,
}

impl Points {
    /// Checks the size and finiteness.
    pub fn new(frames: usize, count: usize, data: Vec<f64>, what: &str) -> Result<Points> {
        if data.len() != frames * count * 3 {
            return Err(MotionError::Shape {
                what: what.into(),
                expected: format!("[{frames}, {count}, 3]"),
                found: format!("{} values", data.len()),
            });
        }
        if let Some(i) = data.iter().position(|x| !x.is_finite()) {
            return Err(invalid(
                what,
                format!(
                    "non-finite value at frame {}, point {}",
                    i / (3 * count),
                    (i / 3) % count
                ),
            ));
        }
        Ok(Points {
            frames,
            count,
            data,
        })
    }
    pub fn get(&self, t: usize, k: usize) -> DVec3 {
        let i = 3 * (t * self.count + k);
        DVec3::new(self.data[i], self.data[i + 1], self.data[i + 2])
    }
    pub fn set(&mut self, t: usize, k: usize, p: DVec3) {
        let i = 3 * (t * self.count + k);
        self.data[i..i + 3].copy_from_slice(&p.to_array());
    }
    /// Applies `f` to every point.
    pub fn map(&self, f: impl Fn(DVec3) -> DVec3) -> Points {
        let mut out = self.clone();
        for c in out.data.chunks_exact_mut(3) {
            let p = f(DVec3::new(c[0], c[1], c[2]));
            c.copy_from_slice(&p.to_array());
        }
        out
    }
}

/// The frame-0 canonical frame (docs/method.md §3.2): `p' = Rᵀ(p − o)`, columns of R = (right, forward, up).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CanonicalFrame {
    pub rotation: DMat3,
    pub origin: DVec3,
}

impl CanonicalFrame {
    /// From the frame-0 left and right hip joints (Z-up world) and an origin.
    pub fn from_hips(left_hip: DVec3, right_hip: DVec3, origin: DVec3) -> Result<CanonicalFrame> {
        let mut x = right_hip - left_hip;
        x.z = 0.0;
        if x.length() < 1e-9 || !x.is_finite() {
            return Err(invalid(
                "canonical frame",
                "the hips of frame 0 coincide on the floor plane (is the world Z-up?)",
            ));
        }
        let x = x.normalize();
        let z = DVec3::Z;
        let y = z.cross(x).normalize();
        Ok(CanonicalFrame {
            rotation: DMat3::from_cols(x, y, z),
            origin,
        })
    }
    pub fn to_canonical(&self, p: DVec3) -> DVec3 {
        self.rotation.transpose() * (p - self.origin)
    }
    pub fn to_world(&self, q: DVec3) -> DVec3 {
        self.rotation * q + self.origin
    }
}

/// Appends `src` reflect-padded by `left`/`right` columns (no edge repeat) to `out`.
fn pad_row_into(src: &[f64], left: usize, right: usize, out: &mut Vec<f64>) {
    let w = src.len();
    out.extend((0..left).map(|k| src[left - k]));
    out.extend_from_slice(src);
    out.extend((0..right).map(|k| src[w - 2 - k]));
}

/// An image `[C, H, W]`, row-major (`[(c * H + h) * W + w]`).
#[derive(Clone, Debug, PartialEq)]
pub struct Image {
    pub channels: usize,
    pub rows: usize,
    pub cols: usize,
    pub data: Vec<f64>,
}

impl Image {
    pub fn zeros(channels: usize, rows: usize, cols: usize) -> Image {
        Image {
            channels,
            rows,
            cols,
            data: vec![0.0; channels * rows * cols],
        }
    }
    pub fn at(&self, c: usize, h: usize, w: usize) -> f64 {
        self.data[(c * self.rows + h) * self.cols + w]
    }
    pub fn at_mut(&mut self, c: usize, h: usize, w: usize) -> &mut f64 {
        &mut self.data[(c * self.rows + h) * self.cols + w]
    }
    pub fn shape(&self) -> [usize; 3] {
        [self.channels, self.rows, self.cols]
    }
    /// `torch.nn.functional.pad(img, (left, right, top, bottom), mode='reflect')`.
    pub fn reflect_pad(
        &self,
        left: usize,
        right: usize,
        top: usize,
        bottom: usize,
    ) -> Result<Image> {
        if left >= self.cols || right >= self.cols || top >= self.rows || bottom >= self.rows {
            return Err(invalid(
                "reflect padding",
                format!(
                    "pad ({left}, {right}, {top}, {bottom}) needs an image larger than {}×{}",
                    self.rows, self.cols
                ),
            ));
        }
        let (h2, w2) = (self.rows + top + bottom, self.cols + left + right);
        let (n, w) = (self.rows as isize, self.cols);
        let refl = |i: isize| -> usize {
            (if i < 0 {
                -i
            } else if i >= n {
                2 * (n - 1) - i
            } else {
                i
            }) as usize
        };
        let mut data = Vec::with_capacity(self.channels * h2 * w2);
        for c in 0..self.channels {
            for h in 0..h2 {
                let sh = refl(h as isize - top as isize);
                pad_row_into(
                    &self.data[(c * self.rows + sh) * w..(c * self.rows + sh + 1) * w],
                    left,
                    right,
                    &mut data,
                );
            }
        }
        Ok(Image {
            channels: self.channels,
            rows: h2,
            cols: w2,
            data,
        })
    }
    /// As a numpy-writable array `[C, H, W]` (f64).
    pub fn to_array(&self) -> Array {
        Array::f64(&[self.channels, self.rows, self.cols], self.data.clone())
    }
}

// ------------------------------------------------------------------------------------------------
// global_markers

/// Normalisation statistics of `global_markers` (`preprocess_stats_smooth_withHand_global_markers.npz`):
/// `Xmean` `[1,1,243]`, `Xstd` `[243]`.
#[derive(Clone, Debug, PartialEq)]
pub struct GlobalMarkerStats {
    pub xmean: Vec<f64>,
    pub xstd: Vec<f64>,
}

impl GlobalMarkerStats {
    pub fn dims(&self) -> usize {
        self.xmean.len()
    }
    pub fn load(path: &Path) -> Result<GlobalMarkerStats> {
        let npz = Npz::open(path)?;
        let (_, xmean) = npz.f64("Xmean", &[Dim::Is(1), Dim::Is(1), Dim::Any])?;
        let (_, xstd) = npz.f64("Xstd", &[Dim::Is(xmean.len())])?;
        if let Some(i) = xstd.iter().position(|&s| s <= 0.0) {
            return Err(MotionError::BadValue {
                path: path.into(),
                key: "Xstd".into(),
                message: format!("entry {i} is not positive"),
            });
        }
        Ok(GlobalMarkerStats { xmean, xstd })
    }
    pub fn save(&self, path: &Path) -> Result<()> {
        let d = self.dims();
        NpzWriter::new()
            .add("Xmean", Array::f64(&[1, 1, d], self.xmean.clone()))
            .add("Xstd", Array::f64(&[d], self.xstd.clone()))
            .write(path)?;
        Ok(())
    }
    /// LEMO's recipe: `Xmean` = per-dimension mean over all clips and frames of the canonical
    /// positions; `Xstd` = the standard deviation (ddof 0) of all values, one scalar for all dims.
    pub fn compute(clips: &[GlobalMarkersRepr]) -> Result<GlobalMarkerStats> {
        let mut b = GlobalMarkerStatsBuilder::default();
        for c in clips {
            b.add(c)?;
        }
        b.finish()
    }
}

/// Mean and sum of squared deviations of a set of values, merged set by set (Chan et al.'s
/// pairwise update), so that statistics over clips streamed one at a time equal those over all
/// values at once to rounding.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Moments {
    pub count: f64,
    pub mean: f64,
    /// Sum of squared deviations from `mean`.
    pub m2: f64,
}

impl Moments {
    /// The moments of `values` (two passes over them).
    pub fn of(values: &[f64]) -> Moments {
        if values.is_empty() {
            return Moments::default();
        }
        let count = values.len() as f64;
        let mean = values.iter().sum::<f64>() / count;
        let m2 = values.iter().map(|x| (x - mean).powi(2)).sum();
        Moments { count, mean, m2 }
    }

    /// The moments of the union of the two sets.
    pub fn merge(self, o: Moments) -> Moments {
        if o.count == 0.0 {
            return self;
        }
        if self.count == 0.0 {
            return o;
        }
        let count = self.count + o.count;
        let delta = o.mean - self.mean;
        Moments {
            count,
            mean: self.mean + delta * o.count / count,
            m2: self.m2 + o.m2 + delta * delta * self.count * o.count / count,
        }
    }

    /// Standard deviation with ddof 0.
    pub fn std(&self) -> f64 {
        (self.m2 / self.count.max(1.0)).sqrt()
    }
}

/// [`GlobalMarkerStats`] accumulated one clip at a time (for datasets streamed from disk).
#[derive(Clone, Debug, Default)]
pub struct GlobalMarkerStatsBuilder {
    sum: Vec<f64>,
    frames: usize,
    all: Moments,
}

impl GlobalMarkerStatsBuilder {
    pub fn add(&mut self, c: &GlobalMarkersRepr) -> Result<()> {
        let d = c.canonical.count * 3;
        if self.sum.is_empty() {
            self.sum = vec![0.0; d];
        } else if self.sum.len() != d {
            return Err(invalid(
                "global stats",
                "clips have different marker counts",
            ));
        }
        for row in c.canonical.data.chunks_exact(d) {
            for (s, x) in self.sum.iter_mut().zip(row) {
                *s += x;
            }
            self.frames += 1;
        }
        self.all = self.all.merge(Moments::of(&c.canonical.data));
        Ok(())
    }

    pub fn finish(&self) -> Result<GlobalMarkerStats> {
        if self.frames == 0 {
            return Err(invalid("global stats", "no clips"));
        }
        let xmean = self.sum.iter().map(|s| s / self.frames as f64).collect();
        Ok(GlobalMarkerStats {
            xmean,
            xstd: vec![self.all.std(); self.sum.len()],
        })
    }
}

/// The smoothness-prior representation of one clip.
#[derive(Clone, Debug)]
pub struct GlobalMarkersRepr {
    pub frame: CanonicalFrame,
    /// Canonical marker positions `[T, K, 3]`.
    pub canonical: Points,
    /// Padded normalised velocity image `[1, 3K+2, T−1+16]` (the network input).
    pub padded: Image,
}

impl GlobalMarkersRepr {
    /// `(X − Xmean) / Xstd`, `[T, 3K]` frame-major.
    pub fn normalised(&self, stats: &GlobalMarkerStats) -> Vec<f64> {
        let d = self.canonical.count * 3;
        self.canonical
            .data
            .chunks_exact(d)
            .flat_map(|row| {
                row.iter()
                    .zip(&stats.xmean)
                    .zip(&stats.xstd)
                    .map(|((x, m), s)| (x - m) / s)
            })
            .collect()
    }
    /// The velocity image `[1, 3K, T−1]` (the padded image without its padding).
    pub fn velocity(&self) -> Image {
        let (h, w) = (
            self.padded.rows - 2 * PAD_ROWS,
            self.padded.cols - 2 * PAD_TIME,
        );
        let mut data = Vec::with_capacity(h * w);
        for r in 0..h {
            let start = (r + PAD_ROWS) * self.padded.cols + PAD_TIME;
            data.extend_from_slice(&self.padded.data[start..start + w]);
        }
        Image {
            channels: 1,
            rows: h,
            cols: w,
            data,
        }
    }
}

/// Builds `global_markers` (docs/method.md §3.3) from markers `[T, 81, 3]` and the frame-0 hip joints: the velocity
/// `X̃[:, t+1] − X̃[:, t]` of the normalised positions `X̃ = (X − Xmean)/Xstd`, reflect-padded.
pub fn global_markers(
    markers: &Points,
    left_hip0: DVec3,
    right_hip0: DVec3,
    stats: &GlobalMarkerStats,
) -> Result<GlobalMarkersRepr> {
    let (t, k) = (markers.frames, markers.count);
    let d = 3 * k;
    if stats.dims() != d {
        return Err(invalid(
            "global_markers",
            format!("stats have {} dims, markers give {d}", stats.dims()),
        ));
    }
    if t < PAD_TIME + 2 || d < 2 {
        return Err(invalid(
            "global_markers",
            format!(
                "{t} frames: at least {} needed for the padding",
                PAD_TIME + 2
            ),
        ));
    }
    let frame = CanonicalFrame::from_hips(left_hip0, right_hip0, markers.get(0, 0))?;
    let rt = frame.rotation.transpose();
    let mut cdata = Vec::with_capacity(markers.data.len());
    for c in markers.data.chunks_exact(3) {
        let q = rt * (DVec3::new(c[0], c[1], c[2]) - frame.origin);
        cdata.extend_from_slice(&[q.x, q.y, q.z]);
    }
    let canonical = Points {
        frames: t,
        count: k,
        data: cdata,
    };
    let (h2, w2) = (d + 2 * PAD_ROWS, t - 1 + 2 * PAD_TIME);
    let mut data = Vec::with_capacity(h2 * w2);
    let c = &canonical.data;
    let w = t - 1;
    // velocity rows r0..r1, read frame by frame (contiguous) and written row by row
    const BLOCK: usize = 8;
    let mut rows = vec![0.0; BLOCK * w];
    let mut emit = |r0: usize, r1: usize, data: &mut Vec<f64>| {
        for f in 0..w {
            let (a, b) = (
                &c[f * d + r0..f * d + r1],
                &c[(f + 1) * d + r0..(f + 1) * d + r1],
            );
            for (i, r) in (r0..r1).enumerate() {
                let (m, s) = (stats.xmean[r], stats.xstd[r]);
                rows[i * w + f] = (b[i] - m) / s - (a[i] - m) / s;
            }
        }
        for i in 0..r1 - r0 {
            pad_row_into(&rows[i * w..(i + 1) * w], PAD_TIME, PAD_TIME, data);
        }
    };
    emit(1, 2, &mut data); // top padding row = row 1
    for r0 in (0..d).step_by(BLOCK) {
        emit(r0, (r0 + BLOCK).min(d), &mut data);
    }
    emit(d - 2, d - 1, &mut data); // bottom padding row = row d − 2
    let padded = Image {
        channels: 1,
        rows: h2,
        cols: w2,
        data,
    };
    Ok(GlobalMarkersRepr {
        frame,
        canonical,
        padded,
    })
}

// ------------------------------------------------------------------------------------------------
// local_markers_4chan

/// How the facing direction is treated (docs/method.md §3.4, §10).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Facing {
    /// Training loader and PROX: Gaussian smoothing over time (`sigma_frames` = 20 in LEMO), as
    /// `scipy.ndimage.gaussian_filter1d(mode='nearest', truncate=4.0)`, then re-normalised.
    Smoothed { sigma_frames: f64 },
    /// LEMO's AMASS optimisation loader: no smoothing.
    Unsmoothed,
}

impl Facing {
    /// LEMO's training setting (σ = 20 frames).
    pub const LEMO_TRAINING: Facing = Facing::Smoothed { sigma_frames: 20.0 };
}

/// `scipy.ndimage.gaussian_filter1d(x, sigma, mode='nearest', truncate=4.0)` on a 1-d signal.
pub fn gaussian_filter1d_nearest(x: &[f64], sigma: f64) -> Vec<f64> {
    let radius = (4.0 * sigma + 0.5) as isize;
    let w: Vec<f64> = (-radius..=radius)
        .map(|i| (-0.5 * (i * i) as f64 / (sigma * sigma)).exp())
        .collect();
    let sw: f64 = w.iter().sum();
    if x.is_empty() {
        return Vec::new();
    }
    // 'nearest': extend by `radius` copies of each edge value, then a plain correlation
    let r = radius as usize;
    let mut ext = Vec::with_capacity(x.len() + 2 * r);
    ext.extend(std::iter::repeat_n(x[0], r));
    ext.extend_from_slice(x);
    ext.extend(std::iter::repeat_n(x[x.len() - 1], r));
    let inv = 1.0 / sw;
    (0..x.len())
        .map(|i| {
            ext[i..i + w.len()]
                .iter()
                .zip(&w)
                .map(|(a, b)| a * b)
                .sum::<f64>()
                * inv
        })
        .collect()
}

/// Normalisation statistics of `local_markers_4chan`
/// (`preprocess_stats_infill_local_markers_4chan.npz`).
#[derive(Clone, Debug, PartialEq)]
pub struct LocalMarkerStats {
    /// `[208]`
    pub xmean_local: Vec<f64>,
    /// `[208]`
    pub xstd_local: Vec<f64>,
    pub xmean_global_xy: f64,
    pub xstd_global_xy: f64,
    pub xmean_global_r: f64,
    pub xstd_global_r: f64,
}

impl LocalMarkerStats {
    pub fn load(path: &Path) -> Result<LocalMarkerStats> {
        let npz = Npz::open(path)?;
        let (_, xmean_local) = npz.f64("Xmean_local", &[Dim::Is(LOCAL_ROWS)])?;
        let (_, xstd_local) = npz.f64("Xstd_local", &[Dim::Is(LOCAL_ROWS)])?;
        let s = LocalMarkerStats {
            xmean_local,
            xstd_local,
            xmean_global_xy: npz.scalar("Xmean_global_xy")?,
            xstd_global_xy: npz.scalar("Xstd_global_xy")?,
            xmean_global_r: npz.scalar("Xmean_global_r")?,
            xstd_global_r: npz.scalar("Xstd_global_r")?,
        };
        let bad = |key: &str, message: String| MotionError::BadValue {
            path: path.into(),
            key: key.into(),
            message,
        };
        if let Some(i) = s.xstd_local.iter().position(|&v| v <= 0.0) {
            return Err(bad("Xstd_local", format!("entry {i} is not positive")));
        }
        if s.xstd_global_xy <= 0.0 {
            return Err(bad("Xstd_global_xy", "not positive".into()));
        }
        if s.xstd_global_r <= 0.0 {
            return Err(bad("Xstd_global_r", "not positive".into()));
        }
        Ok(s)
    }
    pub fn save(&self, path: &Path) -> Result<()> {
        NpzWriter::new()
            .add(
                "Xmean_local",
                Array::f64(&[LOCAL_ROWS], self.xmean_local.clone()),
            )
            .add(
                "Xstd_local",
                Array::f64(&[LOCAL_ROWS], self.xstd_local.clone()),
            )
            .add("Xmean_global_xy", Array::scalar(self.xmean_global_xy))
            .add("Xstd_global_xy", Array::scalar(self.xstd_global_xy))
            .add("Xmean_global_r", Array::scalar(self.xmean_global_r))
            .add("Xstd_global_r", Array::scalar(self.xstd_global_r))
            .write(path)?;
        Ok(())
    }
    /// LEMO's recipe (docs/method.md §3.6) from encoded clips: channel 0 mean per row over clips and frames,
    /// one std over all channel-0 values (contact rows included), then contact rows mean 0 / std 1;
    /// the root velocities (channels 1 and 2) pooled; the yaw velocity (channel 3) alone (ddof 0).
    pub fn compute(clips: &[&LocalMarkersRepr]) -> Result<LocalMarkerStats> {
        let mut b = LocalMarkerStatsBuilder::default();
        for c in clips {
            b.add(c);
        }
        b.finish()
    }
}

/// [`LocalMarkerStats`] accumulated one clip at a time (for datasets streamed from disk).
#[derive(Clone, Debug, Default)]
pub struct LocalMarkerStatsBuilder {
    sum: Vec<f64>,
    cols: usize,
    local: Moments,
    xy: Moments,
    r: Moments,
}

impl LocalMarkerStatsBuilder {
    pub fn add(&mut self, c: &LocalMarkersRepr) {
        let w = c.cols();
        if self.sum.is_empty() {
            self.sum = vec![0.0; LOCAL_ROWS];
        }
        for (r, row) in c.local.chunks_exact(w).enumerate() {
            self.sum[r] += row.iter().sum::<f64>();
        }
        self.cols += w;
        self.local = self.local.merge(Moments::of(&c.local));
        self.xy = self
            .xy
            .merge(Moments::of(&c.root_vel_x))
            .merge(Moments::of(&c.root_vel_y));
        self.r = self.r.merge(Moments::of(&c.yaw_vel));
    }

    pub fn finish(&self) -> Result<LocalMarkerStats> {
        if self.cols == 0 {
            return Err(invalid("local stats", "no clips"));
        }
        let mut xmean_local: Vec<f64> = self.sum.iter().map(|s| s / self.cols as f64).collect();
        let mut xstd_local = vec![self.local.std(); LOCAL_ROWS];
        for r in CONTACT_ROW..LOCAL_ROWS {
            xmean_local[r] = 0.0;
            xstd_local[r] = 1.0;
        }
        Ok(LocalMarkerStats {
            xmean_local,
            xstd_local,
            xmean_global_xy: self.xy.mean,
            xstd_global_xy: self.xy.std(),
            xmean_global_r: self.r.mean,
            xstd_global_r: self.r.std(),
        })
    }
}

/// The infilling-prior representation of one clip.
#[derive(Clone, Debug)]
pub struct LocalMarkersRepr {
    /// Canonical frame (origin = pelvis@t0).
    pub frame: CanonicalFrame,
    /// Floor shift: the minimum canonical height over all points and frames (add it back to
    /// decoded heights to return to the canonical frame).
    pub z_transl: f64,
    /// Heading of frame 0, ψ₀ (radians).
    pub rot_0_pivot: f64,
    /// Headings ψ_t of all T frames.
    pub headings: Vec<f64>,
    /// Contact labels of frames 0..T−2: `[L-heel, R-heel, L-toe, R-toe]`.
    pub contacts: Vec<[bool; 4]>,
    /// Channel 0 un-normalised, `[208, T−1]` row-major: pelvis, 67 local markers, 4 contacts.
    pub local: Vec<f64>,
    /// Channels 1–3 un-normalised (each repeated over all 208 rows in the image), `[T−1]` each:
    /// local root velocity x and y (m/frame) and yaw velocity (rad/frame).
    pub root_vel_x: Vec<f64>,
    pub root_vel_y: Vec<f64>,
    pub yaw_vel: Vec<f64>,
}

impl LocalMarkersRepr {
    /// Number of columns (frames) of the image, T − 1.
    pub fn cols(&self) -> usize {
        self.yaw_vel.len()
    }

    fn channel_rows(&self, c: usize) -> &[f64] {
        match c {
            1 => &self.root_vel_x,
            2 => &self.root_vel_y,
            _ => &self.yaw_vel,
        }
    }

    /// The un-normalised image `[4, 208, T−1]`.
    pub fn raw_image(&self) -> Image {
        let w = self.cols();
        let mut data = Vec::with_capacity(4 * LOCAL_ROWS * w);
        data.extend_from_slice(&self.local);
        for c in 1..4 {
            for _ in 0..LOCAL_ROWS {
                data.extend_from_slice(self.channel_rows(c));
            }
        }
        Image {
            channels: 4,
            rows: LOCAL_ROWS,
            cols: w,
            data,
        }
    }

    /// The normalised image `[4, 208, T−1]` (docs/method.md §3.6).
    pub fn normalised(&self, stats: &LocalMarkerStats) -> Image {
        let w = self.cols();
        let mut data = Vec::with_capacity(4 * LOCAL_ROWS * w);
        for (r, row) in self.local.chunks_exact(w).enumerate() {
            let (m, inv) = (stats.xmean_local[r], 1.0 / stats.xstd_local[r]);
            data.extend(row.iter().map(|x| (x - m) * inv));
        }
        for c in 1..4 {
            let row = normalised_global(self.channel_rows(c), c, stats);
            for _ in 0..LOCAL_ROWS {
                data.extend_from_slice(&row);
            }
        }
        Image {
            channels: 4,
            rows: LOCAL_ROWS,
            cols: w,
            data,
        }
    }

    /// The normalised image padded with (8, 8, 1, 1) reflect → `[4, 210, T−1+16]`, built in one
    /// pass (equal to `normalised(stats).reflect_pad(8, 8, 1, 1)`).
    pub fn padded(&self, stats: &LocalMarkerStats) -> Result<Image> {
        let w = self.cols();
        if w <= PAD_TIME {
            return Err(invalid(
                "local_markers_4chan padding",
                format!("{w} columns: more than {PAD_TIME} needed"),
            ));
        }
        let (h2, w2) = (LOCAL_ROWS + 2 * PAD_ROWS, w + 2 * PAD_TIME);
        let refl = |h: usize| -> usize {
            if h == 0 {
                1
            } else if h == h2 - 1 {
                LOCAL_ROWS - 2
            } else {
                h - 1
            }
        };
        let mut data = Vec::with_capacity(4 * h2 * w2);
        let mut buf = Vec::with_capacity(w);
        for h in 0..h2 {
            let r = refl(h);
            let (m, inv) = (stats.xmean_local[r], 1.0 / stats.xstd_local[r]);
            buf.clear();
            buf.extend(self.local[r * w..(r + 1) * w].iter().map(|x| (x - m) * inv));
            pad_row_into(&buf, PAD_TIME, PAD_TIME, &mut data);
        }
        for c in 1..4 {
            let row = normalised_global(self.channel_rows(c), c, stats);
            let start = data.len();
            pad_row_into(&row, PAD_TIME, PAD_TIME, &mut data);
            for _ in 1..h2 {
                data.extend_from_within(start..start + w2);
            }
        }
        Ok(Image {
            channels: 4,
            rows: h2,
            cols: w2,
            data,
        })
    }
}

fn normalised_global(v: &[f64], c: usize, stats: &LocalMarkerStats) -> Vec<f64> {
    let (m, s) = if c == 3 {
        (stats.xmean_global_r, stats.xstd_global_r)
    } else {
        (stats.xmean_global_xy, stats.xstd_global_xy)
    };
    let inv = 1.0 / s;
    v.iter().map(|x| (x - m) * inv).collect()
}

fn rz(a: f64, x: f64, y: f64) -> (f64, f64) {
    let (s, c) = a.sin_cos();
    (c * x - s * y, s * x + c * y)
}

fn wrap(a: f64) -> f64 {
    a.sin().atan2(a.cos())
}

/// Builds `local_markers_4chan` (docs/method.md §3.4) from the pelvis joint `[T]` and the 67 SSM2 markers
/// `[T, 67, 3]` (Z-up world), and the frame-0 hip joints. Normalise and pad with
/// [`LocalMarkersRepr::normalised`] / [`LocalMarkersRepr::padded`].
pub fn local_markers_4chan(
    pelvis: &[DVec3],
    markers: &Points,
    left_hip0: DVec3,
    right_hip0: DVec3,
    facing: Facing,
) -> Result<LocalMarkersRepr> {
    check_local_markers_input(pelvis, markers, facing)?;
    let frame = CanonicalFrame::from_hips(left_hip0, right_hip0, pelvis[0])?;
    let mut p = canonical_points(&frame, pelvis, markers);
    // (a) contacts, before the floor shift
    let contacts = foot_contacts(&p);
    // (b) floor shift
    let z_transl = shift_to_floor(&mut p);
    let headings = facing_headings(&p, facing)?;
    let ch = local_channels(&p, &headings, &contacts);
    Ok(LocalMarkersRepr {
        frame,
        z_transl,
        rot_0_pivot: headings[0],
        headings,
        contacts,
        local: ch.local,
        root_vel_x: ch.root_vel_x,
        root_vel_y: ch.root_vel_y,
        yaw_vel: ch.yaw_vel,
    })
}

/// Checks the inputs of [`local_markers_4chan`]: 67 markers, one finite pelvis per frame, enough
/// frames for the padding and a positive smoothing sigma.
fn check_local_markers_input(pelvis: &[DVec3], markers: &Points, facing: Facing) -> Result<()> {
    let t_n = markers.frames;
    if markers.count != N_SSM2 {
        return Err(invalid(
            "local_markers_4chan",
            format!("{} markers, expected the 67 SSM2 markers", markers.count),
        ));
    }
    if pelvis.len() != t_n {
        return Err(invalid(
            "local_markers_4chan",
            format!("{} pelvis frames for {t_n} marker frames", pelvis.len()),
        ));
    }
    if t_n < PAD_TIME + 2 {
        return Err(invalid(
            "local_markers_4chan",
            format!(
                "{t_n} frames: at least {} needed for the padding",
                PAD_TIME + 2
            ),
        ));
    }
    if let Facing::Smoothed { sigma_frames } = facing
        && !(sigma_frames.is_finite() && sigma_frames > 0.0)
    {
        return Err(invalid(
            "local_markers_4chan",
            format!("smoothing sigma {sigma_frames} must be positive"),
        ));
    }
    if let Some(i) = pelvis.iter().position(|p| !p.is_finite()) {
        return Err(invalid(
            "local_markers_4chan",
            format!("pelvis of frame {i} is not finite"),
        ));
    }
    Ok(())
}

/// The pelvis and the 67 markers in the canonical frame, P `[T, 68, 3]` (point 0 = pelvis).
fn canonical_points(frame: &CanonicalFrame, pelvis: &[DVec3], markers: &Points) -> Points {
    let t_n = markers.frames;
    let np = N_SSM2 + 1;
    let mut p = Points {
        frames: t_n,
        count: np,
        data: vec![0.0; t_n * np * 3],
    };
    for (t, &pel) in pelvis.iter().enumerate() {
        p.set(t, 0, frame.to_canonical(pel));
        for k in 0..N_SSM2 {
            p.set(t, k + 1, frame.to_canonical(markers.get(t, k)));
        }
    }
    p
}

/// Foot contact labels of frames 0..T−1 (heels and toes slow and near the lowest marker).
fn foot_contacts(p: &Points) -> Vec<[bool; 4]> {
    let t_n = p.frames;
    let np = p.count;
    let z_thr = (0..t_n)
        .flat_map(|t| (1..np).map(move |k| (t, k)))
        .map(|(t, k)| p.get(t, k).z)
        .fold(f64::INFINITY, f64::min)
        + CONTACT_HEIGHT_M;
    let w_n = t_n - 1;
    let mut contacts = vec![[false; 4]; w_n];
    for (t, c) in contacts.iter_mut().enumerate() {
        for (j, &m) in CONTACT_MARKERS.iter().enumerate() {
            let a = p.get(t, m + 1);
            let b = p.get(t + 1, m + 1);
            let speed = (b - a).length() * REPR_FPS;
            c[j] = speed < CONTACT_SPEED_M_S && a.z < z_thr;
        }
    }
    contacts
}

/// Shifts all points down so that the lowest one is at height 0; returns the shift.
fn shift_to_floor(p: &mut Points) -> f64 {
    let n = p.frames * p.count;
    let z_transl = (0..n)
        .map(|i| p.data[3 * i + 2])
        .fold(f64::INFINITY, f64::min);
    for i in 0..n {
        p.data[3 * i + 2] -= z_transl;
    }
    z_transl
}

/// The heading ψ_t of each frame, from the shoulders and thighs (smoothed as `facing` says).
fn facing_headings(p: &Points, facing: Facing) -> Result<Vec<f64>> {
    let (mut fx, mut fy) = facing_directions(p)?;
    if let Facing::Smoothed { sigma_frames } = facing {
        fx = gaussian_filter1d_nearest(&fx, sigma_frames);
        fy = gaussian_filter1d_nearest(&fy, sigma_frames);
    }
    headings_of(&fx, &fy)
}

/// The unit facing direction (x, y) of each frame: perpendicular to the left→right shoulder and
/// thigh axes.
fn facing_directions(p: &Points) -> Result<(Vec<f64>, Vec<f64>)> {
    let t_n = p.frames;
    let mut fx = vec![0.0; t_n];
    let mut fy = vec![0.0; t_n];
    for t in 0..t_n {
        let a =
            (p.get(t, RSHO + 1) - p.get(t, LSHO + 1)) + (p.get(t, RTHI + 1) - p.get(t, LTHI + 1));
        let l = a.length();
        if l < 1e-12 {
            return Err(invalid(
                "local_markers_4chan",
                format!("frame {t}: shoulders and thighs give no facing direction"),
            ));
        }
        let a = a / l;
        fx[t] = -a.y;
        fy[t] = a.x;
    }
    Ok((fx, fy))
}

/// The heading angle of each facing direction (re-normalised).
fn headings_of(fx: &[f64], fy: &[f64]) -> Result<Vec<f64>> {
    let t_n = fx.len();
    let mut headings = vec![0.0; t_n];
    for t in 0..t_n {
        let l = (fx[t] * fx[t] + fy[t] * fy[t]).sqrt();
        if l < 1e-12 {
            return Err(invalid(
                "local_markers_4chan",
                format!("frame {t}: the facing direction is vertical"),
            ));
        }
        headings[t] = (-fx[t] / l).atan2(fy[t] / l);
    }
    Ok(headings)
}

/// The un-normalised channels of the image (see [`LocalMarkersRepr`]).
struct LocalChannels {
    local: Vec<f64>,
    root_vel_x: Vec<f64>,
    root_vel_y: Vec<f64>,
    yaw_vel: Vec<f64>,
}

/// Channel 0 (points relative to the pelvis, rotated by −ψ_t, and the contacts) and channels 1–3
/// (local root velocity and yaw velocity) of frames 0..T−1.
fn local_channels(p: &Points, headings: &[f64], contacts: &[[bool; 4]]) -> LocalChannels {
    let np = p.count;
    let w_n = p.frames - 1;
    let mut local = vec![0.0; LOCAL_ROWS * w_n];
    let (mut root_vel_x, mut root_vel_y, mut yaw_vel) = (
        Vec::with_capacity(w_n),
        Vec::with_capacity(w_n),
        Vec::with_capacity(w_n),
    );
    for t in 0..w_n {
        let r = p.get(t, 0);
        let r1 = p.get(t + 1, 0);
        let (sn, cs) = (-headings[t]).sin_cos();
        for k in 0..np {
            let q = p.get(t, k);
            let (dx, dy) = (q.x - r.x, q.y - r.y);
            local[3 * k * w_n + t] = cs * dx - sn * dy;
            local[(3 * k + 1) * w_n + t] = sn * dx + cs * dy;
            local[(3 * k + 2) * w_n + t] = q.z;
        }
        for j in 0..4 {
            local[(CONTACT_ROW + j) * w_n + t] = if contacts[t][j] { 1.0 } else { 0.0 };
        }
        let (vx, vy) = rz(-headings[t + 1], r1.x - r.x, r1.y - r.y);
        root_vel_x.push(vx);
        root_vel_y.push(vy);
        yaw_vel.push(wrap(headings[t + 1] - headings[t]));
    }
    LocalChannels {
        local,
        root_vel_x,
        root_vel_y,
        yaw_vel,
    }
}

/// Normalises (or, with `inverse`, de-normalises) a `[4, 208, W]` image with `stats`.
pub fn normalise_local(img: &Image, stats: &LocalMarkerStats, inverse: bool) -> Image {
    let mut out = img.clone();
    let w = img.cols;
    for c in 0..img.channels.min(4) {
        for r in 0..img.rows {
            let (m, s) = match c {
                0 => (stats.xmean_local[r], stats.xstd_local[r]),
                1 | 2 => (stats.xmean_global_xy, stats.xstd_global_xy),
                _ => (stats.xmean_global_r, stats.xstd_global_r),
            };
            let row = &mut out.data[(c * img.rows + r) * w..(c * img.rows + r + 1) * w];
            if inverse {
                row.iter_mut().for_each(|v| *v = *v * s + m);
            } else {
                let inv = 1.0 / s;
                row.iter_mut().for_each(|v| *v = (*v - m) * inv);
            }
        }
    }
    out
}

/// How decoded contact rows are read.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ContactRows {
    /// 0/1 labels (an encoded image): contact iff value > 0.5.
    Labels,
    /// Network logits: contact iff sigmoid(value) > 0.5, i.e. value > 0.
    Logits,
}

/// A decoded clip.
#[derive(Clone, Debug)]
pub struct DecodedLocal {
    /// Pelvis + 67 markers `[W, 68, 3]` in the floor-shifted canonical frame.
    pub points: Points,
    pub contacts: Vec<[bool; 4]>,
}

impl DecodedLocal {
    /// Back to the world: undo the floor shift and the canonical frame.
    pub fn to_world(&self, frame: &CanonicalFrame, z_transl: f64) -> Points {
        self.points
            .map(|q| frame.to_world(DVec3::new(q.x, q.y, q.z + z_transl)))
    }
}

/// Decodes a **normalised** `[4, 208, W]` image (docs/method.md §3.4, decoding): de-normalises it, integrates the
/// root velocity and yaw from `rot_0_pivot`, and reads the contact rows. The global channels are
/// read from row 0 (all rows hold the same value).
pub fn decode_local_markers(
    normalised: &Image,
    rot_0_pivot: f64,
    stats: &LocalMarkerStats,
    contact_rows: ContactRows,
) -> Result<DecodedLocal> {
    if normalised.channels != 4 || normalised.rows != LOCAL_ROWS || normalised.cols == 0 {
        return Err(invalid(
            "decode_local_markers",
            format!(
                "image of shape {:?}, expected [4, 208, W]",
                normalised.shape()
            ),
        ));
    }
    if !rot_0_pivot.is_finite() {
        return Err(invalid("decode_local_markers", "rot_0_pivot is not finite"));
    }
    if let Some(i) = normalised.data.iter().position(|x| !x.is_finite()) {
        return Err(invalid(
            "decode_local_markers",
            format!("non-finite value at flat index {i}"),
        ));
    }
    let img = normalise_local(normalised, stats, true);
    let w_n = img.cols;
    let np = N_SSM2 + 1;
    let mut points = Points {
        frames: w_n,
        count: np,
        data: vec![0.0; w_n * np * 3],
    };
    let mut contacts = vec![[false; 4]; w_n];
    let mut psi = rot_0_pivot;
    let (mut tx, mut ty) = (0.0, 0.0);
    for (t, contact) in contacts.iter_mut().enumerate() {
        let (sn, cs) = psi.sin_cos();
        for k in 0..np {
            let (lx, ly) = (img.at(0, 3 * k, t), img.at(0, 3 * k + 1, t));
            let (gx, gy) = (cs * lx - sn * ly, sn * lx + cs * ly);
            points.set(t, k, DVec3::new(gx + tx, gy + ty, img.at(0, 3 * k + 2, t)));
        }
        for (j, c) in contact.iter_mut().enumerate() {
            let v = img.at(0, CONTACT_ROW + j, t);
            *c = match contact_rows {
                ContactRows::Labels => v > 0.5,
                ContactRows::Logits => v > 0.0,
            };
        }
        psi += img.at(3, 0, t);
        let (dx, dy) = rz(psi, img.at(1, 0, t), img.at(2, 0, t));
        tx += dx;
        ty += dy;
    }
    Ok(DecodedLocal { points, contacts })
}

// ------------------------------------------------------------------------------------------------
// occlusion masks

/// Masks channel 0 of a normalised image `[4, 208, W]` in place (docs/method.md §3.4, masking): an occluded
/// marker's 3 rows become 0; a foot's contact rows (left: 204, 206; right: 205, 207) become 0
/// where its heel or toe marker is occluded. The pelvis rows and the global channels are never
/// masked. Frames 0..W of the mask are used.
pub fn mask_local_image(mask: &MarkerMask, img: &mut Image) -> Result<()> {
    if img.rows != LOCAL_ROWS || img.channels < 1 {
        return Err(invalid(
            "mask",
            format!("image of shape {:?}, expected [4, 208, W]", img.shape()),
        ));
    }
    if mask.markers != N_SSM2 {
        return Err(invalid(
            "mask",
            format!("{} markers, expected {N_SSM2}", mask.markers),
        ));
    }
    if mask.frames < img.cols {
        return Err(invalid(
            "mask",
            format!("mask has {} frames, the image {}", mask.frames, img.cols),
        ));
    }
    for t in 0..img.cols {
        for k in 0..N_SSM2 {
            if !mask.is_visible(t, k) {
                for c in 0..3 {
                    *img.at_mut(0, 3 + 3 * k + c, t) = 0.0;
                }
            }
        }
        let left = mask.is_visible(t, LHEE) && mask.is_visible(t, LTOE);
        let right = mask.is_visible(t, RHEE) && mask.is_visible(t, RTOE);
        for (j, vis) in [left, right, left, right].into_iter().enumerate() {
            if !vis {
                *img.at_mut(0, CONTACT_ROW + j, t) = 0.0;
            }
        }
    }
    Ok(())
}
