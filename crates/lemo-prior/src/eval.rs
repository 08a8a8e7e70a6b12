//! How good a trained prior is, on held-out clips.
//!
//! * Infilling: occlude markers of normalised `local_markers_4chan` clips with real PROX occlusion
//!   masks, reconstruct them with the network and with per-marker linear interpolation in time
//!   (between the nearest visible frames; held constant before the first / after the last visible
//!   frame; the clip mean where a marker is never visible), and compare the errors in metres.
//!   The contact rows are scored too: the network's logits (contact iff > 0) against the clips'
//!   labels, separately for foot contacts whose input rows the mask hides (the foot's heel or toe
//!   occluded) and for those it shows.
//! * Smoothness: `E_smooth` of clean velocity images against the same clips with jittered
//!   positions.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use tch::{Kind, Tensor};

use lemo_metrics::ground::{ContactScores, contact_scores};

use crate::energy::{PAD, latent_time_diff_sq};
use crate::nets::{InfillAe, SmoothPrior};
use crate::train::MaskPool;
use crate::{Result, check_shape};

/// Mean marker errors (metres, in the clips' local frame) on the occluded entries.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct InfillComparison {
    pub infill_m: f64,
    pub linear_m: f64,
    /// Occluded (clip, marker, frame) entries compared.
    pub occluded: usize,
    pub clips: usize,
    /// Foot contacts (4 per frame: left heel, right heel, left toe, right toe) whose input rows
    /// the masks hide: what the prior must infer. None when the masks hide none.
    pub contact_hidden: Option<ContactScores>,
    /// Foot contacts whose labels are in the input. None when the masks hide all.
    pub contact_shown: Option<ContactScores>,
}

/// Predicted and true contacts, split by whether the mask hid the input row.
#[derive(Default)]
struct ContactTally {
    hidden: (Vec<bool>, Vec<bool>),
    shown: (Vec<bool>, Vec<bool>),
}

impl ContactTally {
    /// `logits`, `labels` and `mask` `[N, 4, W]`: the output's, the clips' and the mask's contact rows.
    fn add(&mut self, logits: &Tensor, labels: &Tensor, mask: &Tensor) -> Result<()> {
        let flat =
            |t: Tensor| -> Result<Vec<bool>> { Ok(Vec::try_from(&t.contiguous().reshape([-1]))?) };
        let pred = flat(logits.gt(0.0))?;
        let truth = flat(labels.gt(0.5))?;
        let shown = flat(mask.gt(0.5))?;
        for ((p, t), s) in pred.into_iter().zip(truth).zip(shown) {
            let side = if s { &mut self.shown } else { &mut self.hidden };
            side.0.push(p);
            side.1.push(t);
        }
        Ok(())
    }

    fn scores(&self) -> Result<(Option<ContactScores>, Option<ContactScores>)> {
        let score = |(pred, truth): &(Vec<bool>, Vec<bool>)| -> Result<Option<ContactScores>> {
            if pred.is_empty() {
                return Ok(None);
            }
            Ok(Some(contact_scores(pred, truth)?))
        };
        Ok((score(&self.hidden)?, score(&self.shown)?))
    }
}

