//! `E_smooth` (docs/method.md §4.1) and the `global_markers` velocity image (§3.3), differentiable
//! with respect to the markers; the canonical frame (from joints of frame 0) and its origin (marker 0
//! of frame 0) are detached, as in LEMO.

use std::path::{Path, PathBuf};

use tch::nn::VarStore;
use tch::{Device, Kind, Tensor};

use crate::nets::SmoothPrior;
use crate::{PriorError, Result, check_shape};

/// Number of `SSM2_withhand` markers the smoothness prior sees.
pub const SMOOTH_MARKERS: i64 = 81;
/// Reflect padding (left, right, top, bottom) of both priors: time ±8, rows ±1.
pub const PAD: [i64; 4] = [8, 8, 1, 1];

/// Normalisation statistics of the smoothness prior (`preprocess_stats_smooth_withHand_global_markers.npz`).
#[derive(Debug)]
pub struct SmoothStats {
    /// `[243]`
    pub xmean: Tensor,
    /// `[243]`
    pub xstd: Tensor,
}

impl SmoothStats {
    /// Reads `Xmean` `[1, 1, 243]` (or `[243]`) and `Xstd` `[243]` (or a scalar).
    pub fn load(path: &Path, device: Device) -> Result<SmoothStats> {
        let npz = lemo_io::Npz::open(path)?;
        let d = (SMOOTH_MARKERS * 3) as usize;
        let mean = match npz.get("Xmean")?.shape.len() {
            3 => {
                npz.f64(
                    "Xmean",
                    &[
                        lemo_io::Dim::Is(1),
                        lemo_io::Dim::Is(1),
                        lemo_io::Dim::Is(d),
                    ],
                )?
                .1
            }
            _ => npz.f64("Xmean", &[lemo_io::Dim::Is(d)])?.1,
        };
        let std = match npz.get("Xstd")?.shape.len() {
            0 => vec![npz.scalar("Xstd")?; d],
            _ => npz.f64("Xstd", &[lemo_io::Dim::Is(d)])?.1,
        };
        // the statistics are used in float32: a value must stay finite, and a deviation
        // positive, there (1e300 would become infinity, 1e-300 zero)
        if let Some((i, m)) = mean
            .iter()
            .enumerate()
            .find(|(_, m)| !(**m as f32).is_finite())
        {
            return Err(PriorError::Invalid {
                what: format!("{}: Xmean[{i}]", path.display()),
                message: format!("{m} is beyond the float32 range"),
            });
        }
        if let Some((i, s)) = std
            .iter()
            .enumerate()
            .find(|(_, s)| !((**s as f32).is_finite() && (**s as f32) >= f32::MIN_POSITIVE))
        {
            return Err(PriorError::Invalid {
                what: format!("{}: Xstd[{i}]", path.display()),
                message: format!("must be a positive float32 number, got {s}"),
            });
        }
        let to = |v: &[f64]| Tensor::from_slice(v).to_kind(Kind::Float).to_device(device);
        Ok(SmoothStats {
            xmean: to(&mean),
            xstd: to(&std),
        })
    }
}

/// The canonical frame of docs/method.md §3.2 from joints of frame 0 `[>=3, 3]`: columns x̂ (right), ŷ (forward),
/// ẑ (up), as a `[3, 3]` matrix. Detached.
pub fn canonical_rotation(j0: &Tensor) -> Tensor {
    let j0 = j0.detach();
    let x = j0.get(2) - j0.get(1);
    let mask = Tensor::from_slice(&[1.0f64, 1.0, 0.0])
        .to_kind(x.kind())
        .to_device(x.device());
    let x = &x * mask;
    let x = &x / x.norm().clamp_min(1e-12);
    let z = Tensor::from_slice(&[0.0f64, 0.0, 1.0])
        .to_kind(x.kind())
        .to_device(x.device());
    let y = z.linalg_cross(&x, -1);
    let y = &y / y.norm().clamp_min(1e-12);
    Tensor::stack(&[x, y, z], 1)
}

