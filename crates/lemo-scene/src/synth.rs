//! Synthetic recordings in the PROX layout, from a motion, a body model and a scene.
//!
//! What is written under `<out>` (see [`crate::prox::recording`] for the layout):
//! * `recordings/<rec>/` (no images), `calibration/Color.json` (PROX intrinsics),
//!   `cam2world/<Scene>.json` (a camera looking at the motion from −y, 1.4 m above the floor);
//! * `scenes/<Scene>.ply` (binary) and `scenes_sdf/<Scene>.json` + `<Scene>_sdf.npy`;
//! * `keypoints/<rec>/<stem>_keypoints.json`: the model joints mapped to OpenPose
//!   ([`JointMapper`]), projected, plus Gaussian pixel noise. A keypoint gets confidence 0 (and
//!   position 0) when its joint is behind the camera, projects outside the image, is hidden by
//!   the scene (the ray from the camera centre hits the scene mesh more than `occlusion_margin_m`
//!   in front of it; PROX's rule on rendered depth), when the model has no such joint, or by a
//!   random dropout. Whole frames drop out too (no file, or a file with no person);
//! * `PROXD/<rec>/results/<stem>/000.npz`: noisy initial per-frame fits in the *camera* frame
//!   (translation, orientation, body pose and betas perturbed; hands as full 45-d axis-angle);
//! * `mask_markers/<rec>/mask_markers.npy` [T, M] (1 = visible) with the same occlusion test on
//!   the marker vertices (markers outside the image count as visible, as in PROX's script);
//! * `ground_truth/<rec>/motion.npz`: the motion at the recording's frame rate (AMASS SMPL-X G
//!   keys, world frame) plus `transl_cam`/`global_orient_cam`, `keypoints_gt` [T,118,3] (noise-free
//!   pixels, visibility as confidence) and `frame_ids`.
//!
//! The motion is an AMASS-style `.npz` (SMPL-X G: `root_orient`, `pose_body`, `pose_hand`,
//! `pose_jaw`, `pose_eye`, or `poses` [T,165] / SMPL+H [T,156]; `trans`, `betas`,
//! `mocap_frame_rate`/`mocap_framerate`), z-up. It is resampled to `fps` by nearest frame.

use std::path::{Path, PathBuf};

use glam::{DMat3, DVec3};
use lemo_body::rotation::cpu::{axis_angle_to_mat3, mat3_to_axis_angle};
use lemo_body::{BodyModel, BodyParams, LoadOptions, MarkerSet};
use lemo_io::{Array, Dim, Npz, NpzWriter};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tch::{Device, Kind, Tensor};

use crate::bvh::Bvh;
use crate::mesh::TriMesh;
use crate::mesh_sdf::{mesh_sdf, padded_bounds, MeshSdfOptions};
use crate::prox::camera::{CamToWorld, Intrinsics};
use crate::prox::fits::ProxFit;
use crate::prox::joint_map::JointMapper;
use crate::prox::openpose::{write_keypoints, write_no_person, KeypointFrame, Keypoints, NUM_KEYPOINTS};
use crate::prox::recording::{MarkerMask, ProxLayout};
use crate::scenes::{Layout, SyntheticScene, SCENE_NAMES};
use crate::sdf::SdfGrid;
use crate::{Result, SceneError};

/// Where the scene comes from.
#[derive(Clone, Debug, PartialEq)]
pub enum SceneSource {
    /// One of [`SCENE_NAMES`], built around the motion.
    Named(String),
    /// A folder with one `.ply`/`.obj` mesh in the motion's world frame (and optionally its PROX
    /// SDF files `<stem>.json` + `<stem>_sdf.npy`; otherwise the SDF is computed from the mesh).
    Dir(PathBuf),
}

impl SceneSource {
    /// A known name, else an existing folder.
    pub fn parse(s: &str) -> Result<SceneSource> {
        if SCENE_NAMES.contains(&s) {
            return Ok(SceneSource::Named(s.to_string()));
        }
        let p = PathBuf::from(s);
        if p.is_dir() {
            return Ok(SceneSource::Dir(p));
        }
        Err(crate::invalid("--scene", format!("`{s}` is neither a scene name ({}) nor a folder", SCENE_NAMES.join(", "))))
    }
}

