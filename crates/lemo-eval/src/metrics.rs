//! The report type ([`Metrics`]: one JSON schema for `lemo eval`, `lemo fit` and the
//! experiments) and [`evaluate`], which fills it from a motion and its ground truth.
//! Positions in millimetres, accelerations in m/s², jerk in m/s³ (docs/metrics.md).

use lemo_body::MarkerMask;
use lemo_io::UpAxis;
use lemo_metrics as m;
use serde::{Deserialize, Serialize};

use crate::motion::EvalMotion;
use crate::points::PointArray;
use crate::{Result, invalid};

/// Position, dynamics and PSKL metrics of one point set (joints or markers) against ground truth.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PointMetrics {
    /// Points evaluated per frame.
    pub count: usize,
    pub mpjpe_mm: f64,
    pub pa_mpjpe_mm: f64,
    pub per_point_mm: Vec<f64>,
    pub per_frame_mm: Vec<f64>,
    /// Frames with an occluded marker, and the mean error over them.
    pub occluded_frames: Option<usize>,
    pub mpjpe_occluded_frames_mm: Option<f64>,
    /// The error split by a per-point visibility mask.
    pub split: Option<m::SplitError>,
    pub accel_error_mps2: Option<f64>,
    pub accel_mps2: Option<f64>,
    pub accel_gt_mps2: Option<f64>,
    pub jitter_mps3: Option<f64>,
    pub jitter_gt_mps3: Option<f64>,
    /// PSKL of the accelerations (the prediction against the ground truth, and back).
    pub pskl_pred_gt: Option<f64>,
    pub pskl_gt_pred: Option<f64>,
}

/// Ground penetration of the prediction and of the ground truth.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GroundPenetrationPair {
    /// `vertices` or `joints`.
    pub points: String,
    pub pred: m::GroundPenetration,
    pub gt: m::GroundPenetration,
}

/// Every metric of one motion (a method's result on one recording, or one stage of a fit).
/// Entries the inputs do not allow are absent.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    pub frames: usize,
    pub fps: f64,
    /// The body joints (the first `body_joints` of the files' joints).
    pub joints: PointMetrics,
    pub markers: Option<PointMetrics>,
    pub skating: Option<m::SkatingComparison>,
    pub ground_penetration: Option<GroundPenetrationPair>,
    pub contact: Option<m::ContactScores>,
    /// Against the recording's (or the ground truth file's) 2D keypoints.
    pub joint_error_2d: Option<m::JointError2d>,
    pub non_collision: Option<m::NonCollision>,
    /// The body joints' error along the recording camera's optical axis and across it.
    pub camera_axes: Option<m::CameraAxisError>,
}

/// Settings of [`evaluate`].
#[derive(Clone, Debug)]
pub struct EvalOptions {
    /// Frame rate (default: the files', else 30).
    pub fps: Option<f64>,
    /// Joints `0..body_joints` are evaluated (22: the SMPL-X body joints).
    pub body_joints: usize,
    pub up: UpAxis,
    pub floor_height_m: f64,
    /// Per-joint visibility `[T, J]` or `[J]` over the body joints.
    pub joint_mask: Option<Vec<bool>>,
    /// Marker visibility (splits the marker error; its occluded frames split the joint error).
    pub marker_mask: Option<MarkerMask>,
    /// OpenPose confidence threshold for 2DJE (keypoints count when confidence > it).
    pub conf_threshold: f64,
    /// The skating definition, and its ankle height threshold when not the definition's own.
    pub skating: m::SkatingDefinition,
    pub skating_ankle_height_m: Option<f64>,
}

impl Default for EvalOptions {
    fn default() -> Self {
        EvalOptions {
            fps: None,
            body_joints: 22,
            up: UpAxis::Z,
            floor_height_m: 0.0,
            joint_mask: None,
            marker_mask: None,
            conf_threshold: 0.0,
            skating: m::SkatingDefinition::AnyFoot,
            skating_ankle_height_m: None,
        }
    }
}

impl Metrics {
    /// Errors on the first metric that is not finite, naming it (JSON would write it as `null`,
    /// passing a broken metric as an absent one): inputs far outside metres, or degenerate.
    pub fn check_finite(&self) -> Result<()> {
        match crate::finite::first_non_finite(self) {
            Some((path, v)) => Err(invalid(
                "metrics",
                format!(
                    "`{path}` is not finite ({v}): the inputs are too large or degenerate for it (positions must be in metres)"
                ),
            )),
            None => Ok(()),
        }
    }
}

