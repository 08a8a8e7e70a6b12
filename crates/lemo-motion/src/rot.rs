//! Rotation helpers in f64 (glam), column-vector convention: `p_parent = R · p_child`.

use glam::{DMat3, DQuat, DVec3};

/// A rotation axis of an Euler channel.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Axis {
    X,
    Y,
    Z,
}

impl Axis {
    pub fn unit(self) -> DVec3 {
        match self {
            Axis::X => DVec3::X,
            Axis::Y => DVec3::Y,
            Axis::Z => DVec3::Z,
        }
    }
    /// Parses `x`/`X`.
    pub fn from_letter(c: char) -> Option<Axis> {
        match c.to_ascii_lowercase() {
            'x' => Some(Axis::X),
            'y' => Some(Axis::Y),
            'z' => Some(Axis::Z),
            _ => None,
        }
    }
}

/// How a listed sequence of Euler angles composes into one rotation.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EulerConvention {
    /// BVH: `R = R(a₁)·R(a₂)·R(a₃)` for channels listed a₁ a₂ a₃ (intrinsic, first listed outermost).
    IntrinsicListed,
    /// ASF/AMC: the listed order is the order of application about fixed axes:
    /// `R = R(a₃)·R(a₂)·R(a₁)` (the first listed is applied first).
    ExtrinsicListed,
}

/// Rotation about one axis by `angle_rad`.
pub fn axis_rotation(axis: Axis, angle_rad: f64) -> DMat3 {
    match axis {
        Axis::X => DMat3::from_rotation_x(angle_rad),
        Axis::Y => DMat3::from_rotation_y(angle_rad),
        Axis::Z => DMat3::from_rotation_z(angle_rad),
    }
}

/// Composes Euler angles (radians) given with their axes, in `convention`.
pub fn euler(axes: &[Axis], angles_rad: &[f64], convention: EulerConvention) -> DMat3 {
    let mut r = DMat3::IDENTITY;
    for (&a, &ang) in axes.iter().zip(angles_rad) {
        let m = axis_rotation(a, ang);
        r = match convention {
            EulerConvention::IntrinsicListed => r * m,
            EulerConvention::ExtrinsicListed => m * r,
        };
    }
    r
}

/// Axis-angle (rotation vector, radians) → matrix.
pub fn aa_to_mat(aa: [f64; 3]) -> DMat3 {
    DMat3::from_quat(DQuat::from_scaled_axis(DVec3::from_array(aa)))
}

/// Matrix → axis-angle with angle in [0, π].
pub fn mat_to_aa(m: DMat3) -> [f64; 3] {
    let q = DQuat::from_mat3(&m).normalize();
    let q = if q.w < 0.0 { -q } else { q };
    q.to_scaled_axis().to_array()
}

/// Spherical interpolation between two axis-angle rotations (shortest path).
pub fn slerp_aa(a: [f64; 3], b: [f64; 3], s: f64) -> [f64; 3] {
    let qa = DQuat::from_scaled_axis(DVec3::from_array(a));
    let mut qb = DQuat::from_scaled_axis(DVec3::from_array(b));
    if qa.dot(qb) < 0.0 {
        qb = -qb;
    }
    let q = qa.slerp(qb, s).normalize();
    let q = if q.w < 0.0 { -q } else { q };
    q.to_scaled_axis().to_array()
}

/// The rotation that maps the orthonormal frame built from (`primary`, `secondary`) of `from`
/// onto the one of `to` (Gram–Schmidt; `secondary` only fixes the twist about `primary`).
pub fn frame_alignment(from: (DVec3, DVec3), to: (DVec3, DVec3)) -> DMat3 {
    frame(to.0, to.1) * frame(from.0, from.1).transpose()
}

/// Orthonormal frame with first column along `a` and second column in the plane of `a`, `b`.
pub fn frame(a: DVec3, b: DVec3) -> DMat3 {
    let e1 = a.normalize();
    let e2 = (b - e1 * e1.dot(b)).normalize();
    DMat3::from_cols(e1, e2, e1.cross(e2))
}

/// Angle in radians between two rotation matrices.
pub fn angle_between(a: DMat3, b: DMat3) -> f64 {
    let r = a.transpose() * b;
    let c = ((r.x_axis.x + r.y_axis.y + r.z_axis.z - 1.0) * 0.5).clamp(-1.0, 1.0);
    c.acos()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn euler_conventions_compose_in_opposite_orders() {
        let axes = [Axis::Z, Axis::Y, Axis::X];
        let ang = [0.3, -0.7, 1.1];
        let rz = DMat3::from_rotation_z(0.3);
        let ry = DMat3::from_rotation_y(-0.7);
        let rx = DMat3::from_rotation_x(1.1);
        let i = euler(&axes, &ang, EulerConvention::IntrinsicListed);
        let e = euler(&axes, &ang, EulerConvention::ExtrinsicListed);
        assert!((i - rz * ry * rx).abs_diff_eq(DMat3::ZERO, 1e-12));
        assert!((e - rx * ry * rz).abs_diff_eq(DMat3::ZERO, 1e-12));
    }

    #[test]
    fn axis_angle_round_trip_and_slerp() {
        let aa = [0.4, -1.2, 2.0];
        let back = mat_to_aa(aa_to_mat(aa));
        for k in 0..3 {
            assert!((aa[k] - back[k]).abs() < 1e-12);
        }
        let mid = slerp_aa([0.0, 0.0, 0.0], [0.0, 0.0, 1.0], 0.5);
        assert!((mid[2] - 0.5).abs() < 1e-12);
        let f = frame_alignment((DVec3::X, DVec3::Y), (DVec3::Y, DVec3::Z));
        assert!((f * DVec3::X - DVec3::Y).length() < 1e-12);
        assert!((f * DVec3::Y - DVec3::Z).length() < 1e-12);
    }
}