/// Options of [`synthesize`].
#[derive(Clone, Debug)]
pub struct SynthOptions {
    pub motion: PathBuf,
    pub model: PathBuf,
    pub scene: SceneSource,
    pub out: PathBuf,
    /// Marker set (LEMO/SOMA JSON) for the occlusion masks; `None`: no mask file.
    pub markers: Option<PathBuf>,
    /// Recording name `<Scene>_<Subject>_<Seq>`; `None`: `Synth<Scene>_00001_01`.
    pub name: Option<String>,
    /// Standard deviation of the keypoint noise, pixels.
    pub keypoint_noise_px: f64,
    pub seed: u64,
    /// Output frame rate (PROX: 30).
    pub fps: f64,
    /// At most this many output frames (`None`: all).
    pub max_frames: Option<usize>,
    /// Probability that one visible keypoint is dropped.
    pub keypoint_dropout: f64,
    /// Probability that a whole frame has no detection.
    pub frame_dropout: f64,
    /// Occluded when the scene is hit more than this in front of the point, metres (PROX: 0.1).
    pub occlusion_margin_m: f64,
    /// Noise of the initial fits: translation (m), orientation and body pose (rad), betas.
    pub fit_noise_transl_m: f64,
    pub fit_noise_pose_rad: f64,
    pub fit_noise_betas: f64,
    /// SDF grid samples per axis.
    pub sdf_dim: usize,
    pub threads: usize,
}

impl SynthOptions {
    pub fn new(motion: PathBuf, model: PathBuf, scene: SceneSource, out: PathBuf) -> SynthOptions {
        SynthOptions {
            motion,
            model,
            scene,
            out,
            markers: None,
            name: None,
            keypoint_noise_px: 2.0,
            seed: 0,
            fps: 30.0,
            max_frames: None,
            keypoint_dropout: 0.02,
            frame_dropout: 0.02,
            occlusion_margin_m: 0.1,
            fit_noise_transl_m: 0.03,
            fit_noise_pose_rad: 0.05,
            fit_noise_betas: 0.1,
            sdf_dim: 128,
            threads: 2,
        }
    }

    pub fn validate(&self) -> Result<()> {
        let w = "synth options";
        let nonneg = |name: &str, x: f64| -> Result<()> {
            if x.is_finite() && x >= 0.0 { Ok(()) } else { Err(crate::invalid(w, format!("`{name}` must be finite and >= 0, got {x}"))) }
        };
        nonneg("keypoint_noise_px", self.keypoint_noise_px)?;
        nonneg("occlusion_margin_m", self.occlusion_margin_m)?;
        nonneg("fit_noise_transl_m", self.fit_noise_transl_m)?;
        nonneg("fit_noise_pose_rad", self.fit_noise_pose_rad)?;
        nonneg("fit_noise_betas", self.fit_noise_betas)?;
        for (n, p) in [("keypoint_dropout", self.keypoint_dropout), ("frame_dropout", self.frame_dropout)] {
            if !(0.0..=1.0).contains(&p) {
                return Err(crate::invalid(w, format!("`{n}` must be a probability, got {p}")));
            }
        }
        if !(self.fps.is_finite() && self.fps > 0.0) {
            return Err(crate::invalid(w, format!("`fps` must be > 0, got {}", self.fps)));
        }
        if self.sdf_dim < 2 || self.threads == 0 || self.max_frames == Some(0) {
            return Err(crate::invalid(w, "`sdf_dim` >= 2, `threads` >= 1 and `max_frames` >= 1 are required"));
        }
        Ok(())
    }
}

/// What [`synthesize`] wrote (the in-memory copy, for checks and reports).
#[derive(Debug)]
pub struct SynthRecording {
    pub layout: ProxLayout,
    pub frames: Vec<String>,
    pub intrinsics: Intrinsics,
    pub cam2world: CamToWorld,
    pub keypoints: Vec<KeypointFrame>,
    pub fits: Vec<ProxFit>,
    pub marker_mask: Option<MarkerMask>,
    pub scene_mesh: TriMesh,
    pub sdf: SdfGrid,
    /// Fraction of the model-mapped keypoints (over observed frames) hidden by the scene.
    pub occluded_keypoint_fraction: f64,
    /// Fraction of frames with at least one occluded marker.
    pub frames_with_occluded_markers: f64,
}

