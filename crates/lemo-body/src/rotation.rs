//! Differentiable, batched rotation conversions on tch tensors, and glam versions for CPU
//! geometry.
//!
//! Conventions:
//! - axis-angle `[..., 3]`: direction = axis, norm = angle in radians;
//! - matrices `[..., 3, 3]` act on column vectors;
//! - 6D `[..., 6]` = the first two **columns** of the matrix, flattened row-major
//!   (`[R00, R01, R10, R11, R20, R21]`), as LEMO and VPoser use it;
//! - quaternions `[..., 4]` are `(w, x, y, z)`, scalar first.

use tch::{Kind, Tensor};

/// Rodrigues' formula with the `smplx` epsilon convention: the angle is `‖aa + 1e-8‖` (the epsilon
/// is added to every component before the norm), so that the result and its gradient at zero match
/// `smplx.lbs.batch_rodrigues` exactly.
pub fn axis_angle_to_matrix(aa: &Tensor) -> Tensor {
    let shape = aa.size();
    let flat = aa.reshape([-1, 3]);
    let angle = (&flat + 1e-8).norm_scalaropt_dim(2, [1], true); // [N,1]
    let dir = &flat / &angle;
    let cos = angle.cos().unsqueeze(-1); // [N,1,1]
    let sin = angle.sin().unsqueeze(-1);
    let k = skew(&dir); // [N,3,3]
    let eye = Tensor::eye(3, (flat.kind(), flat.device())).unsqueeze(0);
    let kk = k.matmul(&k);
    let r = eye + &sin * &k + (-&cos + 1.0) * kk;
    let mut out_shape: Vec<i64> = shape[..shape.len() - 1].to_vec();
    out_shape.extend([3, 3]);
    r.reshape(out_shape)
}

/// Skew-symmetric (cross-product) matrices of vectors `[N, 3]` → `[N, 3, 3]`.
pub fn skew(v: &Tensor) -> Tensor {
    let x = v.select(-1, 0);
    let y = v.select(-1, 1);
    let z = v.select(-1, 2);
    let zero = x.zeros_like();
    Tensor::stack(
        &[&zero, &(-&z), &y, &z, &zero, &(-&x), &(-&y), &x, &zero],
        -1,
    )
    .reshape([-1, 3, 3])
}

/// Gram–Schmidt 6D → matrix (Zhou et al.): columns `b1 = n(c0)`, `b2 = n(c1 − (b1·c1) b1)`,
/// `b3 = b1 × b2`, where `c0 = (x0, x2, x4)` and `c1 = (x1, x3, x5)`.
pub fn rot6d_to_matrix(x: &Tensor) -> Tensor {
    let shape = x.size();
    let m = x.reshape([-1, 3, 2]);
    let c0 = m.select(2, 0);
    let c1 = m.select(2, 1);
    let b1 = normalize(&c0);
    let dot = (&b1 * &c1).sum_dim_intlist([-1].as_slice(), true, None::<Kind>);
    let b2 = normalize(&(&c1 - dot * &b1));
    let b3 = b1.cross(&b2, -1);
    let r = Tensor::stack(&[b1, b2, b3], -1);
    let mut out_shape: Vec<i64> = shape[..shape.len() - 1].to_vec();
    out_shape.extend([3, 3]);
    r.reshape(out_shape)
}

/// Matrix → 6D: the first two columns, flattened row-major.
pub fn matrix_to_rot6d(r: &Tensor) -> Tensor {
    let shape = r.size();
    let six = r.narrow(-1, 0, 2).reshape([-1, 6]);
    let mut out_shape: Vec<i64> = shape[..shape.len() - 2].to_vec();
    out_shape.push(6);
    six.reshape(out_shape)
}

fn normalize(v: &Tensor) -> Tensor {
    // F.normalize semantics: v / max(‖v‖, 1e-12)
    let n = v.norm_scalaropt_dim(2, [-1], true).clamp_min(1e-12);
    v / n
}

