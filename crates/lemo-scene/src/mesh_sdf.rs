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
    // Validates the box and dims.
    let mut grid = SdfGrid::new(min, max, dims, vec![0.0; dims[0] * dims[1] * dims[2]])?;
    let threads = opts.threads.max(1);
    let bvh = Bvh::build(mesh);
    let sp = grid.spacing();
    let [nx, ny, nz] = dims;
    let pos = |i: usize, j: usize, k: usize| {
        DVec3::new(
            min[0] + i as f64 * sp[0],
            min[1] + j as f64 * sp[1],
            min[2] + k as f64 * sp[2],
        )
    };

    // 1. Unsigned distances, one x slab at a time.
    {
        let work = Mutex::new(grid.values.chunks_mut(ny * nz).enumerate());
        std::thread::scope(|s| {
            for _ in 0..threads {
                s.spawn(|| {
                    loop {
                        let next = work.lock().map(|mut w| w.next()).unwrap_or(None);
                        let Some((i, slab)) = next else { break };
                        let mut hint = None;
                        for j in 0..ny {
                            for k in 0..nz {
                                if let Some((c, h)) = bvh.closest(pos(i, j, k), hint) {
                                    slab[j * nz + k] = c.dist_sq.sqrt() as f32;
                                    hint = Some(h);
                                }
                            }
                        }
                    }
                });
            }
        });
    }

    // 2. Inside votes from rays along the three axes.
    let (mlo, mhi) = mesh.bounds();
    let lo = mlo.min(DVec3::from_array(min));
    let hi = mhi.max(DVec3::from_array(max));
    let diag = (hi - lo).length().max(1e-9);
    let margin = 0.01 * diag + 1e-6;
    // Irrational-ish fractions of the spacing keep rays off exact edges of grid-aligned geometry.
    let jitter = [0.000_173_205_08, 0.000_141_421_36, 0.000_223_606_80];
    let mut votes = vec![0u8; nx * ny * nz];

    // Winding along one line: writes inside flags for the samples at parameters `ts` (sorted).
    let line = |o: DVec3,
                d: DVec3,
                ts: &mut dyn Iterator<Item = f64>,
                out: &mut dyn FnMut(bool),
                hits: &mut Vec<Hit>| {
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
    };

    // Rays along z and y: parallel over x slabs (contiguous in `votes`).
    {
        let work = Mutex::new(votes.chunks_mut(ny * nz).enumerate());
        std::thread::scope(|s| {
            for _ in 0..threads {
                s.spawn(|| {
                    let mut hits = Vec::new();
                    loop {
                        let next = work.lock().map(|mut w| w.next()).unwrap_or(None);
                        let Some((i, slab)) = next else { break };
                        let x = min[0] + i as f64 * sp[0];
                        // along z
                        for j in 0..ny {
                            let y = min[1] + j as f64 * sp[1];
                            let o = DVec3::new(
                                x + jitter[0] * sp[0],
                                y + jitter[1] * sp[1],
                                lo.z - margin,
                            );
                            let mut ts = (0..nz).map(|k| min[2] + k as f64 * sp[2] - o.z);
                            let mut k = 0usize;
                            line(
                                o,
                                DVec3::Z,
                                &mut ts,
                                &mut |inside| {
                                    slab[j * nz + k] += u8::from(inside);
                                    k += 1;
                                },
                                &mut hits,
                            );
                        }
                        // along y
                        for k in 0..nz {
                            let z = min[2] + k as f64 * sp[2];
                            let o = DVec3::new(
                                x + jitter[2] * sp[0],
                                lo.y - margin,
                                z + jitter[0] * sp[2],
                            );
                            let mut ts = (0..ny).map(|j| min[1] + j as f64 * sp[1] - o.y);
                            let mut j = 0usize;
                            line(
                                o,
                                DVec3::Y,
                                &mut ts,
                                &mut |inside| {
                                    slab[j * nz + k] += u8::from(inside);
                                    j += 1;
                                },
                                &mut hits,
                            );
                        }
                    }
                });
            }
        });
    }
    // Rays along x: parallel over y, into a [j][k][i] buffer, merged afterwards.
    {
        let mut xbuf = vec![0u8; nx * ny * nz];
        let work = Mutex::new(xbuf.chunks_mut(nz * nx).enumerate());
        std::thread::scope(|s| {
            for _ in 0..threads {
                s.spawn(|| {
                    let mut hits = Vec::new();
                    loop {
                        let next = work.lock().map(|mut w| w.next()).unwrap_or(None);
                        let Some((j, slab)) = next else { break };
                        let y = min[1] + j as f64 * sp[1];
                        for k in 0..nz {
                            let z = min[2] + k as f64 * sp[2];
                            let o = DVec3::new(
                                lo.x - margin,
                                y + jitter[1] * sp[1],
                                z + jitter[2] * sp[2],
                            );
                            let mut ts = (0..nx).map(|i| min[0] + i as f64 * sp[0] - o.x);
                            let mut i = 0usize;
                            line(
                                o,
                                DVec3::X,
                                &mut ts,
                                &mut |inside| {
                                    slab[k * nx + i] = u8::from(inside);
                                    i += 1;
                                },
                                &mut hits,
                            );
                        }
                    }
                });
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
    for (v, &n) in grid.values.iter_mut().zip(&votes) {
        if n >= 2 {
            *v = -*v;
        }
    }
    Ok(grid)
}
