//! Stage configurations: one validated struct per optimisation stage, read from TOML or JSON,
//! with presets that reproduce LEMO's settings (`presets/*.toml`).
//!
//! Unknown keys are errors (a typo never silently falls back to a default), and [`FitConfig::load`]
//! validates every value, naming the offending field (`stage2.window.stride`).

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{FitError, Result};

/// The fewest frames a temporal window may have: the smoothness prior's `E_smooth` and the
/// infilling prior's clip representation pad 8 frames by reflection (shorter windows would pass
/// here and fail after Stage 1).
pub const MIN_WINDOW_FRAMES: usize = lemo_prior::energy::MIN_FRAMES;
/// The most frames a window may have (LEMO: 100; memory grows with it).
pub const MAX_WINDOW_FRAMES: usize = 1000;
/// The most iterations of an Adam run, and of L-BFGS `max_iter` × `steps` (LEMO: 900 Adam
/// steps per window): a bound on the work one configuration value can ask for.
pub const MAX_ITERATIONS: usize = 1_000_000;
/// The longest L-BFGS memory (torch's default: 100).
pub const MAX_HISTORY: usize = 1000;
/// The most Stage 1 phases (PROX-D runs 7).
pub const MAX_PHASES: usize = 100;

/// The optimiser of a stage.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum OptimizerConfig {
    /// Adam with a piecewise-constant learning rate: `lr` until the first entry of `lr_steps`, …;
    /// or, with `cosine`, a linear warm-up to `lr` and a cosine decay.
    Adam {
        lr: f64,
        iterations: usize,
        /// `[iteration, lr]` pairs: from `iteration` on (strictly after, as LEMO's `step > k`), use `lr`.
        #[serde(default)]
        lr_steps: Vec<LrStep>,
        /// A warm-up and cosine decay instead of `lr_steps` (the `lemo-fast` preset).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        cosine: Option<CosineSchedule>,
        /// Learning-rate multipliers per parameter group (1 everywhere: LEMO's single group).
        #[serde(default, skip_serializing_if = "LrScale::is_uniform")]
        lr_scale: LrScale,
        /// Adam's second-moment decay ([`ADAM_BETA2`], torch's default, when left out).
        #[serde(default = "adam_beta2", skip_serializing_if = "is_adam_beta2")]
        beta2: f64,
    },
    /// L-BFGS with strong-Wolfe line search; `steps` calls of up to `max_iter` iterations each.
    Lbfgs {
        #[serde(default = "one")]
        lr: f64,
        max_iter: usize,
        steps: usize,
        #[serde(default = "lbfgs_tolerance_grad")]
        tolerance_grad: f64,
        #[serde(default = "lbfgs_tolerance_change")]
        tolerance_change: f64,
        #[serde(default = "lbfgs_history")]
        history_size: usize,
    },
}

/// torch's default second-moment decay of Adam (LEMO's).
pub const ADAM_BETA2: f64 = 0.999;

fn adam_beta2() -> f64 {
    ADAM_BETA2
}

// serde's skip_serializing_if passes a reference
#[allow(clippy::trivially_copy_pass_by_ref)]
fn is_adam_beta2(b: &f64) -> bool {
    *b == ADAM_BETA2
}

/// Multipliers of Adam's learning rate per parameter group, as torch's parameter groups with
/// their own `lr`. Adam moves every coordinate by about `lr` a step whatever its unit, so a single
/// rate gives metres of translation, radians of the global rotation and the hands' angles the same
/// step; these give each group its own. A group left out keeps 1.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LrScale {
    #[serde(default = "unit")]
    pub transl: f64,
    #[serde(default = "unit")]
    pub global_orient: f64,
    /// The body pose (the pose prior's latent, or axis-angle without one).
    #[serde(default = "unit")]
    pub body_pose: f64,
    /// Both hands' poses.
    #[serde(default = "unit")]
    pub hand_pose: f64,
    /// Jaw, eyes and expression.
    #[serde(default = "unit")]
    pub face: f64,
}

fn unit() -> f64 {
    1.0
}

impl Default for LrScale {
    fn default() -> Self {
        LrScale {
            transl: 1.0,
            global_orient: 1.0,
            body_pose: 1.0,
            hand_pose: 1.0,
            face: 1.0,
        }
    }
}

impl LrScale {
    /// Whether every group keeps the base learning rate.
    pub fn is_uniform(&self) -> bool {
        *self == LrScale::default()
    }

