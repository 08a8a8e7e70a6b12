//! The PROX scene signed-distance grid and trilinear sampling.
//!
//! File format (PROX / LEMO, `scenes_sdf/`): `<scene>.json` = `{"min": [x,y,z], "max": [x,y,z],
//! "dim": n}` (this crate also accepts `"dim": `[nx, ny, nz]``) and `<scene>_sdf.npy` = float32 values,
//! flat `[nx·ny·nz]` or `[nx, ny, nz]`, indexed `[ix][iy][iz]` (x slowest), metres, **negative
//! inside** geometry.
//!
//! Sampling convention: this crate uses torch `grid_sample(align_corners=True,
//! padding_mode="border")` with `g = 2·(p − min)/(max − min) − 1`. Voxel `i` along an axis then
//! sits at `min + i·(max − min)/(n − 1)`: the first voxel is *at* `min`, the last *at* `max`.
//! LEMO (torch 1.4) samples with `align_corners=False`, which puts voxel `i` at
//! `min + (i + ½)·(max − min)/n`, i.e. about half a voxel (≈ 0.5·extent/256, 1–2 cm for rooms) away.
//! PROX (torch 1.0.1) had the `align_corners=True` behaviour. Grids written by this crate
//! ([`crate::mesh_sdf`], [`crate::scenes`]) put their samples where this convention expects them,
//! so they are exact at the voxels; real PROX grids are read as PROX sampled them.
//! Outside the box, coordinates are clamped to the border voxels.

use std::path::{Path, PathBuf};

use lemo_io::{Array, Data};
use tch::{Device, Kind, Tensor};

use crate::{Result, SceneError};

/// The most samples a grid may have (512³: 512 MiB of float32; PROX's grids are 256³). Every
/// grid size, from a file or an option, is checked against it before anything is allocated.
pub const MAX_SDF_SAMPLES: usize = 512 * 512 * 512;

/// Checks grid dimensions (each at least 2, the product at most [`MAX_SDF_SAMPLES`]) before a
/// grid of them is allocated; returns the sample count. `what` names their source.
pub fn check_dims(what: &str, dims: [usize; 3]) -> Result<usize> {
    if let Some(a) = (0..3).find(|&a| dims[a] < 2) {
        return Err(crate::invalid(
            what,
            format!("axis {a}: need at least 2 samples, got {}", dims[a]),
        ));
    }
    dims.iter()
        .try_fold(1usize, |n, &d| n.checked_mul(d))
        .filter(|&n| n <= MAX_SDF_SAMPLES)
        .ok_or_else(|| {
            crate::invalid(
                what,
                format!(
                    "dims {dims:?}: more than {MAX_SDF_SAMPLES} samples (512³); use fewer samples per axis"
                ),
            )
        })
}

/// A scene SDF on a regular grid (see the module documentation for the convention).
#[derive(Clone, Debug, PartialEq)]
pub struct SdfGrid {
    pub min: [f64; 3],
    pub max: [f64; 3],
    pub dims: [usize; 3],
    /// `dims[0]·dims[1]·dims[2]` values, x slowest, metres, negative inside.
    pub values: Vec<f32>,
}

impl SdfGrid {
    /// Checks the box and the value count.
    pub fn new(
        min: [f64; 3],
        max: [f64; 3],
        dims: [usize; 3],
        values: Vec<f32>,
    ) -> Result<SdfGrid> {
        let what = "SDF grid";
        for a in 0..3 {
            if !(min[a].is_finite() && max[a].is_finite() && max[a] > min[a]) {
                return Err(crate::invalid(
                    what,
                    format!(
                        "axis {a}: need finite min < max, got min {} max {}",
                        min[a], max[a]
                    ),
                ));
            }
            if !(max[a] - min[a]).is_finite() {
                return Err(crate::invalid(
                    what,
                    format!(
                        "axis {a}: the extent from {} to {} overflows",
                        min[a], max[a]
                    ),
                ));
            }
        }
        let n = check_dims(what, dims)?;
        if values.len() != n {
            return Err(crate::invalid(
                what,
                format!("dims {dims:?} need {n} values, got {}", values.len()),
            ));
        }
        if let Some(i) = values.iter().position(|v| !v.is_finite()) {
            return Err(crate::invalid(
                what,
                format!("non-finite value {} at flat index {i}", values[i]),
            ));
        }
        Ok(SdfGrid {
            min,
            max,
            dims,
            values,
        })
    }

