//! Ground-related metrics: foot skating (RoHM's definition, and this project's earlier one),
//! ground penetration, and contact precision/recall.

use serde::{Deserialize, Serialize};

use crate::array::Track;
use crate::error::{MetricsError, Result, check_finite_param, check_len, check_positive};

pub use lemo_io::UpAxis;

fn check_3d(track: &Track<'_>) -> Result<()> {
    if track.dim() != 3 {
        return Err(MetricsError::ShapeMismatch {
            input: track.name().to_string(),
            expected: "[T, J, 3]".into(),
            found: track.shape().to_vec(),
        });
    }
    Ok(())
}

/// Which definition of foot skating the headline ratio follows. Both share the per-foot test (a
/// foot skates over a step when its ankle and its toe are both near the floor at the step's
/// first frame and both move horizontally faster than the speed threshold); they differ in how
/// the feet combine and in the ankle threshold.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum SkatingDefinition {
    /// RoHM's evaluation code (`eval_prox_egobody.py`, `eval_amass_full.py`; Zhang et al., CVPR
    /// 2024): a step skates when **both** feet skate; ankle below 0.15 m, toe below 0.10 m,
    /// speeds above 0.10 m/s.
    Rohm,
    /// This project's earlier definition (its first reading of RoHM): a step skates when **at
    /// least one** foot skates; ankle and toe below 0.10 m, speeds above 0.10 m/s.
    AnyFoot,
}

impl SkatingDefinition {
    /// The ankle height threshold the definition uses (m).
    pub fn ankle_height_m(self) -> f64 {
        match self {
            SkatingDefinition::Rohm => 0.15,
            SkatingDefinition::AnyFoot => 0.10,
        }
    }
}

/// Foot-skating settings. Defaults: the any-foot definition, SMPL-X joints L ankle 7, L foot (toe)
/// 10, R ankle 8, R foot 11; 0.10 m height and 0.10 m/s horizontal speed thresholds; 30 fps; z up,
/// floor at 0. [`SkatingConfig::rohm`] gives RoHM's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SkatingConfig {
    pub definition: SkatingDefinition,
    pub fps: f64,
    pub up: UpAxis,
    pub floor_height_m: f64,
    /// `[ankle, toe]` joint indices of the left foot.
    pub left_foot: [usize; 2],
    /// `[ankle, toe]` joint indices of the right foot.
    pub right_foot: [usize; 2],
    /// The ankle counts as near the floor below this height (m).
    pub ankle_height_m: f64,
    /// The toe counts as near the floor below this height (m).
    pub toe_height_m: f64,
    /// A joint moves when its horizontal speed exceeds this (m/s).
    pub speed_mps: f64,
}

impl Default for SkatingConfig {
    fn default() -> Self {
        SkatingConfig::for_definition(SkatingDefinition::AnyFoot)
    }
}

impl SkatingConfig {
    /// The settings of `definition` (its ankle threshold), SMPL-X feet, 30 fps, z up, floor 0.
    pub fn for_definition(definition: SkatingDefinition) -> Self {
        SkatingConfig {
            definition,
            fps: 30.0,
            up: UpAxis::Z,
            floor_height_m: 0.0,
            left_foot: [7, 10],
            right_foot: [8, 11],
            ankle_height_m: definition.ankle_height_m(),
            toe_height_m: 0.10,
            speed_mps: 0.10,
        }
    }

    /// RoHM's definition (both feet, ankle 0.15 m).
    pub fn rohm() -> Self {
        SkatingConfig::for_definition(SkatingDefinition::Rohm)
    }

    pub fn validate(&self) -> Result<()> {
        check_positive("fps", self.fps)?;
        check_finite_param("floor_height_m", self.floor_height_m)?;
        check_positive("ankle_height_m", self.ankle_height_m)?;
        check_positive("toe_height_m", self.toe_height_m)?;
        check_finite_param("speed_mps", self.speed_mps)?;
        if self.speed_mps < 0.0 {
            return Err(MetricsError::InvalidParameter {
                name: "speed_mps".into(),
                message: "must be >= 0".into(),
            });
        }
        Ok(())
    }
}

/// Foot-skating ratios over the T − 1 frame steps.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Skating {
    /// The definition of `ratio` and the ankle threshold used (m).
    pub definition: SkatingDefinition,
    pub ankle_height_m: f64,
    /// The headline number: the fraction of steps that skate by `definition` (both feet for
    /// RoHM's, at least one for the any-foot one).
    pub ratio: f64,
    pub left_ratio: f64,
    pub right_ratio: f64,
    /// Fraction of steps in which at least one foot skates.
    pub any_ratio: f64,
    /// Fraction of steps in which both feet skate.
    pub both_ratio: f64,
    pub steps: usize,
}