/// Matrix → quaternion `(w, x, y, z)` with Shepperd's case selection (robust for every angle; the
/// sign is chosen so that the largest of |w|, |x|, |y|, |z| is taken from a square root of a
/// positive quantity). `w ≥ 0` is not enforced.
pub fn matrix_to_quaternion(r: &Tensor) -> Tensor {
    let shape = r.size();
    let m = r.reshape([-1, 3, 3]);
    let e = |i: i64, j: i64| m.select(1, i).select(1, j);
    let (m00, m01, m02) = (e(0, 0), e(0, 1), e(0, 2));
    let (m10, m11, m12) = (e(1, 0), e(1, 1), e(1, 2));
    let (m20, m21, m22) = (e(2, 0), e(2, 1), e(2, 2));
    // four candidate (unnormalised) quaternions, each accurate when its leading term is large
    let tw = &m00 + &m11 + &m22 + 1.0;
    let tx = &m00 - &m11 - &m22 + 1.0;
    let ty = -&m00 + &m11 - &m22 + 1.0;
    let tz = -&m00 - &m11 + &m22 + 1.0;
    let qw = Tensor::stack(
        &[tw.shallow_clone(), &m21 - &m12, &m02 - &m20, &m10 - &m01],
        -1,
    );
    let qx = Tensor::stack(
        &[&m21 - &m12, tx.shallow_clone(), &m10 + &m01, &m02 + &m20],
        -1,
    );
    let qy = Tensor::stack(
        &[&m02 - &m20, &m10 + &m01, ty.shallow_clone(), &m21 + &m12],
        -1,
    );
    let qz = Tensor::stack(
        &[&m10 - &m01, &m02 + &m20, &m21 + &m12, tz.shallow_clone()],
        -1,
    );
    let t = Tensor::stack(&[&tw, &tx, &ty, &tz], -1); // [N,4]
    let best = t.argmax(-1, true); // [N,1]
    let cands = Tensor::stack(&[qw, qx, qy, qz], 1); // [N,4(case),4]
    let q = cands
        .gather(1, &best.unsqueeze(-1).expand([-1, 1, 4], false), false)
        .squeeze_dim(1);
    let tbest = t.gather(1, &best, false).clamp_min(1e-30); // [N,1]
    let q = q * (tbest.sqrt().reciprocal() * 0.5);
    let mut out_shape: Vec<i64> = shape[..shape.len() - 2].to_vec();
    out_shape.push(4);
    q.reshape(out_shape)
}

/// Quaternion `(w, x, y, z)` (any norm > 0) → axis-angle with angle in `[0, π]`. Uses
/// `2·atan2(‖v‖, |w|)` and a series at small angles, so it is finite and differentiable at 0.
pub fn quaternion_to_axis_angle(q: &Tensor) -> Tensor {
    let shape = q.size();
    let q = q.reshape([-1, 4]);
    // canonical hemisphere w >= 0 (q and -q are the same rotation)
    let sign = q.select(1, 0).sign() + q.select(1, 0).eq(0.0).to_kind(q.kind());
    let q = q * sign.unsqueeze(-1);
    let w = q.select(1, 0);
    let v = q.narrow(1, 1, 3);
    let sin_half_sq = (&v * &v).sum_dim_intlist([-1].as_slice(), false, None::<Kind>);
    let small = sin_half_sq.lt(1e-12);
    let sin_half = sin_half_sq
        .where_self(&small.logical_not(), &sin_half_sq.ones_like())
        .sqrt();
    let angle = sin_half.atan2(&w) * 2.0;
    // factor = angle / sin(angle/2); near 0: 2 / w (first-order series, w ≈ ‖q‖)
    let factor_big = &angle / &sin_half;
    let factor_small = w.reciprocal() * 2.0;
    let factor = factor_small.where_self(&small, &factor_big);
    let aa = v * factor.unsqueeze(-1);
    let mut out_shape: Vec<i64> = shape[..shape.len() - 1].to_vec();
    out_shape.push(3);
    aa.reshape(out_shape)
}

/// Matrix → axis-angle (via [`matrix_to_quaternion`]); robust at 0 and π.
pub fn matrix_to_axis_angle(r: &Tensor) -> Tensor {
    quaternion_to_axis_angle(&matrix_to_quaternion(r))
}

/// Axis-angle → unit quaternion `(w, x, y, z)`.
pub fn axis_angle_to_quaternion(aa: &Tensor) -> Tensor {
    let angle = (aa * aa)
        .sum_dim_intlist([-1].as_slice(), true, None::<Kind>)
        .clamp_min(1e-24)
        .sqrt();
    let half = &angle * 0.5;
    let w = half.cos();
    let s = half.sin() / &angle;
    Tensor::cat(&[w, aa * s], -1)
}

/// Unit quaternion `(w, x, y, z)` → matrix.
pub fn quaternion_to_matrix(q: &Tensor) -> Tensor {
    let shape = q.size();
    let q = normalize(&q.reshape([-1, 4]));
    let (w, x, y, z) = (
        q.select(1, 0),
        q.select(1, 1),
        q.select(1, 2),
        q.select(1, 3),
    );
    let r = Tensor::stack(
        &[
            (&y * &y + &z * &z) * -2.0 + 1.0,
            (&x * &y - &w * &z) * 2.0,
            (&x * &z + &w * &y) * 2.0,
            (&x * &y + &w * &z) * 2.0,
            (&x * &x + &z * &z) * -2.0 + 1.0,
            (&y * &z - &w * &x) * 2.0,
            (&x * &z - &w * &y) * 2.0,
            (&y * &z + &w * &x) * 2.0,
            (&x * &x + &y * &y) * -2.0 + 1.0,
        ],
        -1,
    );
    let mut out_shape: Vec<i64> = shape[..shape.len() - 1].to_vec();
    out_shape.extend([3, 3]);
    r.reshape(out_shape)
}