    /// The multiplier of each fitted parameter, by its name in [`crate::params::PARAM_NAMES`].
    pub fn by_param(&self) -> std::collections::BTreeMap<String, f64> {
        crate::params::PARAM_NAMES
            .iter()
            .map(|&n| {
                let s = match n {
                    "transl" => self.transl,
                    "global_orient" => self.global_orient,
                    "pose" => self.body_pose,
                    "left_hand_pose" | "right_hand_pose" => self.hand_pose,
                    _ => self.face,
                };
                (n.to_string(), s)
            })
            .collect()
    }

    fn validate(&self, field: &str) -> Result<()> {
        for (name, v) in [
            ("transl", self.transl),
            ("global_orient", self.global_orient),
            ("body_pose", self.body_pose),
            ("hand_pose", self.hand_pose),
            ("face", self.face),
        ] {
            positive(&format!("{field}.{name}"), v)?;
        }
        Ok(())
    }
}

/// Adam's learning rate over `iterations` steps: `lr · (it + 1) / warmup` for the first `warmup`
/// steps, then a cosine from `lr` down to `final_lr` at the last step.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CosineSchedule {
    pub warmup: usize,
    pub final_lr: f64,
}

impl CosineSchedule {
    /// The learning rate at iteration `it` of `iterations`, peaking at `lr`.
    pub fn lr_at(&self, lr: f64, it: usize, iterations: usize) -> f64 {
        if it < self.warmup {
            return lr * (it + 1) as f64 / self.warmup as f64;
        }
        let decay = iterations.saturating_sub(self.warmup).max(1);
        let x = ((it - self.warmup) as f64 / decay as f64).min(1.0);
        self.final_lr + 0.5 * (lr - self.final_lr) * (1.0 + (std::f64::consts::PI * x).cos())
    }
}

/// A learning-rate change: after iteration `after` (exclusive), use `lr`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LrStep {
    pub after: usize,
    pub lr: f64,
}

// Defaults of fields a configuration file may leave out: the optimiser's own (torch's), one place.
fn one() -> f64 {
    crate::optim::LbfgsConfig::default().lr
}
fn lbfgs_tolerance_grad() -> f64 {
    crate::optim::LbfgsConfig::default().tolerance_grad
}
fn lbfgs_tolerance_change() -> f64 {
    crate::optim::LbfgsConfig::default().tolerance_change
}
fn lbfgs_history() -> usize {
    crate::optim::LbfgsConfig::default().history_size
}

impl OptimizerConfig {
    /// A fresh Adam for this configuration (its first learning rate and its per-group
    /// multipliers); `None` for L-BFGS.
    pub fn adam(&self) -> Option<crate::optim::Adam> {
        let OptimizerConfig::Adam {
            lr_scale, beta2, ..
        } = self
        else {
            return None;
        };
        let mut adam = crate::optim::Adam::new(self.lr_at(0));
        adam.beta2 = *beta2;
        if !lr_scale.is_uniform() {
            adam.lr_scale = lr_scale.by_param();
        }
        Some(adam)
    }

    /// The Adam learning rate at iteration `it` (0-based).
    pub fn lr_at(&self, it: usize) -> f64 {
        match self {
            // the steps increase (validated): the last one passed is the first from the end
            OptimizerConfig::Adam {
                lr,
                iterations,
                cosine: Some(c),
                ..
            } => c.lr_at(*lr, it, *iterations),
            OptimizerConfig::Adam { lr, lr_steps, .. } => lr_steps
                .iter()
                .rev()
                .find(|s| it > s.after)
                .map_or(*lr, |s| s.lr),
            OptimizerConfig::Lbfgs { lr, .. } => *lr,
        }
    }