/// Foot skating. For the step from frame t to t+1, a foot skates when both its ankle and its toe are
/// near the floor at frame t (height above the floor below `ankle_height_m` / `toe_height_m`) and both
/// move horizontally faster than `speed_mps` (`‖Δp_horizontal‖ · fps`); the step skates when both
/// feet do (RoHM) or one does (any-foot). Needs T ≥ 2.
pub fn foot_skating(joints: &Track<'_>, cfg: &SkatingConfig) -> Result<Skating> {
    cfg.validate()?;
    check_3d(joints)?;
    joints.check_min_frames(2)?;
    for &j in cfg.left_foot.iter().chain(&cfg.right_foot) {
        if j >= joints.points() {
            return Err(MetricsError::IndexOutOfRange {
                input: format!("{} (foot joint)", joints.name()),
                index: j,
                bound: joints.points(),
            });
        }
    }
    let up = cfg.up.index();
    let [h0, h1] = cfg.up.horizontal();
    let foot_skates = |t: usize, foot: [usize; 2]| {
        foot.iter()
            .zip([cfg.ankle_height_m, cfg.toe_height_m])
            .all(|(&j, thr)| {
                let (p, q) = (joints.at(t, j), joints.at(t + 1, j));
                let height = p[up] - cfg.floor_height_m;
                let speed = ((q[h0] - p[h0]).powi(2) + (q[h1] - p[h1]).powi(2)).sqrt() * cfg.fps;
                height < thr && speed > cfg.speed_mps
            })
    };
    let steps = joints.frames() - 1;
    let (mut any, mut left, mut right, mut both) = (0usize, 0usize, 0usize, 0usize);
    for t in 0..steps {
        let l = foot_skates(t, cfg.left_foot);
        let r = foot_skates(t, cfg.right_foot);
        left += l as usize;
        right += r as usize;
        any += (l || r) as usize;
        both += (l && r) as usize;
    }
    let n = steps as f64;
    let (any_ratio, both_ratio) = (any as f64 / n, both as f64 / n);
    Ok(Skating {
        definition: cfg.definition,
        ankle_height_m: cfg.ankle_height_m,
        ratio: match cfg.definition {
            SkatingDefinition::Rohm => both_ratio,
            SkatingDefinition::AnyFoot => any_ratio,
        },
        left_ratio: left as f64 / n,
        right_ratio: right as f64 / n,
        any_ratio,
        both_ratio,
        steps,
    })
}

/// The fit's skating next to the ground truth's own (ground truth skates too: mocap noise, the body
/// model's fit to markers, the floor estimate).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SkatingComparison {
    pub pred: Skating,
    pub gt: Skating,
}

pub fn foot_skating_vs_gt(
    pred: &Track<'_>,
    gt: &Track<'_>,
    cfg: &SkatingConfig,
) -> Result<SkatingComparison> {
    Ok(SkatingComparison {
        pred: foot_skating(pred, cfg)?,
        gt: foot_skating(gt, cfg)?,
    })
}

/// Ground penetration of a point set (body vertices, or joints) against the floor plane.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GroundPenetration {
    /// Fraction of frames whose lowest point is more than `tolerance_m` below the floor.
    pub frequency: f64,
    /// Mean penetration depth over the penetrating frames (m); 0 when none penetrates.
    pub mean_depth_m: f64,
    /// Mean of the per-frame depth over all frames (m).
    pub mean_depth_all_frames_m: f64,
    pub max_depth_m: f64,
    /// Per frame, `max(0, floor − lowest point height)` (m).
    pub per_frame_depth_m: Vec<f64>,
}

/// Ground penetration: per frame, depth = `max(0, floor_height_m − min_j p_j[up])`; the frame
/// penetrates when depth > `tolerance_m` (≥ 0).
pub fn ground_penetration(
    points: &Track<'_>,
    up: UpAxis,
    floor_height_m: f64,
    tolerance_m: f64,
) -> Result<GroundPenetration> {
    check_3d(points)?;
    check_finite_param("floor_height_m", floor_height_m)?;
    check_finite_param("tolerance_m", tolerance_m)?;
    if tolerance_m < 0.0 {
        return Err(MetricsError::InvalidParameter {
            name: "tolerance_m".into(),
            message: format!("must be >= 0, got {tolerance_m}"),
        });
    }
    let u = up.index();
    let per_frame: Vec<f64> = (0..points.frames())
        .map(|t| {
            let low = (0..points.points())
                .map(|j| points.at(t, j)[u])
                .fold(f64::INFINITY, f64::min);
            (floor_height_m - low).max(0.0)
        })
        .collect();
    let pen: Vec<f64> = per_frame
        .iter()
        .copied()
        .filter(|&d| d > tolerance_m)
        .collect();
    let n = per_frame.len() as f64;
    Ok(GroundPenetration {
        frequency: pen.len() as f64 / n,
        mean_depth_m: if pen.is_empty() {
            0.0
        } else {
            pen.iter().sum::<f64>() / pen.len() as f64
        },
        mean_depth_all_frames_m: per_frame.iter().sum::<f64>() / n,
        max_depth_m: per_frame.iter().copied().fold(0.0, f64::max),
        per_frame_depth_m: per_frame,
    })
}

