//! What a fit needs, loaded and checked once: the recording (keypoints, camera, scene, marker
//! occlusion mask, initial per-frame fits), the body model with its marker and contact vertex
//! sets, and the priors.

use std::path::{Path, PathBuf};

use lemo_body::{BodyModel, LoadOptions, MarkerMask, MarkerSet};
use lemo_motion::repr::LocalMarkerStats;
use lemo_prior::checkpoint::NamedTensors;
use lemo_prior::energy::SmoothEnergy;
use lemo_prior::nets::VPoserV1;
use lemo_scene::SdfTensor;
use lemo_scene::losses::ContactScene;
use lemo_scene::prox::openpose::NUM_KEYPOINTS;
use lemo_scene::prox::{CamToWorld, Intrinsics, JointMapper, ProxRecording};
use lemo_scene::segments::ContactVertexSets;
use tch::nn::VarStore;
use tch::{Device, Kind, Tensor};

use crate::error::{Result, input_err};
use crate::masks::MaskSource;
use crate::scan::FrameScan;

/// Where the body assets and the priors are.
#[derive(Clone, Debug)]
pub struct AssetPaths {
    /// SMPL-X-layout body model (`.npz`; `<model>.vertex_ids.json` beside it adds the extra
    /// vertex joints).
    pub model: PathBuf,
    /// Folder with `SSM2.json` (67 markers), `SSM2_withhand.json` (81), `body_segments/` and,
    /// for bodies that are not SMPL-X topology, `foot_verts/` (left/right heel/toe vertex sets).
    pub body_assets: PathBuf,
    /// Smoothness-prior encoder weights (LEMO's `Enc_last_model.npz`, or `.safetensors`).
    pub smooth_weights: Vec<PathBuf>,
    /// Its normalisation statistics (`preprocess_stats_smooth_withHand_global_markers.npz`).
    pub smooth_stats: PathBuf,
    /// Pose prior (VPoser v1 layout). With it, the body pose is its 32-d latent, as in LEMO;
    /// without, the body pose is optimised as axis-angle with an L2 prior.
    pub pose_prior: Option<PathBuf>,
    /// Infilling prior weights and statistics (Stage 3).
    pub infill_weights: Option<PathBuf>,
    pub infill_stats: Option<PathBuf>,
}

impl AssetPaths {
    /// The paths a tool that only poses bodies needs (the model, its assets, the pose prior);
    /// the motion priors are left empty, so [`Problem::load`] cannot use them.
    pub fn body_only(
        model: PathBuf,
        body_assets: PathBuf,
        pose_prior: Option<PathBuf>,
    ) -> AssetPaths {
        AssetPaths {
            model,
            body_assets,
            smooth_weights: Vec::new(),
            smooth_stats: PathBuf::new(),
            pose_prior,
            infill_weights: None,
            infill_stats: None,
        }
    }
}

/// A frozen pose prior.
#[derive(Debug)]
pub struct PosePrior {
    pub vs: VarStore,
    pub net: VPoserV1,
    pub path: PathBuf,
}

impl PosePrior {
    pub fn load(path: &Path, device: Device) -> Result<PosePrior> {
        let mut vs = VarStore::new(device);
        let net = VPoserV1::new(&vs.root());
        NamedTensors::read(path)?.load_into(&mut vs, "pose prior (VPoser v1)", |_| false)?;
        vs.freeze();
        Ok(PosePrior {
            vs,
            net,
            path: path.to_path_buf(),
        })
    }

    /// Axis-angle body pose `[B, 63]` → the latent mean `[B, 32]` (the starting point of a fit
    /// whose initial fits hold no `pose_embedding`).
    pub fn encode(&self, pose: &Tensor) -> Result<Tensor> {
        Ok(tch::no_grad(|| self.net.encode(&pose.to_kind(Kind::Float), false))?.0)
    }
}

/// The pretrained infilling prior (its weights are re-loaded for every window's fine-tuning).
#[derive(Debug)]
pub struct InfillPrior {
    pub weights: NamedTensors,
    pub stats: LocalMarkerStats,
    pub path: PathBuf,
}