    fn validate(&self, field: &str) -> Result<()> {
        match self {
            OptimizerConfig::Adam {
                lr,
                iterations,
                lr_steps,
                cosine,
                lr_scale,
                beta2,
            } => {
                positive(&format!("{field}.lr"), *lr)?;
                lr_scale.validate(&format!("{field}.lr_scale"))?;
                if !(*beta2 > 0.0 && *beta2 < 1.0) {
                    return Err(config_err(
                        &format!("{field}.beta2"),
                        &format!("{beta2}: must lie strictly between 0 and 1"),
                    ));
                }
                count_in(
                    &format!("{field}.iterations"),
                    *iterations,
                    1,
                    MAX_ITERATIONS,
                )?;
                if let Some(c) = cosine {
                    if !lr_steps.is_empty() {
                        return Err(config_err(
                            &format!("{field}.cosine"),
                            "replaces lr_steps: give one of the two",
                        ));
                    }
                    count_in(&format!("{field}.cosine.warmup"), c.warmup, 0, *iterations)?;
                    positive(&format!("{field}.cosine.final_lr"), c.final_lr)?;
                    if c.final_lr > *lr {
                        return Err(config_err(
                            &format!("{field}.cosine.final_lr"),
                            &format!("{} is above the peak lr {lr}", c.final_lr),
                        ));
                    }
                }
                for (i, s) in lr_steps.iter().enumerate() {
                    positive(&format!("{field}.lr_steps[{i}].lr"), s.lr)?;
                    if i > 0 && s.after <= lr_steps[i - 1].after {
                        return Err(config_err(
                            &format!("{field}.lr_steps[{i}].after"),
                            "must increase",
                        ));
                    }
                }
            }
            OptimizerConfig::Lbfgs {
                lr,
                max_iter,
                steps,
                tolerance_grad,
                tolerance_change,
                history_size,
            } => {
                positive(&format!("{field}.lr"), *lr)?;
                count_in(&format!("{field}.max_iter"), *max_iter, 1, MAX_ITERATIONS)?;
                count_in(&format!("{field}.steps"), *steps, 1, MAX_ITERATIONS)?;
                if max_iter.saturating_mul(*steps) > MAX_ITERATIONS {
                    return Err(config_err(
                        &format!("{field}.steps"),
                        &format!(
                            "max_iter {max_iter} × steps {steps} exceeds {MAX_ITERATIONS} iterations"
                        ),
                    ));
                }
                non_negative(&format!("{field}.tolerance_grad"), *tolerance_grad)?;
                non_negative(&format!("{field}.tolerance_change"), *tolerance_change)?;
                count_in(
                    &format!("{field}.history_size"),
                    *history_size,
                    1,
                    MAX_HISTORY,
                )?;
            }
        }
        Ok(())
    }
}

/// OpenPose keypoint weighting (shared by the stages that use 2D keypoints).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct KeypointConfig {
    /// Weight of the 42 hand keypoints.
    pub hand_weight: f64,
    /// Weight of the 51 face keypoints.
    pub face_weight: f64,
    /// BODY_25 keypoints given weight 0 (LEMO: neck 1, right hip 9, left hip 12).
    pub ignore_body: Vec<usize>,
}

/// One phase of Stage 1's weight schedule (PROX-D runs 7).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Stage1Phase {
    pub data: f64,
    pub pose: f64,
    pub shape: f64,
    pub expression: f64,
    pub hand: f64,
    /// Per-component jaw prior weights.
    pub jaw: [f64; 3],
    /// Bending prior weight (PROX: 3.17 × pose).
    pub bend: f64,
    pub hand_keypoints: f64,
    pub face_keypoints: f64,
    pub penetration: f64,
    pub contact: f64,
    /// PROX-D's scan-to-mesh and mesh-to-scan weights (frames with depth; 0 without).
    #[serde(default)]
    pub s2m: f64,
    #[serde(default)]
    pub m2s: f64,
    /// Whether the translation is free in this phase.
    pub optimize_translation: bool,
}

/// Where Stage 1's per-frame fits come from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Stage1Source {
    /// Fit every frame to the 2D keypoints (PROX-D-like), warm-started from the previous frame.
    Fit,
    /// Use the recording's per-frame fits (e.g. PROX-D's) as they are.
    Import,
}

/// Where Stage 1 starts a frame's fit.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Stage1Start {
    /// Every frame from scratch, as PROX-D: the mean pose at the frame's initial translation
    /// (mean of its depth points, else the similar-triangles guess), the camera/orientation
    /// initialisation, and the 180° retry on side views.
    PerFrame,
    /// Frame 0 as `per_frame`; every later frame from the previous frame's result (faster, and
    /// the schedule may then be shorter).
    PreviousFrame,
}

