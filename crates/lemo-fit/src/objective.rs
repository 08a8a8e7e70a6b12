//! The fitting objective: every term of PROX's Stage 1 (docs/method.md §5.2) and of
//! LEMO's temporal stages (§6.3, §6.4), evaluated on a batch of frames.
//!
//! Conventions (as in the references): prior weights are squared (`λ²·‖x‖²`), the 2D term's weight
//! is squared in the robust (Stage 1) form and not in the L1 (temporal) form, the scene and motion
//! terms' weights are not squared. Bodies live in the camera frame; the scene and motion terms
//! see them mapped to the (z-up) world with cam2world.

use lemo_scene::losses::{self, ContactConfig, FootContactConfig, FrictionConfig};
use lemo_scene::prox::openpose::NUM_KEYPOINTS;
use tch::{Kind, Tensor};

use crate::config::DepthAnchorConfig;
use crate::error::{FitError, Result};
use crate::params::MotionParams;
use crate::problem::Problem;
use crate::scan::{DepthWeights, FrameScan, Visibility, mesh_to_scan, scan_to_mesh};

/// Elbow (y) and knee (x) components of the 63-d body pose and their signs (PROX's bending prior).
pub const BEND_INDEX: [i64; 4] = [52, 55, 9, 12];
pub const BEND_SIGN: [f64; 4] = [1.0, -1.0, -1.0, -1.0];

/// The form of the 2D keypoint term.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum DataTerm {
    /// PROX Stage 1: `λ² · Σ (w·c)² · ρ²r²/(r²+ρ²)` per coordinate.
    Gmof { rho_px: f64 },
    /// LEMO S2/S3: `λ · mean (w·c)² · |r|` over frames × 118 × 2.
    L1Mean,
}

/// All term weights of one optimisation (a Stage 1 phase or a temporal stage).
#[derive(Clone, Debug, PartialEq)]
pub struct Weights {
    pub data: f64,
    pub data_term: DataTerm,
    /// Per-keypoint weights (118): 1 body, 0 ignored, hand / face weights.
    pub keypoint_weights: Vec<f64>,
    pub pose: f64,
    pub shape: f64,
    pub hand: f64,
    pub expression: f64,
    pub jaw: [f64; 3],
    pub bend: f64,
    pub penetration: f64,
    /// PROX's contact term (Stage 1).
    pub contact: Option<ContactConfig>,
    /// PROX-D's scan-to-mesh and mesh-to-scan terms (Stage 1, frames with depth).
    pub depth: Option<DepthWeights>,
    pub friction: Option<FrictionConfig>,
    pub smooth: f64,
    /// The classical L2 baselines on the 81 markers (camera frame): velocity and acceleration.
    pub smooth_velocity: f64,
    pub smooth_acceleration: f64,
    /// Stage 3: L1 pull of occluded markers and the contact-aware foot term.
    pub infill_rec: f64,
    pub infill_contact: Option<FootContactConfig>,
    /// The temporal stages' pull of the pelvis depth to Stage 1's (an extension; off in LEMO).
    pub depth_anchor: Option<DepthAnchorConfig>,
}

pub use lemo_scene::prox::joint_map::keypoint_weights;

/// Targets of Stage 3's infilling terms for one window of T frames.
#[derive(Debug)]
pub struct InfillTargets {
    /// Infilled SSM2 markers `[T−1, 67, 3]`, world.
    pub markers: Tensor,
    /// `[T−1, 67]` true where the marker is occluded (the pull acts there only).
    pub occluded: Tensor,
    /// Predicted foot contacts `[T−1, 4]` (left heel, right heel, left toe, right toe).
    pub contacts: Tensor,
}

/// What some terms compare the body with besides the keypoints.
#[derive(Clone, Copy, Debug, Default)]
pub struct Targets<'a> {
    /// Stage 3's infilled markers and contacts.
    pub infill: Option<&'a InfillTargets>,
    /// Stage 1: the frame's depth points and the body's visible vertices.
    pub scan: Option<(&'a FrameScan, &'a Visibility)>,
    /// The temporal stages' depth anchor: Stage 1's pelvis depth of each frame `[T]`, metres.
    pub stage1_depth: Option<&'a Tensor>,
}

impl Targets<'_> {
    /// Nothing besides the keypoints.
    pub const NONE: Targets<'static> = Targets {
        infill: None,
        scan: None,
        stage1_depth: None,
    };
}