    /// Paths of the PROX files of `scene` in `dir`: (`<scene>.json`, `<scene>_sdf.npy`).
    pub fn prox_paths(dir: &Path, scene: &str) -> (PathBuf, PathBuf) {
        (
            dir.join(format!("{scene}.json")),
            dir.join(format!("{scene}_sdf.npy")),
        )
    }

    /// Reads `dir/<scene>.json` and `dir/<scene>_sdf.npy`.
    pub fn load_prox(dir: &Path, scene: &str) -> Result<SdfGrid> {
        let (json, npy) = Self::prox_paths(dir, scene);
        Self::load(&json, &npy)
    }

    /// Reads a grid from its JSON description and its `.npy` values; errors name both files when
    /// they disagree.
    pub fn load(json_path: &Path, npy_path: &Path) -> Result<SdfGrid> {
        let json = crate::read_json(json_path)?;
        let field = |f: &str, m: String| SceneError::Field {
            path: json_path.to_path_buf(),
            field: f.into(),
            message: m,
        };
        let vec3 = |key: &str| -> Result<[f64; 3]> {
            let v = json
                .get(key)
                .ok_or_else(|| field(key, "missing (expected [x, y, z])".into()))?;
            let arr = v
                .as_array()
                .filter(|a| a.len() == 3)
                .ok_or_else(|| field(key, format!("expected [x, y, z], got {v}")))?;
            let mut out = [0.0; 3];
            for (o, x) in out.iter_mut().zip(arr) {
                *o = x
                    .as_f64()
                    .filter(|x| x.is_finite())
                    .ok_or_else(|| field(key, format!("not a finite number: {x}")))?;
            }
            Ok(out)
        };
        let min = vec3("min")?;
        let max = vec3("max")?;
        let dim_v = json.get("dim").ok_or_else(|| {
            field(
                "dim",
                "missing (expected an integer or [nx, ny, nz])".into(),
            )
        })?;
        let as_dim = |x: &serde_json::Value| x.as_u64().filter(|&d| d >= 2).map(|d| d as usize);
        let dims = if let Some(d) = as_dim(dim_v) {
            [d; 3]
        } else if let Some(a) = dim_v.as_array().filter(|a| a.len() == 3) {
            let mut d = [0usize; 3];
            for (o, x) in d.iter_mut().zip(a) {
                *o = as_dim(x)
                    .ok_or_else(|| field("dim", format!("expected integers >= 2, got {dim_v}")))?;
            }
            d
        } else {
            return Err(field(
                "dim",
                format!("expected an integer >= 2 or [nx, ny, nz], got {dim_v}"),
            ));
        };
        for a in 0..3 {
            if max[a] <= min[a] || !(max[a] - min[a]).is_finite() {
                return Err(field(
                    "max",
                    format!(
                        "axis {a}: max {} is not a finite distance above min {}",
                        max[a], min[a]
                    ),
                ));
            }
        }
        let count = check_dims(&format!("{}: field `dim`", json_path.display()), dims)?;
        let arr = lemo_io::read_npy(npy_path)?;
        let shape_ok = arr.len() == count && (arr.shape.len() == 1 || arr.shape == dims.to_vec());
        if !shape_ok {
            return Err(SceneError::DimMismatch {
                json: json_path.to_path_buf(),
                npy: npy_path.to_path_buf(),
                json_dims: dims,
                json_count: count,
                npy_shape: arr.shape.clone(),
            });
        }
        let values: Vec<f32> = match arr.data {
            Data::F32(v) => v,
            Data::F64(v) => v.into_iter().map(|x| x as f32).collect(),
            other => {
                return Err(SceneError::Npy(lemo_io::IoError::DType {
                    path: npy_path.to_path_buf(),
                    key: "array".into(),
                    expected: "float32 or float64".into(),
                    found: format!("{:?}", std::mem::discriminant(&other)),
                }));
            }
        };
        if let Some(index) = values.iter().position(|v| !v.is_finite()) {
            return Err(SceneError::Npy(lemo_io::IoError::NonFinite {
                path: npy_path.to_path_buf(),
                key: "array".into(),
                index,
                value: f64::from(values[index]),
            }));
        }
        Ok(SdfGrid {
            min,
            max,
            dims,
            values,
        })
    }