/// Stage 1: per-frame fitting.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Stage1Config {
    pub source: Stage1Source,
    pub start: Stage1Start,
    pub optimizer: OptimizerConfig,
    /// GMoF robustness scale of the 2D term, pixels.
    pub rho_px: f64,
    /// Scene contact: robust scale (metres) and the normal-angle test (degrees).
    pub contact_rho_m: f64,
    pub contact_angle_deg: f64,
    /// GMoF scales of scan-to-mesh and mesh-to-scan, metres (PROX: 0.2, 0.5).
    pub s2m_rho_m: f64,
    pub m2s_rho_m: f64,
    /// At most this many depth points per frame in the scan-to-mesh sum (an evenly strided
    /// subsample, scaled to the full count; docs/fitting.md).
    pub max_scan_points: usize,
    /// The camera/orientation initialisation: λ_depth of `λ_depth²·(t_z − t0_z)²` (PROX's
    /// `depth_loss_weight`, 1e2) and the shoulder distance below which a frame is a side view
    /// and is fitted twice, the second time turned by 180° (PROX's `side_view_thsh`, 25 px).
    pub init_depth_weight: f64,
    pub side_view_threshold_px: f64,
    /// λ of `λ²·(t_z − t_fit_z)²` pulling every phase's depth to the recording's own per-frame
    /// fit (e.g. an imported PROX-D fit). Off (0) in the presets: a synthetic recording's fits
    /// derive from its ground truth.
    #[serde(default, alias = "depth_weight")]
    pub fit_anchor_weight: f64,
    /// BODY_25 keypoints given weight 0 (the hand and face weights are per phase).
    pub ignore_body_keypoints: Vec<usize>,
    /// The schedule for frames with depth (PROX-D: 7 phases with the depth terms).
    pub phases: Vec<Stage1Phase>,
    /// With `start = "previous_frame"`, warm-started frames skip the phases before this index
    /// (the early phases exist to bring a mean-pose start into shape). 0 runs them all.
    #[serde(default)]
    pub warm_start_phase: usize,
    /// With `start = "previous_frame"`, the optimiser of warm-started frames (default:
    /// `optimizer`); a warm start needs far fewer iterations than a start from the mean pose.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub warm_optimizer: Option<OptimizerConfig>,
    /// The schedule for frames without depth (PROX's RGB configuration); when empty, `phases`
    /// without their depth terms.
    #[serde(default)]
    pub rgb_phases: Vec<Stage1Phase>,
}

impl Stage1Config {
    /// The phases of a warm-started frame: the schedule from [`Stage1Config::warm_start_phase`].
    pub fn warm_schedule(&self, depth: crate::scan::DepthAvailability) -> Vec<Stage1Phase> {
        self.schedule(depth)
            .into_iter()
            .skip(self.warm_start_phase)
            .collect()
    }

    /// The schedule of a frame with or without depth points.
    pub fn schedule(&self, depth: crate::scan::DepthAvailability) -> Vec<Stage1Phase> {
        match depth {
            crate::scan::DepthAvailability::Present => self.phases.clone(),
            crate::scan::DepthAvailability::Absent if !self.rgb_phases.is_empty() => {
                self.rgb_phases.clone()
            }
            crate::scan::DepthAvailability::Absent => self
                .phases
                .iter()
                .map(|p| Stage1Phase {
                    s2m: 0.0,
                    m2s: 0.0,
                    ..p.clone()
                })
                .collect(),
        }
    }
}

/// Sliding windows of the temporal stages.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WindowConfig {
    pub frames: usize,
    pub stride: usize,
    /// Leading frames of every window but the first, frozen at the previous window's result.
    pub frozen: usize,
}

/// Term weights of the temporal stages (Stage 2; Stage 3 adds [`InfillConfig`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TemporalWeights {
    pub data: f64,
    pub pose: f64,
    pub hand: f64,
    pub expression: f64,
    pub jaw: f64,
    pub bend: f64,
    pub penetration: f64,
    pub friction_normal: f64,
    pub friction_tangent: f64,
    pub smooth: f64,
    /// The classical baseline (LEMO's disabled `smooth_vel`): the element-wise mean of the squared
    /// first time differences of the 81 markers, camera frame (metres per frame), times this
    /// (LEMO: 1e3). 0 (the default) leaves the term out.
    #[serde(default)]
    pub smooth_velocity: f64,
    /// The classical baseline (LEMO's disabled `smooth_acc`): the element-wise mean of the squared
    /// second time differences of the 81 markers, camera frame, times this (LEMO: 1e6).
    #[serde(default)]
    pub smooth_acceleration: f64,
}

/// LEMO's friction term.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FrictionConfig {
    /// Vertices with scene SDF below this are in contact, metres.
    pub contact_distance_m: f64,
    /// Tangential speeds at or below this are ignored, metres per frame.
    pub min_tangent_speed_m_per_frame: f64,
}

/// An extension, not LEMO's: a temporal stage's pull of every frame's pelvis depth (its camera z)
/// towards Stage 1's, which the depth image fixed. LEMO's temporal stages use no depth term, so
/// there the depth along each camera ray is free (docs/fitting.md, "Depth in the temporal
/// stages").
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DepthAnchorConfig {
    /// λ of `λ · mean_t ρ²d²/(d² + ρ²)`, with `d` the pelvis' camera z minus Stage 1's (metres).
    pub weight: f64,
    /// ρ, metres: a frame whose depth is much farther than ρ from Stage 1's (a failed Stage 1
    /// frame) pulls with at most `λ·ρ²`.
    pub rho_m: f64,
}

impl DepthAnchorConfig {
    fn validate(&self, stage: &str) -> Result<()> {
        non_negative(&format!("{stage}.depth_anchor.weight"), self.weight)?;
        positive(&format!("{stage}.depth_anchor.rho_m"), self.rho_m)
    }
}

