//! Step 5: writing the recording in the PROX layout (the Kinect images: `crate::kinect`).

use std::path::PathBuf;

use lemo_body::MarkerMask;
use lemo_io::Array;
use lemo_scene::SceneError;
use lemo_scene::prox::openpose::{KeypointFrame, NUM_KEYPOINTS, write_keypoints, write_no_person};
use lemo_scene::prox::recording::ProxLayout;

use crate::fits::Fits;
use crate::posed::PosedMotion;
use crate::stage::Stage;
use crate::{InitialFits, MarkerMasks, Overwrite, Result, SynthError, SynthOptions};

/// The folders that belong to one recording alone (files shared with other recordings of the
/// base, such as the calibration and the scene, are rewritten, not removed).
fn recording_folders(layout: &ProxLayout) -> Vec<PathBuf> {
    let own = |top: &str| layout.base.join(top).join(&layout.name);
    vec![
        layout.recording_dir(),
        layout.keypoints_dir(),
        own("PROXD"),
        own("mask_markers"),
        own("ground_truth"),
    ]
}

/// Refuses an output that already holds this recording, or removes its folders first.
pub(crate) fn prepare_output(layout: &ProxLayout, overwrite: Overwrite) -> Result<()> {
    let existing: Vec<PathBuf> = recording_folders(layout)
        .into_iter()
        .filter(|p| p.exists())
        .collect();
    match (existing.first(), overwrite) {
        (None, _) => Ok(()),
        (Some(first), Overwrite::Refuse) => Err(SynthError::OutputExists {
            path: first.clone(),
            name: layout.name.clone(),
        }),
        (Some(_), Overwrite::Replace) => {
            for dir in existing {
                std::fs::remove_dir_all(&dir)
                    .map_err(|source| SceneError::File { path: dir, source })?;
            }
            Ok(())
        }
    }
}

/// Writes every file of the recording but the Kinect images.
pub(crate) fn recording(
    opts: &SynthOptions,
    posed: &PosedMotion,
    stage: &Stage,
    fits: &Fits,
    keypoints: &[KeypointFrame],
    keypoints_gt: &[f64],
    mask: Option<&MarkerMask>,
) -> Result<()> {
    let layout = &stage.layout;
    let dir = layout.recording_dir();
    std::fs::create_dir_all(&dir).map_err(|source| SceneError::File { path: dir, source })?;
    stage.kinect.save(&layout.calibration_dir())?;
    stage.cam2world.save(&layout.cam2world())?;
    stage.mesh.write_ply(&layout.scene_mesh())?;
    stage
        .sdf
        .save_prox(&layout.base.join("scenes_sdf"), &layout.scene)?;
    for (stem, kp) in stage.frames.iter().zip(keypoints) {
        match kp {
            KeypointFrame::Observed(k) => write_keypoints(&layout.keypoint_file(stem), k)?,
            KeypointFrame::Unobserved(why) if why == "no person detected" => {
                write_no_person(&layout.keypoint_file(stem))?;
            }
            KeypointFrame::Unobserved(_) => {}
        }
    }
    if opts.initial_fits == InitialFits::Noisy {
        for (stem, fit) in stage.frames.iter().zip(&fits.fits) {
            fit.save(&layout.fit_file(stem))?;
        }
    }
    if let Some(mask) = mask {
        std::fs::create_dir_all(layout.ground_truth().parent().unwrap_or(&layout.base)).map_err(
            |source| SceneError::File {
                path: layout.ground_truth(),
                source,
            },
        )?;
        mask.save(&layout.ground_truth_mask())?;
        if opts.marker_masks == MarkerMasks::Recording {
            mask.save(&layout.mask_markers())?;
        }
    }
    ground_truth(posed, stage, fits, keypoints_gt)
}

/// `ground_truth/<rec>/motion.npz`: the motion (AMASS SMPL-X G, world) and the camera-frame
/// extras.
fn ground_truth(
    posed: &PosedMotion,
    stage: &Stage,
    fits: &Fits,
    keypoints_gt: &[f64],
) -> Result<()> {
    let t_n = posed.frames();
    let mut w = lemo_motion::amass::smplx_g_arrays(&posed.motion)?;
    w.add(
        "transl_cam",
        Array::f64(&[t_n, 3], fits.gt_transl_cam.clone()),
    )
    .add(
        "global_orient_cam",
        Array::f64(&[t_n, 3], fits.gt_orient_cam.clone()),
    )
    .add(
        "keypoints_gt",
        Array::f64(&[t_n, NUM_KEYPOINTS, 3], keypoints_gt.to_vec()),
    )
    .add(
        "source_frame",
        Array::i64(
            &[t_n],
            posed.source_frames.iter().map(|&i| i as i64).collect(),
        ),
    );
    w.write(stage.layout.ground_truth())?;
    Ok(())
}
