//! A recording's ground truth, posed once, and the metrics of any motion of the recording
//! against it (what `lemo fit` prints after every stage).

use std::path::Path;

use lemo_body::{BodyModel, LoadOptions};
use lemo_scene::prox::recording::ProxRecording;

use crate::metrics::{EvalOptions, Metrics, evaluate};
use crate::motion::{EvalMotion, LoadContext};
use crate::{Result, input_err, invalid, recording};

/// How evaluation loads the body model: full 45-d hands with a flat hand mean (as motion files
/// store hands), posed in float64. Scores are computed from positions, and PSKL differentiates
/// them twice; float32 posing leaves libtorch's run-to-run rounding (1e-7 of a metre, which
/// moved PSKL in its fourth digit between two runs) in every score.
pub fn scoring_load_options() -> LoadOptions {
    LoadOptions {
        kind: tch::Kind::Double,
        flat_hand_mean: true,
        ..LoadOptions::default()
    }
}

/// The ground truth of a synthetic recording (`ground_truth/<rec>/motion.npz`), posed on the body
/// model, with the recording it belongs to.
#[derive(Debug)]
pub struct GroundTruth {
    pub model: BodyModel,
    pub motion: EvalMotion,
    pub recording: ProxRecording,
    pub options: EvalOptions,
}

/// The masks that tell the evaluation which frames have an occluded marker: the ground truth's
/// own (`ground_truth/<rec>/mask_markers.npy`, as `lemo synth` writes them) when present, else the
/// recording's.
fn occlusion_mask(rec: &ProxRecording) -> Result<Option<lemo_body::MarkerMask>> {
    let path = rec.layout.ground_truth_mask();
    if !path.exists() {
        return Ok(rec.marker_mask.clone());
    }
    let mask = lemo_body::MarkerMask::load(&path)?;
    if mask.frames != rec.frames.len() {
        return Err(input_err(
            &path,
            format!(
                "{} frames of masks, the recording has {}",
                mask.frames,
                rec.frames.len()
            ),
        ));
    }
    Ok(Some(mask))
}

impl GroundTruth {
    /// `None` when the recording has no ground truth. The model is loaded with full hands and a
    /// flat hand mean (as motion files store hands); the ground truth's marker masks (else the
    /// recording's) give the frames with occlusion.
    pub fn for_recording(rec: &ProxRecording, model_path: &Path) -> Result<Option<GroundTruth>> {
        let Some(path) = rec.ground_truth() else {
            return Ok(None);
        };
        let model = BodyModel::load(model_path, &scoring_load_options())?;
        let motion = EvalMotion::load(
            &path,
            &LoadContext {
                model: Some(&model),
                ..LoadContext::default()
            },
        )?;
        if motion.frames != rec.frames.len() {
            return Err(invalid(
                path.display().to_string(),
                format!(
                    "{} frames, the recording has {}",
                    motion.frames,
                    rec.frames.len()
                ),
            ));
        }
        let options = EvalOptions {
            fps: Some(30.0),
            marker_mask: occlusion_mask(rec)?,
            ..EvalOptions::default()
        };
        Ok(Some(GroundTruth {
            model,
            motion,
            recording: rec.clone(),
            options,
        }))
    }

    /// A motion file of the recording (AMASS SMPL-X G, world frame), posed and evaluated: against
    /// the ground truth, the recording's keypoints (2DJE) and its scene (non-collision).
    pub fn evaluate_file(&self, motion: &Path) -> Result<Metrics> {
        let pred = EvalMotion::load(
            motion,
            &LoadContext {
                model: Some(&self.model),
                ..LoadContext::default()
            },
        )?;
        self.evaluate(&pred)
    }

    /// [`GroundTruth::evaluate_file`] for a loaded motion.
    pub fn evaluate(&self, pred: &EvalMotion) -> Result<Metrics> {
        let mut m = evaluate(pred, &self.motion, &self.options)?;
        recording::add_recording_metrics(
            &mut m,
            &self.recording,
            pred,
            &self.motion,
            &self.options,
        )?;
        Ok(m)
    }
}