/// Hamilton product `a ⊗ b` of quaternions `(w, x, y, z)`.
pub fn quaternion_multiply(a: &Tensor, b: &Tensor) -> Tensor {
    let (aw, ax, ay, az) = (
        a.select(-1, 0),
        a.select(-1, 1),
        a.select(-1, 2),
        a.select(-1, 3),
    );
    let (bw, bx, by, bz) = (
        b.select(-1, 0),
        b.select(-1, 1),
        b.select(-1, 2),
        b.select(-1, 3),
    );
    Tensor::stack(
        &[
            &aw * &bw - &ax * &bx - &ay * &by - &az * &bz,
            &aw * &bx + &ax * &bw + &ay * &bz - &az * &by,
            &aw * &by - &ax * &bz + &ay * &bw + &az * &bx,
            &aw * &bz + &ax * &by - &ay * &bx + &az * &bw,
        ],
        -1,
    )
}

/// CPU geometry with glam (f64), column-vector convention (`p_parent = R · p_child`): the one
/// rotation module of the project for CPU code (axis-angle, quaternions, Euler channels of mocap
/// files, slerp, orthonormal frames).
pub mod cpu {
    use glam::{DMat3, DQuat, DVec3};

    /// Axis-angle → matrix (exact Rodrigues; identity at zero).
    pub fn axis_angle_to_mat3(aa: DVec3) -> DMat3 {
        let angle = aa.length();
        if angle < 1e-15 {
            return DMat3::IDENTITY;
        }
        DMat3::from_axis_angle(aa / angle, angle)
    }

    /// Matrix → axis-angle, angle in `[0, π]` (via the quaternion; robust at 0 and π).
    pub fn mat3_to_axis_angle(m: DMat3) -> DVec3 {
        quat_to_axis_angle(DQuat::from_mat3(&m))
    }

    /// Quaternion → axis-angle, angle in `[0, π]`.
    pub fn quat_to_axis_angle(q: DQuat) -> DVec3 {
        let q = if q.w < 0.0 { -q } else { q }.normalize();
        let v = DVec3::new(q.x, q.y, q.z);
        let s = v.length();
        if s < 1e-12 {
            return v * 2.0;
        }
        let angle = 2.0 * s.atan2(q.w);
        v * (angle / s)
    }

    /// Axis-angle → quaternion.
    pub fn axis_angle_to_quat(aa: DVec3) -> DQuat {
        let angle = aa.length();
        if angle < 1e-15 {
            return DQuat::IDENTITY;
        }
        DQuat::from_axis_angle(aa / angle, angle)
    }

    /// Spherical interpolation between two axis-angle rotations (shortest path), `s` in `[0, 1]`.
    pub fn slerp_axis_angle(a: DVec3, b: DVec3, s: f64) -> DVec3 {
        let qa = axis_angle_to_quat(a);
        let mut qb = axis_angle_to_quat(b);
        if qa.dot(qb) < 0.0 {
            qb = -qb;
        }
        quat_to_axis_angle(qa.slerp(qb, s))
    }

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

