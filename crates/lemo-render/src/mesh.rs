//! Borrowed meshes for rendering, their checks, and owned helper shapes (box, icosphere).

use std::collections::HashMap;

use crate::error::{RenderError, Result, positive};

/// Marks "no surface" in [`crate::DepthFrame`]'s object, mesh and triangle buffers; no mesh may
/// use it as its object id.
pub const NONE: u32 = u32::MAX;

/// A borrowed triangle mesh in the camera frame (OpenCV axes, metres), tagged with an object id
/// (for example scene = 0, body = 1) that the depth frame records per pixel.
///
/// Faces index `vertices_cam`; their winding only matters with [`crate::Cull`] other than
/// `Cull::None`. Several meshes may share an object id.
#[derive(Clone, Copy, Debug)]
pub struct MeshRef<'a> {
    /// Vertex positions in the camera frame, metres.
    pub vertices_cam: &'a [[f64; 3]],
    /// Triangles as vertex indices.
    pub faces: &'a [[u32; 3]],
    /// Object id recorded in the depth frame; `u32::MAX` is reserved.
    pub object: u32,
}

impl<'a> MeshRef<'a> {
    /// A mesh reference (checked when rendered).
    pub fn new(vertices_cam: &'a [[f64; 3]], faces: &'a [[u32; 3]], object: u32) -> Self {
        MeshRef {
            vertices_cam,
            faces,
            object,
        }
    }

    /// Fails on the reserved object id, too many faces, a non-finite vertex or a face index out
    /// of range; `mesh` is the mesh's position in the slice, used in the error.
    pub fn validate(&self, mesh: usize) -> Result<()> {
        let object = self.object;
        if object == NONE {
            return Err(RenderError::ReservedObjectId { mesh, object });
        }
        if self.faces.len() >= NONE as usize {
            let what = format!("faces of mesh {mesh}");
            return Err(RenderError::TooMany {
                what,
                count: self.faces.len(),
            });
        }
        if let Some(vertex) = self
            .vertices_cam
            .iter()
            .position(|v| v.iter().any(|c| !c.is_finite()))
        {
            let value = self.vertices_cam.get(vertex).copied().unwrap_or_default();
            return Err(RenderError::NonFiniteVertex {
                mesh,
                object,
                vertex,
                value,
            });
        }
        self.check_faces(mesh)
    }

    fn check_faces(&self, mesh: usize) -> Result<()> {
        let vertex_count = self.vertices_cam.len();
        for (face, f) in self.faces.iter().enumerate() {
            if let Some(&vertex) = f.iter().find(|&&v| v as usize >= vertex_count) {
                let object = self.object;
                return Err(RenderError::FaceIndexOutOfRange {
                    mesh,
                    object,
                    face,
                    vertex,
                    vertex_count,
                });
            }
        }
        Ok(())
    }

    /// The three vertices of face `face`; `None` when the face or a vertex index is out of
    /// range.
    pub fn triangle(&self, face: usize) -> Option<[[f64; 3]; 3]> {
        let f = self.faces.get(face)?;
        let v = |k: usize| self.vertices_cam.get(f[k] as usize).copied();
        Some([v(0)?, v(1)?, v(2)?])
    }
}

/// Which way the faces of a [`TriMesh::cuboid`] point.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Facing {
    /// Normals point out of the box (a solid object).
    Outward,
    /// Normals point into the box (a room seen from inside).
    Inward,
}

/// An owned triangle mesh: the helper shapes, and a convenient holder for transformed vertices.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TriMesh {
    /// Vertex positions, metres (in whatever frame the mesh was built).
    pub vertices: Vec<[f64; 3]>,
    /// Triangles as vertex indices, counter-clockwise seen from the side their normal points to.
    pub faces: Vec<[u32; 3]>,
}

/// The largest cuboid subdivision accepted (12 · 512² ≈ 3.1 M faces).
pub const MAX_CUBOID_SUBDIVISIONS: usize = 512;
/// The largest icosphere subdivision level accepted (20 · 4⁸ ≈ 1.3 M faces).
pub const MAX_ICOSPHERE_LEVEL: u32 = 8;