/// Stage 2: temporal fitting with the smoothness prior and friction.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Stage2Config {
    pub window: WindowConfig,
    pub optimizer: OptimizerConfig,
    pub weights: TemporalWeights,
    pub friction: FrictionConfig,
    pub keypoints: KeypointConfig,
    /// Off (absent) in LEMO's presets.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub depth_anchor: Option<DepthAnchorConfig>,
}

/// Where Stage 3 starts.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Stage3Init {
    /// From Stage 2's result (the intended S1 → S2 → S3 chain).
    Stage2,
    /// From Stage 1's per-frame fits (what LEMO's released code does, by an option-name typo).
    Stage1,
}

/// The contact-aware motion infilling prior in Stage 3.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InfillConfig {
    /// L1 pull of occluded markers toward the infilled ones.
    pub rec_weight: f64,
    /// Contact-aware foot term.
    pub contact_weight: f64,
    /// Per-window test-time fine-tuning: Adam steps and learning rate.
    pub finetune_steps: usize,
    pub finetune_lr: f64,
    /// Foot-vertex speeds above this count on predicted-contact frames, m/s.
    pub foot_speed_threshold_m_per_s: f64,
}

/// Stage 3: Stage 2's terms plus the infilling prior.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Stage3Config {
    pub init: Stage3Init,
    pub window: WindowConfig,
    pub optimizer: OptimizerConfig,
    pub weights: TemporalWeights,
    pub friction: FrictionConfig,
    pub keypoints: KeypointConfig,
    pub infill: InfillConfig,
    /// Off (absent) in LEMO's presets.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub depth_anchor: Option<DepthAnchorConfig>,
}

/// LEMO's AMASS per-frame fitting to (infilled) markers.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AmassPerFrameConfig {
    /// Adam for frame 0 (LEMO: lr 0.1) and for later frames (0.01), each with its own schedule.
    pub first_frame: OptimizerConfig,
    pub later_frames: OptimizerConfig,
    pub marker: f64,
    pub pose: f64,
    pub shape: f64,
    pub hand: f64,
    /// Initial translation and axis-angle orientation of frame 0 (floor-shifted canonical frame).
    pub init_transl: [f64; 3],
    pub init_orient: [f64; 3],
}

/// LEMO's AMASS temporal fitting.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AmassTemporalConfig {
    pub optimizer: OptimizerConfig,
    pub marker: f64,
    pub pose: f64,
    pub shape: f64,
    pub hand: f64,
    pub foot: f64,
    pub smooth: f64,
    pub foot_speed_threshold_m_per_s: f64,
}

/// A whole fitting configuration.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FitConfig {
    pub stage1: Stage1Config,
    pub stage2: Stage2Config,
    pub stage3: Stage3Config,
    pub amass_perframe: AmassPerFrameConfig,
    pub amass_temporal: AmassTemporalConfig,
}

/// The key of a configuration that starts from a preset.
const EXTENDS: &str = "extends";
/// How many presets a configuration may extend in a chain (the shipped ones need 2).
const MAX_EXTENDS_DEPTH: usize = 4;

/// `table` with its `extends` chain resolved: the named preset's table with `table` merged in.
fn resolve_extends(mut table: toml::Table, path: &Path, depth: usize) -> Result<toml::Table> {
    let Some(base) = table.remove(EXTENDS) else {
        return Ok(table);
    };
    let names: Vec<&str> = Preset::ALL.iter().map(|p| p.name()).collect();
    let preset = base
        .as_str()
        .and_then(Preset::from_name)
        .ok_or_else(|| FitError::ConfigFile {
            path: path.to_path_buf(),
            message: format!("`{EXTENDS}` = {base}: expected a preset name, one of {names:?}"),
        })?;
    if depth >= MAX_EXTENDS_DEPTH {
        return Err(FitError::ConfigFile {
            path: path.to_path_buf(),
            message: format!("`{EXTENDS}` chains more than {MAX_EXTENDS_DEPTH} presets"),
        });
    }
    let base: toml::Table =
        preset
            .toml()
            .parse()
            .map_err(|e: toml::de::Error| FitError::ConfigFile {
                path: Path::new(preset.name()).to_path_buf(),
                message: e.to_string(),
            })?;
    let mut merged = resolve_extends(base, Path::new(preset.name()), depth + 1)?;
    merge_tables(&mut merged, table);
    Ok(merged)
}

