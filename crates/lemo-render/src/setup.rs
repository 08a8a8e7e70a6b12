//! Triangle setup: back-face culling, near-plane clipping in the camera frame, projection, and
//! the screen-space edge functions the rasteriser evaluates.

use glam::DVec3;

use crate::Cull;
use crate::camera::Pinhole;

/// Which fragment wins a depth tie: the lower `(object, mesh, triangle)`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub(crate) struct Key {
    pub object: u32,
    pub mesh: u32,
    pub triangle: u32,
}

/// An edge function `w(p) = dx·(p.y − ay) − dy·(p.x − ax)`, positive inside the triangle.
///
/// The base point and direction come from the edge's endpoints in a canonical (lexicographic)
/// order, and the orientation is applied by negating `dx, dy` (exact in IEEE arithmetic), so two
/// triangles sharing an edge evaluate exactly opposite values: no pixel centre on a shared edge
/// falls between them.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Edge {
    pub ax: f64,
    pub ay: f64,
    pub dx: f64,
    pub dy: f64,
}

impl Edge {
    /// The canonical edge through `p` and `q`, and the sign that turns its value into that of
    /// the directed edge `p → q`.
    fn canonical(p: [f64; 2], q: [f64; 2]) -> (Edge, f64) {
        let (a, b, sign) = if (p[0], p[1]) <= (q[0], q[1]) {
            (p, q, 1.0)
        } else {
            (q, p, -1.0)
        };
        (
            Edge {
                ax: a[0],
                ay: a[1],
                dx: b[0] - a[0],
                dy: b[1] - a[1],
            },
            sign,
        )
    }

    #[inline]
    pub fn eval(&self, px: f64, py: f64) -> f64 {
        self.dx * (py - self.ay) - self.dy * (px - self.ax)
    }

    fn negated(self) -> Edge {
        Edge {
            dx: -self.dx,
            dy: -self.dy,
            ..self
        }
    }
}

/// A projected triangle ready to rasterise: `edges[k]` is opposite vertex `k` (its value is that
/// vertex's barycentric weight times twice the area), `inv_z[k]` the vertex's `1 / z`, and the
/// pixel bounding box (inclusive) clamped to the image.
#[derive(Clone, Copy, Debug)]
pub(crate) struct ScreenTri {
    pub edges: [Edge; 3],
    pub inv_z: [f64; 3],
    pub cols: (usize, usize),
    pub rows: (usize, usize),
    pub key: Key,
}

/// Appends the screen triangles of one camera-frame triangle (none when culled, behind the near
/// plane, degenerate or off-screen; up to two when clipped).
pub(crate) fn push_triangle(
    out: &mut Vec<ScreenTri>,
    camera: &Pinhole,
    tri: [DVec3; 3],
    near_m: f64,
    cull: Cull,
    key: Key,
) {
    if culled(tri, cull) {
        return;
    }
    let (poly, n) = clip_near(tri, near_m);
    let projected: [[f64; 2]; 4] = std::array::from_fn(|k| project(camera, poly[k]));
    for k in 1..n.saturating_sub(1) {
        let corners = [projected[0], projected[k], projected[k + 1]];
        let inv_z = [1.0 / poly[0].z, 1.0 / poly[k].z, 1.0 / poly[k + 1].z];
        if let Some(screen) = screen_triangle(camera, corners, inv_z, key) {
            out.push(screen);
        }
    }
}

/// Whether `cull` drops the triangle. Its front side is the one its normal
/// `(v1 − v0) × (v2 − v0)` points to (counter-clockwise as seen from there); the camera is at
/// the origin.
fn culled(tri: [DVec3; 3], cull: Cull) -> bool {
    let facing = (tri[1] - tri[0]).cross(tri[2] - tri[0]).dot(tri[0]);
    match cull {
        Cull::None => false,
        Cull::Back => facing.is_nan() || facing >= 0.0,
        Cull::Front => facing.is_nan() || facing <= 0.0,
    }
}

/// Sutherland–Hodgman clipping of a triangle to `z ≥ near`: a polygon of 0, 3 or 4 vertices.
/// An intersection is always computed from the inside endpoint, so triangles sharing an edge
/// get bit-identical clip points.
fn clip_near(tri: [DVec3; 3], near: f64) -> ([DVec3; 4], usize) {
    let mut poly = [DVec3::ZERO; 4];
    if tri.iter().all(|p| p.z >= near) {
        poly[..3].copy_from_slice(&tri);
        return (poly, 3);
    }
    let mut n = 0;
    for k in 0..3 {
        let (cur, next) = (tri[k], tri[(k + 1) % 3]);
        let (cur_in, next_in) = (cur.z >= near, next.z >= near);
        if cur_in {
            poly[n] = cur;
            n += 1;
        }
        if cur_in != next_in {
            let (inside, outside) = if cur_in { (cur, next) } else { (next, cur) };
            poly[n] = intersect_near(inside, outside, near);
            n += 1;
        }
    }
    (poly, n)
}

