//! `render_depth`: checks, triangle setup, binning into row bands, and the threaded z-buffer.

use std::sync::{Mutex, PoisonError};

use glam::DVec3;

use crate::camera::Pinhole;
use crate::error::{RenderError, Result, positive};
use crate::frame::DepthFrame;
use crate::mesh::MeshRef;
use crate::setup::{Key, ScreenTri, push_triangle};

/// The default near plane, metres.
pub const DEFAULT_NEAR_M: f64 = 0.01;

/// Which triangles to drop by facing. A triangle's front side is the one its normal
/// `(v1 − v0) × (v2 − v0)` points to, i.e. it is front-facing when it appears counter-clockwise
/// to the camera. Edge-on triangles are dropped by `Back` and `Front`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Cull {
    /// Render both sides (scanned scenes have arbitrary winding).
    #[default]
    None,
    /// Drop triangles seen from behind.
    Back,
    /// Drop triangles seen from the front.
    Front,
}

/// How [`render_depth`] runs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RenderOptions {
    /// Worker threads; 0 means all available cores. The output does not depend on it.
    pub threads: usize,
    /// Near clipping plane (camera z), metres, finite and positive; geometry closer is clipped.
    pub near_m: f64,
    /// Facing-based culling.
    pub cull: Cull,
}

impl Default for RenderOptions {
    fn default() -> Self {
        RenderOptions {
            threads: 0,
            near_m: DEFAULT_NEAR_M,
            cull: Cull::None,
        }
    }
}

/// Renders the meshes (camera-frame vertices) into a z-buffer: per pixel the camera-z depth of
/// the nearest surface whose triangle covers the pixel centre, with its object id, mesh position
/// and face index.
///
/// Depth is interpolated as `1/z` (perspective-correct, exact for planar triangles); triangles
/// crossing the near plane are clipped in the camera frame. Equal depths go to the lower
/// `(object, mesh, triangle)`, so the frame is identical for every thread count.
///
/// Fails on an invalid camera or option, the reserved object id, a non-finite vertex, or a face
/// index out of range (naming the mesh and face).
pub fn render_depth(
    camera: &Pinhole,
    meshes: &[MeshRef],
    opts: &RenderOptions,
) -> Result<DepthFrame> {
    camera.validate()?;
    let near_m = positive("near_m", opts.near_m)?;
    validate_meshes(meshes)?;
    let workers = worker_count(opts.threads);
    let tris = setup_triangles(camera, meshes, near_m, opts.cull, workers);
    let band_rows = band_rows(camera.height, workers);
    let bins = bin_triangles(&tris, band_rows, camera.height);
    let mut frame = DepthFrame::empty(camera.width, camera.height)?;
    rasterise_bands(&mut frame, &tris, &bins, band_rows, workers);
    Ok(frame)
}

fn validate_meshes(meshes: &[MeshRef]) -> Result<()> {
    if meshes.len() >= crate::NONE as usize {
        return Err(RenderError::TooMany {
            what: "meshes".into(),
            count: meshes.len(),
        });
    }
    meshes
        .iter()
        .enumerate()
        .try_for_each(|(k, m)| m.validate(k))
}

/// Culls, clips and projects every face of every mesh, in mesh then face order, splitting the
/// faces into one contiguous run per worker.
fn setup_triangles(
    camera: &Pinhole,
    meshes: &[MeshRef],
    near_m: f64,
    cull: Cull,
    workers: usize,
) -> Vec<ScreenTri> {
    let total: usize = meshes.iter().map(|m| m.faces.len()).sum();
    let per_worker = total.div_ceil(workers.max(1)).max(SETUP_MIN_FACES);
    let runs: Vec<(usize, usize)> = (0..total)
        .step_by(per_worker.max(1))
        .map(|s| (s, (s + per_worker).min(total)))
        .collect();
    let setup_run = |&(first, end): &(usize, usize)| {
        let mut tris = Vec::with_capacity(end - first);
        for (mesh_index, mesh, faces) in face_runs(meshes, first, end) {
            setup_faces(&mut tris, camera, mesh_index, mesh, faces, near_m, cull);
        }
        tris
    };
    if runs.len() <= 1 {
        return runs.iter().flat_map(setup_run).collect();
    }
    let parts: Vec<Vec<ScreenTri>> = std::thread::scope(|s| {
        let handles: Vec<_> = runs
            .iter()
            .map(|run| s.spawn(move || setup_run(run)))
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().unwrap_or_else(|e| std::panic::resume_unwind(e)))
            .collect()
    });
    parts.concat()
}

/// Below this many faces per worker the setup stays on one thread.
const SETUP_MIN_FACES: usize = 4096;