/// Merges `top` into `base`: tables key by key, every other value replaced. A table whose `kind`
/// changes (an optimiser: `adam` for `lbfgs`) is replaced whole, since the other kind's keys
/// would not fit it.
fn merge_tables(base: &mut toml::Table, top: toml::Table) {
    for (k, v) in top {
        match (base.get_mut(&k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(t))
                if t.get("kind").is_none_or(|kind| b.get("kind") == Some(kind)) =>
            {
                merge_tables(b, t);
            }
            (_, v) => {
                base.insert(k, v);
            }
        }
    }
}

/// Shipped presets.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum Preset {
    /// LEMO's PROX Stage 2/3 (`PROXD_temp_S2.yaml`, `S3.yaml`), PROX-D's Stage 1 schedule, and
    /// LEMO's AMASS per-frame and temporal fitting.
    Lemo,
    /// Few iterations for the demo and the tests.
    Demo,
    /// `lemo` with a third of the temporal stages' Adam steps, under a warm-up and cosine decay
    /// of the learning rate (docs/performance.md, "converge").
    LemoFast,
}

impl Preset {
    pub fn name(self) -> &'static str {
        match self {
            Preset::Lemo => "lemo",
            Preset::Demo => "demo",
            Preset::LemoFast => "lemo-fast",
        }
    }

    /// Every preset, in the order of the documentation.
    pub const ALL: [Preset; 3] = [Preset::Lemo, Preset::LemoFast, Preset::Demo];

    pub fn from_name(name: &str) -> Option<Preset> {
        Preset::ALL.into_iter().find(|p| p.name() == name)
    }

    /// The preset's TOML text (`lemo-fast`'s names the preset it `extends`).
    pub fn toml(self) -> &'static str {
        match self {
            Preset::Lemo => include_str!("../presets/lemo.toml"),
            Preset::Demo => include_str!("../presets/demo.toml"),
            Preset::LemoFast => include_str!("../presets/lemo-fast.toml"),
        }
    }

    pub fn config(self) -> Result<FitConfig> {
        FitConfig::from_toml(self.toml(), Path::new(self.name()))
    }
}