/// A motion read from an AMASS-style file, world frame (z-up).
#[derive(Clone, Debug)]
struct Motion {
    fps: f64,
    betas: Vec<f64>,
    gender: String,
    transl: Vec<[f64; 3]>,
    /// Per frame: global 3, body 63, jaw 3, leye 3, reye 3, left hand 45, right hand 45.
    pose: Vec<Vec<f64>>,
}

const POSE_W: usize = 165;

fn read_motion(path: &Path) -> Result<Motion> {
    let npz = Npz::open(path)?;
    let fps = if npz.contains("mocap_frame_rate") { npz.scalar("mocap_frame_rate")? } else { npz.scalar("mocap_framerate")? };
    if fps.is_nan() || fps <= 0.0 {
        return Err(SceneError::Field { path: path.to_path_buf(), field: "mocap_frame_rate".into(), message: format!("must be > 0, got {fps}") });
    }
    let (ts, trans) = npz.f64("trans", &[Dim::Any, Dim::Is(3)])?;
    let n = ts[0];
    if n == 0 {
        return Err(SceneError::Field { path: path.to_path_buf(), field: "trans".into(), message: "no frames".into() });
    }
    let (_, betas) = npz.f64("betas", &[Dim::Any])?;
    let gender = npz.string("gender").unwrap_or_else(|_| "neutral".into());
    let take = |key: &str, w: usize| -> Result<Vec<f64>> { Ok(npz.f64(key, &[Dim::Is(n), Dim::Is(w)])?.1) };
    let mut pose = vec![vec![0.0; POSE_W]; n];
    if npz.contains("root_orient") && npz.contains("pose_body") {
        let ro = take("root_orient", 3)?;
        let pb = take("pose_body", 63)?;
        let ph = if npz.contains("pose_hand") { take("pose_hand", 90)? } else { vec![0.0; n * 90] };
        let pj = if npz.contains("pose_jaw") { take("pose_jaw", 3)? } else { vec![0.0; n * 3] };
        let pe = if npz.contains("pose_eye") { take("pose_eye", 6)? } else { vec![0.0; n * 6] };
        for t in 0..n {
            let p = &mut pose[t];
            p[0..3].copy_from_slice(&ro[t * 3..t * 3 + 3]);
            p[3..66].copy_from_slice(&pb[t * 63..t * 63 + 63]);
            p[66..69].copy_from_slice(&pj[t * 3..t * 3 + 3]);
            p[69..75].copy_from_slice(&pe[t * 6..t * 6 + 6]);
            p[75..165].copy_from_slice(&ph[t * 90..t * 90 + 90]);
        }
    } else {
        let a = npz.get("poses")?;
        match a.shape.as_slice() {
            [m, 165] if *m == n => {
                let v = take("poses", 165)?;
                for t in 0..n {
                    pose[t].copy_from_slice(&v[t * 165..(t + 1) * 165]);
                }
            }
            [m, 156] if *m == n => {
                let v = take("poses", 156)?;
                for t in 0..n {
                    let s = &v[t * 156..(t + 1) * 156];
                    pose[t][0..66].copy_from_slice(&s[0..66]);
                    pose[t][75..165].copy_from_slice(&s[66..156]);
                }
            }
            other => {
                return Err(SceneError::Field {
                    path: path.to_path_buf(),
                    field: "poses".into(),
                    message: format!("expected [{n}, 165] (SMPL-X) or [{n}, 156] (SMPL+H), got {other:?}"),
                });
            }
        }
    }
    let transl = trans.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
    Ok(Motion { fps, betas, gender, transl, pose })
}