/// Position, dynamics and PSKL metrics of `pred` against `gt` (same shape).
fn point_metrics(
    pred: &m::Track<'_>,
    gt: &m::Track<'_>,
    fps: f64,
    occluded_frames: Option<&[bool]>,
    mask: Option<&[bool]>,
) -> Result<PointMetrics> {
    let e = m::mpjpe(pred, gt)?;
    let occ: Option<Vec<f64>> = occluded_frames.map(|o| {
        e.per_frame_m
            .iter()
            .zip(o)
            .filter(|(_, o)| **o)
            .map(|(x, _)| *x)
            .collect()
    });
    let mut p = PointMetrics {
        count: pred.points(),
        mpjpe_mm: e.mean_m * 1e3,
        pa_mpjpe_mm: m::pa_mpjpe(pred, gt)?.mean_m * 1e3,
        per_point_mm: e.per_point_m.iter().map(|x| x * 1e3).collect(),
        per_frame_mm: e.per_frame_m.iter().map(|x| x * 1e3).collect(),
        occluded_frames: occ.as_ref().map(Vec::len),
        mpjpe_occluded_frames_mm: occ
            .as_ref()
            .filter(|o| !o.is_empty())
            .map(|o| o.iter().sum::<f64>() / o.len() as f64 * 1e3),
        split: mask
            .map(|v| m::split_position_error(pred, gt, v, "visibility mask"))
            .transpose()?,
        accel_error_mps2: None,
        accel_mps2: None,
        accel_gt_mps2: None,
        jitter_mps3: None,
        jitter_gt_mps3: None,
        pskl_pred_gt: None,
        pskl_gt_pred: None,
    };
    if pred.frames() >= 3 {
        p.accel_error_mps2 = Some(m::acceleration_error(pred, gt, fps)?.mean);
        p.accel_mps2 = Some(m::mean_acceleration(pred, fps)?.mean);
        p.accel_gt_mps2 = Some(m::mean_acceleration(gt, fps)?.mean);
        let sp = m::Sequences::new(pred.name(), pred.data(), &pred.shape())?;
        let sg = m::Sequences::new(gt.name(), gt.data(), &gt.shape())?;
        let r = m::pskl(
            &sp,
            &sg,
            &m::PsklConfig {
                fps,
                ..Default::default()
            },
        )?;
        (p.pskl_pred_gt, p.pskl_gt_pred) = (Some(r.pskl_ab), Some(r.pskl_ba));
    }
    if pred.frames() >= 4 {
        p.jitter_mps3 = Some(m::jitter(pred, fps)?.mean);
        p.jitter_gt_mps3 = Some(m::jitter(gt, fps)?.mean);
    }
    Ok(p)
}

/// The frame rate of a pair: given, else the files' (which must agree), else 30.
fn pair_fps(pred: &EvalMotion, gt: &EvalMotion, given: Option<f64>) -> Result<f64> {
    match (given, pred.fps, gt.fps) {
        (Some(f), _, _) => Ok(f),
        (None, Some(p), Some(g)) if (p - g).abs() > 1e-9 => Err(invalid(
            "frame rates",
            format!(
                "the prediction says {p} fps, the ground truth {g} fps (resample, or give the rate)"
            ),
        )),
        (None, p, g) => Ok(p.or(g).unwrap_or(30.0)),
    }
}

/// Checks that both motions have the same frames and at least the evaluated joints.
fn check_pair(pred: &EvalMotion, gt: &EvalMotion, body_joints: usize) -> Result<()> {
    if pred.frames != gt.frames {
        return Err(invalid(
            "motions",
            format!(
                "{} predicted frames, {} ground-truth frames",
                pred.frames, gt.frames
            ),
        ));
    }
    if body_joints == 0 {
        return Err(invalid("body joints", "at least one joint is evaluated"));
    }
    for (who, j) in [
        ("prediction", pred.joints.points),
        ("ground truth", gt.joints.points),
    ] {
        if j < body_joints {
            return Err(invalid(
                "joints",
                format!(
                    "the {who} has {j} joints per frame; {body_joints} body joints are evaluated"
                ),
            ));
        }
    }
    Ok(())
}

/// Every metric the two motions allow (see [`Metrics`]).
pub fn evaluate(pred: &EvalMotion, gt: &EvalMotion, opts: &EvalOptions) -> Result<Metrics> {
    check_pair(pred, gt, opts.body_joints)?;
    let fps = pair_fps(pred, gt, opts.fps)?;
    let (pb, gb) = (
        pred.joints.leading(opts.body_joints),
        gt.joints.leading(opts.body_joints),
    );
    let occluded = opts.marker_mask.as_ref().map(MarkerMask::occluded_frames);
    if let Some(o) = &occluded
        && o.len() != pred.frames
    {
        return Err(invalid(
            "marker mask",
            format!("{} frames, the motions {}", o.len(), pred.frames),
        ));
    }
    let joints = point_metrics(
        &pb.track("prediction joints")?,
        &gb.track("ground-truth joints")?,
        fps,
        occluded.as_deref(),
        opts.joint_mask.as_deref(),
    )?;
    let metrics = Metrics {
        frames: pred.frames,
        fps,
        joints,
        markers: marker_metrics(pred, gt, fps, opts)?,
        skating: skating(pred, gt, fps, opts)?,
        ground_penetration: Some(ground_pair(pred, gt, opts)?),
        contact: contact(pred, gt)?,
        joint_error_2d: joint_error_2d(pred, gt, opts)?,
        non_collision: non_collision(pred)?,
        camera_axes: None,
    };
    metrics.check_finite()?;
    Ok(metrics)
}