/// Contact classification scores against ground-truth labels.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ContactScores {
    /// TP / (TP + FP); None when nothing is predicted in contact.
    pub precision: Option<f64>,
    /// TP / (TP + FN); None when the ground truth has no contact.
    pub recall: Option<f64>,
    /// Harmonic mean of precision and recall; None when either is None or both are 0.
    pub f1: Option<f64>,
    pub accuracy: f64,
    pub true_positive: usize,
    pub false_positive: usize,
    pub false_negative: usize,
    pub true_negative: usize,
}

/// Precision/recall of predicted contact labels against ground truth (same length, e.g. `[T, K]` flat).
pub fn contact_scores(pred: &[bool], gt: &[bool]) -> Result<ContactScores> {
    if pred.len() != gt.len() {
        return Err(MetricsError::ShapeMismatch {
            input: "gt contact labels".into(),
            expected: format!("{} labels (as many as the predicted ones)", pred.len()),
            found: vec![gt.len()],
        });
    }
    if pred.is_empty() {
        return Err(MetricsError::Empty {
            input: "pred contact labels".into(),
            what: "no labels".into(),
        });
    }
    let (mut tp, mut fp, mut fneg, mut tn) = (0, 0, 0, 0);
    for (&p, &g) in pred.iter().zip(gt) {
        match (p, g) {
            (true, true) => tp += 1,
            (true, false) => fp += 1,
            (false, true) => fneg += 1,
            (false, false) => tn += 1,
        }
    }
    let precision = (tp + fp > 0).then(|| tp as f64 / (tp + fp) as f64);
    let recall = (tp + fneg > 0).then(|| tp as f64 / (tp + fneg) as f64);
    let f1 = match (precision, recall) {
        (Some(p), Some(r)) if p + r > 0.0 => Some(2.0 * p * r / (p + r)),
        _ => None,
    };
    Ok(ContactScores {
        precision,
        recall,
        f1,
        accuracy: (tp + tn) as f64 / pred.len() as f64,
        true_positive: tp,
        false_positive: fp,
        false_negative: fneg,
        true_negative: tn,
    })
}

/// Contact labels `[T, K]` derived from motion, for the `joints` chosen: a joint is in contact at frame
/// t when its height above the floor is below `height_m` and its speed (full 3D, from frame t to t+1;
/// the last frame reuses the previous step) is below `speed_mps`. Needs T ≥ 2.
pub fn contact_labels_from_motion(
    points: &Track<'_>,
    joints: &[usize],
    fps: f64,
    up: UpAxis,
    floor_height_m: f64,
    height_m: f64,
    speed_mps: f64,
) -> Result<Vec<bool>> {
    check_3d(points)?;
    check_positive("fps", fps)?;
    check_finite_param("floor_height_m", floor_height_m)?;
    check_positive("height_m", height_m)?;
    check_positive("speed_mps", speed_mps)?;
    points.check_min_frames(2)?;
    if let Some(&bad) = joints.iter().find(|&&j| j >= points.points()) {
        return Err(MetricsError::IndexOutOfRange {
            input: points.name().to_string(),
            index: bad,
            bound: points.points(),
        });
    }
    let t_max = points.frames();
    let mut out = Vec::with_capacity(t_max * joints.len());
    for t in 0..t_max {
        let (a, b) = if t + 1 < t_max {
            (t, t + 1)
        } else {
            (t - 1, t)
        };
        for &j in joints {
            let (p, q) = (points.at(a, j), points.at(b, j));
            let speed = p
                .iter()
                .zip(q)
                .map(|(x, y)| (y - x) * (y - x))
                .sum::<f64>()
                .sqrt()
                * fps;
            out.push(points.at(t, j)[up.index()] - floor_height_m < height_m && speed < speed_mps);
        }
    }
    check_len("contact labels", out.len(), &[t_max, joints.len()])?;
    Ok(out)
}