    /// Writes `dir/<scene>.json` and `dir/<scene>_sdf.npy` (float32, shape `[nx, ny, nz]`).
    pub fn save_prox(&self, dir: &Path, scene: &str) -> Result<()> {
        let (json, npy) = Self::prox_paths(dir, scene);
        let dim = if self.dims[0] == self.dims[1] && self.dims[1] == self.dims[2] {
            serde_json::json!(self.dims[0])
        } else {
            serde_json::json!(self.dims)
        };
        crate::write_json(
            &json,
            &serde_json::json!({ "min": self.min, "max": self.max, "dim": dim }),
        )?;
        lemo_io::write_npy(&npy, &Array::f32(&self.dims, self.values.clone()))?;
        Ok(())
    }

    /// Distance between neighbouring samples along each axis.
    pub fn spacing(&self) -> [f64; 3] {
        std::array::from_fn(|a| (self.max[a] - self.min[a]) / (self.dims[a] - 1) as f64)
    }

    /// World position of sample `(i, j, k)`.
    pub fn voxel_position(&self, i: usize, j: usize, k: usize) -> [f64; 3] {
        let s = self.spacing();
        [
            self.min[0] + i as f64 * s[0],
            self.min[1] + j as f64 * s[1],
            self.min[2] + k as f64 * s[2],
        ]
    }

    #[inline]
    pub fn index(&self, i: usize, j: usize, k: usize) -> usize {
        (i * self.dims[1] + j) * self.dims[2] + k
    }

    /// Cell corner, fractional offsets, and per axis whether the point is strictly inside the box
    /// (where grid_sample's border clipping leaves a gradient).
    #[inline]
    fn cell_full(&self, p: [f64; 3]) -> ([usize; 3], [f64; 3], [bool; 3]) {
        let mut i0 = [0usize; 3];
        let mut t = [0.0; 3];
        let mut interior = [false; 3];
        for a in 0..3 {
            let n = self.dims[a];
            let top = (n - 1) as f64;
            let raw = (p[a] - self.min[a]) * (top / (self.max[a] - self.min[a]));
            interior[a] = raw > 0.0 && raw < top;
            let f = if raw.is_nan() {
                0.0
            } else {
                raw.clamp(0.0, top)
            };
            let i = (f as usize).min(n - 2);
            i0[a] = i;
            t[a] = f - i as f64;
        }
        (i0, t, interior)
    }

    #[inline]
    fn cell(&self, p: [f64; 3]) -> ([usize; 3], [f64; 3]) {
        let (i, t, _) = self.cell_full(p);
        (i, t)
    }