fn marker_metrics(
    pred: &EvalMotion,
    gt: &EvalMotion,
    fps: f64,
    opts: &EvalOptions,
) -> Result<Option<PointMetrics>> {
    let (Some(p), Some(g)) = (&pred.markers, &gt.markers) else {
        return Ok(None);
    };
    let mask = match &opts.marker_mask {
        Some(mm) if mm.markers != p.points => {
            return Err(invalid(
                "marker mask",
                format!("{} markers, the motions {}", mm.markers, p.points),
            ));
        }
        Some(mm) => Some(mm.visible.clone()),
        None => None,
    };
    let pm = point_metrics(
        &p.track("prediction markers")?,
        &g.track("ground-truth markers")?,
        fps,
        None,
        mask.as_deref(),
    )?;
    Ok(Some(pm))
}

/// Foot skating of both (SMPL-X joints 7, 10, 8, 11 of all joints).
fn skating(
    pred: &EvalMotion,
    gt: &EvalMotion,
    fps: f64,
    opts: &EvalOptions,
) -> Result<Option<m::SkatingComparison>> {
    if pred.joints.points < 12 || gt.joints.points < 12 || pred.frames < 2 {
        return Ok(None);
    }
    let base = m::SkatingConfig::for_definition(opts.skating);
    let cfg = m::SkatingConfig {
        fps,
        up: opts.up,
        floor_height_m: opts.floor_height_m,
        ankle_height_m: opts.skating_ankle_height_m.unwrap_or(base.ankle_height_m),
        ..base
    };
    Ok(Some(m::foot_skating_vs_gt(
        &pred.joints.track("prediction joints")?,
        &gt.joints.track("ground-truth joints")?,
        &cfg,
    )?))
}

/// Ground penetration on vertices where both have them, else on the evaluated body joints.
fn ground_pair(
    pred: &EvalMotion,
    gt: &EvalMotion,
    opts: &EvalOptions,
) -> Result<GroundPenetrationPair> {
    let one = |points: &PointArray, name: &str| -> Result<m::GroundPenetration> {
        Ok(m::ground_penetration(
            &points.track(name)?,
            opts.up,
            opts.floor_height_m,
            0.0,
        )?)
    };
    match (&pred.vertices, &gt.vertices) {
        (Some(p), Some(g)) => Ok(GroundPenetrationPair {
            points: "vertices".into(),
            pred: one(p, "prediction vertices")?,
            gt: one(g, "ground-truth vertices")?,
        }),
        _ => Ok(GroundPenetrationPair {
            points: "joints".into(),
            pred: one(&pred.joints.leading(opts.body_joints), "prediction joints")?,
            gt: one(&gt.joints.leading(opts.body_joints), "ground-truth joints")?,
        }),
    }
}

fn contact(pred: &EvalMotion, gt: &EvalMotion) -> Result<Option<m::ContactScores>> {
    let (Some((kp, p)), Some((kg, g))) = (&pred.contact, &gt.contact) else {
        return Ok(None);
    };
    if kp != kg {
        return Err(invalid(
            "contact labels",
            format!("{kp} per frame predicted, {kg} in the ground truth"),
        ));
    }
    Ok(Some(m::contact_scores(p, g)?))
}

/// 2DJE of a prediction's `joints_2d` against the ground truth file's `keypoints`.
fn joint_error_2d(
    pred: &EvalMotion,
    gt: &EvalMotion,
    opts: &EvalOptions,
) -> Result<Option<m::JointError2d>> {
    let (Some(p), Some(k)) = (&pred.joints_2d, &gt.keypoints) else {
        return Ok(None);
    };
    if p.points != k.points {
        return Err(invalid(
            "2DJE",
            format!("{} predicted 2D joints, {} keypoints", p.points, k.points),
        ));
    }
    let xy: Vec<f64> = k.data.chunks_exact(3).flat_map(|c| [c[0], c[1]]).collect();
    let conf: Vec<f64> = k.data.chunks_exact(3).map(|c| c[2]).collect();
    let kt = PointArray::new(k.frames, k.points, 2, xy)?;
    let ignore = if k.points == 25 {
        m::OPENPOSE_IGNORED_JOINTS.to_vec()
    } else {
        Vec::new()
    };
    let cfg = m::JointError2dConfig {
        confidence_threshold: opts.conf_threshold,
        ignore,
    };
    Ok(Some(m::joint_error_2d(
        &p.track("projected joints")?,
        &kt.track("keypoints")?,
        &conf,
        &cfg,
    )?))
}

/// Non-collision from a prediction's per-vertex SDF values.
fn non_collision(pred: &EvalMotion) -> Result<Option<m::NonCollision>> {
    let Some((v, sdf)) = &pred.sdf else {
        return Ok(None);
    };
    Ok(Some(m::non_collision(
        "prediction sdf",
        sdf,
        pred.frames,
        *v,
    )?))
}
