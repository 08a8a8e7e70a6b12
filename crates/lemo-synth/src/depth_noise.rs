//! The Kinect-like depth noise of synthetic depth images (docs/scene.md).
//!
//! On the rendered camera-z depth of each pixel (surface normal and viewing ray from the triangle
//! the pixel shows):
//! * **missing pixels** (depth 0): outside the working range [`MIN_RANGE_M`]–[`MAX_RANGE_M`]
//!   (Kinect v2's specified 0.5–4.5 m); at grazing angles, where the angle θ between the
//!   surface normal and the viewing ray exceeds [`MAX_INCIDENCE_DEG`]; and at depth
//!   discontinuities, on both sides of a jump of more than [`EDGE_JUMP_M`] to a 4-neighbour
//!   (where a time-of-flight pixel mixes two surfaces);
//! * **axial noise**: Gaussian, standard deviation (Nguyen, Izadi & Lovell 2012, "Modeling
//!   Kinect sensor noise for improved 3D reconstruction and tracking", Eq. 3 and the angle term)
//!   `σ_z = 0.0012 + 0.0019·(z − 0.4)² + 0.0001/√z · θ²/(π/2 − θ)²` metres, z in metres. Those
//!   constants were measured on a Kinect v1 (structured light, 0.5–2.75 m); the Kinect v2's
//!   time-of-flight noise is smaller, so the model errs on the noisy side;
//! * then quantisation to the PNG's 1/8 mm.
//!
//! Lateral noise, multipath and flying pixels that are not dropped are not modelled.

use lemo_render::{DepthFrame, MeshRef, NONE, Pinhole};
use rand_chacha::ChaCha8Rng;

use crate::observe::normal;

/// Whether synthetic depth images carry the Kinect-like noise.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum DepthNoise {
    /// Missing pixels and axial noise as the module documentation says.
    #[default]
    Kinect,
    /// The rendered depth, only quantised to 1/8 mm.
    Off,
}

/// Nguyen et al.'s constant term, metres.
pub const AXIAL_NOISE_BASE_M: f64 = 0.0012;
/// Nguyen et al.'s quadratic coefficient, metres per square metre.
pub const AXIAL_NOISE_QUADRATIC_PER_M: f64 = 0.0019;
/// The depth at which the quadratic term vanishes, metres.
pub const AXIAL_NOISE_OFFSET_M: f64 = 0.4;
/// Nguyen et al.'s angle coefficient, metres · √metres.
pub const AXIAL_NOISE_ANGLE_M: f64 = 0.0001;
/// Pixels seeing a surface at more than this angle to its normal are missing, degrees.
pub const MAX_INCIDENCE_DEG: f64 = 80.0;
/// A depth jump to a 4-neighbour larger than this drops both pixels, metres.
pub const EDGE_JUMP_M: f64 = 0.05;
/// Kinect v2's working range, metres.
pub const MIN_RANGE_M: f64 = 0.5;
pub const MAX_RANGE_M: f64 = 4.5;

/// The axial noise standard deviation at depth `z_m` and incidence angle `theta_rad`, metres.
pub fn axial_sigma_m(z_m: f64, theta_rad: f64) -> f64 {
    let q = z_m - AXIAL_NOISE_OFFSET_M;
    let grazing = std::f64::consts::FRAC_PI_2 - theta_rad;
    let angle = if grazing > 0.0 {
        AXIAL_NOISE_ANGLE_M / z_m.max(1e-3).sqrt() * theta_rad * theta_rad / (grazing * grazing)
    } else {
        f64::INFINITY
    };
    AXIAL_NOISE_BASE_M + AXIAL_NOISE_QUADRATIC_PER_M * q * q + angle
}

/// The incidence angle of the surface seen at pixel `(i, j)` (radians, 0 = facing the camera);
/// `None` where the frame has no surface or names no triangle of `meshes`.
fn incidence_rad(
    frame: &DepthFrame,
    meshes: &[MeshRef],
    camera: &Pinhole,
    i: usize,
    j: usize,
) -> Option<f64> {
    let hit = frame.hit_at(i, j)?;
    let tri = meshes
        .get(hit.mesh as usize)?
        .triangle(hit.triangle as usize)?;
    let v = |k: usize| glam::DVec3::from_array(tri[k]);
    let n = (v(1) - v(0)).cross(v(2) - v(0)).normalize_or_zero();
    let ray = glam::DVec3::from_array(camera.ray(i as f64, j as f64)).normalize_or_zero();
    let c = n.dot(ray).abs().min(1.0);
    (n != glam::DVec3::ZERO).then(|| c.acos())
}

/// Whether pixel index `p` (depth `d > 0`) has a 4-neighbour with a surface more than
/// [`EDGE_JUMP_M`] nearer or farther.
fn at_edge(depth: &[f32], width: usize, p: usize, d: f32) -> bool {
    let (i, j) = (p % width, p / width);
    let height = depth.len() / width;
    let mut neighbours = [None; 4];
    if i > 0 {
        neighbours[0] = Some(p - 1);
    }
    if i + 1 < width {
        neighbours[1] = Some(p + 1);
    }
    if j > 0 {
        neighbours[2] = Some(p - width);
    }
    if j + 1 < height {
        neighbours[3] = Some(p + width);
    }
    neighbours.iter().flatten().any(|&q| {
        let dq = depth[q];
        dq > 0.0 && f64::from((dq - d).abs()) > EDGE_JUMP_M
    })
}

/// The depth image (camera z, metres, 0 = missing) a Kinect would record of `frame`, rendered
/// from `meshes` through `camera`.
pub(crate) fn kinect_depth(
    frame: &DepthFrame,
    meshes: &[MeshRef],
    camera: &Pinhole,
    noise: DepthNoise,
    rng: &mut ChaCha8Rng,
) -> Vec<f32> {
    if noise == DepthNoise::Off {
        return frame.depth_m.clone();
    }
    let max_theta = MAX_INCIDENCE_DEG.to_radians();
    let w = frame.width;
    let mut out = vec![0.0f32; frame.depth_m.len()];
    for (p, (&d, o)) in frame.depth_m.iter().zip(out.iter_mut()).enumerate() {
        let z = f64::from(d);
        if d <= 0.0 || frame.object[p] == NONE || !(MIN_RANGE_M..=MAX_RANGE_M).contains(&z) {
            continue;
        }
        let Some(theta) = incidence_rad(frame, meshes, camera, p % w, p / w) else {
            continue;
        };
        if theta > max_theta || at_edge(&frame.depth_m, w, p, d) {
            continue;
        }
        let noisy = z + axial_sigma_m(z, theta) * normal(rng);
        *o = if noisy > 0.0 { noisy as f32 } else { 0.0 };
    }
    out
}