    /// Trilinear value at `p` (border clamping outside the box).
    pub fn sample(&self, p: [f64; 3]) -> f64 {
        let ([i, j, k], [tx, ty, tz]) = self.cell(p);
        let v = |di: usize, dj: usize, dk: usize| {
            f64::from(self.values[self.index(i + di, j + dj, k + dk)])
        };
        let c00 = v(0, 0, 0) * (1.0 - tz) + v(0, 0, 1) * tz;
        let c01 = v(0, 1, 0) * (1.0 - tz) + v(0, 1, 1) * tz;
        let c10 = v(1, 0, 0) * (1.0 - tz) + v(1, 0, 1) * tz;
        let c11 = v(1, 1, 0) * (1.0 - tz) + v(1, 1, 1) * tz;
        let c0 = c00 * (1.0 - ty) + c01 * ty;
        let c1 = c10 * (1.0 - ty) + c11 * ty;
        c0 * (1.0 - tx) + c1 * tx
    }

    /// Value and gradient together (one cell lookup).
    #[inline]
    pub fn sample_with_gradient(&self, p: [f64; 3]) -> (f64, [f64; 3]) {
        GridView::new(self).sample_with_gradient(p)
    }

    /// Gradient of the trilinear interpolant at `p` (world units; zero along clamped axes).
    pub fn gradient(&self, p: [f64; 3]) -> [f64; 3] {
        let ([i, j, k], t) = self.cell(p);
        let s = self.spacing();
        let v = |di: usize, dj: usize, dk: usize| {
            f64::from(self.values[self.index(i + di, j + dj, k + dk)])
        };
        let w = |a: usize, d: usize| if d == 0 { 1.0 - t[a] } else { t[a] };
        let mut g = [0.0; 3];
        for di in 0..2 {
            for dj in 0..2 {
                for dk in 0..2 {
                    let val = v(di, dj, dk);
                    let sgn = |d: usize| if d == 0 { -1.0 } else { 1.0 };
                    g[0] += val * sgn(di) * w(1, dj) * w(2, dk);
                    g[1] += val * w(0, di) * sgn(dj) * w(2, dk);
                    g[2] += val * w(0, di) * w(1, dj) * sgn(dk);
                }
            }
        }
        for a in 0..3 {
            // As grid_sample's border clipping: no gradient at or beyond the border.
            let f = (p[a] - self.min[a]) / (self.max[a] - self.min[a]);
            g[a] = if f > 0.0 && f < 1.0 { g[a] / s[a] } else { 0.0 };
        }
        g
    }

    /// Values and gradients at many points (`points` = x,y,z triples), on `threads` threads;
    /// `grads` may be empty (values only).
    pub fn sample_many<T: Sample>(
        &self,
        points: &[T],
        threads: usize,
        values: &mut [T],
        grads: &mut [T],
    ) {
        let n = points.len() / 3;
        let per = n.div_ceil(threads.max(1)).max(4096);
        let with_grad = !grads.is_empty();
        let view = GridView::new(self);
        let view = &view;
        std::thread::scope(|sc| {
            let mut gchunks = grads.chunks_mut(per * 3);
            for (p, v) in points.chunks(per * 3).zip(values.chunks_mut(per)) {
                let g = if with_grad { gchunks.next() } else { None };
                sc.spawn(move || match g {
                    Some(g) => {
                        for ((q, vv), gg) in p
                            .chunks_exact(3)
                            .zip(v.iter_mut())
                            .zip(g.chunks_exact_mut(3))
                        {
                            let (val, grad) = view.sample_with_gradient([
                                q[0].to_f64(),
                                q[1].to_f64(),
                                q[2].to_f64(),
                            ]);
                            *vv = T::from_f64(val);
                            for a in 0..3 {
                                gg[a] = T::from_f64(grad[a]);
                            }
                        }
                    }
                    None => {
                        for (q, vv) in p.chunks_exact(3).zip(v.iter_mut()) {
                            *vv = T::from_f64(
                                view.sample_with_gradient([
                                    q[0].to_f64(),
                                    q[1].to_f64(),
                                    q[2].to_f64(),
                                ])
                                .0,
                            );
                        }
                    }
                });
            }
        });
    }

