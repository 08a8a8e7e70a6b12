//! The three networks, built on a [`tch::nn::VarStore`] whose variable names are exactly LEMO's (and
//! VPoser's) PyTorch state-dict names, e.g. `enc_blc1.main.0.weight` or `dec_blc5.deconv2.bias`.
//!
//! Layouts follow PyTorch: `Conv2d` weights `[cout, cin, 3, 3]`, `ConvTranspose2d` weights
//! `[cin, cout, 3, 3]`, `Linear` weights `[out, in]`. Initialisation follows PyTorch's defaults
//! (uniform in ±1/√fan_in for weights and biases), so that fresh networks train like LEMO's.

use tch::Tensor;
use tch::nn::{Init, Path};

use crate::{PriorError, Result, check_shape};

/// LeakyReLU with slope 0.2 (LEMO's only activation). Gradient: 1 where x > 0, else 0.2, as PyTorch.
/// (tch's `leaky_relu` has no slope argument; PReLU with a constant, non-trainable slope runs the
/// same fused kernel shape: one pass forward, one pass backward.)
pub fn leaky_relu_02(x: &Tensor) -> Tensor {
    let slope = Tensor::from_slice(&[0.2f64])
        .to_kind(x.kind())
        .to_device(x.device());
    x.prelu(&slope)
}

/// One convolution's weight and bias.
#[derive(Debug)]
struct ConvParams {
    weight: Tensor,
    bias: Tensor,
}

impl ConvParams {
    /// `Conv2d(cin, cout, 3)`: weight `[cout, cin, 3, 3]`.
    fn conv(p: &Path, cin: i64, cout: i64) -> ConvParams {
        let bound = 1.0 / ((cin * 9) as f64).sqrt();
        let init = Init::Uniform {
            lo: -bound,
            up: bound,
        };
        ConvParams {
            weight: p.var("weight", &[cout, cin, 3, 3], init),
            bias: p.var("bias", &[cout], init),
        }
    }
    /// `ConvTranspose2d(cin, cout, 3)`: weight `[cin, cout, 3, 3]` (PyTorch's fan-in is `cout·9`).
    fn deconv(p: &Path, cin: i64, cout: i64) -> ConvParams {
        let bound = 1.0 / ((cout * 9) as f64).sqrt();
        let init = Init::Uniform {
            lo: -bound,
            up: bound,
        };
        ConvParams {
            weight: p.var("weight", &[cin, cout, 3, 3], init),
            bias: p.var("bias", &[cout], init),
        }
    }
    fn conv_forward(&self, x: &Tensor) -> Tensor {
        x.conv2d(&self.weight, Some(&self.bias), [1, 1], [1, 1], [1, 1], 1)
    }
    fn deconv_forward(&self, x: &Tensor, stride: i64, output_padding: [i64; 2]) -> Tensor {
        x.conv_transpose2d(
            &self.weight,
            Some(&self.bias),
            [stride, stride],
            [1, 1],
            output_padding,
            1,
            [1, 1],
        )
    }
}

/// One `Linear` layer.
#[derive(Debug)]
struct LinearParams {
    weight: Tensor,
    bias: Tensor,
}

impl LinearParams {
    fn new(p: &Path, cin: i64, cout: i64) -> LinearParams {
        let bound = 1.0 / (cin as f64).sqrt();
        let init = Init::Uniform {
            lo: -bound,
            up: bound,
        };
        LinearParams {
            weight: p.var("weight", &[cout, cin], init),
            bias: p.var("bias", &[cout], init),
        }
    }
    fn forward(&self, x: &Tensor) -> Tensor {
        x.linear(&self.weight, Some(&self.bias))
    }
}

/// The channel plan of LEMO's conv autoencoders: encoder block i maps `enc[i].0 → enc[i].1` channels.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ChannelPlan {
    pub enc: [(i64, i64); 5],
    pub dec: [(i64, i64); 5],
}