/// The body model and its vertex sets, on the fitting device (f32).
#[derive(Debug)]
pub struct BodyAssets {
    pub model: BodyModel,
    /// Hand pose columns: 12 (PROX-D's PCA) or 45 (axis-angle).
    pub hand_dim: usize,
    /// `SSM2_withhand` (81, smoothness prior) and `SSM2` (67, infilling prior) vertex ids.
    pub markers81: Tensor,
    pub markers67: Tensor,
    pub friction: Tensor,
    pub contact: Tensor,
    /// Left heel, right heel, left toe, right toe.
    pub foot_parts: Vec<Tensor>,
    /// Which of the 118 OpenPose slots the model can fill.
    pub keypoint_valid: [bool; NUM_KEYPOINTS],
    /// The model's triangles (for the visibility z-buffer).
    pub faces: Vec<[u32; 3]>,
    /// Per vertex: in the head set (`body_segments/body_mask.json`), which mesh-to-scan leaves
    /// out; all false when the assets have no such file.
    pub head: Vec<bool>,
}

/// The model's faces as vertex-index triples.
fn face_triples(model: &BodyModel) -> Result<Vec<[u32; 3]>> {
    let flat = Vec::<i64>::try_from(&model.faces().to_device(Device::Cpu).reshape([-1]))?;
    Ok(flat
        .chunks_exact(3)
        .map(|c| [c[0] as u32, c[1] as u32, c[2] as u32])
        .collect())
}

/// The head set of the body assets, as a per-vertex mask.
fn head_mask(body_assets: &Path, num_vertices: usize) -> Result<Vec<bool>> {
    let path = body_assets.join("body_segments/body_mask.json");
    let mut head = vec![false; num_vertices];
    if !path.exists() {
        tracing::warn!(
            "{}: no head set; mesh-to-scan uses every visible vertex",
            path.display()
        );
        return Ok(head);
    }
    for v in lemo_scene::segments::load_vertex_list(&path, num_vertices)? {
        head[v as usize] = true;
    }
    Ok(head)
}

impl BodyAssets {
    /// The model (f32 on `device`) and the vertex sets from `paths.body_assets`.
    pub fn load(
        paths: &AssetPaths,
        device: Device,
        hand_pca: Option<usize>,
        flat_hand_mean: bool,
    ) -> Result<BodyAssets> {
        let model = BodyModel::load(
            &paths.model,
            &LoadOptions {
                kind: Kind::Float,
                device,
                hand_pca,
                flat_hand_mean,
                ..LoadOptions::default()
            },
        )?;
        let nv = model.num_vertices();
        let m81 = MarkerSet::load(asset(&paths.body_assets, "SSM2_withhand.json")?, nv)?;
        let m67 = MarkerSet::load(asset(&paths.body_assets, "SSM2.json")?, nv)?;
        for (set, want, name) in [(&m81, 81, "SSM2_withhand.json"), (&m67, 67, "SSM2.json")] {
            if set.len() != want {
                return Err(input_err(
                    &paths.body_assets.join(name),
                    format!("{} markers, expected {want}", set.len()),
                ));
            }
        }
        let foot = paths.body_assets.join("foot_verts");
        let sets = ContactVertexSets::load(
            &asset(&paths.body_assets, "body_segments")?,
            foot.is_dir().then_some(foot.as_path()),
            nv,
        )?;
        Ok(BodyAssets {
            faces: face_triples(&model)?,
            head: head_mask(&paths.body_assets, nv)?,
            hand_dim: model.hand_pose_dim(),
            markers81: ids(&m81.vertex_ids, device),
            markers67: ids(&m67.vertex_ids, device),
            friction: ids(&sets.friction, device),
            contact: ids(&sets.contact, device),
            foot_parts: sets.foot_parts.iter().map(|p| ids(p, device)).collect(),
            keypoint_valid: JointMapper::default().valid(model.num_output_joints()),
            model,
        })
    }
}

impl InfillPrior {
    /// Reads the weights (checked against the network) and the statistics.
    pub fn load(weights: &Path, stats: &Path) -> Result<InfillPrior> {
        let nt = NamedTensors::read(weights)?;
        let mut vs = VarStore::new(Device::Cpu);
        let _net = lemo_prior::nets::InfillAe::new(&vs.root());
        nt.load_into(&mut vs, "infilling prior", |_| false)?;
        Ok(InfillPrior {
            weights: nt,
            stats: LocalMarkerStats::load(stats)?,
            path: weights.to_path_buf(),
        })
    }
}