    /// The grid as a tch sampler on `device` with `kind` (Float or Double).
    pub fn to_tensor(&self, device: Device, kind: Kind) -> SdfTensor {
        let d = self.dims.map(|d| d as i64);
        let grid = Tensor::from_slice(&self.values)
            .reshape([1, 1, d[0], d[1], d[2]])
            .to_kind(kind)
            .to_device(device);
        let min = Tensor::from_slice(&self.min)
            .to_kind(kind)
            .to_device(device);
        let scale: Vec<f64> = (0..3).map(|a| 2.0 / (self.max[a] - self.min[a])).collect();
        let scale = Tensor::from_slice(&scale).to_kind(kind).to_device(device);
        SdfTensor {
            grid,
            min,
            scale,
            cpu: std::sync::Arc::new(self.clone()),
            threads: 2,
        }
    }
}

/// A differentiable SDF sampler (tch), see [`SdfGrid::to_tensor`].
///
/// On the CPU the values and their gradients are computed together in Rust (multithreaded) and
/// returned as `s + ((p − p̄)·∇s).sum(-1)` with `p̄ = p` detached: the value is exactly `s`, the
/// gradient w.r.t. the points exactly ∇s (second derivatives are not available). On other devices
/// it calls libtorch's `grid_sampler_3d`. Both follow `grid_sample(align_corners=True,
/// padding_mode="border")`.
#[derive(Debug)]
pub struct SdfTensor {
    /// `[1, 1, nx, ny, nz]`
    pub grid: Tensor,
    min: Tensor,
    scale: Tensor,
    cpu: std::sync::Arc<SdfGrid>,
    /// Worker threads of the CPU sampler.
    pub threads: usize,
}

impl SdfTensor {
    /// SDF values at `points` [..., 3] (world), shape [...]; differentiable w.r.t. `points`.
    pub fn sample(&self, points: &Tensor) -> Result<Tensor> {
        if points.device() == Device::Cpu {
            self.sample_cpu(points)
        } else {
            self.sample_grid_sample(points)
        }
    }

    /// The CPU path (see the type documentation).
    pub fn sample_cpu(&self, points: &Tensor) -> Result<Tensor> {
        match points.kind() {
            Kind::Float => self.sample_cpu_as::<f32>(points),
            _ => self.sample_cpu_as::<f64>(points),
        }
    }

    fn sample_cpu_as<T: Sample + tch::kind::Element>(&self, points: &Tensor) -> Result<Tensor> {
        let size = Self::check(points)?;
        let kind = points.kind();
        let flat: Vec<T> =
            Vec::try_from(&points.detach().to_kind(<T as Sample>::KIND).reshape([-1]))?;
        let n = flat.len() / 3;
        let need_grad = points.requires_grad();
        let mut v = vec![T::from_f64(0.0); n];
        let mut g = if need_grad {
            vec![T::from_f64(0.0); 3 * n]
        } else {
            Vec::new()
        };
        self.cpu.sample_many(&flat, self.threads, &mut v, &mut g);
        drop(flat);
        let out_shape = &size[..size.len() - 1];
        let values = Tensor::from_slice(&v).to_kind(kind).reshape(out_shape);
        if !need_grad {
            return Ok(values);
        }
        let grads = Tensor::from_slice(&g).to_kind(kind).reshape(&size[..]);
        let delta = points - points.detach();
        Ok(values + (delta * grads).sum_dim_intlist([-1i64].as_slice(), false, kind))
    }

    /// `Σ_{s<0} |s|` over all `points` [..., 3], differentiable w.r.t. the points: the penetration
    /// sum of [`crate::losses::penetration`]. On the CPU it is fused: values, the gradients `G` of the
    /// penetrating points and the sum are computed in one Rust pass; the result is `sum + (d − d̄)`
    /// with `d = Σ_penetrating p·G` (`d − d̄` is exactly 0 and has gradient `G`).
    pub fn penetration_sum(&self, points: &Tensor) -> Result<Tensor> {
        Self::check(points)?;
        if points.device() != Device::Cpu {
            let s = self.sample_grid_sample(points)?;
            return Ok(-s.clamp_max(0.0).sum(s.kind()));
        }
        match points.kind() {
            Kind::Float => self.penetration_as::<f32>(points),
            _ => self.penetration_as::<f64>(points),
        }
    }