/// The fewest frames `E_smooth` takes: its reflect padding by 8 along time needs more than 8
/// velocity columns.
pub const MIN_FRAMES: usize = 10;

fn check_inputs(markers: &Tensor, joints: &Tensor) -> Result<()> {
    check_shape(
        markers,
        "markers [T, 81, 3]",
        &[None, Some(SMOOTH_MARKERS), Some(3)],
    )?;
    check_shape(joints, "joints [T, >=3, 3]", &[None, None, Some(3)])?;
    let (t, tj, nj) = (markers.size()[0], joints.size()[0], joints.size()[1]);
    if nj < 3 {
        return Err(PriorError::InputShape {
            what: "joints (pelvis, left hip, right hip needed)".into(),
            expected: "[T, >=3, 3]".into(),
            found: joints.size(),
        });
    }
    if tj != t {
        return Err(PriorError::InputShape {
            what: "joints (frame count must equal the markers')".into(),
            expected: format!("[{t}, _, 3]"),
            found: joints.size(),
        });
    }
    // reflect padding by 8 along time needs T−1 > 8 velocity columns
    if t < MIN_FRAMES as i64 {
        return Err(PriorError::InputShape {
            what: "markers (at least 10 frames for the reflect padding)".into(),
            expected: "[T >= 10, 81, 3]".into(),
            found: markers.size(),
        });
    }
    Ok(())
}

/// The padded, normalised velocity image of docs/method.md §3.3: markers `[T, 81, 3]`, joints `[T, >=3, 3]` →
/// `[1, 1, 245, T+15]` (f32).
pub fn velocity_image(markers: &Tensor, joints: &Tensor, stats: &SmoothStats) -> Result<Tensor> {
    check_inputs(markers, joints)?;
    let m = markers.to_kind(Kind::Float);
    let j0 = joints.get(0).to_kind(Kind::Float);
    let t = m.size()[0];
    let r = canonical_rotation(&j0);
    let o = m.get(0).get(0).detach();
    let local = (m - o).matmul(&r); // [T, 81, 3]
    let x = local.reshape([t, SMOOTH_MARKERS * 3]);
    let x = (x - &stats.xmean) / &stats.xstd;
    let img = x.transpose(0, 1).unsqueeze(0).unsqueeze(0); // [1,1,243,T]
    let v = img.narrow(3, 1, t - 1) - img.narrow(3, 0, t - 1);
    Ok(v.reflection_pad2d(PAD))
}

/// Mean squared first time difference of a latent map `[B, C, H, W]`.
pub fn latent_time_diff_sq(z: &Tensor) -> Tensor {
    let w = z.size()[3];
    (z.narrow(3, 1, w - 1) - z.narrow(3, 0, w - 1))
        .square()
        .mean(Kind::Float)
}

/// The frozen smoothness-prior encoder with its statistics.
#[derive(Debug)]
pub struct SmoothEnergy {
    pub vs: VarStore,
    pub prior: SmoothPrior,
    pub stats: SmoothStats,
}

impl SmoothEnergy {
    /// `weights`: one or more files holding `enc_blc*` (an `Enc_last_model.npz` or a `.safetensors`
    /// with encoder tensors; `dec_blc*` tensors in the same files are ignored).
    pub fn load(weights: &[PathBuf], stats: &Path, device: Device) -> Result<SmoothEnergy> {
        let mut vs = VarStore::new(device);
        let prior = SmoothPrior::encoder_only(&vs.root(), 64)?;
        let nt = crate::checkpoint::NamedTensors::read_all(weights)?;
        nt.load_into(&mut vs, "smoothness-prior encoder (z = 64)", |n| {
            n.starts_with("dec_blc")
        })?;
        vs.freeze();
        Ok(SmoothEnergy {
            vs,
            prior,
            stats: SmoothStats::load(stats, device)?,
        })
    }