        /// Parses `x`/`X`, `y`/`Y`, `z`/`Z`.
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
        /// BVH: `R = R(a₁)·R(a₂)·R(a₃)` for channels listed a₁ a₂ a₃ (intrinsic, first listed
        /// outermost).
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
        fn axis_angle_round_trip_slerp_and_frames() {
            let aa = DVec3::new(0.4, -1.2, 2.0);
            let back = mat3_to_axis_angle(axis_angle_to_mat3(aa));
            assert!((aa - back).length() < 1e-12);
            let mid = slerp_axis_angle(DVec3::ZERO, DVec3::new(0.0, 0.0, 1.0), 0.5);
            assert!((mid.z - 0.5).abs() < 1e-12);
            let f = frame_alignment((DVec3::X, DVec3::Y), (DVec3::Y, DVec3::Z));
            assert!((f * DVec3::X - DVec3::Y).length() < 1e-12);
            assert!((f * DVec3::Y - DVec3::Z).length() < 1e-12);
            let r = axis_angle_to_mat3(DVec3::new(0.0, 0.3, 0.0));
            assert!((angle_between(DMat3::IDENTITY, r) - 0.3).abs() < 1e-12);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::Device;

    fn rand_aa(n: i64, scale: f64) -> Tensor {
        Tensor::randn([n, 3], (Kind::Double, Device::Cpu)) * scale
    }

    fn max_abs(t: &Tensor) -> f64 {
        t.abs().max().double_value(&[])
    }

    #[test]
    fn round_trips() {
        tch::manual_seed(1);
        let aa = rand_aa(200, 1.0);
        let r = axis_angle_to_matrix(&aa);
        // orthonormal
        let rtr = r.transpose(-1, -2).matmul(&r) - Tensor::eye(3, (Kind::Double, Device::Cpu));
        // not exactly orthonormal: the smplx epsilon is added to the vector before the norm
        assert!(max_abs(&rtr) < 1e-7);
        // angles within (0, π): aa → R → aa returns aa (wrap-free sample)
        let mask = aa.norm_scalaropt_dim(2, [1], false).lt(3.0);
        let back = matrix_to_axis_angle(&r);
        let err = (&back - &aa).norm_scalaropt_dim(2, [1], false) * mask.to_kind(Kind::Double);
        assert!(max_abs(&err) < 1e-7, "{}", max_abs(&err));
        // 6D
        // 6D: Gram–Schmidt of an orthonormal matrix's columns is the matrix itself (r is
        // orthonormal to ~1e-8 only, so compare after one projection)
        let r2 = rot6d_to_matrix(&matrix_to_rot6d(&r));
        assert!(max_abs(&(&r2 - &r)) < 1e-7);
        let r3 = rot6d_to_matrix(&matrix_to_rot6d(&r2));
        assert!(max_abs(&(&r3 - &r2)) < 1e-12);
        // quaternion
        let r3 = quaternion_to_matrix(&axis_angle_to_quaternion(&aa));
        assert!(max_abs(&(&r3 - &r)) < 1e-7);
    }

    #[test]
    fn matrix_to_axis_angle_is_robust_at_zero_and_pi() {
        let eye = Tensor::eye(3, (Kind::Double, Device::Cpu)).unsqueeze(0);
        let aa = matrix_to_axis_angle(&eye);
        assert!(max_abs(&aa) < 1e-12);
        for axis in [
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, 0.0, 1.0],
            [0.6, 0.0, 0.8],
        ] {
            let a = Tensor::from_slice(&axis).reshape([1, 3]) * std::f64::consts::PI;
            let r = axis_angle_to_matrix(&a);
            let back = matrix_to_axis_angle(&r);
            let r_back = axis_angle_to_matrix(&back);
            assert!(max_abs(&(&r_back - &r)) < 1e-6, "axis {axis:?}");
            let ang = back.norm().double_value(&[]);
            assert!((ang - std::f64::consts::PI).abs() < 1e-6);
        }
        // gradient through identity is finite
        let x = Tensor::zeros([1, 3], (Kind::Double, Device::Cpu)).set_requires_grad(true);
        let r = axis_angle_to_matrix(&x);
        let aa = matrix_to_axis_angle(&r);
        aa.sum(Kind::Double).backward();
        let g = x.grad();
        assert!(g.isfinite().all().int64_value(&[]) == 1);
    }

    #[test]
    #[allow(clippy::approx_constant)] // LEMO's initial orientation is written with 3.14
    fn lemo_6d_layout() {
        // aa (0, 1.6, 3.14) has 6D (−0.9277, 0.3326, −0.3326, −0.5304, 0.1695, 0.7798) (docs/method.md §4.3)
        let aa = Tensor::from_slice(&[0.0f64, 1.6, 3.14]).reshape([1, 3]);
        let six = matrix_to_rot6d(&axis_angle_to_matrix(&aa));
        let want = Tensor::from_slice(&[-0.9277f64, 0.3326, -0.3326, -0.5304, 0.1695, 0.7798])
            .reshape([1, 6]);
        assert!(max_abs(&(six - want)) < 1e-4);
    }

    #[test]
    fn glam_versions_agree_with_tensors() {
        let v = glam::DVec3::new(0.3, -1.2, 0.7);
        let m = cpu::axis_angle_to_mat3(v);
        let t = axis_angle_to_matrix(&Tensor::from_slice(&[v.x, v.y, v.z]).reshape([1, 3]));
        for i in 0..3 {
            for j in 0..3 {
                let a = m.col(j)[i];
                let b = t.double_value(&[0, i as i64, j as i64]);
                assert!((a - b).abs() < 1e-7);
            }
        }
        let back = cpu::mat3_to_axis_angle(m);
        assert!((back - v).length() < 1e-12);
    }
}