    fn penetration_as<T: Sample + tch::kind::Element>(&self, points: &Tensor) -> Result<Tensor> {
        let kind = points.kind();
        let flat: Vec<T> =
            Vec::try_from(&points.detach().to_kind(<T as Sample>::KIND).reshape([-1]))?;
        let need_grad = points.requires_grad();
        let n = flat.len() / 3;
        let per = n.div_ceil(self.threads.max(1)).max(4096);
        let view = GridView::new(&self.cpu);
        let view = &view;
        // Per chunk: the penetration sum, and the penetrating points with their gradients.
        type Part<T> = (f64, Vec<i64>, Vec<T>);
        let parts: Vec<Option<Part<T>>> = std::thread::scope(|sc| {
            let handles: Vec<_> = flat
                .chunks(per * 3)
                .enumerate()
                .map(|(c, p)| {
                    sc.spawn(move || {
                        let mut sum = 0.0;
                        let mut idx = Vec::new();
                        let mut gs = Vec::new();
                        for (k, q) in p.chunks_exact(3).enumerate() {
                            let (v, grad) = view.sample_with_gradient([
                                q[0].to_f64(),
                                q[1].to_f64(),
                                q[2].to_f64(),
                            ]);
                            if v < 0.0 {
                                sum -= v;
                                if need_grad {
                                    idx.push((c * per + k) as i64);
                                    gs.extend(grad.iter().map(|g| T::from_f64(-g)));
                                }
                            }
                        }
                        (sum, idx, gs)
                    })
                })
                .collect();
            handles.into_iter().map(|h| h.join().ok()).collect()
        });
        let mut total = 0.0;
        let mut idx = Vec::new();
        let mut gs = Vec::new();
        for part in parts {
            let (s, i, g) =
                part.ok_or_else(|| crate::invalid("SDF penetration", "a sampling thread failed"))?;
            total += s;
            idx.extend(i);
            gs.extend(g);
        }
        drop(flat);
        let value = Tensor::from_slice(&[total])
            .to_kind(kind)
            .reshape([0i64; 0]);
        if !need_grad || idx.is_empty() {
            return Ok(value);
        }
        // d = Σ_penetrating p·G: its gradient w.r.t. the points is G on the penetrating points.
        let m = idx.len() as i64;
        let sel = points
            .reshape([n as i64, 3])
            .index_select(0, &Tensor::from_slice(&idx));
        let gt = Tensor::from_slice(&gs).to_kind(kind).reshape([m, 3]);
        let d = (sel * gt).sum(kind);
        Ok(value + (&d - d.detach()))
    }

    /// libtorch's `grid_sampler_3d` (any device).
    pub fn sample_grid_sample(&self, points: &Tensor) -> Result<Tensor> {
        let size = Self::check(points)?;
        let n = points.numel() as i64 / 3;
        let g = (points.reshape([n, 3]).to_kind(self.grid.kind()) - &self.min) * &self.scale - 1.0;
        // grid_sample's first grid coordinate indexes the last array axis: (z, y, x).
        let g = g.flip([1]).reshape([1, 1, 1, n, 3]);
        let out = self.grid.f_grid_sampler_3d(&g, 0, 1, true)?;
        Ok(out.reshape(&size[..size.len() - 1]))
    }

    fn check(points: &Tensor) -> Result<Vec<i64>> {
        let size = points.size();
        if size.last() != Some(&3) {
            return Err(SceneError::Shape {
                what: "SDF sample points".into(),
                expected: "[..., 3]".into(),
                found: size,
            });
        }
        Ok(size)
    }
}