impl ChannelPlan {
    /// LEMO's plan for `in_channels` and `z_channels` ∈ {64, 256}: channel_2 = channel_3 = 64 for
    /// z = 64, and 128 / 256 for z = 256 (docs/method.md §4.1).
    pub fn lemo(in_channels: i64, z_channels: i64) -> Result<ChannelPlan> {
        let (c2, c3) = match z_channels {
            64 => (64, 64),
            256 => (128, 256),
            z => {
                return Err(PriorError::Invalid {
                    what: "z_channels".into(),
                    message: format!(
                        "LEMO defines the channel plan for z = 64 or 256 only, got {z}"
                    ),
                });
            }
        };
        if in_channels < 1 {
            return Err(PriorError::Invalid {
                what: "in_channels".into(),
                message: format!("must be >= 1, got {in_channels}"),
            });
        }
        let z = z_channels;
        Ok(ChannelPlan {
            enc: [(in_channels, 32), (32, 64), (64, c2), (c2, c3), (c3, z)],
            dec: [(z, c3), (c3, c2), (c2, 64), (64, 32), (32, 1)],
        })
    }
}

/// `EncBlock`: conv3×3 → LReLU → conv3×3 → LReLU → (MaxPool 3/2/1 if down-sampling).
#[derive(Debug)]
struct EncBlock {
    conv0: ConvParams,
    conv2: ConvParams,
}

/// LEMO's convolutional encoder (`enc_blc1..5`).
#[derive(Debug)]
pub struct ConvEncoder {
    blocks: Vec<EncBlock>,
    downsample: bool,
    in_channels: i64,
}

/// Spatial sizes recorded by the encoder: the input's and each of the first four blocks' outputs
/// (`[H, W]`), which the decoder's transposed convolutions reproduce.
pub type EncoderSizes = [[i64; 2]; 5];

impl ConvEncoder {
    pub fn new(p: &Path, plan: &ChannelPlan, downsample: bool) -> ConvEncoder {
        let blocks = plan
            .enc
            .iter()
            .enumerate()
            .map(|(i, &(cin, cout))| {
                let b = p / format!("enc_blc{}", i + 1) / "main";
                EncBlock {
                    conv0: ConvParams::conv(&(&b / "0"), cin, cout),
                    conv2: ConvParams::conv(&(&b / "2"), cout, cout),
                }
            })
            .collect();
        ConvEncoder {
            blocks,
            downsample,
            in_channels: plan.enc[0].0,
        }
    }

    /// `x` `[B, C, H, W]` → (latent, sizes).
    pub fn forward(&self, x: &Tensor) -> Result<(Tensor, EncoderSizes)> {
        check_shape(
            x,
            "encoder input",
            &[None, Some(self.in_channels), None, None],
        )?;
        let mut sizes = [[0i64; 2]; 5];
        let mut h = x.shallow_clone();
        for (i, b) in self.blocks.iter().enumerate() {
            let s = h.size();
            if s[2] < 1 || s[3] < 1 {
                return Err(PriorError::InputShape {
                    what: format!("input of enc_blc{}", i + 1),
                    expected: "H, W >= 1".into(),
                    found: s,
                });
            }
            sizes[i] = [s[2], s[3]];
            h = leaky_relu_02(&b.conv0.conv_forward(&h));
            h = leaky_relu_02(&b.conv2.conv_forward(&h));
            if self.downsample {
                h = h.max_pool2d([3, 3], [2, 2], [1, 1], [1, 1], false);
            }
        }
        Ok((h, sizes))
    }
}

/// `DecBlock`: ConvT3×3 (stride s, to a given output size) → LReLU → ConvT3×3 (stride 1) → LReLU
/// (no activation after the last one in the output block).
#[derive(Debug)]
struct DecBlock {
    deconv1: ConvParams,
    deconv2: ConvParams,
}

/// LEMO's transposed-convolution decoder (`dec_blc1..5`), linear output layer.
#[derive(Debug)]
pub struct ConvDecoder {
    blocks: Vec<DecBlock>,
    stride: i64,
    z_channels: i64,
}

impl ConvDecoder {
    /// `upsample` = the encoder down-sampled (transposed convs with stride 2), else stride 1.
    pub fn new(p: &Path, plan: &ChannelPlan, upsample: bool) -> ConvDecoder {
        let blocks = plan
            .dec
            .iter()
            .enumerate()
            .map(|(i, &(cin, cout))| {
                let b = p / format!("dec_blc{}", i + 1);
                DecBlock {
                    deconv1: ConvParams::deconv(&(&b / "deconv1"), cin, cout),
                    deconv2: ConvParams::deconv(&(&b / "deconv2"), cout, cout),
                }
            })
            .collect();
        ConvDecoder {
            blocks,
            stride: if upsample { 2 } else { 1 },
            z_channels: plan.dec[0].0,
        }
    }