fn resample(m: &Motion, fps: f64, max_frames: Option<usize>) -> (Vec<usize>, f64) {
    let n = m.transl.len();
    let duration = (n - 1) as f64 / m.fps;
    let mut idx = Vec::new();
    let mut k = 0usize;
    loop {
        let t = k as f64 / fps;
        if t > duration + 1e-9 || max_frames.is_some_and(|mx| idx.len() >= mx) {
            break;
        }
        idx.push(((t * m.fps).round() as usize).min(n - 1));
        k += 1;
    }
    (idx, fps)
}

fn normal(rng: &mut ChaCha8Rng) -> f64 {
    // Box–Muller
    let u1: f64 = rng.random::<f64>().max(1e-300);
    let u2: f64 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

fn frame_stem(k: usize, fps: f64) -> String {
    let ms_total = ((k + 1) as f64 / fps * 1000.0).round() as u64;
    let (h, m, s, ms) = (ms_total / 3_600_000, (ms_total / 60_000) % 60, (ms_total / 1000) % 60, ms_total % 1000);
    format!("s001_frame_{:05}__{h:02}.{m:02}.{s:02}.{ms:03}", k + 1)
}

fn to_vec3s(t: &Tensor) -> Result<Vec<Vec<[f64; 3]>>> {
    let s = t.size();
    let flat: Vec<f64> = Vec::try_from(&t.to_kind(Kind::Double).reshape([-1]))?;
    let (b, n) = (s[0] as usize, s[1] as usize);
    Ok((0..b).map(|i| (0..n).map(|j| {
        let o = (i * n + j) * 3;
        [flat[o], flat[o + 1], flat[o + 2]]
    }).collect()).collect())
}

fn capitalize(s: &str) -> String {
    let mut c = s.chars();
    match c.next() {
        Some(f) => f.to_uppercase().collect::<String>() + c.as_str(),
        None => String::new(),
    }
}

/// Occluded when the scene is hit between the camera and `p`, more than `margin` in front of `p`.
fn hidden(bvh: &Bvh, eye: DVec3, p: DVec3, margin: f64) -> bool {
    let d = p - eye;
    let dist = d.length();
    if dist <= margin {
        return false;
    }
    bvh.first_hit(eye, d / dist, 1e-6, dist - margin).is_some()
}

/// Writes a synthetic recording; see the module documentation.
pub fn synthesize(opts: &SynthOptions) -> Result<SynthRecording> {
    opts.validate()?;
    let motion = read_motion(&opts.motion)?;
    let model = BodyModel::load(&opts.model, &LoadOptions { kind: Kind::Double, device: Device::Cpu, hand_pca: None, flat_hand_mean: true, ..Default::default() })
        .map_err(|e| crate::invalid(opts.model.display().to_string(), e.to_string()))?;
    let (idx, fps) = resample(&motion, opts.fps, opts.max_frames);
    let t_n = idx.len();
    let nb = model.num_betas();
    let mut betas = motion.betas.clone();
    betas.resize(nb, 0.0);

    // Forward pass (world frame), in chunks.
    let pose_rows: Vec<&Vec<f64>> = idx.iter().map(|&i| &motion.pose[i]).collect();
    let transl_rows: Vec<[f64; 3]> = idx.iter().map(|&i| motion.transl[i]).collect();
    let col = |a: usize, b: usize, rows: &[&Vec<f64>]| -> Tensor {
        let v: Vec<f64> = rows.iter().flat_map(|r| r[a..b].iter().copied()).collect();
        Tensor::from_slice(&v).reshape([rows.len() as i64, (b - a) as i64])
    };
    let betas_t = Tensor::from_slice(&betas).reshape([1, nb as i64]);
    let mut verts = Vec::with_capacity(t_n);
    let mut joints = Vec::with_capacity(t_n);
    for chunk in (0..t_n).collect::<Vec<_>>().chunks(64) {
        let rows: Vec<&Vec<f64>> = chunk.iter().map(|&k| pose_rows[k]).collect();
        let tr: Vec<f64> = chunk.iter().flat_map(|&k| transl_rows[k]).collect();
        let params = BodyParams {
            betas: Some(betas_t.shallow_clone()),
            global_orient: Some(col(0, 3, &rows)),
            body_pose: Some(col(3, 66, &rows)),
            jaw_pose: Some(col(66, 69, &rows)),
            leye_pose: Some(col(69, 72, &rows)),
            reye_pose: Some(col(72, 75, &rows)),
            left_hand_pose: Some(col(75, 120, &rows)),
            right_hand_pose: Some(col(120, 165, &rows)),
            transl: Some(Tensor::from_slice(&tr).reshape([chunk.len() as i64, 3])),
            ..Default::default()
        };
        let out = model.forward(&params).map_err(|e| crate::invalid("body model forward", e.to_string()))?;
        verts.extend(to_vec3s(&out.vertices)?);
        joints.extend(to_vec3s(&out.joints)?);
    }
    // Rest pelvis for this shape (the centre of the global rotation).
    let rest = model
        .forward(&BodyParams { betas: Some(betas_t.shallow_clone()), ..Default::default() })
        .map_err(|e| crate::invalid("body model forward", e.to_string()))?;
    let pelvis_rest = DVec3::from_array(to_vec3s(&rest.joints)?[0][0]);

    // Layout from the motion.
    let mut floor_z = f64::INFINITY;
    for f in &verts {
        for v in f {
            floor_z = floor_z.min(v[2]);
        }
    }
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for f in &joints {
        for a in 0..2 {
            lo[a] = lo[a].min(f[0][a]);
            hi[a] = hi[a].max(f[0][a]);
        }
    }
    let center = [(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0];
    let half = [((hi[0] - lo[0]) / 2.0 + 0.3).max(0.5), ((hi[1] - lo[1]) / 2.0 + 0.3).max(0.5)];
    let layout_geo = Layout { center_xy: center, floor_z, half_extent_xy: half };

    // Scene mesh and SDF.
    let (scene_label, mesh, sdf) = match &opts.scene {
        SceneSource::Named(name) => {
            let s = SyntheticScene::build(name, &layout_geo)?;
            (name.clone(), s.mesh(), s.sdf_grid(opts.sdf_dim, 0.5)?)
        }
        SceneSource::Dir(dir) => load_scene_dir(dir, opts)?,
    };
    // Stored meshes are float32: keep the in-memory copy identical to what the file holds.
    let mesh = TriMesh {
        vertices: mesh.vertices.iter().map(|v| DVec3::new(v.x as f32 as f64, v.y as f32 as f64, v.z as f32 as f64)).collect(),
        faces: mesh.faces,
    };
    let bvh = Bvh::build(&mesh);
    let scene_name = format!("Synth{}", capitalize(&scene_label.replace(['_', ' ', '-'], "")));
    let rec_name = opts.name.clone().unwrap_or_else(|| format!("{scene_name}_00001_01"));
    let layout = ProxLayout::new(&opts.out, &rec_name)?;

    // Camera.
    let eye = layout_geo.camera_eye();
    let cam2world = CamToWorld::look_at(eye, layout_geo.camera_target())?;
    let world2cam = cam2world.inverse();
    let intr = Intrinsics::default();
    let eye_v = DVec3::from_array(eye);

    let mut rng = ChaCha8Rng::seed_from_u64(opts.seed);
    let mapper = JointMapper::default();
    let frames: Vec<String> = (0..t_n).map(|k| frame_stem(k, fps)).collect();
    let mut keypoints = Vec::with_capacity(t_n);
    let mut kp_gt = Vec::with_capacity(t_n * NUM_KEYPOINTS * 3);
    let (mut n_mapped, mut n_hidden) = (0usize, 0usize);
    for (k, stem) in frames.iter().enumerate() {
        let mapped = mapper.map_frame(&joints[k]);
        let mut pts = Vec::with_capacity(NUM_KEYPOINTS);
        for slot in &mapped {
            let mut kp = [0.0; 3];
            let mut gt = [0.0; 3];
            if let Some(pw) = slot {
                let pc = world2cam.apply(*pw);
                if let Some(uv) = intr.project(pc) {
                    n_mapped += 1;
                    let occ = hidden(&bvh, eye_v, DVec3::from_array(*pw), opts.occlusion_margin_m);
                    n_hidden += usize::from(occ);
                    if intr.in_image(uv) && !occ {
                        gt = [uv[0], uv[1], 1.0];
                        if rng.random::<f64>() >= opts.keypoint_dropout {
                            let conf = 0.6 + 0.35 * rng.random::<f64>();
                            kp = [uv[0] + opts.keypoint_noise_px * normal(&mut rng), uv[1] + opts.keypoint_noise_px * normal(&mut rng), conf];
                        }
                    }
                }
            }
            pts.push(kp);
            kp_gt.extend_from_slice(&gt);
        }
        let path = layout.keypoint_file(stem);
        if rng.random::<f64>() < opts.frame_dropout {
            if rng.random::<bool>() {
                keypoints.push(KeypointFrame::Unobserved("no keypoint file".into()));
            } else {
                write_no_person(&path)?;
                keypoints.push(KeypointFrame::Unobserved("no person detected".into()));
            }
        } else {
            let kp = Keypoints { points: pts };
            write_keypoints(&path, &kp)?;
            keypoints.push(KeypointFrame::Observed(kp));
        }
    }

    // Initial fits (camera frame) and ground-truth camera-frame parameters.
    let r_w2c = DMat3::from_cols_array_2d(&world2cam.r).transpose(); // from row-major
    let t_w2c = DVec3::from_array(world2cam.t);
    let mut fits = Vec::with_capacity(t_n);
    let mut gt_transl_cam = Vec::with_capacity(t_n * 3);
    let mut gt_orient_cam = Vec::with_capacity(t_n * 3);
    for k in 0..t_n {
        let p = pose_rows[k];
        let rg = axis_angle_to_mat3(DVec3::new(p[0], p[1], p[2]));
        let rc = r_w2c * rg;
        let tr = DVec3::from_array(transl_rows[k]);
        let tc = r_w2c * (pelvis_rest + tr) + t_w2c - pelvis_rest;
        let oc = mat3_to_axis_angle(rc);
        gt_transl_cam.extend_from_slice(&tc.to_array());
        gt_orient_cam.extend_from_slice(&oc.to_array());
        let noise_rot = axis_angle_to_mat3(DVec3::new(normal(&mut rng), normal(&mut rng), normal(&mut rng)) * opts.fit_noise_pose_rad);
        let o_noisy = mat3_to_axis_angle(noise_rot * rc);
        let t_noisy = tc + DVec3::new(normal(&mut rng), normal(&mut rng), normal(&mut rng)) * opts.fit_noise_transl_m;
        let v3 = |a: usize| -> [f64; 3] { std::array::from_fn(|i| p[a + i]) };
        fits.push(ProxFit {
            transl: t_noisy.to_array(),
            global_orient: o_noisy.to_array(),
            betas: betas.iter().map(|b| b + opts.fit_noise_betas * normal(&mut rng)).collect(),
            body_pose: p[3..66].iter().map(|x| x + opts.fit_noise_pose_rad * normal(&mut rng)).collect(),
            pose_embedding: None,
            left_hand_pose: p[75..120].to_vec(),
            right_hand_pose: p[120..165].to_vec(),
            jaw_pose: v3(66),
            leye_pose: v3(69),
            reye_pose: v3(72),
            expression: vec![0.0; model.num_expression()],
        });
    }

    // Marker occlusion masks.
    let marker_mask = match &opts.markers {
        None => None,
        Some(path) => {
            let set = MarkerSet::load(path, model.num_vertices()).map_err(|e| crate::invalid(path.display().to_string(), e.to_string()))?;
            let m = set.len();
            let mut visible = Vec::with_capacity(t_n * m);
            for f in &verts {
                for &vid in &set.vertex_ids {
                    let pw = f[vid as usize];
                    let pc = world2cam.apply(pw);
                    let inside = intr.project(pc).is_some_and(|uv| intr.in_image(uv));
                    visible.push(!(inside && hidden(&bvh, eye_v, DVec3::from_array(pw), opts.occlusion_margin_m)));
                }
            }
            Some(MarkerMask { frames: t_n, markers: m, visible })
        }
    };

    // Write everything.
    std::fs::create_dir_all(layout.recording_dir()).map_err(|source| SceneError::File { path: layout.recording_dir(), source })?;
    intr.save(&layout.calibration())?;
    cam2world.save(&layout.cam2world())?;
    mesh.write_ply(&layout.scene_mesh())?;
    sdf.save_prox(&layout.base.join("scenes_sdf"), &layout.scene)?;
    for (stem, fit) in frames.iter().zip(&fits) {
        fit.save(&layout.fit_file(stem))?;
    }
    if let Some(mask) = &marker_mask {
        mask.save(&layout.mask_markers())?;
    }
    let mut gt = NpzWriter::new();
    let rows = |a: usize, b: usize| -> Vec<f64> { pose_rows.iter().flat_map(|r| r[a..b].iter().copied()).collect() };
    let mut hands = Vec::with_capacity(t_n * 90);
    for r in &pose_rows {
        hands.extend_from_slice(&r[75..165]);
    }
    gt.add("gender", Array::string(&motion.gender))
        .add("surface_model_type", Array::string("smplx"))
        .add("mocap_frame_rate", Array::scalar(fps))
        .add("trans", Array::f64(&[t_n, 3], transl_rows.iter().flatten().copied().collect()))
        .add("poses", Array::f64(&[t_n, 165], rows(0, 165)))
        .add("root_orient", Array::f64(&[t_n, 3], rows(0, 3)))
        .add("pose_body", Array::f64(&[t_n, 63], rows(3, 66)))
        .add("pose_jaw", Array::f64(&[t_n, 3], rows(66, 69)))
        .add("pose_eye", Array::f64(&[t_n, 6], rows(69, 75)))
        .add("pose_hand", Array::f64(&[t_n, 90], hands))
        .add("betas", Array::f64(&[nb], betas.clone()))
        .add("transl_cam", Array::f64(&[t_n, 3], gt_transl_cam))
        .add("global_orient_cam", Array::f64(&[t_n, 3], gt_orient_cam))
        .add("keypoints_gt", Array::f64(&[t_n, NUM_KEYPOINTS, 3], kp_gt))
        .add("source_frame", Array::i64(&[t_n], idx.iter().map(|&i| i as i64).collect()));
    gt.write(layout.ground_truth())?;

    let occluded_keypoint_fraction = if n_mapped == 0 { 0.0 } else { n_hidden as f64 / n_mapped as f64 };
    let frames_with_occluded_markers = marker_mask.as_ref().map_or(0.0, |m| {
        (0..m.frames).filter(|&t| (0..m.markers).any(|j| !m.is_visible(t, j))).count() as f64 / m.frames as f64
    });
    Ok(SynthRecording {
        layout,
        frames,
        intrinsics: intr,
        cam2world,
        keypoints,
        fits,
        marker_mask,
        scene_mesh: mesh,
        sdf,
        occluded_keypoint_fraction,
        frames_with_occluded_markers,
    })
}

fn load_scene_dir(dir: &Path, opts: &SynthOptions) -> Result<(String, TriMesh, SdfGrid)> {
    let rd = std::fs::read_dir(dir).map_err(|source| SceneError::File { path: dir.to_path_buf(), source })?;
    let mut meshes: Vec<PathBuf> = rd
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().and_then(|e| e.to_str()).is_some_and(|e| e.eq_ignore_ascii_case("ply") || e.eq_ignore_ascii_case("obj")))
        .collect();
    meshes.sort();
    let [path] = meshes.as_slice() else {
        return Err(SceneError::Missing { path: dir.to_path_buf(), what: format!("exactly one .ply/.obj scene mesh (found {})", meshes.len()) });
    };
    let stem = path.file_stem().and_then(|s| s.to_str()).unwrap_or("scene").to_string();
    let (mesh, _report) = TriMesh::load(path)?;
    let (json, npy) = SdfGrid::prox_paths(dir, &stem);
    let sdf = if json.exists() && npy.exists() {
        SdfGrid::load(&json, &npy)?
    } else {
        let (min, max) = padded_bounds(&mesh, 0.5);
        mesh_sdf(&mesh, min, max, [opts.sdf_dim; 3], MeshSdfOptions { threads: opts.threads })?
    };
    Ok((stem, mesh, sdf))
}
