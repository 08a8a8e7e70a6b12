//! Exact signed-distance grids from triangle meshes.
//!
//! * Magnitude: the exact Euclidean distance from each sample position (see [`crate::sdf`] for
//!   where samples sit) to the closest point of the mesh, found with a [`Bvh`]. Queries sweep the
//!   grid along z and seed each query with the previous sample's closest triangle, which bounds the
//!   search tightly.
//! * Sign: *ray winding with a three-axis vote*. For every grid line along x, y and z one ray is cast
//!   from outside the mesh through the whole line (offset by a tiny fixed jitter so that it cannot
//!   run exactly through mesh edges or vertices of axis-aligned geometry); crossings count +1 where
//!   the ray enters a face (against its outward, counter-clockwise normal) and −1 where it leaves.
//!   The running sum is the winding number of the mesh around each sample on the line; a sample is
//!   inside for that axis when it is ≥ 1. Overlapping closed parts (a chair made of boxes) are thus
//!   handled. A sample is inside when at least two of the three axes say so, which makes single
//!   bad crossings (holes, grazing hits, small orientation errors) harmless. For open scans the
//!   result is only as good as the mesh: open surfaces have no well-defined inside.
//! * Work is split over `threads` worker threads with `std::thread::scope` (x slabs handed out
//!   dynamically).

use std::sync::Mutex;

use glam::DVec3;

use crate::Result;
use crate::bvh::{Bvh, Hit};
use crate::mesh::TriMesh;
use crate::sdf::SdfGrid;

/// Options of [`mesh_sdf`].
#[derive(Clone, Copy, Debug)]
pub struct MeshSdfOptions {
    /// Worker threads (≥ 1).
    pub threads: usize,
}

impl Default for MeshSdfOptions {
    fn default() -> Self {
        MeshSdfOptions { threads: 2 }
    }
}

/// Bounds of `mesh` padded by `padding_m` on every side.
pub fn padded_bounds(mesh: &TriMesh, padding_m: f64) -> ([f64; 3], [f64; 3]) {
    let (lo, hi) = mesh.bounds();
    (
        (lo - DVec3::splat(padding_m)).to_array(),
        (hi + DVec3::splat(padding_m)).to_array(),
    )
}

/// The most worker threads a grid is computed with, whatever `threads` asks.
pub const MAX_THREADS: usize = 256;

/// The signed-distance grid of `mesh` on the box `[min, max]` with `dims` samples per axis.
pub fn mesh_sdf(
    mesh: &TriMesh,
    min: [f64; 3],
    max: [f64; 3],
    dims: [usize; 3],
    opts: MeshSdfOptions,
) -> Result<SdfGrid> {
    if mesh.faces.is_empty() {
        return Err(crate::invalid("mesh SDF", "the mesh has no faces"));
    }
    // Validates the box and dims (the size before allocating).
    let n = crate::sdf::check_dims("mesh SDF", dims)?;
    let mut grid = SdfGrid::new(min, max, dims, vec![0.0; n])?;
    // more workers than slabs (or than any machine has cores) only cost thread stacks
    let threads = opts.threads.clamp(1, MAX_THREADS.min(dims[0]));
    let bvh = Bvh::build(mesh);
    let lattice = Lattice {
        min,
        sp: grid.spacing(),
        dims,
    };

    // 1. Unsigned distances, one x slab at a time.
    unsigned_distances(&bvh, &lattice, &mut grid.values, threads);

    // 2. Inside votes from rays along the three axes.
    let rays = RaySetup::new(mesh, min, max);
    let mut votes = vec![0u8; n];
    vote_along_z_and_y(&bvh, &lattice, &rays, &mut votes, threads);
    vote_along_x(&bvh, &lattice, &rays, &mut votes, threads);
    apply_sign(&mut grid.values, &votes);
    Ok(grid)
}

/// The sample lattice of the grid: sample `(i, j, k)` sits at `min + (i, j, k) · sp`.
struct Lattice {
    min: [f64; 3],
    sp: [f64; 3],
    dims: [usize; 3],
}

impl Lattice {
    /// Coordinate of sample index `i` along `axis`.
    fn coord(&self, axis: usize, i: usize) -> f64 {
        self.min[axis] + i as f64 * self.sp[axis]
    }

    /// World position of sample `(i, j, k)`.
    fn pos(&self, i: usize, j: usize, k: usize) -> DVec3 {
        DVec3::new(self.coord(0, i), self.coord(1, j), self.coord(2, k))
    }
}

/// Where the sign rays start: outside both the mesh and the grid, by a margin.
struct RaySetup {
    /// Lower corner of the union of the mesh bounds and the grid box.
    lo: DVec3,
    /// Distance the ray origins keep below `lo`.
    margin: f64,
}

/// Irrational-ish fractions of the spacing keep rays off exact edges of grid-aligned geometry.
const JITTER: [f64; 3] = [0.000_173_205_08, 0.000_141_421_36, 0.000_223_606_80];

impl RaySetup {
    /// Ray start bounds for `mesh` and the grid box `[min, max]`.
    fn new(mesh: &TriMesh, min: [f64; 3], max: [f64; 3]) -> RaySetup {
        let (mlo, mhi) = mesh.bounds();
        let lo = mlo.min(DVec3::from_array(min));
        let hi = mhi.max(DVec3::from_array(max));
        let diag = (hi - lo).length().max(1e-9);
        let margin = 0.01 * diag + 1e-6;
        RaySetup { lo, margin }
    }
}