/// Everything a fit reads.
#[derive(Debug)]
pub struct Problem {
    pub recording_dir: PathBuf,
    pub rec: ProxRecording,
    pub frames: usize,
    /// Recording frame rate (PROX: 30).
    pub fps: f64,
    /// `[T, 118, 3]` (x px, y px, confidence); unobserved frames are zeros.
    pub keypoints: Tensor,
    pub observed: Vec<bool>,
    pub body: BodyAssets,
    pub sdf: SdfTensor,
    pub intrinsics: Intrinsics,
    pub cam2world: CamToWorld,
    pub smooth: SmoothEnergy,
    pub pose_prior: Option<PosePrior>,
    pub infill: Option<InfillPrior>,
    pub mapper: JointMapper,
    pub device: Device,
    contact_scene: std::sync::OnceLock<ContactScene>,
    /// Marker masks computed from Stage 1 when the recording has none (set once).
    computed_mask: std::sync::OnceLock<MarkerMask>,
    /// Stage 1's pelvis depth per frame `[T]` (camera z, metres), the target of the temporal
    /// stages' depth anchor (set once).
    stage1_depth: std::sync::OnceLock<Tensor>,
}

fn ids(v: &[i64], device: Device) -> Tensor {
    Tensor::from_slice(v).to_device(device)
}

fn asset(dir: &Path, name: &str) -> Result<PathBuf> {
    let p = dir.join(name);
    if p.exists() {
        Ok(p)
    } else {
        Err(input_err(
            &p,
            format!(
                "missing body asset `{name}` (the body-assets folder holds SSM2.json, SSM2_withhand.json, body_segments/ and foot_verts/)"
            ),
        ))
    }
}

impl Problem {
    /// Opens a recording (`<BASE>/recordings/<rec>`) and loads the assets for it.
    pub fn load(recording_dir: &Path, paths: &AssetPaths, device: Device) -> Result<Problem> {
        let rec = ProxRecording::open(recording_dir)?;
        let frames = rec.frames.len();
        // hands: PROX-D stores 12 PCA coefficients (with the mean hand); other fits full axis-angle
        let hand_len = rec
            .fits
            .iter()
            .flatten()
            .map(|f| f.left_hand_pose.len())
            .next()
            .unwrap_or(0);
        let (hand_pca, flat_hand_mean) = match hand_len {
            0 | 45 => (None, true),
            n => (Some(n), false),
        };
        let body = BodyAssets::load(paths, device, hand_pca, flat_hand_mean)?;
        let hand_dim = body.hand_dim;
        for (stem, f) in rec.frames.iter().zip(&rec.fits) {
            if let Some(f) = f {
                for (key, len) in [
                    ("left_hand_pose", f.left_hand_pose.len()),
                    ("right_hand_pose", f.right_hand_pose.len()),
                ] {
                    if len != 0 && len != hand_dim {
                        return Err(input_err(
                            &rec.layout.fit_file(stem),
                            format!("`{key}` has {len} values, the other fits {hand_dim}"),
                        ));
                    }
                }
            }
        }
        let mut kp = vec![0f32; frames * NUM_KEYPOINTS * 3];
        let mut observed = vec![false; frames];
        for (t, k) in rec.keypoints.iter().enumerate() {
            if let Some(k) = k.keypoints() {
                observed[t] = true;
                for (j, p) in k.points.iter().enumerate() {
                    for c in 0..3 {
                        kp[(t * NUM_KEYPOINTS + j) * 3 + c] = p[c] as f32;
                    }
                }
            }
        }
        if !observed.iter().any(|&o| o) {
            return Err(input_err(
                &rec.layout.keypoints_dir(),
                "no frame has OpenPose keypoints",
            ));
        }
        let keypoints = Tensor::from_slice(&kp)
            .reshape([frames as i64, NUM_KEYPOINTS as i64, 3])
            .to_device(device);
        let sdf = rec.scene_sdf()?.to_tensor(device, Kind::Float);
        let smooth = SmoothEnergy::load(&paths.smooth_weights, &paths.smooth_stats, device)?;
        let pose_prior = paths
            .pose_prior
            .as_ref()
            .map(|p| PosePrior::load(p, device))
            .transpose()?;
        let infill = match (&paths.infill_weights, &paths.infill_stats) {
            // the tensors are checked against the network now, not in Stage 3
            (Some(w), Some(s)) => Some(InfillPrior::load(w, s)?),
            (None, None) => None,
            (Some(w), None) => {
                return Err(input_err(
                    w,
                    "infilling weights given without their statistics (`_stats.npz`)",
                ));
            }
            (None, Some(s)) => {
                return Err(input_err(s, "infilling statistics given without weights"));
            }
        };
        Ok(Problem {
            recording_dir: recording_dir.to_path_buf(),
            frames,
            fps: 30.0,
            keypoints,
            observed,
            body,
            sdf,
            intrinsics: rec.intrinsics.clone(),
            cam2world: rec.cam2world.clone(),
            smooth,
            pose_prior,
            infill,
            mapper: JointMapper::default(),
            device,
            contact_scene: std::sync::OnceLock::new(),
            computed_mask: std::sync::OnceLock::new(),
            stage1_depth: std::sync::OnceLock::new(),
            rec,
        })
    }

