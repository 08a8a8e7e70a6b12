//! `lemo masks`: LEMO's marker occlusion masks for any recording, from a stage's parameters.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use clap::Args;
use lemo_fit::AssetPaths;
use lemo_fit::masks::masks_for_params;

#[derive(Args, Debug)]
pub struct MasksArgs {
    /// Recording folder in the PROX layout (`<BASE>/recordings/<rec>`).
    #[arg(long)]
    pub recording: PathBuf,
    /// A stage's camera-frame parameters, e.g. `OUT/stage1/params.npz` of `lemo fit`.
    #[arg(long)]
    pub params: PathBuf,
    /// SMPL-X-layout body model (.npz) the parameters belong to.
    #[arg(long)]
    pub model: PathBuf,
    /// Body assets with SSM2.json (default: the model's folder).
    #[arg(long)]
    pub body_assets: Option<PathBuf>,
    /// Pose prior, when the parameters hold its latents.
    #[arg(long)]
    pub pose_prior: Option<PathBuf>,
    /// Output `.npy` `[T, 67]` (1 = visible); default: the recording's
    /// `<BASE>/mask_markers/<rec>/mask_markers.npy`.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Replace an existing output file.
    #[arg(long)]
    pub overwrite: bool,
}

pub fn run(a: &MasksArgs) -> anyhow::Result<()> {
    let body_assets = a
        .body_assets
        .clone()
        .unwrap_or_else(|| a.model.parent().map(Path::to_path_buf).unwrap_or_default());
    let paths = AssetPaths::body_only(a.model.clone(), body_assets, a.pose_prior.clone());
    let (rec, mask) = masks_for_params(&a.recording, &a.params, &paths, tch::Device::Cpu)?;
    let out = a.out.clone().unwrap_or_else(|| rec.layout.mask_markers());
    if out.exists() && !a.overwrite {
        bail!(
            "{}: exists; pass --overwrite to replace it (or --out elsewhere)",
            out.display()
        );
    }
    if let Some(dir) = out.parent() {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("{}: cannot create", dir.display()))?;
    }
    mask.save(&out)?;
    let occluded = mask.occluded_frames().iter().filter(|o| **o).count();
    println!(
        "{}: {} frames, {occluded} with an occluded marker, {:.2} % of the entries occluded",
        out.display(),
        mask.frames,
        100.0 * mask.occluded_fraction()
    );
    if let Some(own) = rec.marker_mask.as_ref().filter(|_| a.out.is_some()) {
        println!(
            "agreement with the recording's masks: {:.2} % of the entries",
            100.0 * mask.agreement(own)?
        );
    }
    Ok(())
}