    /// `z` → output with the encoder input's size. Block i's first transposed conv produces
    /// `sizes[4 - i]` through a per-axis output padding `target − ((n−1)·s + 1)` ∈ [0, s).
    pub fn forward(&self, z: &Tensor, sizes: &EncoderSizes) -> Result<Tensor> {
        check_shape(
            z,
            "decoder input",
            &[None, Some(self.z_channels), None, None],
        )?;
        let mut h = z.shallow_clone();
        let last = self.blocks.len() - 1;
        for (i, b) in self.blocks.iter().enumerate() {
            let target = sizes[4 - i];
            let s = h.size();
            let mut op = [0i64; 2];
            for a in 0..2 {
                let natural = (s[2 + a] - 1) * self.stride + 1;
                op[a] = target[a] - natural;
                if op[a] < 0 || op[a] >= self.stride {
                    return Err(PriorError::InputShape {
                        what: format!("dec_blc{} output size", i + 1),
                        expected: format!(
                            "{} or up to {} (from input {})",
                            natural,
                            natural + self.stride - 1,
                            s[2 + a]
                        ),
                        found: target.to_vec(),
                    });
                }
            }
            h = leaky_relu_02(&b.deconv1.deconv_forward(&h, self.stride, op));
            h = b.deconv2.deconv_forward(&h, 1, [0, 0]);
            if i != last {
                h = leaky_relu_02(&h);
            }
        }
        Ok(h)
    }
}

/// Motion smoothness prior (`AE_sep.Enc` + `Dec`, `downsample=False`): input the padded
/// normalised marker-velocity image `[B, 1, 245, T+15]`; latent `[B, z, 245, T+15]`.
#[derive(Debug)]
pub struct SmoothPrior {
    pub enc: ConvEncoder,
    pub dec: Option<ConvDecoder>,
}

impl SmoothPrior {
    /// Encoder and decoder (for training); both live at the root of `p`'s var store.
    pub fn new(p: &Path, z_channels: i64) -> Result<SmoothPrior> {
        let plan = ChannelPlan::lemo(1, z_channels)?;
        Ok(SmoothPrior {
            enc: ConvEncoder::new(p, &plan, false),
            dec: Some(ConvDecoder::new(p, &plan, false)),
        })
    }
    /// Encoder only (what fitting needs; LEMO's `Enc_last_model`).
    pub fn encoder_only(p: &Path, z_channels: i64) -> Result<SmoothPrior> {
        let plan = ChannelPlan::lemo(1, z_channels)?;
        Ok(SmoothPrior {
            enc: ConvEncoder::new(p, &plan, false),
            dec: None,
        })
    }
    pub fn encode(&self, v: &Tensor) -> Result<Tensor> {
        Ok(self.enc.forward(v)?.0)
    }
    /// (reconstruction, latent).
    pub fn forward(&self, v: &Tensor) -> Result<(Tensor, Tensor)> {
        let dec = self.dec.as_ref().ok_or_else(|| PriorError::Invalid {
            what: "smoothness prior".into(),
            message: "built without a decoder (encoder_only)".into(),
        })?;
        let (z, sizes) = self.enc.forward(v)?;
        Ok((dec.forward(&z, &sizes)?, z))
    }
}

/// Contact-aware motion infilling prior (`AE.AE`, `downsample=True`, `in_channel=4`): input
/// `[B, 4, 210, 135]`, output `[B, 1, 210, 135]` (the local channel; rows 205..209 hold contact logits).
#[derive(Debug)]
pub struct InfillAe {
    pub enc: ConvEncoder,
    pub dec: ConvDecoder,
}

impl InfillAe {
    pub fn new(p: &Path) -> InfillAe {
        // ChannelPlan::lemo(4, 256) cannot fail.
        let plan = ChannelPlan {
            enc: [(4, 32), (32, 64), (64, 128), (128, 256), (256, 256)],
            dec: [(256, 256), (256, 128), (128, 64), (64, 32), (32, 1)],
        };
        InfillAe {
            enc: ConvEncoder::new(p, &plan, true),
            dec: ConvDecoder::new(p, &plan, true),
        }
    }
    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let (z, sizes) = self.enc.forward(x)?;
        self.dec.forward(&z, &sizes)
    }
}

/// Batch-norm parameters and running statistics (`BatchNorm1d`, eps 1e-5, momentum 0.1).
#[derive(Debug)]
struct BatchNorm {
    weight: Tensor,
    bias: Tensor,
    running_mean: Tensor,
    running_var: Tensor,
}