    /// The scene as points with normals for PROX's contact term (built on first use).
    pub fn contact_scene(&self) -> Result<&ContactScene> {
        if let Some(s) = self.contact_scene.get() {
            return Ok(s);
        }
        let (mesh, _) = self.rec.scene_mesh()?;
        let s = ContactScene::from_mesh(&mesh)?;
        Ok(self.contact_scene.get_or_init(|| s))
    }

    /// Frame `t`'s person depth points (colour-camera frame) for the depth terms, at most
    /// `max_points` of them in the scan-to-mesh sum; `None` when the frame has no depth image or
    /// no person pixel.
    pub fn frame_scan(&self, t: usize, max_points: usize) -> Result<Option<FrameScan>> {
        let Some(scan) = self.rec.scan(t)? else {
            return Ok(None);
        };
        Ok(FrameScan::new(&scan.points_cam, max_points, self.device))
    }

    /// The marker masks Stage 3 uses: the recording's, else those computed from Stage 1.
    pub fn marker_mask(&self) -> (Option<&MarkerMask>, MaskSource) {
        match (&self.rec.marker_mask, self.computed_mask.get()) {
            (Some(m), _) => (Some(m), MaskSource::Recording),
            (None, Some(m)) => (Some(m), MaskSource::Stage1),
            (None, None) => (None, MaskSource::None),
        }
    }

    /// Uses `mask` (computed from Stage 1) for a recording without masks; ignored when the
    /// recording has its own or one was set already.
    pub fn set_computed_mask(&self, mask: MarkerMask) {
        if self.rec.marker_mask.is_none() {
            let _ = self.computed_mask.set(mask);
        }
    }

    /// Stage 1's pelvis depth per frame `[T]` (camera z, metres), once set.
    pub fn stage1_depth(&self) -> Option<&Tensor> {
        self.stage1_depth.get()
    }

    /// Sets the temporal stages' depth-anchor target (`[T]` values, metres) from Stage 1's
    /// result; ignored when one was set already.
    pub fn set_stage1_depth(&self, depth_m: &[f64]) -> Result<()> {
        if depth_m.len() != self.frames {
            return Err(input_err(
                &self.recording_dir,
                format!(
                    "{} Stage 1 depths for {} frames",
                    depth_m.len(),
                    self.frames
                ),
            ));
        }
        let t = Tensor::from_slice(depth_m)
            .to_kind(Kind::Float)
            .to_device(self.device);
        let _ = self.stage1_depth.set(t);
        Ok(())
    }

    /// Marker visibility of frames `start..start + len` as `[len, 67]` (true = visible); all
    /// visible when there is no mask ([`Problem::marker_mask`]).
    pub fn visibility(&self, start: usize, len: usize) -> Vec<bool> {
        match self.marker_mask().0 {
            Some(m) => (start..start + len)
                .flat_map(|t| (0..67).map(move |k| (t, k)))
                .map(|(t, k)| m.is_visible(t, k))
                .collect(),
            None => vec![true; len * 67],
        }
    }
}
