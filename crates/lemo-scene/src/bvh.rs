//! A bounding-volume hierarchy over the triangles of a mesh: exact closest-point queries and
//! ray casts (first hit, all hits with their orientation).

use glam::DVec3;

use crate::mesh::TriMesh;

const LEAF_SIZE: usize = 4;

#[derive(Clone, Copy, Debug)]
struct Node {
    lo: DVec3,
    hi: DVec3,
    /// Leaf: first triangle; inner: index of the left child (right = left + 1).
    start: u32,
    /// Leaf: number of triangles; inner: 0.
    count: u32,
}

/// BVH over a triangle soup (triangles copied in tree order).
#[derive(Clone, Debug)]
pub struct Bvh {
    nodes: Vec<Node>,
    tris: Vec<[DVec3; 3]>,
    /// Original face index of each triangle in `tris`.
    ids: Vec<u32>,
}

/// A closest-point result.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Closest {
    pub dist_sq: f64,
    pub point: DVec3,
    /// Face index in the source mesh.
    pub face: u32,
}

/// A ray hit: parameter along the ray and whether the ray enters the solid there
/// (direction against the face normal of a counter-clockwise, outward-oriented face).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    pub t: f64,
    pub entering: bool,
    pub face: u32,
}

fn box_dist_sq(p: DVec3, lo: DVec3, hi: DVec3) -> f64 {
    let d = (lo - p).max(DVec3::ZERO).max(p - hi);
    d.length_squared()
}

/// Closest point on triangle (a, b, c) to p (Ericson, Real-Time Collision Detection §5.1.5).
pub fn closest_point_triangle(p: DVec3, a: DVec3, b: DVec3, c: DVec3) -> DVec3 {
    let ab = b - a;
    let ac = c - a;
    let ap = p - a;
    let d1 = ab.dot(ap);
    let d2 = ac.dot(ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return a;
    }
    let bp = p - b;
    let d3 = ab.dot(bp);
    let d4 = ac.dot(bp);
    if d3 >= 0.0 && d4 <= d3 {
        return b;
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return a + ab * v;
    }
    let cp = p - c;
    let d5 = ab.dot(cp);
    let d6 = ac.dot(cp);
    if d6 >= 0.0 && d5 <= d6 {
        return c;
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return a + ac * w;
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return b + (c - b) * w;
    }
    let denom = 1.0 / (va + vb + vc);
    let v = vb * denom;
    let w = vc * denom;
    a + ab * v + ac * w
}

/// Möller–Trumbore; returns (t, det) for hits with t > t_min.
fn ray_triangle(o: DVec3, d: DVec3, tri: &[DVec3; 3], t_min: f64) -> Option<(f64, f64)> {
    let e1 = tri[1] - tri[0];
    let e2 = tri[2] - tri[0];
    let pv = d.cross(e2);
    let det = e1.dot(pv);
    if det.abs() < 1e-300 {
        return None;
    }
    let inv = 1.0 / det;
    let tv = o - tri[0];
    let u = tv.dot(pv) * inv;
    if !(0.0..=1.0).contains(&u) {
        return None;
    }
    let qv = tv.cross(e1);
    let v = d.dot(qv) * inv;
    if v < 0.0 || u + v > 1.0 {
        return None;
    }
    let t = e2.dot(qv) * inv;
    (t > t_min).then_some((t, det))
}

fn ray_box(o: DVec3, inv_d: DVec3, lo: DVec3, hi: DVec3, t_max: f64) -> bool {
    let t1 = (lo - o) * inv_d;
    let t2 = (hi - o) * inv_d;
    let tmin = t1.min(t2).max_element().max(0.0);
    let tmax = t1.max(t2).min_element().min(t_max);
    // NaN (0·inf) comparisons fall through to `false` only when the box is truly missed.
    tmin <= tmax
}

