//! A k-d tree over 3-D points for exact nearest-neighbour queries (scene vertices for the PROX
//! contact term).

use glam::DVec3;

/// Static k-d tree (median splits, points permuted into tree order).
#[derive(Clone, Debug)]
pub struct KdTree {
    points: Vec<DVec3>,
    /// Original index of each point in tree order.
    ids: Vec<u32>,
    /// Tree position of each original index.
    positions: Vec<u32>,
}

impl KdTree {
    pub fn build(points: &[DVec3]) -> KdTree {
        let mut items: Vec<(DVec3, u32)> =
            points.iter().copied().zip(0..points.len() as u32).collect();
        fn rec(items: &mut [(DVec3, u32)], depth: usize) {
            if items.len() <= 1 {
                return;
            }
            let axis = depth % 3;
            let mid = items.len() / 2;
            items.select_nth_unstable_by(mid, |a, b| a.0[axis].total_cmp(&b.0[axis]));
            let (lo, hi) = items.split_at_mut(mid);
            rec(lo, depth + 1);
            rec(&mut hi[1..], depth + 1);
        }
        rec(&mut items, 0);
        let mut positions = vec![0u32; items.len()];
        for (k, x) in items.iter().enumerate() {
            positions[x.1 as usize] = k as u32;
        }
        KdTree {
            points: items.iter().map(|x| x.0).collect(),
            ids: items.iter().map(|x| x.1).collect(),
            positions,
        }
    }

    pub fn len(&self) -> usize {
        self.points.len()
    }

    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// Index (into the points given to [`KdTree::build`]) and squared distance of the nearest point.
    pub fn nearest(&self, q: DVec3) -> Option<(usize, f64)> {
        if self.points.is_empty() {
            return None;
        }
        let mut best = (usize::MAX, f64::INFINITY);
        self.search(q, 0, self.points.len(), 0, &mut best);
        Some((self.ids[best.0] as usize, best.1))
    }

    /// [`KdTree::nearest`] started from a guess: the original index `hint` (e.g. the answer for
    /// a nearby query) bounds the search, which then prunes far more. The result is exact; an
    /// out-of-range hint is ignored.
    pub fn nearest_with_hint(&self, q: DVec3, hint: usize) -> Option<(usize, f64)> {
        let Some(&pos) = self.positions.get(hint) else {
            return self.nearest(q);
        };
        let pos = pos as usize;
        let mut best = (pos, (self.points[pos] - q).length_squared());
        self.search(q, 0, self.points.len(), 0, &mut best);
        Some((self.ids[best.0] as usize, best.1))
    }

    fn search(&self, q: DVec3, lo: usize, hi: usize, depth: usize, best: &mut (usize, f64)) {
        if lo >= hi {
            return;
        }
        let mid = lo + (hi - lo) / 2;
        let p = self.points[mid];
        let d = (p - q).length_squared();
        if d < best.1 {
            *best = (mid, d);
        }
        if hi - lo == 1 {
            return;
        }
        let axis = depth % 3;
        let diff = q[axis] - p[axis];
        let (near, far) = if diff < 0.0 {
            ((lo, mid), (mid + 1, hi))
        } else {
            ((mid + 1, hi), (lo, mid))
        };
        self.search(q, near.0, near.1, depth + 1, best);
        if diff * diff < best.1 {
            self.search(q, far.0, far.1, depth + 1, best);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A small deterministic point cloud (a linear congruential generator).
    fn cloud(n: usize, seed: u64) -> Vec<DVec3> {
        let mut s = seed;
        let mut next = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        (0..n).map(|_| DVec3::new(next(), next(), next())).collect()
    }

    #[test]
    fn nearest_and_hinted_nearest_equal_brute_force() {
        let points = cloud(500, 1);
        let tree = KdTree::build(&points);
        for (k, q) in cloud(200, 2).into_iter().enumerate() {
            let want = points
                .iter()
                .map(|p| (*p - q).length_squared())
                .fold(f64::INFINITY, f64::min);
            let (i, d) = tree.nearest(q).unwrap();
            assert_eq!(d, want);
            assert_eq!((points[i] - q).length_squared(), want);
            for hint in [0, k, 499, 10_000] {
                let (j, e) = tree.nearest_with_hint(q, hint).unwrap();
                assert_eq!(e, want, "hint {hint}");
                assert_eq!((points[j] - q).length_squared(), want);
            }
        }
        assert!(KdTree::build(&[]).nearest(DVec3::ZERO).is_none());
    }
}