impl BatchNorm {
    fn new(p: &Path, n: i64) -> BatchNorm {
        BatchNorm {
            weight: p.var("weight", &[n], Init::Const(1.0)),
            bias: p.var("bias", &[n], Init::Const(0.0)),
            running_mean: p.zeros_no_train("running_mean", &[n]),
            running_var: p.ones_no_train("running_var", &[n]),
        }
    }
    fn forward(&self, x: &Tensor, train: bool) -> Tensor {
        Tensor::batch_norm(
            x,
            Some(&self.weight),
            Some(&self.bias),
            Some(&self.running_mean),
            Some(&self.running_var),
            train,
            0.1,
            1e-5,
            false,
        )
    }
}

/// VPoser v1.0 (`human_body_prior` `VPoser(num_neurons=512, latentD=32, data_shape=[1,21,3],
/// use_cont_repr=True)`). The decoder is docs/method.md §4.3; the encoder is VPoser v1.0's
/// (BatchNorm → Linear → LReLU → BatchNorm → Dropout → Linear → LReLU → (μ, softplus(σ-head)));
/// see docs/priors.md. Dropout (p = 0.25 in v1.0's code, 0.1 in the spec's decoder description) only
/// acts in training; [`VPoserV1::decode`] is the evaluation path.
#[derive(Debug)]
pub struct VPoserV1 {
    enc_bn1: BatchNorm,
    enc_fc1: LinearParams,
    enc_bn2: BatchNorm,
    enc_fc2: LinearParams,
    enc_mu: LinearParams,
    enc_logvar: LinearParams,
    dec_fc1: LinearParams,
    dec_fc2: LinearParams,
    dec_out: LinearParams,
    pub latent_dim: i64,
    pub num_joints: i64,
}

/// Output of [`VPoserV1::decode`].
#[derive(Debug)]
pub struct VPoserDecoded {
    /// `[B, 21, 3, 3]`
    pub matrot: Tensor,
    /// `[B, 63]` axis-angle body pose (SMPL-X `body_pose`).
    pub body_pose: Tensor,
}

impl VPoserV1 {
    pub const NUM_NEURONS: i64 = 512;
    pub const LATENT: i64 = 32;
    pub const JOINTS: i64 = 21;

    pub fn new(p: &Path) -> VPoserV1 {
        let (n, z, nf) = (Self::NUM_NEURONS, Self::LATENT, Self::JOINTS * 3);
        VPoserV1 {
            enc_bn1: BatchNorm::new(&(p / "bodyprior_enc_bn1"), nf),
            enc_fc1: LinearParams::new(&(p / "bodyprior_enc_fc1"), nf, n),
            enc_bn2: BatchNorm::new(&(p / "bodyprior_enc_bn2"), n),
            enc_fc2: LinearParams::new(&(p / "bodyprior_enc_fc2"), n, n),
            enc_mu: LinearParams::new(&(p / "bodyprior_enc_mu"), n, z),
            enc_logvar: LinearParams::new(&(p / "bodyprior_enc_logvar"), n, z),
            dec_fc1: LinearParams::new(&(p / "bodyprior_dec_fc1"), z, n),
            dec_fc2: LinearParams::new(&(p / "bodyprior_dec_fc2"), n, n),
            dec_out: LinearParams::new(&(p / "bodyprior_dec_out"), n, Self::JOINTS * 6),
            latent_dim: z,
            num_joints: Self::JOINTS,
        }
    }

    /// Decoder output before the rotation decoding: `[B, 126]` (21 × 6D).
    pub fn decode_6d(&self, z: &Tensor, train: bool) -> Result<Tensor> {
        check_shape(z, "VPoser latent", &[None, Some(self.latent_dim)])?;
        let h = leaky_relu_02(&self.dec_fc1.forward(z)).dropout(0.1, train);
        let h = leaky_relu_02(&self.dec_fc2.forward(&h));
        Ok(self.dec_out.forward(&h))
    }

    /// Evaluation decode: `z [B, 32]` → rotation matrices and axis-angle body pose.
    pub fn decode(&self, z: &Tensor) -> Result<VPoserDecoded> {
        let b = z.size()[0];
        let r6 = self.decode_6d(z, false)?.reshape([b, self.num_joints, 6]);
        let matrot = lemo_body::rotation::rot6d_to_matrix(&r6);
        let body_pose =
            lemo_body::rotation::matrix_to_axis_angle(&matrot).reshape([b, self.num_joints * 3]);
        Ok(VPoserDecoded { matrot, body_pose })
    }