impl Bvh {
    pub fn build(mesh: &TriMesh) -> Bvh {
        let mut tris: Vec<[DVec3; 3]> = mesh
            .faces
            .iter()
            .map(|f| f.map(|i| mesh.vertices[i as usize]))
            .collect();
        let mut ids: Vec<u32> = (0..tris.len() as u32).collect();
        let mut centroids: Vec<DVec3> = tris.iter().map(|t| (t[0] + t[1] + t[2]) / 3.0).collect();
        let mut nodes = Vec::with_capacity(2 * tris.len() / LEAF_SIZE + 1);
        if tris.is_empty() {
            return Bvh { nodes, tris, ids };
        }
        nodes.push(Node {
            lo: DVec3::ZERO,
            hi: DVec3::ZERO,
            start: 0,
            count: tris.len() as u32,
        });
        let mut stack = vec![0usize];
        while let Some(ni) = stack.pop() {
            let start = nodes[ni].start as usize;
            let count = nodes[ni].count as usize;
            let mut lo = DVec3::splat(f64::INFINITY);
            let mut hi = DVec3::splat(f64::NEG_INFINITY);
            let mut clo = DVec3::splat(f64::INFINITY);
            let mut chi = DVec3::splat(f64::NEG_INFINITY);
            for k in start..start + count {
                for v in &tris[k] {
                    lo = lo.min(*v);
                    hi = hi.max(*v);
                }
                clo = clo.min(centroids[k]);
                chi = chi.max(centroids[k]);
            }
            nodes[ni].lo = lo;
            nodes[ni].hi = hi;
            if count <= LEAF_SIZE {
                continue;
            }
            let ext = chi - clo;
            let axis = if ext.x >= ext.y && ext.x >= ext.z {
                0
            } else if ext.y >= ext.z {
                1
            } else {
                2
            };
            if ext[axis] <= 0.0 {
                continue; // all centroids coincide: keep as a (large) leaf
            }
            // Median split along the axis.
            let mid = count / 2;
            let mut order: Vec<usize> = (start..start + count).collect();
            order.select_nth_unstable_by(mid, |&a, &b| {
                centroids[a][axis].total_cmp(&centroids[b][axis])
            });
            let t2: Vec<[DVec3; 3]> = order.iter().map(|&k| tris[k]).collect();
            let i2: Vec<u32> = order.iter().map(|&k| ids[k]).collect();
            let c2: Vec<DVec3> = order.iter().map(|&k| centroids[k]).collect();
            tris[start..start + count].copy_from_slice(&t2);
            ids[start..start + count].copy_from_slice(&i2);
            centroids[start..start + count].copy_from_slice(&c2);
            let left = nodes.len();
            nodes.push(Node {
                lo,
                hi,
                start: start as u32,
                count: mid as u32,
            });
            nodes.push(Node {
                lo,
                hi,
                start: (start + mid) as u32,
                count: (count - mid) as u32,
            });
            nodes[ni].start = left as u32;
            nodes[ni].count = 0;
            stack.push(left);
            stack.push(left + 1);
        }
        Bvh { nodes, tris, ids }
    }

    pub fn is_empty(&self) -> bool {
        self.tris.is_empty()
    }

    /// Exact distance from `p` to triangle `face` (original index), squared, with the point.
    pub fn face_closest(&self, p: DVec3, tree_index: usize) -> (f64, DVec3) {
        let t = &self.tris[tree_index];
        let q = closest_point_triangle(p, t[0], t[1], t[2]);
        ((q - p).length_squared(), q)
    }