/// Runs `work(index, slab, hits)` over the `chunk`-sized slabs of `buf` on `threads` workers
/// (slabs handed out dynamically; `hits` is a per-worker scratch buffer).
fn for_each_slab<T: Send>(
    buf: &mut [T],
    chunk: usize,
    threads: usize,
    work: impl Fn(usize, &mut [T], &mut Vec<Hit>) + Sync,
) {
    let slabs = Mutex::new(buf.chunks_mut(chunk).enumerate());
    std::thread::scope(|s| {
        for _ in 0..threads {
            s.spawn(|| {
                let mut hits = Vec::new();
                loop {
                    let next = slabs.lock().map(|mut w| w.next()).unwrap_or(None);
                    let Some((i, slab)) = next else { break };
                    work(i, slab, &mut hits);
                }
            });
        }
    });
}

/// Step 1: the unsigned distance of every sample, sweeping z with the previous closest triangle
/// as the hint.
fn unsigned_distances(bvh: &Bvh, lattice: &Lattice, values: &mut [f32], threads: usize) {
    let [_, ny, nz] = lattice.dims;
    for_each_slab(values, ny * nz, threads, |i, slab, _| {
        let mut hint = None;
        for j in 0..ny {
            for k in 0..nz {
                if let Some((c, h)) = bvh.closest(lattice.pos(i, j, k), hint) {
                    slab[j * nz + k] = c.dist_sq.sqrt() as f32;
                    hint = Some(h);
                }
            }
        }
    });
}

/// Winding along one line: writes inside flags for the samples at parameters `ts` (sorted).
fn winding_line(
    bvh: &Bvh,
    o: DVec3,
    d: DVec3,
    ts: &mut dyn Iterator<Item = f64>,
    out: &mut dyn FnMut(bool),
    hits: &mut Vec<Hit>,
) {
    bvh.ray_hits(o, d, hits);
    hits.sort_by(|a, b| a.t.total_cmp(&b.t));
    let mut w: i32 = 0;
    let mut h = 0usize;
    for t in ts {
        while h < hits.len() && hits[h].t < t {
            w += if hits[h].entering { 1 } else { -1 };
            h += 1;
        }
        out(w >= 1);
    }
}

/// Step 2a: inside votes from rays along z and y, parallel over x slabs (contiguous in `votes`).
fn vote_along_z_and_y(
    bvh: &Bvh,
    lattice: &Lattice,
    rays: &RaySetup,
    votes: &mut [u8],
    threads: usize,
) {
    let [_, ny, nz] = lattice.dims;
    let sp = lattice.sp;
    let (lo, margin) = (rays.lo, rays.margin);
    for_each_slab(votes, ny * nz, threads, |i, slab, hits| {
        let x = lattice.coord(0, i);
        // along z
        for j in 0..ny {
            let y = lattice.coord(1, j);
            let o = DVec3::new(x + JITTER[0] * sp[0], y + JITTER[1] * sp[1], lo.z - margin);
            let mut ts = (0..nz).map(|k| lattice.coord(2, k) - o.z);
            let mut k = 0usize;
            let mut out = |inside: bool| {
                slab[j * nz + k] += u8::from(inside);
                k += 1;
            };
            winding_line(bvh, o, DVec3::Z, &mut ts, &mut out, hits);
        }
        // along y
        for k in 0..nz {
            let z = lattice.coord(2, k);
            let o = DVec3::new(x + JITTER[2] * sp[0], lo.y - margin, z + JITTER[0] * sp[2]);
            let mut ts = (0..ny).map(|j| lattice.coord(1, j) - o.y);
            let mut j = 0usize;
            let mut out = |inside: bool| {
                slab[j * nz + k] += u8::from(inside);
                j += 1;
            };
            winding_line(bvh, o, DVec3::Y, &mut ts, &mut out, hits);
        }
    });
}

/// Step 2b: inside votes from rays along x, parallel over y into a `[j][k][i]` buffer, then
/// added to `votes`.
fn vote_along_x(bvh: &Bvh, lattice: &Lattice, rays: &RaySetup, votes: &mut [u8], threads: usize) {
    let [nx, ny, nz] = lattice.dims;
    let sp = lattice.sp;
    let (lo, margin) = (rays.lo, rays.margin);
    let mut xbuf = vec![0u8; nx * ny * nz];
    for_each_slab(&mut xbuf, nz * nx, threads, |j, slab, hits| {
        let y = lattice.coord(1, j);
        for k in 0..nz {
            let z = lattice.coord(2, k);
            let o = DVec3::new(lo.x - margin, y + JITTER[1] * sp[1], z + JITTER[2] * sp[2]);
            let mut ts = (0..nx).map(|i| lattice.coord(0, i) - o.x);
            let mut i = 0usize;
            let mut out = |inside: bool| {
                slab[k * nx + i] = u8::from(inside);
                i += 1;
            };
            winding_line(bvh, o, DVec3::X, &mut ts, &mut out, hits);
        }
    });
    for i in 0..nx {
        for j in 0..ny {
            for k in 0..nz {
                votes[(i * ny + j) * nz + k] += xbuf[(j * nz + k) * nx + i];
            }
        }
    }
}

/// Step 3: a sample is inside (negative distance) when at least two of the three axes say so.
fn apply_sign(values: &mut [f32], votes: &[u8]) {
    for (v, &n) in values.iter_mut().zip(votes) {
        if n >= 2 {
            *v = -*v;
        }
    }
}