/// `clips` `[N, 4, 208, W]` normalised (as `lemo prior dataset infill` writes), `marker_std` the
/// statistics' `Xstd_local[3..204]` (one per row; metres per normalised unit). Each clip is occluded
/// with `draws` masks from `masks` (seeded).
pub fn infill_vs_linear(
    net: &InfillAe,
    clips: &Tensor,
    masks: &MaskPool,
    draws: usize,
    seed: u64,
    marker_std: &[f64],
) -> Result<InfillComparison> {
    check_shape(clips, "infill clips", &[None, Some(4), Some(208), None])?;
    let (n, w) = (clips.size()[0], clips.size()[3]);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let std = Tensor::from_slice(marker_std)
        .to_kind(Kind::Float)
        .reshape([1, 201, 1]);
    let (mut e_net, mut e_lin, mut count) = (0.0, 0.0, 0usize);
    let mut tally = ContactTally::default();
    for _ in 0..draws {
        let mask = masks.draw(&mut rng, n as usize, w)?; // [N, 208, W]
        let x0 = clips.select(1, 0) * &mask;
        let x = Tensor::cat(&[x0.unsqueeze(1), clips.narrow(1, 1, 3)], 1).reflection_pad2d(PAD);
        let out = tch::no_grad(|| net.forward(&x))?
            .select(1, 0)
            .narrow(1, 1, 208)
            .narrow(2, 8, w);
        tally.add(
            &out.narrow(1, 204, 4),
            &clips.select(1, 0).narrow(1, 204, 4),
            &mask.narrow(1, 204, 4),
        )?;
        let gt = clips.select(1, 0).narrow(1, 3, 201);
        let pred = out.narrow(1, 3, 201);
        let lin = linear_fill(&gt, &mask.narrow(1, 3, 201))?;
        // per marker: Euclidean over its 3 rows, on frames where it is occluded
        let occ = mask
            .narrow(1, 3, 201)
            .reshape([n, 67, 3, w])
            .select(2, 0)
            .lt(0.5); // [N, 67, W]
        let dist = |p: &Tensor| {
            ((p - &gt) * &std)
                .reshape([n, 67, 3, w])
                .square()
                .sum_dim_intlist([2i64].as_slice(), false, Kind::Float)
                .sqrt()
        };
        let k = occ.to_kind(Kind::Float).sum(Kind::Float).double_value(&[]);
        e_net += (dist(&pred) * occ.to_kind(Kind::Float))
            .sum(Kind::Float)
            .double_value(&[]);
        e_lin += (dist(&lin) * occ.to_kind(Kind::Float))
            .sum(Kind::Float)
            .double_value(&[]);
        count += k as usize;
    }
    let c = count.max(1) as f64;
    let (contact_hidden, contact_shown) = tally.scores()?;
    Ok(InfillComparison {
        infill_m: e_net / c,
        linear_m: e_lin / c,
        occluded: count,
        clips: n as usize,
        contact_hidden,
        contact_shown,
    })
}

/// Per-row linear interpolation in time of the masked entries of `x` `[N, R, W]` (mask 0 = missing).
fn linear_fill(x: &Tensor, mask: &Tensor) -> Result<Tensor> {
    let s = x.size();
    let (n, r, w) = (s[0] as usize, s[1] as usize, s[2] as usize);
    let xv: Vec<f32> = Vec::try_from(&x.contiguous().reshape([-1]))?;
    let mv: Vec<f32> = Vec::try_from(&mask.contiguous().reshape([-1]))?;
    let mut out = xv.clone();
    for row in 0..n * r {
        let o = row * w;
        let vis: Vec<usize> = (0..w).filter(|&t| mv[o + t] > 0.5).collect();
        for t in 0..w {
            if mv[o + t] > 0.5 {
                continue;
            }
            let before = vis.iter().rev().find(|&&v| v < t);
            let after = vis.iter().find(|&&v| v > t);
            out[o + t] = match (before, after) {
                (Some(&a), Some(&b)) => {
                    let f = (t - a) as f32 / (b - a) as f32;
                    xv[o + a] * (1.0 - f) + xv[o + b] * f
                }
                (Some(&a), None) => xv[o + a],
                (None, Some(&b)) => xv[o + b],
                (None, None) => 0.0, // normalised data: 0 is the training mean
            };
        }
    }
    Ok(Tensor::from_slice(&out).reshape([n as i64, r as i64, w as i64]))
}

/// Mean `E_smooth` of normalised `global_markers` clips `[N, 1, 243, T]` (docs/method.md §4.1 on prepared
/// images), and of the same clips with Gaussian jitter of `jitter_std` normalised units added to
/// the positions.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SmoothComparison {
    pub real: f64,
    pub jittered: f64,
    pub clips: usize,
}

pub fn smooth_real_vs_jittered(
    prior: &SmoothPrior,
    clips: &Tensor,
    jitter_std: f64,
    seed: i64,
) -> Result<SmoothComparison> {
    check_shape(clips, "smooth clips", &[None, Some(1), Some(243), None])?;
    let t = clips.size()[3];
    tch::manual_seed(seed);
    let energy = |x: &Tensor| -> Result<f64> {
        let v = (x.narrow(3, 1, t - 1) - x.narrow(3, 0, t - 1)).reflection_pad2d(PAD);
        let z = tch::no_grad(|| prior.encode(&v))?;
        Ok(latent_time_diff_sq(&z).double_value(&[]))
    };
    let noisy = clips + clips.randn_like() * jitter_std;
    Ok(SmoothComparison {
        real: energy(clips)?,
        jittered: energy(&noisy)?,
        clips: clips.size()[0] as usize,
    })
}