impl FitConfig {
    /// Reads a `.toml` or `.json` file, then validates it.
    pub fn load(path: &Path) -> Result<FitConfig> {
        let text = std::fs::read_to_string(path).map_err(|e| FitError::ConfigFile {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        match path.extension().and_then(|e| e.to_str()) {
            Some("toml") => Self::from_toml(&text, path),
            Some("json") => {
                let cfg: FitConfig =
                    serde_json::from_str(&text).map_err(|e| FitError::ConfigFile {
                        path: path.to_path_buf(),
                        message: e.to_string(),
                    })?;
                cfg.validate().map_err(|e| e.in_file(path))?;
                Ok(cfg)
            }
            _ => Err(FitError::ConfigFile {
                path: path.to_path_buf(),
                message: "expected a .toml or .json file".into(),
            }),
        }
    }

    /// Reads a configuration from TOML text (`path` names it in errors). A top-level
    /// `extends = "PRESET"` starts from that preset and replaces what the text gives: tables are
    /// merged key by key, every other value (arrays such as `stage1.phases` included) is replaced.
    pub fn from_toml(text: &str, path: &Path) -> Result<FitConfig> {
        let file_err = |message: String| FitError::ConfigFile {
            path: path.to_path_buf(),
            message,
        };
        // a TOML table holds integers up to i64::MAX only: a text it cannot hold goes to serde
        // directly, which reads `usize` fields whole and so reports their bounds by name
        let cfg: FitConfig = match text.parse::<toml::Table>() {
            Ok(table) if table.contains_key(EXTENDS) => {
                toml::Value::Table(resolve_extends(table, path, 0)?)
                    .try_into()
                    .map_err(|e: toml::de::Error| file_err(e.to_string()))?
            }
            // parsed from the text, so that errors point at its lines
            _ => toml::from_str(text).map_err(|e| file_err(e.to_string()))?,
        };
        cfg.validate().map_err(|e| e.in_file(path))?;
        Ok(cfg)
    }

    pub fn to_toml(&self) -> String {
        toml::to_string(self).unwrap_or_default()
    }

    /// Checks every value; errors name the field.
    pub fn validate(&self) -> Result<()> {
        self.stage1.validate()?;
        let s2 = &self.stage2;
        validate_temporal(
            "stage2",
            &s2.window,
            &s2.optimizer,
            &s2.weights,
            &s2.friction,
            &s2.keypoints,
        )?;
        if let Some(d) = &s2.depth_anchor {
            d.validate("stage2")?;
        }
        self.stage3.validate()?;
        self.amass_perframe.validate()?;
        self.amass_temporal.validate()
    }
}

impl Stage1Phase {
    fn validate(&self, field: &str) -> Result<()> {
        let p = self;
        for (name, v) in [
            ("data", p.data),
            ("pose", p.pose),
            ("shape", p.shape),
            ("expression", p.expression),
            ("hand", p.hand),
            ("bend", p.bend),
            ("hand_keypoints", p.hand_keypoints),
            ("face_keypoints", p.face_keypoints),
            ("penetration", p.penetration),
            ("contact", p.contact),
            ("s2m", p.s2m),
            ("m2s", p.m2s),
            ("jaw[0]", p.jaw[0]),
            ("jaw[1]", p.jaw[1]),
            ("jaw[2]", p.jaw[2]),
        ] {
            non_negative(&format!("{field}.{name}"), v)?;
        }
        Ok(())
    }
}

impl Stage1Config {
    fn validate(&self) -> Result<()> {
        self.optimizer.validate("stage1.optimizer")?;
        if let Some(o) = &self.warm_optimizer {
            o.validate("stage1.warm_optimizer")?;
        }
        positive("stage1.rho_px", self.rho_px)?;
        positive("stage1.contact_rho_m", self.contact_rho_m)?;
        in_range(
            "stage1.contact_angle_deg",
            self.contact_angle_deg,
            0.0,
            180.0,
        )?;
        positive("stage1.s2m_rho_m", self.s2m_rho_m)?;
        positive("stage1.m2s_rho_m", self.m2s_rho_m)?;
        at_least_one("stage1.max_scan_points", self.max_scan_points)?;
        non_negative("stage1.init_depth_weight", self.init_depth_weight)?;
        non_negative("stage1.side_view_threshold_px", self.side_view_threshold_px)?;
        non_negative("stage1.fit_anchor_weight", self.fit_anchor_weight)?;
        if let Some(bad) = self.ignore_body_keypoints.iter().find(|&&k| k >= 25) {
            return Err(config_err(
                "stage1.ignore_body_keypoints",
                &format!("{bad} is not a BODY_25 keypoint (0..=24)"),
            ));
        }
        if self.phases.len() > MAX_PHASES {
            return Err(config_err(
                "stage1.phases",
                &format!("{} phases: at most {MAX_PHASES}", self.phases.len()),
            ));
        }
        if self.phases.is_empty() && self.source == Stage1Source::Fit {
            return Err(config_err(
                "stage1.phases",
                "at least one phase is needed to fit",
            ));
        }
        for (i, p) in self.phases.iter().enumerate() {
            p.validate(&format!("stage1.phases[{i}]"))?;
        }
        for (i, p) in self.rgb_phases.iter().enumerate() {
            p.validate(&format!("stage1.rgb_phases[{i}]"))?;
        }
        let shortest = if self.rgb_phases.is_empty() {
            self.phases.len()
        } else {
            self.phases.len().min(self.rgb_phases.len())
        };
        if self.source == Stage1Source::Fit && self.warm_start_phase >= shortest {
            return Err(config_err(
                "stage1.warm_start_phase",
                &format!(
                    "{} leaves no phase for warm-started frames (the schedules have {shortest})",
                    self.warm_start_phase
                ),
            ));
        }
        Ok(())
    }
}

impl Stage3Config {
    fn validate(&self) -> Result<()> {
        validate_temporal(
            "stage3",
            &self.window,
            &self.optimizer,
            &self.weights,
            &self.friction,
            &self.keypoints,
        )?;
        if let Some(d) = &self.depth_anchor {
            d.validate("stage3")?;
        }
        let i = &self.infill;
        non_negative("stage3.infill.rec_weight", i.rec_weight)?;
        non_negative("stage3.infill.contact_weight", i.contact_weight)?;
        positive("stage3.infill.finetune_lr", i.finetune_lr)?;
        count_in(
            "stage3.infill.finetune_steps",
            i.finetune_steps,
            0,
            MAX_ITERATIONS,
        )?;
        non_negative(
            "stage3.infill.foot_speed_threshold_m_per_s",
            i.foot_speed_threshold_m_per_s,
        )
    }
}

impl AmassPerFrameConfig {
    fn validate(&self) -> Result<()> {
        self.first_frame.validate("amass_perframe.first_frame")?;
        self.later_frames.validate("amass_perframe.later_frames")?;
        for (name, v) in [
            ("marker", self.marker),
            ("pose", self.pose),
            ("shape", self.shape),
            ("hand", self.hand),
        ] {
            non_negative(&format!("amass_perframe.{name}"), v)?;
        }
        if self.init_transl.iter().any(|v| !v.is_finite()) {
            return Err(config_err("amass_perframe.init_transl", "must be finite"));
        }
        if self.init_orient.iter().any(|v| !v.is_finite()) {
            return Err(config_err("amass_perframe.init_orient", "must be finite"));
        }
        Ok(())
    }
}

impl AmassTemporalConfig {
    fn validate(&self) -> Result<()> {
        self.optimizer.validate("amass_temporal.optimizer")?;
        for (name, v) in [
            ("marker", self.marker),
            ("pose", self.pose),
            ("shape", self.shape),
            ("hand", self.hand),
            ("foot", self.foot),
            ("smooth", self.smooth),
        ] {
            non_negative(&format!("amass_temporal.{name}"), v)?;
        }
        non_negative(
            "amass_temporal.foot_speed_threshold_m_per_s",
            self.foot_speed_threshold_m_per_s,
        )
    }
}

impl KeypointConfig {
    fn validate(&self, field: &str) -> Result<()> {
        non_negative(&format!("{field}.hand_weight"), self.hand_weight)?;
        non_negative(&format!("{field}.face_weight"), self.face_weight)?;
        if let Some(bad) = self.ignore_body.iter().find(|&&k| k >= 25) {
            return Err(config_err(
                &format!("{field}.ignore_body"),
                &format!("{bad} is not a BODY_25 keypoint (0..=24)"),
            ));
        }
        Ok(())
    }
}

fn validate_temporal(
    stage: &str,
    w: &WindowConfig,
    o: &OptimizerConfig,
    tw: &TemporalWeights,
    f: &FrictionConfig,
    k: &KeypointConfig,
) -> Result<()> {
    if !(MIN_WINDOW_FRAMES..=MAX_WINDOW_FRAMES).contains(&w.frames) {
        return Err(config_err(
            &format!("{stage}.window.frames"),
            &format!(
                "{}: must be in {MIN_WINDOW_FRAMES}..={MAX_WINDOW_FRAMES} (the priors pad 8 frames by reflection)",
                w.frames
            ),
        ));
    }
    at_least_one(&format!("{stage}.window.stride"), w.stride)?;
    if w.stride > w.frames {
        return Err(config_err(
            &format!("{stage}.window.stride"),
            &format!("{} exceeds the window length {}", w.stride, w.frames),
        ));
    }
    if w.frozen.saturating_add(w.stride) > w.frames {
        return Err(config_err(
            &format!("{stage}.window.frozen"),
            &format!(
                "{} frozen frames + stride {} exceed the window length {}: frozen frames must lie in the previous window",
                w.frozen, w.stride, w.frames
            ),
        ));
    }
    o.validate(&format!("{stage}.optimizer"))?;
    for (name, v) in [
        ("data", tw.data),
        ("pose", tw.pose),
        ("hand", tw.hand),
        ("expression", tw.expression),
        ("jaw", tw.jaw),
        ("bend", tw.bend),
        ("penetration", tw.penetration),
        ("friction_normal", tw.friction_normal),
        ("friction_tangent", tw.friction_tangent),
        ("smooth", tw.smooth),
        ("smooth_velocity", tw.smooth_velocity),
        ("smooth_acceleration", tw.smooth_acceleration),
    ] {
        non_negative(&format!("{stage}.weights.{name}"), v)?;
    }
    non_negative(
        &format!("{stage}.friction.contact_distance_m"),
        f.contact_distance_m,
    )?;
    non_negative(
        &format!("{stage}.friction.min_tangent_speed_m_per_frame"),
        f.min_tangent_speed_m_per_frame,
    )?;
    k.validate(&format!("{stage}.keypoints"))
}

fn config_err(field: &str, message: &str) -> FitError {
    FitError::Config {
        field: field.to_string(),
        message: message.to_string(),
    }
}

fn positive(field: &str, v: f64) -> Result<()> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(config_err(
            field,
            &format!("{v}: must be a positive number"),
        ))
    }
}

fn non_negative(field: &str, v: f64) -> Result<()> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(config_err(
            field,
            &format!("{v}: must be a finite number ≥ 0"),
        ))
    }
}

fn in_range(field: &str, v: f64, lo: f64, hi: f64) -> Result<()> {
    if v.is_finite() && v >= lo && v <= hi {
        Ok(())
    } else {
        Err(config_err(field, &format!("{v}: must be in [{lo}, {hi}]")))
    }
}

fn count_in(field: &str, v: usize, lo: usize, hi: usize) -> Result<()> {
    if (lo..=hi).contains(&v) {
        Ok(())
    } else {
        Err(config_err(field, &format!("{v}: must be in {lo}..={hi}")))
    }
}

fn at_least_one(field: &str, v: usize) -> Result<()> {
    if v >= 1 {
        Ok(())
    } else {
        Err(config_err(field, "must be at least 1"))
    }
}