    /// The closest surface point to `p`. `hint` (a tree-order triangle index from a previous,
    /// nearby query) seeds the bound, which speeds up grid sweeps. Returns the result and the
    /// tree-order index to pass as the next hint. `None` for an empty mesh.
    pub fn closest(&self, p: DVec3, hint: Option<usize>) -> Option<(Closest, usize)> {
        if self.tris.is_empty() {
            return None;
        }
        let (mut best, mut best_pt, mut best_k) = match hint {
            Some(k) if k < self.tris.len() => {
                let (d, q) = self.face_closest(p, k);
                (d, q, k)
            }
            _ => (f64::INFINITY, p, usize::MAX),
        };
        let mut stack: [u32; 128] = [0; 128];
        let mut sp = 1usize;
        stack[0] = 0;
        while sp > 0 {
            sp -= 1;
            let n = self.nodes[stack[sp] as usize];
            if box_dist_sq(p, n.lo, n.hi) >= best {
                continue;
            }
            if n.count > 0 {
                for k in n.start as usize..(n.start + n.count) as usize {
                    let (d, q) = self.face_closest(p, k);
                    if d < best {
                        best = d;
                        best_pt = q;
                        best_k = k;
                    }
                }
            } else {
                let l = n.start as usize;
                let (a, b) = (self.nodes[l], self.nodes[l + 1]);
                let da = box_dist_sq(p, a.lo, a.hi);
                let db = box_dist_sq(p, b.lo, b.hi);
                // Push the farther child first so the nearer one is visited next.
                let (first, second) = if da <= db { (l + 1, l) } else { (l, l + 1) };
                if sp + 2 <= stack.len() {
                    stack[sp] = first as u32;
                    stack[sp + 1] = second as u32;
                    sp += 2;
                } else {
                    // Degenerate, extremely deep tree: fall back to scanning the subtrees' leaves.
                    for child in [first, second] {
                        self.scan_subtree(p, child, &mut best, &mut best_pt, &mut best_k);
                    }
                }
            }
        }
        Some((
            Closest {
                dist_sq: best,
                point: best_pt,
                face: self.ids[best_k],
            },
            best_k,
        ))
    }

    fn scan_subtree(
        &self,
        p: DVec3,
        node: usize,
        best: &mut f64,
        best_pt: &mut DVec3,
        best_k: &mut usize,
    ) {
        let mut stack = vec![node];
        while let Some(ni) = stack.pop() {
            let n = self.nodes[ni];
            if box_dist_sq(p, n.lo, n.hi) >= *best {
                continue;
            }
            if n.count > 0 {
                for k in n.start as usize..(n.start + n.count) as usize {
                    let (d, q) = self.face_closest(p, k);
                    if d < *best {
                        *best = d;
                        *best_pt = q;
                        *best_k = k;
                    }
                }
            } else {
                stack.push(n.start as usize);
                stack.push(n.start as usize + 1);
            }
        }
    }

    /// Every intersection of the ray `o + t·d`, `t > 0` (unsorted).
    pub fn ray_hits(&self, o: DVec3, d: DVec3, out: &mut Vec<Hit>) {
        out.clear();
        if self.tris.is_empty() {
            return;
        }
        let inv_d = DVec3::ONE / d;
        let mut stack = vec![0usize];
        while let Some(ni) = stack.pop() {
            let n = self.nodes[ni];
            if !ray_box(o, inv_d, n.lo, n.hi, f64::INFINITY) {
                continue;
            }
            if n.count > 0 {
                for k in n.start as usize..(n.start + n.count) as usize {
                    if let Some((t, det)) = ray_triangle(o, d, &self.tris[k], 0.0) {
                        out.push(Hit {
                            t,
                            entering: det > 0.0,
                            face: self.ids[k],
                        });
                    }
                }
            } else {
                stack.push(n.start as usize);
                stack.push(n.start as usize + 1);
            }
        }
    }

    /// The first intersection with `t_min < t < t_max`, if any.
    pub fn first_hit(&self, o: DVec3, d: DVec3, t_min: f64, t_max: f64) -> Option<Hit> {
        if self.tris.is_empty() {
            return None;
        }
        let inv_d = DVec3::ONE / d;
        let mut best: Option<Hit> = None;
        let mut t_best = t_max;
        let mut stack = vec![0usize];
        while let Some(ni) = stack.pop() {
            let n = self.nodes[ni];
            if !ray_box(o, inv_d, n.lo, n.hi, t_best) {
                continue;
            }
            if n.count > 0 {
                for k in n.start as usize..(n.start + n.count) as usize {
                    if let Some((t, det)) = ray_triangle(o, d, &self.tris[k], t_min)
                        && t < t_best
                    {
                        t_best = t;
                        best = Some(Hit {
                            t,
                            entering: det > 0.0,
                            face: self.ids[k],
                        });
                    }
                }
            } else {
                stack.push(n.start as usize);
                stack.push(n.start as usize + 1);
            }
        }
        best
    }
}