    /// Encoder: axis-angle body pose `[B, 63]` → (μ, σ) of the posterior, each `[B, 32]`
    /// (σ = softplus of the second head, as VPoser v1.0).
    pub fn encode(&self, pose: &Tensor, train: bool) -> Result<(Tensor, Tensor)> {
        check_shape(pose, "VPoser body pose", &[None, Some(self.num_joints * 3)])?;
        let h = self.enc_bn1.forward(pose, train);
        let h = leaky_relu_02(&self.enc_fc1.forward(&h));
        let h = self.enc_bn2.forward(&h, train).dropout(0.25, train);
        let h = leaky_relu_02(&self.enc_fc2.forward(&h));
        Ok((
            self.enc_mu.forward(&h),
            self.enc_logvar.forward(&h).softplus(),
        ))
    }
}

/// Number of elements of all trainable variables of a var store.
pub fn num_parameters(vs: &tch::nn::VarStore) -> i64 {
    vs.trainable_variables()
        .iter()
        .map(|t| t.numel() as i64)
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::nn::VarStore;
    use tch::{Device, Kind};

    #[test]
    fn shapes_parameter_counts_and_names() {
        let vs = VarStore::new(Device::Cpu);
        let ae = InfillAe::new(&vs.root());
        let x = Tensor::zeros([1, 4, 210, 135], (Kind::Float, Device::Cpu));
        let (z, sizes) = ae.enc.forward(&x).expect("enc");
        assert_eq!(z.size(), [1, 256, 7, 5]);
        assert_eq!(sizes, [[210, 135], [105, 68], [53, 34], [27, 17], [14, 9]]);
        assert_eq!(ae.forward(&x).expect("fwd").size(), [1, 1, 210, 135]);
        let x = Tensor::zeros([1, 4, 210, 136], (Kind::Float, Device::Cpu));
        assert_eq!(ae.forward(&x).expect("fwd").size(), [1, 1, 210, 136]);
        let names = vs.variables();
        assert_eq!(names.len(), 40);
        assert_eq!(names["dec_blc1.deconv1.weight"].size(), [256, 256, 3, 3]);
        assert_eq!(names["enc_blc1.main.0.weight"].size(), [32, 4, 3, 3]);

        let vs = VarStore::new(Device::Cpu);
        let _ = SmoothPrior::new(&vs.root(), 256).expect("z256");
        assert_eq!(
            vs.variables()["enc_blc4.main.0.weight"].size(),
            [256, 128, 3, 3]
        );
        assert_eq!(
            vs.variables()["dec_blc2.deconv1.weight"].size(),
            [256, 128, 3, 3]
        );
        assert!(SmoothPrior::new(&VarStore::new(Device::Cpu).root(), 100).is_err());

        let vs = VarStore::new(Device::Cpu);
        let vp = VPoserV1::new(&vs.root());
        let d = vp
            .decode(&Tensor::zeros([3, 32], (Kind::Float, Device::Cpu)))
            .expect("decode");
        assert_eq!(d.body_pose.size(), [3, 63]);
        assert_eq!(d.matrot.size(), [3, 21, 3, 3]);
        assert!(vs.variables().contains_key("bodyprior_enc_bn1.running_var"));
        assert!(!vs.variables()["bodyprior_enc_bn1.running_var"].requires_grad());
    }

    #[test]
    fn bad_inputs_are_errors() {
        let vs = VarStore::new(Device::Cpu);
        let ae = InfillAe::new(&vs.root());
        let e = ae
            .forward(&Tensor::zeros([1, 3, 210, 135], (Kind::Float, Device::Cpu)))
            .expect_err("3 channels");
        assert!(e.to_string().contains("encoder input"), "{e}");
        let (z, mut sizes) = ae
            .enc
            .forward(&Tensor::zeros([1, 4, 20, 20], (Kind::Float, Device::Cpu)))
            .expect("enc");
        sizes[4] = [25, 20]; // not reachable from 10 rows with stride 2
        assert!(ae.dec.forward(&z, &sizes).is_err());
        let vp = VPoserV1::new(&VarStore::new(Device::Cpu).root());
        assert!(
            vp.decode(&Tensor::zeros([3, 31], (Kind::Float, Device::Cpu)))
                .is_err()
        );
    }
}
