//! `lemo motion …`: import mocap into AMASS SMPL-X files, inspect motion files.

use std::path::PathBuf;

use clap::{Args, Subcommand};
use lemo_motion::amass::{detect, from_npz, write_smplx_g};
use lemo_motion::retarget::{ImportOptions, import_cmu};

#[derive(Subcommand, Debug)]
pub enum MotionCmd {
    /// Retarget CMU mocap (BVH, or ASF + AMC) onto a SMPL-X-layout body; writes an AMASS SMPL-X G file (Z-up).
    Import(ImportArgs),
    /// Print a summary of an AMASS file (either flavour) as JSON.
    Info {
        /// AMASS .npz file.
        #[arg(long)]
        motion: PathBuf,
    },
}

#[derive(Args, Debug)]
pub struct ImportArgs {
    /// Source: a .bvh file, or an .asf skeleton (then give --amc).
    #[arg(long)]
    from: PathBuf,
    /// AMC motion for an .asf skeleton.
    #[arg(long)]
    amc: Option<PathBuf>,
    /// Body model (SMPL-X layout .npz, e.g. fixtures/anny_smplx55_tpose.npz).
    #[arg(long)]
    model: PathBuf,
    /// Output AMASS SMPL-X G .npz.
    #[arg(long)]
    out: PathBuf,
    /// Output frame rate (0 = keep the source rate).
    #[arg(long, default_value_t = 30.0)]
    fps: f64,
    /// Metres per BVH length unit (default: CMU's 1/0.45 inch).
    #[arg(long, default_value_t = lemo_motion::bvh::CMU_METRES_PER_UNIT)]
    bvh_unit_m: f64,
    /// Frame rate of the AMC file (AMC stores none; CMU records at 120).
    #[arg(long, default_value_t = 120.0)]
    amc_fps: f64,
}

pub fn run(cmd: MotionCmd) -> anyhow::Result<()> {
    match cmd {
        MotionCmd::Import(a) => {
            let opts = ImportOptions {
                bvh_metres_per_unit: a.bvh_unit_m,
                amc_fps: a.amc_fps,
                out_fps: (a.fps != 0.0).then_some(a.fps),
            };
            let r = import_cmu(&a.from, a.amc.as_deref(), &a.model, &opts)?;
            write_smplx_g(&a.out, &r.motion)?;
            let mean_err =
                r.bone_error_rad.iter().sum::<f64>() / r.bone_error_rad.len().max(1) as f64;
            println!(
                "{}",
                serde_json::json!({
                    "out": a.out.display().to_string(),
                    "frames": r.motion.num_frames(),
                    "fps": r.motion.fps,
                    "mean_bone_error_deg": mean_err.to_degrees(),
                })
            );
            Ok(())
        }
        MotionCmd::Info { motion } => {
            let npz = lemo_io::Npz::open(&motion)?;
            let flavour = detect(&npz)?;
            let m = from_npz(&npz)?;
            println!(
                "{}",
                serde_json::json!({
                    "path": motion.display().to_string(),
                    "flavour": format!("{flavour:?}"),
                    "frames": m.num_frames(),
                    "fps": m.fps,
                    "seconds": m.num_frames() as f64 / m.fps,
                    "gender": m.gender.as_str(),
                    "num_betas": m.betas.len(),
                    "up": m.up.as_str(),
                })
            );
            Ok(())
        }
    }
}
