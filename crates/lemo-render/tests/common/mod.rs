//! Analytic ray casting shared by the tests.
#![allow(dead_code)]

use lemo_render::{CameraPose, Pinhole};

pub fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// The camera-frame ray through pixel centre (i, j) with z = 1, expressed in the world.
pub fn world_ray(camera: &Pinhole, pose: &CameraPose, i: usize, j: usize) -> [f64; 3] {
    let d = camera.ray(i as f64, j as f64);
    let r = pose.r;
    std::array::from_fn(|k| r[k][0] * d[0] + r[k][1] * d[1] + r[k][2] * d[2])
}

/// Slab test: the entry parameter `t` (> 0) of the ray `o + t d` into the box, if it hits from
/// outside.
pub fn ray_box_entry(o: [f64; 3], d: [f64; 3], lo: [f64; 3], hi: [f64; 3]) -> Option<f64> {
    let (mut t0, mut t1) = (f64::NEG_INFINITY, f64::INFINITY);
    for k in 0..3 {
        let (a, b) = ((lo[k] - o[k]) / d[k], (hi[k] - o[k]) / d[k]);
        t0 = t0.max(a.min(b));
        t1 = t1.min(a.max(b));
    }
    (t0 <= t1 && t0 > 0.0).then_some(t0)
}

/// The exit parameter of a ray starting inside the box.
pub fn ray_box_exit(o: [f64; 3], d: [f64; 3], lo: [f64; 3], hi: [f64; 3]) -> f64 {
    (0..3)
        .map(|k| {
            if d[k] > 0.0 {
                (hi[k] - o[k]) / d[k]
            } else {
                (lo[k] - o[k]) / d[k]
            }
        })
        .fold(f64::INFINITY, f64::min)
}

/// The nearer intersection parameter of the ray `t d` (from the origin) with a sphere.
pub fn ray_sphere(d: [f64; 3], c: [f64; 3], r: f64) -> Option<f64> {
    let (a, b, cc) = (dot(d, d), dot(d, c), dot(c, c) - r * r);
    let disc = b * b - a * cc;
    (disc >= 0.0).then(|| (b - disc.sqrt()) / a)
}

/// Distance from the sphere centre to the ray `t d` (from the origin).
pub fn ray_distance(d: [f64; 3], c: [f64; 3]) -> f64 {
    let t = dot(d, c) / dot(d, d);
    let p: [f64; 3] = std::array::from_fn(|k| t * d[k] - c[k]);
    dot(p, p).sqrt()
}