impl TriMesh {
    /// Borrows the mesh for rendering, taking its vertices as camera-frame points.
    pub fn as_mesh_ref(&self, object: u32) -> MeshRef<'_> {
        MeshRef::new(&self.vertices, &self.faces, object)
    }

    /// The mesh with every vertex moved by `offset_m`.
    pub fn translated(&self, offset_m: [f64; 3]) -> TriMesh {
        let vertices = self
            .vertices
            .iter()
            .map(|v| std::array::from_fn(|k| v[k] + offset_m[k]));
        TriMesh {
            vertices: vertices.collect(),
            faces: self.faces.clone(),
        }
    }

    /// An axis-aligned box from `min_m` to `max_m`, each face an `n × n` grid of quads
    /// (`12 n²` triangles; `1 ≤ n ≤` [`MAX_CUBOID_SUBDIVISIONS`]), faces pointing `facing`.
    /// Grid vertices on shared box edges have bit-identical coordinates.
    pub fn cuboid(min_m: [f64; 3], max_m: [f64; 3], n: usize, facing: Facing) -> Result<TriMesh> {
        check_box(min_m, max_m)?;
        if n == 0 || n > MAX_CUBOID_SUBDIVISIONS {
            let reason = "cuboid subdivisions must be between 1 and 512";
            return Err(RenderError::InvalidParameter {
                name: "n",
                value: n as f64,
                reason,
            });
        }
        let mut mesh = TriMesh::default();
        for axis in 0..3 {
            for side in [Side::Min, Side::Max] {
                mesh.push_box_face(min_m, max_m, n, axis, side, facing);
            }
        }
        Ok(mesh)
    }

    fn push_box_face(
        &mut self,
        min_m: [f64; 3],
        max_m: [f64; 3],
        n: usize,
        axis: usize,
        side: Side,
        facing: Facing,
    ) {
        let (b, c) = ((axis + 1) % 3, (axis + 2) % 3);
        let coord = |ax: usize, k: usize| grid_coord(min_m[ax], max_m[ax], k, n);
        let base = self.vertices.len() as u32;
        for k in 0..=n {
            for l in 0..=n {
                let mut p = [0.0; 3];
                p[axis] = if side == Side::Max {
                    max_m[axis]
                } else {
                    min_m[axis]
                };
                p[b] = coord(b, k);
                p[c] = coord(c, l);
                self.vertices.push(p);
            }
        }
        // e_b × e_c = e_axis: the grid winding faces +axis; flip it for Min xor Inward.
        let flip = (side == Side::Min) != (facing == Facing::Inward);
        let id = |k: usize, l: usize| base + (k * (n + 1) + l) as u32;
        for k in 0..n {
            for l in 0..n {
                let (a, bb, cc, d) = (id(k, l), id(k + 1, l), id(k + 1, l + 1), id(k, l + 1));
                let quad = [[a, bb, cc], [a, cc, d]];
                for [p, q, r] in quad {
                    self.faces.push(if flip { [p, r, q] } else { [p, q, r] });
                }
            }
        }
    }

    /// A sphere of radius `radius_m` around `centre_m`: an icosahedron subdivided `level` times
    /// (`20 · 4^level` faces, `10 · 4^level + 2` vertices, all exactly on the sphere), faces
    /// pointing outward. `level ≤` [`MAX_ICOSPHERE_LEVEL`].
    pub fn icosphere(centre_m: [f64; 3], radius_m: f64, level: u32) -> Result<TriMesh> {
        positive("radius_m", radius_m)?;
        if centre_m.iter().any(|c| !c.is_finite()) {
            let value = centre_m
                .iter()
                .copied()
                .find(|c| !c.is_finite())
                .unwrap_or(f64::NAN);
            let reason = "the centre must be finite";
            return Err(RenderError::InvalidParameter {
                name: "centre_m",
                value,
                reason,
            });
        }
        if level > MAX_ICOSPHERE_LEVEL {
            let reason = "icosphere level must be at most 8";
            let value = level as f64;
            return Err(RenderError::InvalidParameter {
                name: "level",
                value,
                reason,
            });
        }
        let (mut unit, mut faces) = icosahedron();
        for _ in 0..level {
            faces = subdivide(&mut unit, &faces);
        }
        let vertices = unit
            .iter()
            .map(|u| std::array::from_fn(|k| centre_m[k] + radius_m * u[k]))
            .collect();
        Ok(TriMesh { vertices, faces })
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Side {
    Min,
    Max,
}

fn check_box(min_m: [f64; 3], max_m: [f64; 3]) -> Result<()> {
    for k in 0..3 {
        if !(min_m[k].is_finite() && max_m[k].is_finite() && min_m[k] < max_m[k]) {
            let reason = "box corners must be finite with min < max on every axis";
            return Err(RenderError::InvalidParameter {
                name: "min_m",
                value: min_m[k],
                reason,
            });
        }
    }
    Ok(())
}

/// Coordinate `k` of `n` grid steps from `lo` to `hi`, exactly `hi` at the end.
fn grid_coord(lo: f64, hi: f64, k: usize, n: usize) -> f64 {
    if k >= n {
        hi
    } else {
        lo + (hi - lo) * (k as f64 / n as f64)
    }
}

/// The unit icosahedron, faces wound counter-clockwise seen from outside.
fn icosahedron() -> (Vec<[f64; 3]>, Vec<[u32; 3]>) {
    let t = (1.0 + 5f64.sqrt()) / 2.0;
    let raw = [
        [-1.0, t, 0.0],
        [1.0, t, 0.0],
        [-1.0, -t, 0.0],
        [1.0, -t, 0.0],
        [0.0, -1.0, t],
        [0.0, 1.0, t],
        [0.0, -1.0, -t],
        [0.0, 1.0, -t],
        [t, 0.0, -1.0],
        [t, 0.0, 1.0],
        [-t, 0.0, -1.0],
        [-t, 0.0, 1.0],
    ];
    let vertices: Vec<[f64; 3]> = raw.iter().map(|&p| normalised(p)).collect();
    let faces: Vec<[u32; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    let faces = faces.into_iter().map(|f| outward(&vertices, f)).collect();
    (vertices, faces)
}

/// `f`, or `f` reversed when its normal points towards the origin.
fn outward(vertices: &[[f64; 3]], f: [u32; 3]) -> [u32; 3] {
    let p = f.map(|k| glam::DVec3::from_array(vertices[k as usize]));
    let normal = (p[1] - p[0]).cross(p[2] - p[0]);
    if normal.dot(p[0] + p[1] + p[2]) < 0.0 {
        [f[0], f[2], f[1]]
    } else {
        f
    }
}

/// Splits every face into four, adding edge midpoints pushed onto the unit sphere.
fn subdivide(vertices: &mut Vec<[f64; 3]>, faces: &[[u32; 3]]) -> Vec<[u32; 3]> {
    let mut midpoints: HashMap<(u32, u32), u32> = HashMap::new();
    let mut out = Vec::with_capacity(faces.len() * 4);
    for &[a, b, c] in faces {
        let ab = midpoint(vertices, &mut midpoints, a, b);
        let bc = midpoint(vertices, &mut midpoints, b, c);
        let ca = midpoint(vertices, &mut midpoints, c, a);
        out.extend_from_slice(&[[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
    }
    out
}

fn midpoint(
    vertices: &mut Vec<[f64; 3]>,
    cache: &mut HashMap<(u32, u32), u32>,
    a: u32,
    b: u32,
) -> u32 {
    let key = (a.min(b), a.max(b));
    if let Some(&m) = cache.get(&key) {
        return m;
    }
    let (pa, pb) = (vertices[key.0 as usize], vertices[key.1 as usize]);
    let m = vertices.len() as u32;
    vertices.push(normalised(std::array::from_fn(|k| pa[k] + pb[k])));
    cache.insert(key, m);
    m
}

fn normalised(p: [f64; 3]) -> [f64; 3] {
    glam::DVec3::from_array(p).normalize().to_array()
}