    /// `E_smooth` as a scalar tensor, differentiable w.r.t. `markers` (world metres `[T, 81, 3]`).
    pub fn energy(&self, markers: &Tensor, joints: &Tensor) -> Result<Tensor> {
        let v = velocity_image(markers, joints, &self.stats)?;
        let z = self.prior.encode(&v)?;
        Ok(latent_time_diff_sq(&z))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lemo() -> PathBuf {
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/lemo")
    }

    /// Statistics beyond the float32 range (a mean of 1e300, a deviation of 1e-300) are refused
    /// naming the file and the entry: they used to load as infinity and zero.
    #[test]
    fn stats_beyond_float32_are_refused() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("stats.npz");
        let write = |mean: f64, std: f64| {
            let mut w = lemo_io::NpzWriter::new();
            let mut m = vec![0.1; 243];
            m[5] = mean;
            let mut s = vec![0.5; 243];
            s[7] = std;
            w.add("Xmean", lemo_io::Array::f64(&[1, 1, 243], m))
                .add("Xstd", lemo_io::Array::f64(&[243], s));
            w.write(&path).expect("write");
        };
        write(0.1, 0.5);
        assert!(SmoothStats::load(&path, Device::Cpu).is_ok());
        write(1e300, 0.5);
        let e = SmoothStats::load(&path, Device::Cpu)
            .map(|_| ())
            .expect_err("mean")
            .to_string();
        assert!(
            e.contains("stats.npz: Xmean[5]") && e.contains("float32"),
            "{e}"
        );
        write(0.1, 1e-300);
        let e = SmoothStats::load(&path, Device::Cpu)
            .map(|_| ())
            .expect_err("std")
            .to_string();
        assert!(e.contains("stats.npz: Xstd[7]"), "{e}");
    }

    #[test]
    fn canonical_frame_is_right_forward_up() {
        // hips along world +y: right = +y, forward = ẑ × x̂ = −x
        let j0 =
            Tensor::from_slice(&[0.0f32, 0.0, 1.0, 0.0, -0.1, 0.9, 0.0, 0.1, 0.95]).reshape([3, 3]);
        let r = canonical_rotation(&j0);
        let want =
            Tensor::from_slice(&[0.0f32, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0]).reshape([3, 3]);
        assert!((r - want).abs().max().double_value(&[]) < 1e-6);
    }

    #[test]
    fn energy_is_invariant_to_world_pose_and_rejects_bad_shapes() {
        let l = lemo();
        let e = SmoothEnergy::load(
            &[l.join("smooth_prior/Enc_last_model.safetensors")],
            &l.join("preprocess_stats/preprocess_stats_smooth_withHand_global_markers.npz"),
            Device::Cpu,
        )
        .expect("load");
        let m = Tensor::randn([12, 81, 3], (Kind::Float, Device::Cpu)) * 0.2;
        let j = Tensor::randn([12, 3, 3], (Kind::Float, Device::Cpu)) * 0.2;
        let e0 = e.energy(&m, &j).expect("e").double_value(&[]);
        // yaw by 0.7 rad and translate: the canonical frame removes it
        let (c, s) = (0.7f32.cos(), 0.7f32.sin());
        let rz = Tensor::from_slice(&[c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0]).reshape([3, 3]);
        let sh = Tensor::from_slice(&[3.0f32, -2.0, 0.5]);
        let m2 = m.matmul(&rz.tr()) + &sh;
        let j2 = j.matmul(&rz.tr()) + &sh;
        let e1 = e.energy(&m2, &j2).expect("e").double_value(&[]);
        assert!((e0 - e1).abs() / e0 < 1e-3, "{e0} vs {e1}");
        assert!(e.energy(&m.narrow(1, 0, 67), &j).is_err());
        assert!(e.energy(&m, &j.narrow(1, 0, 2)).is_err());
        assert!(e.energy(&m.narrow(0, 0, 9), &j.narrow(0, 0, 9)).is_err());
        assert!(e.energy(&m, &j.narrow(0, 0, 11)).is_err());
    }
}