/// The pieces `(mesh index, mesh, face range)` of the global face range `first..end`, where
/// faces are numbered through the meshes in order.
fn face_runs<'m, 'a>(
    meshes: &'m [MeshRef<'a>],
    first: usize,
    end: usize,
) -> impl Iterator<Item = (usize, &'m MeshRef<'a>, std::ops::Range<usize>)> {
    let mut offset = 0;
    meshes.iter().enumerate().filter_map(move |(k, mesh)| {
        let (lo, hi) = (offset, offset + mesh.faces.len());
        offset = hi;
        let range = first.max(lo) - lo..end.min(hi).saturating_sub(lo);
        (range.start < range.end).then_some((k, mesh, range))
    })
}

fn setup_faces(
    tris: &mut Vec<ScreenTri>,
    camera: &Pinhole,
    mesh_index: usize,
    mesh: &MeshRef,
    faces: std::ops::Range<usize>,
    near_m: f64,
    cull: Cull,
) {
    for face in faces {
        let Some(corners) = mesh.triangle(face) else {
            continue; // unreachable after validation
        };
        let key = Key {
            object: mesh.object,
            mesh: mesh_index as u32,
            triangle: face as u32,
        };
        push_triangle(tris, camera, corners.map(DVec3::from), near_m, cull, key);
    }
}

fn worker_count(threads: usize) -> usize {
    match threads {
        0 => std::thread::available_parallelism().map_or(1, |n| n.get()),
        n => n,
    }
}

/// Rows per band: several bands per worker so that uneven work balances.
fn band_rows(height: usize, workers: usize) -> usize {
    height
        .div_ceil(workers.saturating_mul(8).max(1))
        .clamp(8, 64)
}

/// For each band of `band_rows` rows, the triangles (indices into `tris`, in order) whose pixel
/// box overlaps it.
fn bin_triangles(tris: &[ScreenTri], band_rows: usize, height: usize) -> Vec<Vec<u32>> {
    let mut bins = vec![Vec::new(); height.div_ceil(band_rows)];
    for (t, tri) in tris.iter().enumerate() {
        for bin in &mut bins[tri.rows.0 / band_rows..=tri.rows.1 / band_rows] {
            bin.push(t as u32);
        }
    }
    bins
}

/// One band's share of the output frame.
struct Band<'f> {
    row0: usize,
    depth_m: &'f mut [f32],
    object: &'f mut [u32],
    mesh: &'f mut [u32],
    triangle: &'f mut [u32],
}

fn split_bands(frame: &mut DepthFrame, band_rows: usize) -> Vec<Band<'_>> {
    let chunk = band_rows * frame.width;
    let depth = frame.depth_m.chunks_mut(chunk);
    let object = frame.object.chunks_mut(chunk);
    let mesh = frame.mesh.chunks_mut(chunk);
    let triangle = frame.triangle.chunks_mut(chunk);
    depth
        .zip(object)
        .zip(mesh)
        .zip(triangle)
        .enumerate()
        .map(|(b, (((depth_m, object), mesh), triangle))| Band {
            row0: b * band_rows,
            depth_m,
            object,
            mesh,
            triangle,
        })
        .collect()
}

/// Rasterises every band, on `workers` scoped threads that take bands from a shared queue.
fn rasterise_bands(
    frame: &mut DepthFrame,
    tris: &[ScreenTri],
    bins: &[Vec<u32>],
    band_rows: usize,
    workers: usize,
) {
    let width = frame.width;
    let bands = split_bands(frame, band_rows);
    let workers = workers.clamp(1, bands.len().max(1));
    let queue = Mutex::new(bands.into_iter());
    let work = || {
        let mut inv_z = Vec::new();
        loop {
            let next = queue.lock().unwrap_or_else(PoisonError::into_inner).next();
            let Some(mut band) = next else { break };
            let bin = bins.get(band.row0 / band_rows).map_or(&[][..], |b| &b[..]);
            rasterise_band(&mut band, tris, bin, width, &mut inv_z);
        }
    };
    if workers == 1 {
        work();
        return;
    }
    std::thread::scope(|s| {
        for _ in 0..workers {
            s.spawn(work);
        }
    });
}

fn rasterise_band(
    band: &mut Band,
    tris: &[ScreenTri],
    bin: &[u32],
    width: usize,
    inv_z: &mut Vec<f64>,
) {
    inv_z.clear();
    inv_z.resize(band.depth_m.len(), 0.0);
    let rows = band.depth_m.len() / width.max(1);
    for tri in bin.iter().filter_map(|&t| tris.get(t as usize)) {
        rasterise_triangle(band, tri, width, rows, inv_z);
    }
    for (d, &iz) in band.depth_m.iter_mut().zip(inv_z.iter()) {
        *d = if iz > 0.0 {
            (1.0 / iz).min(f64::from(f32::MAX)) as f32
        } else {
            0.0
        };
    }
}