fn intersect_near(inside: DVec3, outside: DVec3, near: f64) -> DVec3 {
    let t = (near - inside.z) / (outside.z - inside.z);
    let mut p = inside + (outside - inside) * t;
    p.z = near;
    p
}

fn project(camera: &Pinhole, p: DVec3) -> [f64; 2] {
    [
        camera.fx * p.x / p.z + camera.cx,
        camera.fy * p.y / p.z + camera.cy,
    ]
}

/// Edge functions and bounding box of a projected triangle; `None` when it is degenerate,
/// not finite, or covers no pixel centre of the image.
fn screen_triangle(
    camera: &Pinhole,
    v: [[f64; 2]; 3],
    inv_z: [f64; 3],
    key: Key,
) -> Option<ScreenTri> {
    if v.iter().flatten().chain(&inv_z).any(|c| !c.is_finite()) {
        return None;
    }
    let (cols, rows) = pixel_box(camera, v)?;
    let canonical: [(Edge, f64); 3] =
        std::array::from_fn(|k| Edge::canonical(v[(k + 1) % 3], v[(k + 2) % 3]));
    let at_opposite: [f64; 3] =
        std::array::from_fn(|k| canonical[k].1 * canonical[k].0.eval(v[k][0], v[k][1]));
    let orientation = if at_opposite.iter().all(|&a| a > 0.0) {
        1.0
    } else if at_opposite.iter().all(|&a| a < 0.0) {
        -1.0
    } else {
        return None;
    };
    let edges = canonical.map(|(e, sign)| {
        if sign * orientation < 0.0 {
            e.negated()
        } else {
            e
        }
    });
    Some(ScreenTri {
        edges,
        inv_z,
        cols,
        rows,
        key,
    })
}

/// The inclusive pixel-centre box of the triangle clipped to the image; `None` when empty.
fn pixel_box(camera: &Pinhole, v: [[f64; 2]; 3]) -> Option<((usize, usize), (usize, usize))> {
    let span = |axis: usize, size: usize| -> Option<(usize, usize)> {
        let lo = v.iter().map(|p| p[axis]).fold(f64::INFINITY, f64::min);
        let hi = v.iter().map(|p| p[axis]).fold(f64::NEG_INFINITY, f64::max);
        if !(lo.is_finite() && hi.is_finite()) {
            return None;
        }
        let (first, last) = (lo.ceil().max(0.0), hi.floor().min(size as f64 - 1.0));
        (first <= last).then_some((first as usize, last as usize))
    };
    Some((span(0, camera.width)?, span(1, camera.height)?))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clipping_keeps_the_part_beyond_the_near_plane() {
        let tri = [
            DVec3::new(0.0, 0.0, -1.0),
            DVec3::new(1.0, 0.0, 1.0),
            DVec3::new(0.0, 1.0, 1.0),
        ];
        let (poly, n) = clip_near(tri, 0.5);
        assert_eq!(n, 4);
        assert!(poly[..n].iter().all(|p| p.z >= 0.5));
        assert_eq!(poly[0], DVec3::new(0.75, 0.0, 0.5));
        let (_, n) = clip_near(tri.map(|p| p - DVec3::Z * 3.0), 0.5);
        assert_eq!(n, 0);
        let (poly, n) = clip_near(tri.map(|p| p + DVec3::Z * 3.0), 0.5);
        assert_eq!((n, poly[2]), (3, tri[2] + DVec3::Z * 3.0));
    }

    #[test]
    fn shared_edges_evaluate_exactly_opposite() {
        let (p, q, x) = ([0.1, 0.7], [313.3, 17.9], [41.0, 12.0]);
        let (e_pq, s_pq) = Edge::canonical(p, q);
        let (e_qp, s_qp) = Edge::canonical(q, p);
        assert_eq!(
            s_pq * e_pq.eval(x[0], x[1]),
            -(s_qp * e_qp.eval(x[0], x[1]))
        );
        assert_eq!(e_pq.negated().eval(x[0], x[1]), -e_pq.eval(x[0], x[1]));
    }
}