/// A posed batch.
#[derive(Debug)]
pub struct Posed {
    /// Camera frame `[T, V, 3]` / `[T, J, 3]`.
    pub vertices: Tensor,
    pub joints: Tensor,
    /// World frame.
    pub vertices_world: Tensor,
    pub joints_world: Tensor,
    /// `[T, 63]` axis-angle.
    pub body_pose: Tensor,
}

impl Posed {
    /// The pelvis' camera z per frame `[T]` (metres): what the depth anchor compares.
    pub fn pelvis_depth(&self) -> Tensor {
        self.joints.select(1, 0).select(1, 2)
    }
}

/// Poses the body for `p` (betas as given per frame).
pub fn pose(problem: &Problem, p: &MotionParams) -> Result<Posed> {
    let body_pose = p.body_pose(problem.pose_prior.as_ref())?;
    let out = problem
        .body
        .model
        .forward(&p.body_params(body_pose.shallow_clone()))?;
    let vertices_world = problem.cam2world.apply_tensor(&out.vertices)?;
    let joints_world = problem.cam2world.apply_tensor(&out.joints)?;
    Ok(Posed {
        vertices: out.vertices,
        joints: out.joints,
        vertices_world,
        joints_world,
        body_pose,
    })
}

/// One evaluation: the total and every active term (weighted), in a fixed order.
#[derive(Debug)]
pub struct Energy {
    pub total: Tensor,
    pub terms: Vec<(&'static str, Tensor)>,
}

impl Energy {
    /// Term values as numbers.
    pub fn values(&self) -> Vec<(&'static str, f64)> {
        self.terms
            .iter()
            .map(|(n, t)| (*n, t.double_value(&[])))
            .collect()
    }
}

fn sq_sum(x: &Tensor) -> Tensor {
    x.square().sum(Kind::Float)
}

/// The objective of `p` against `keypoints` `[T, 118, 3]` (the frames of `p`).
pub fn energy(
    problem: &Problem,
    p: &MotionParams,
    keypoints: &Tensor,
    w: &Weights,
    targets: Targets<'_>,
) -> Result<Energy> {
    let posed = pose(problem, p)?;
    energy_posed(problem, p, &posed, keypoints, w, targets)
}

/// The named terms of one evaluation, in the order they are summed.
type Terms = Vec<(&'static str, Tensor)>;

/// The 2D keypoint term, over the keypoint slots with a weight only (the others may be unfillable
/// by the model, whose zeros would project to NaN and poison the gradient).
fn keypoint_term(
    problem: &Problem,
    posed: &Posed,
    keypoints: &Tensor,
    w: &Weights,
    t_n: i64,
) -> Result<Option<Tensor>> {
    let dev = problem.device;
    let used: Vec<i64> = w
        .keypoint_weights
        .iter()
        .enumerate()
        .filter(|(_, x)| **x > 0.0)
        .map(|(k, _)| k as i64)
        .collect();
    if w.data <= 0.0 || used.is_empty() {
        return Ok(None);
    }
    let idx = Tensor::from_slice(&used).to_device(dev);
    let mapped = problem.mapper.map(&posed.joints)?.index_select(1, &idx);
    let proj = problem.intrinsics.project_tensor(&mapped)?; // [T,K,2]
    let kps = keypoints.index_select(1, &idx);
    let xy = kps.narrow(2, 0, 2);
    let conf = kps.select(2, 2);
    let kw: Vec<f64> = used
        .iter()
        .map(|&k| w.keypoint_weights[k as usize])
        .collect();
    let kw = Tensor::from_slice(&kw)
        .to_kind(Kind::Float)
        .to_device(dev)
        .reshape([1, -1]);
    let wc2 = (kw * conf).square().unsqueeze(2); // [T,K,1]
    let r = &xy - &proj;
    Ok(Some(match w.data_term {
        DataTerm::Gmof { rho_px } => {
            let r2 = r.square();
            let rho2 = rho_px * rho_px;
            (&wc2 * (&r2 * rho2) / (&r2 + rho2)).sum(Kind::Float) * (w.data * w.data)
        }
        // the mean runs over all 118 slots, as LEMO's
        DataTerm::L1Mean => {
            (&wc2 * r.abs()).sum(Kind::Float) / (t_n * NUM_KEYPOINTS as i64 * 2) as f64 * w.data
        }
    }))
}

/// The per-frame priors (weights squared, `λ²·‖x‖²`; the bending prior `λ²·Σ exp(s·θ)`).
fn prior_terms(p: &MotionParams, posed: &Posed, w: &Weights, dev: tch::Device, terms: &mut Terms) {
    if w.pose > 0.0 {
        terms.push(("pose_prior", sq_sum(&p.pose) * (w.pose * w.pose)));
    }
    if w.shape > 0.0 {
        terms.push(("shape_prior", sq_sum(&p.betas) * (w.shape * w.shape)));
    }
    if w.hand > 0.0 {
        let e = (sq_sum(&p.left_hand_pose) + sq_sum(&p.right_hand_pose)) * (w.hand * w.hand);
        terms.push(("hand_prior", e));
    }
    if w.expression > 0.0 {
        terms.push((
            "expression_prior",
            sq_sum(&p.expression) * (w.expression * w.expression),
        ));
    }
    if w.jaw.iter().any(|&x| x > 0.0) {
        let jw = Tensor::from_slice(&w.jaw)
            .to_kind(Kind::Float)
            .to_device(dev)
            .reshape([1, 3]);
        terms.push(("jaw_prior", sq_sum(&(&p.jaw_pose * jw))));
    }
    if w.bend > 0.0 {
        let idx = Tensor::from_slice(&BEND_INDEX).to_device(dev);
        let sign = Tensor::from_slice(&BEND_SIGN)
            .to_kind(Kind::Float)
            .to_device(dev)
            .reshape([1, 4]);
        let e = (posed.body_pose.index_select(1, &idx) * sign)
            .exp()
            .sum(Kind::Float)
            * (w.bend * w.bend);
        terms.push(("bend_prior", e));
    }
}

/// The scene terms: penetration, PROX contact, LEMO friction.
fn scene_terms(
    problem: &Problem,
    posed: &Posed,
    w: &Weights,
    t_n: i64,
    terms: &mut Terms,
) -> Result<()> {
    if w.penetration > 0.0 {
        terms.push((
            "penetration",
            problem.sdf.penetration_sum(&posed.vertices_world)? * w.penetration,
        ));
    }
    if let Some(c) = &w.contact
        && c.weight > 0.0
    {
        let faces = problem.body.model.faces().to_device(problem.device);
        let e = losses::contact(
            &posed.vertices_world,
            &faces,
            &problem.body.contact,
            problem.contact_scene()?,
            c,
        )?;
        terms.push(("contact", e));
    }
    if let Some(f) = &w.friction
        && t_n >= 2
        && (f.normal_weight > 0.0 || f.tangent_weight > 0.0)
    {
        let fr = losses::friction(
            &problem.sdf,
            &posed.vertices_world,
            &problem.body.friction,
            f,
        )?;
        terms.push(("friction_normal", fr.normal));
        terms.push(("friction_tangent", fr.tangent));
    }
    Ok(())
}

/// Stage 3's terms: the L1 pull of the occluded markers to the infilled ones (a mean over the
/// occluded entries that differ) and the contact-aware foot term.
fn infill_terms(
    problem: &Problem,
    posed: &Posed,
    w: &Weights,
    inf: &InfillTargets,
    t_n: i64,
    terms: &mut Terms,
) -> Result<()> {
    if w.infill_rec > 0.0 {
        let markers = posed
            .vertices_world
            .index_select(1, &problem.body.markers67)
            .narrow(0, 0, t_n - 1);
        let diff = (&inf.markers - markers).abs();
        let mask = inf
            .occluded
            .unsqueeze(2)
            .expand_as(&diff)
            .logical_and(&diff.gt(0.0));
        let count = mask.to_kind(Kind::Float).sum(Kind::Float).clamp_min(1.0);
        let e = diff.where_self(&mask, &diff.zeros_like()).sum(Kind::Float) / count * w.infill_rec;
        terms.push(("infill_rec", e));
    }
    if let Some(fc) = &w.infill_contact
        && fc.weight > 0.0
    {
        let e = losses::foot_contact(
            &posed.vertices_world,
            &problem.body.foot_parts,
            &inf.contacts,
            fc,
        )?;
        terms.push(("infill_contact", e));
    }
    Ok(())
}

/// The classical smoothness baselines (LEMO's `smooth_vel` / `smooth_acc`): the element-wise
/// mean of the squared first (second) time differences of the 81 markers in the camera frame,
/// times the weight.
fn l2_smooth_terms(problem: &Problem, posed: &Posed, w: &Weights, t_n: i64, terms: &mut Terms) {
    if w.smooth_velocity <= 0.0 && w.smooth_acceleration <= 0.0 {
        return;
    }
    let m = posed.vertices.index_select(1, &problem.body.markers81);
    if w.smooth_velocity > 0.0 && t_n >= 2 {
        let v = m.narrow(0, 1, t_n - 1) - m.narrow(0, 0, t_n - 1);
        terms.push((
            "smooth_velocity",
            v.square().mean(Kind::Float) * w.smooth_velocity,
        ));
    }
    if w.smooth_acceleration > 0.0 && t_n >= 3 {
        let a = m.narrow(0, 2, t_n - 2) - m.narrow(0, 1, t_n - 2) * 2.0 + m.narrow(0, 0, t_n - 2);
        terms.push((
            "smooth_acceleration",
            a.square().mean(Kind::Float) * w.smooth_acceleration,
        ));
    }
}

/// PROX-D's depth terms of a single frame.
fn depth_terms(
    posed: &Posed,
    w: &Weights,
    scan: Option<(&FrameScan, &Visibility)>,
    t_n: i64,
    terms: &mut Terms,
) -> Result<()> {
    let (Some(dw), Some((scan, vis))) = (&w.depth, scan) else {
        return Ok(());
    };
    if t_n != 1 {
        return Err(FitError::Config {
            field: "depth terms".into(),
            message: format!("the depth terms fit one frame at a time, got {t_n}"),
        });
    }
    let vertices = posed.vertices.select(0, 0);
    if let Some(e) = scan_to_mesh(&vertices, scan, vis, dw)? {
        terms.push(("scan_to_mesh", e));
    }
    if let Some(e) = mesh_to_scan(&vertices, scan, vis, dw)? {
        terms.push(("mesh_to_scan", e));
    }
    Ok(())
}

/// The depth anchor: `λ · mean_t ρ²d²/(d² + ρ²)` with `d` the pelvis' camera z minus the
/// target's (Stage 1's) in frame t.
fn depth_anchor_term(posed: &Posed, w: &Weights, target: Option<&Tensor>, terms: &mut Terms) {
    let (Some(cfg), Some(z0)) = (&w.depth_anchor, target) else {
        return;
    };
    if cfg.weight <= 0.0 {
        return;
    }
    let d2 = (posed.pelvis_depth() - z0).square();
    let rho2 = cfg.rho_m * cfg.rho_m;
    let e = (&d2 * rho2 / (&d2 + rho2)).mean(Kind::Float) * cfg.weight;
    terms.push(("depth_anchor", e));
}

/// [`energy`] for an already posed batch: the 2D term, the priors, the depth terms, the scene
/// terms, `E_smooth`, the depth anchor and Stage 3's infilling terms, summed in that order.
pub fn energy_posed(
    problem: &Problem,
    p: &MotionParams,
    posed: &Posed,
    keypoints: &Tensor,
    w: &Weights,
    targets: Targets<'_>,
) -> Result<Energy> {
    let dev = problem.device;
    let t_n = p.frames() as i64;
    let mut terms: Terms = Vec::new();
    if let Some(e) = keypoint_term(problem, posed, keypoints, w, t_n)? {
        terms.push(("data_2d", e));
    }
    prior_terms(p, posed, w, dev, &mut terms);
    depth_terms(posed, w, targets.scan, t_n, &mut terms)?;
    scene_terms(problem, posed, w, t_n, &mut terms)?;
    if w.smooth > 0.0 {
        let markers = posed
            .vertices_world
            .index_select(1, &problem.body.markers81);
        terms.push((
            "smooth",
            problem.smooth.energy(&markers, &posed.joints_world)? * w.smooth,
        ));
    }
    l2_smooth_terms(problem, posed, w, t_n, &mut terms);
    depth_anchor_term(posed, w, targets.stage1_depth, &mut terms);
    if let Some(inf) = targets.infill {
        infill_terms(problem, posed, w, inf, t_n, &mut terms)?;
    }
    let mut total = Tensor::zeros([0i64; 0], (Kind::Float, dev));
    for (_, t) in &terms {
        total += t;
    }
    Ok(Energy { total, terms })
}