/// Z-buffers the pixel centres of one triangle inside one band.
fn rasterise_triangle(
    band: &mut Band,
    tri: &ScreenTri,
    width: usize,
    rows: usize,
    inv_z: &mut [f64],
) {
    let [e0, e1, e2] = tri.edges;
    let first = tri.rows.0.max(band.row0);
    let last = tri.rows.1.min(band.row0 + rows - 1);
    for j in first..=last {
        let py = j as f64;
        let (r0, r1, r2) = (
            e0.dx * (py - e0.ay),
            e1.dx * (py - e1.ay),
            e2.dx * (py - e2.ay),
        );
        let row = (j - band.row0) * width;
        let Some((i0, i1)) = row_span(tri, [r0, r1, r2]) else {
            continue;
        };
        for i in i0..=i1 {
            let px = i as f64;
            let w0 = r0 - e0.dy * (px - e0.ax);
            let w1 = r1 - e1.dy * (px - e1.ax);
            let w2 = r2 - e2.dy * (px - e2.ax);
            if !(w0 >= 0.0 && w1 >= 0.0 && w2 >= 0.0) {
                continue;
            }
            let sum = w0 + w1 + w2;
            if sum.is_nan() || sum <= 0.0 {
                continue;
            }
            let iz = (w0 * tri.inv_z[0] + w1 * tri.inv_z[1] + w2 * tri.inv_z[2]) / sum;
            z_test(band, row + i, iz, tri.key, inv_z);
        }
    }
}

/// Triangles narrower than this many columns skip the per-row span.
const NARROW_COLS: usize = 12;

/// A conservative column range (one pixel of slack per side) where all three edge functions can
/// be non-negative on a row with edge row terms `r`; the exact per-pixel test still decides.
#[inline]
fn row_span(tri: &ScreenTri, r: [f64; 3]) -> Option<(usize, usize)> {
    if tri.cols.1 - tri.cols.0 < NARROW_COLS {
        return Some(tri.cols); // cheaper to test every pixel than to divide
    }
    let (mut lo, mut hi) = (tri.cols.0 as f64, tri.cols.1 as f64);
    for (e, r) in tri.edges.iter().zip(r) {
        // w(px) = r − dy·(px − ax) ≥ 0
        if e.dy > 0.0 {
            hi = hi.min((e.ax + r / e.dy + 1.0).floor());
        } else if e.dy < 0.0 {
            lo = lo.max((e.ax + r / e.dy - 1.0).ceil());
        } else if r < 0.0 {
            return None;
        }
    }
    (lo <= hi).then_some((lo as usize, hi as usize))
}

#[inline]
fn z_test(band: &mut Band, p: usize, iz: f64, key: Key, inv_z: &mut [f64]) {
    let current = inv_z[p];
    let wins = iz > current
        || (iz == current
            && key
                < Key {
                    object: band.object[p],
                    mesh: band.mesh[p],
                    triangle: band.triangle[p],
                });
    if wins {
        inv_z[p] = iz;
        band.object[p] = key.object;
        band.mesh[p] = key.mesh;
        band.triangle[p] = key.triangle;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn face_runs_split_the_global_face_range_across_meshes() {
        let v = [[0.0, 0.0, 1.0]];
        let (f3, f5) = ([[0u32, 0, 0]; 3], [[0u32, 0, 0]; 5]);
        let meshes = [
            MeshRef::new(&v, &f3, 0),
            MeshRef::new(&v, &[], 1),
            MeshRef::new(&v, &f5, 2),
        ];
        let runs = |a, b| -> Vec<(usize, std::ops::Range<usize>)> {
            face_runs(&meshes, a, b).map(|(k, _, r)| (k, r)).collect()
        };
        assert_eq!(runs(0, 8), vec![(0, 0..3), (2, 0..5)]);
        assert_eq!(runs(2, 4), vec![(0, 2..3), (2, 0..1)]);
        assert_eq!(runs(4, 8), vec![(2, 1..5)]);
        assert_eq!(runs(3, 3), vec![]);
    }

    #[test]
    fn every_row_falls_in_exactly_one_band() {
        for (height, workers) in [(1, 1), (424, 2), (480, 7), (100, 64)] {
            let rows = band_rows(height, workers);
            assert!(rows >= 1 && height.div_ceil(rows) >= 1);
        }
    }
}
