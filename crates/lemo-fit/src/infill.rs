//! Stage 3's use of the contact-aware infilling prior (docs/method.md §6.4): for one window, build the
//! masked `local_markers_4chan` input from the window's initial markers, fine-tune a fresh copy of
//! the pretrained network on the visible entries, and decode its output into infilled world
//! markers and foot-contact labels.

use glam::DVec3;
use lemo_body::MarkerMask;
use lemo_motion::repr::{self, ContactRows, Facing, Image, LOCAL_ROWS, N_SSM2, Points};
use lemo_prior::nets::InfillAe;
use lemo_prior::train::{Adam, trainable};
use tch::nn::VarStore;
use tch::{Device, Kind, Tensor};

use crate::error::{FitError, Result};
use crate::objective::InfillTargets;
use crate::problem::InfillPrior;

fn image_tensor(img: &Image, device: Device) -> Tensor {
    let d: Vec<f32> = img.data.iter().map(|&x| x as f32).collect();
    Tensor::from_slice(&d)
        .reshape([1, img.channels as i64, img.rows as i64, img.cols as i64])
        .to_device(device)
}

/// What the fine-tuning did.
#[derive(Clone, Debug, PartialEq)]
pub struct FinetuneLog {
    /// Masked L1 reconstruction loss before each step and after the last.
    pub losses: Vec<f64>,
}

/// Infilled targets for a window: `markers` `[T, 67, 3]` and `pelvis` `[T, 3]` world (the window's
/// initial motion), `hips0` the frame-0 left/right hip joints, `visible` `[T·67]`.
/// Returns `None` when no marker is occluded in the window (LEMO adds no infilling terms then).
#[allow(clippy::too_many_arguments)]
pub fn targets(
    prior: &InfillPrior,
    markers: &[f64],
    pelvis: &[DVec3],
    hips0: [DVec3; 2],
    visible: &[bool],
    steps: usize,
    lr: f64,
    device: Device,
) -> Result<Option<(InfillTargets, FinetuneLog)>> {
    let t_n = pelvis.len();
    if visible.iter().all(|&v| v) {
        return Ok(None);
    }
    let pts = Points::new(t_n, N_SSM2, markers.to_vec(), "window markers")?;
    let r = repr::local_markers_4chan(pelvis, &pts, hips0[0], hips0[1], Facing::LEMO_TRAINING)?;
    let w = r.cols();
    let mask = MarkerMask {
        frames: t_n,
        markers: N_SSM2,
        visible: visible.to_vec(),
    };
    let mut input = r.normalised(&prior.stats);
    repr::mask_local_image(&mask, &mut input)?;
    let mut ones = Image::zeros(4, LOCAL_ROWS, w);
    for v in &mut ones.data {
        *v = 1.0;
    }
    repr::mask_local_image(&mask, &mut ones)?;
    let x = image_tensor(&input.reflect_pad(8, 8, 1, 1)?, device);
    let m = image_tensor(&ones.reflect_pad(8, 8, 1, 1)?, device).narrow(1, 0, 1);
    let rows = (LOCAL_ROWS + 2) as i64;
    // loss mask: visible entries of channel 0, without the 4 contact rows and the bottom pad row
    let m = m.narrow(2, 0, rows - 5).gt(0.5);
    let count = m.to_kind(Kind::Float).sum(Kind::Float).clamp_min(1.0);
    let x0 = x.narrow(1, 0, 1).narrow(2, 0, rows - 5);

    let mut vs = VarStore::new(device);
    let net = InfillAe::new(&vs.root());
    prior
        .weights
        .load_into(&mut vs, "infilling prior", |_| false)?;
    let params = trainable(&vs);
    let mut adam = Adam::new(lr);
    let loss_of = |out: &Tensor| -> Tensor {
        let d = (out.narrow(1, 0, 1).narrow(2, 0, rows - 5) - &x0).abs();
        d.where_self(&m, &d.zeros_like()).sum(Kind::Float) / &count
    };
    let mut losses = Vec::with_capacity(steps + 1);
    for _ in 0..steps {
        Adam::zero_grad(&params);
        let loss = loss_of(&net.forward(&x)?);
        let v = loss.double_value(&[]);
        if !v.is_finite() {
            return Err(FitError::NonFinite {
                what: "infilling fine-tuning loss".into(),
                value: v,
            });
        }
        losses.push(v);
        loss.backward();
        adam.update(&params);
    }
    let out = tch::no_grad(|| net.forward(&x))?;
    losses.push(tch::no_grad(|| loss_of(&out)).double_value(&[]));
    // un-pad → [208, W]; the global channels come from the input (docs/method.md §6.4, step 8)
    let out = out
        .narrow(2, 1, LOCAL_ROWS as i64)
        .narrow(3, 8, w as i64)
        .reshape([-1])
        .to_kind(Kind::Double)
        .to_device(Device::Cpu);
    let out: Vec<f64> = Vec::try_from(&out)?;
    let plain = r.normalised(&prior.stats);
    let mut img = plain.clone();
    img.data[..LOCAL_ROWS * w].copy_from_slice(&out);
    let decoded =
        repr::decode_local_markers(&img, r.rot_0_pivot, &prior.stats, ContactRows::Logits)?;
    let world = decoded.to_world(&r.frame, r.z_transl);
    let mut tgt = Vec::with_capacity(w * N_SSM2 * 3);
    for t in 0..w {
        for k in 0..N_SSM2 {
            tgt.extend_from_slice(&world.get(t, k + 1).to_array());
        }
    }
    let occluded: Vec<bool> = (0..w * N_SSM2).map(|i| !visible[i]).collect();
    let contacts: Vec<f32> = decoded
        .contacts
        .iter()
        .flat_map(|c| c.map(|b| if b { 1.0 } else { 0.0 }))
        .collect();
    let tgt: Vec<f32> = tgt.iter().map(|&x| x as f32).collect();
    let wi = w as i64;
    Ok(Some((
        InfillTargets {
            markers: Tensor::from_slice(&tgt)
                .reshape([wi, N_SSM2 as i64, 3])
                .to_device(device),
            occluded: Tensor::from_slice(&occluded)
                .reshape([wi, N_SSM2 as i64])
                .to_device(device),
            contacts: Tensor::from_slice(&contacts)
                .reshape([wi, 4])
                .to_device(device),
        },
        FinetuneLog { losses },
    )))
}