/// Scalar types the CPU sampler works in (f32, f64); arithmetic is done in f64.
pub trait Sample: Copy + Send + Sync {
    const KIND: Kind;
    fn to_f64(self) -> f64;
    fn from_f64(x: f64) -> Self;
}

impl Sample for f32 {
    const KIND: Kind = Kind::Float;
    fn to_f64(self) -> f64 {
        f64::from(self)
    }
    fn from_f64(x: f64) -> Self {
        x as f32
    }
}

impl Sample for f64 {
    const KIND: Kind = Kind::Double;
    fn to_f64(self) -> f64 {
        self
    }
    fn from_f64(x: f64) -> Self {
        x
    }
}

/// Precomputed strides and scales for fast repeated sampling.
#[derive(Debug)]
struct GridView<'a> {
    values: &'a [f32],
    min: [f64; 3],
    /// (n − 1) / (max − min) per axis.
    scale: [f64; 3],
    top: [f64; 3],
    last_cell: [usize; 3],
    sx: usize,
    sy: usize,
}

impl<'a> GridView<'a> {
    fn new(g: &'a SdfGrid) -> GridView<'a> {
        let top = g.dims.map(|n| (n - 1) as f64);
        GridView {
            values: &g.values,
            min: g.min,
            scale: std::array::from_fn(|a| top[a] / (g.max[a] - g.min[a])),
            top,
            last_cell: g.dims.map(|n| n - 2),
            sx: g.dims[1] * g.dims[2],
            sy: g.dims[2],
        }
    }

    #[inline]
    fn sample_with_gradient(&self, p: [f64; 3]) -> (f64, [f64; 3]) {
        let mut c = [0usize; 3];
        let mut t = [0.0; 3];
        let mut interior = [false; 3];
        for a in 0..3 {
            let raw = (p[a] - self.min[a]) * self.scale[a];
            interior[a] = raw > 0.0 && raw < self.top[a];
            let f = if raw.is_nan() {
                0.0
            } else {
                raw.clamp(0.0, self.top[a])
            };
            let i = (f as usize).min(self.last_cell[a]);
            c[a] = i;
            t[a] = f - i as f64;
        }
        let [tx, ty, tz] = t;
        let b = c[0] * self.sx + c[1] * self.sy + c[2];
        let (sx, sy) = (self.sx, self.sy);
        let v = self.values;
        let (v000, v001) = (f64::from(v[b]), f64::from(v[b + 1]));
        let (v010, v011) = (f64::from(v[b + sy]), f64::from(v[b + sy + 1]));
        let (v100, v101) = (f64::from(v[b + sx]), f64::from(v[b + sx + 1]));
        let (v110, v111) = (f64::from(v[b + sx + sy]), f64::from(v[b + sx + sy + 1]));
        let c00 = v000 + (v001 - v000) * tz;
        let c01 = v010 + (v011 - v010) * tz;
        let c10 = v100 + (v101 - v100) * tz;
        let c11 = v110 + (v111 - v110) * tz;
        let c0 = c00 + (c01 - c00) * ty;
        let c1 = c10 + (c11 - c10) * ty;
        let value = c0 + (c1 - c0) * tx;
        let gx = c1 - c0;
        let gy = (c01 - c00) * (1.0 - tx) + (c11 - c10) * tx;
        let d0 = (v001 - v000) * (1.0 - ty) + (v011 - v010) * ty;
        let d1 = (v101 - v100) * (1.0 - ty) + (v111 - v110) * ty;
        let gz = d0 * (1.0 - tx) + d1 * tx;
        let g = [gx, gy, gz];
        (
            value,
            std::array::from_fn(|a| {
                if interior[a] {
                    g[a] * self.scale[a]
                } else {
                    0.0
                }
            }),
        )
    }
}
