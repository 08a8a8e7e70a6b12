//! Reports of [`Metrics`]: the table of a fit's stages (or of several methods), and the markdown +
//! PNG report of `lemo eval`.

use std::path::Path;

use lemo_metrics as m;

use crate::metrics::Metrics;
use crate::plot::{PlotSpec, Series, plot_grouped_bars, plot_lines, plot_power_spectra};
use crate::points::PointArray;
use crate::table::MetricsTable;
use crate::{EvalError, Result};

/// A column of [`summary_table`]: its header and how it reads a value off [`Metrics`].
pub type Column = (&'static str, fn(&Metrics) -> Option<f64>);

/// The columns a fit prints after every stage.
pub const SUMMARY_COLUMNS: [Column; 11] = [
    ("MPJPE mm", |x| Some(x.joints.mpjpe_mm)),
    ("MPJPE occl. mm", |x| x.joints.mpjpe_occluded_frames_mm),
    ("depth err mm", |x| {
        x.camera_axes.as_ref().map(|c| c.depth_m * 1e3)
    }),
    ("MPJPE depth-aligned mm", |x| {
        x.camera_axes
            .as_ref()
            .map(|c| c.mpjpe_depth_aligned_m * 1e3)
    }),
    ("accel err m/s²", |x| x.joints.accel_error_mps2),
    ("PSKL fit‖GT", |x| x.joints.pskl_pred_gt),
    ("PSKL GT‖fit", |x| x.joints.pskl_gt_pred),
    ("2DJE px", |x| {
        x.joint_error_2d.as_ref().and_then(|j| j.mean_px)
    }),
    ("NonColl", |x| x.non_collision.as_ref().map(|n| n.score)),
    ("skating", |x| x.skating.as_ref().map(|s| s.pred.ratio)),
    ("skating GT", |x| x.skating.as_ref().map(|s| s.gt.ratio)),
];

/// One row per named metrics set, with `columns`.
pub fn table(rows: &[(String, Metrics)], columns: &[Column]) -> Result<MetricsTable> {
    let headers: Vec<&str> = columns.iter().map(|c| c.0).collect();
    let mut t = MetricsTable::new(&headers);
    for (name, v) in rows {
        t.push(name, columns.iter().map(|c| (c.1)(v)).collect())?;
    }
    Ok(t)
}

/// [`table`] with [`SUMMARY_COLUMNS`].
pub fn summary_table(rows: &[(String, Metrics)]) -> Result<MetricsTable> {
    table(rows, &SUMMARY_COLUMNS)
}

/// The inputs of [`write_eval_report`].
#[derive(Debug)]
pub struct EvalReport<'a> {
    pub metrics: &'a Metrics,
    pub pred_name: &'a str,
    pub gt_name: &'a str,
    /// The evaluated body joints of both.
    pub pred_joints: &'a PointArray,
    pub gt_joints: &'a PointArray,
    /// The markers of both, when they have them.
    pub markers: Option<(&'a PointArray, &'a PointArray)>,
}

/// `metrics.md` and PNG plots (per-joint error, acceleration over time, power spectra of joints
/// and markers) in `dir`.
pub fn write_eval_report(dir: &Path, r: &EvalReport<'_>) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| EvalError::Report {
        path: dir.to_path_buf(),
        message: e.to_string(),
    })?;
    write_eval_markdown(dir, r)?;
    let j = &r.metrics.joints;
    let cats: Vec<String> = (0..j.per_point_mm.len()).map(|i| format!("{i}")).collect();
    plot_grouped_bars(
        &dir.join("per_joint_error.png"),
        &PlotSpec::new("Per-joint position error", "SMPL-X joint", "error (mm)"),
        &cats,
        &[("prediction".to_string(), j.per_point_mm.clone())],
    )?;
    if r.pred_joints.frames >= 3 {
        write_dynamics_plots(dir, r)?;
    }
    Ok(())
}

fn write_eval_markdown(dir: &Path, r: &EvalReport<'_>) -> Result<()> {
    let x = r.metrics;
    let j = &x.joints;
    let mut table = MetricsTable::new(&[
        "MPJPE (mm)",
        "PA-MPJPE (mm)",
        "accel err (m/s²)",
        "accel (m/s²)",
        "jitter (m/s³)",
        "PSKL-J (·,other)",
        "skating",
        "ground pen. freq",
    ]);
    let gp = x.ground_penetration.as_ref();
    table.push(
        "prediction",
        vec![
            Some(j.mpjpe_mm),
            Some(j.pa_mpjpe_mm),
            j.accel_error_mps2,
            j.accel_mps2,
            j.jitter_mps3,
            j.pskl_pred_gt,
            x.skating.as_ref().map(|s| s.pred.ratio),
            gp.map(|g| g.pred.frequency),
        ],
    )?;
    table.push(
        "ground truth",
        vec![
            None,
            None,
            None,
            j.accel_gt_mps2,
            j.jitter_gt_mps3,
            j.pskl_gt_pred,
            x.skating.as_ref().map(|s| s.gt.ratio),
            gp.map(|g| g.gt.frequency),
        ],
    )?;
    let mut md = String::from("# Evaluation\n\n");
    md.push_str(&format!(
        "prediction `{}` against ground truth `{}`, {} frames at {} fps.\n\n",
        r.pred_name, r.gt_name, x.frames, x.fps
    ));
    md.push_str(&table.to_markdown(3));
    md.push_str("\nPlots: per_joint_error.png, acceleration.png, power_spectra_joints.png");
    if r.markers.is_some() {
        md.push_str(", power_spectra_markers.png");
    }
    md.push('\n');
    lemo_io::write_atomic_bytes(&dir.join("metrics.md"), md.as_bytes())?;
    Ok(())
}

fn write_dynamics_plots(dir: &Path, r: &EvalReport<'_>) -> Result<()> {
    let fps = r.metrics.fps;
    let (p, g) = (
        r.pred_joints.track("prediction")?,
        r.gt_joints.track("ground truth")?,
    );
    let ap = m::mean_acceleration(&p, fps)?.per_frame;
    let ag = m::mean_acceleration(&g, fps)?.per_frame;
    let x: Vec<f64> = (0..ap.len()).map(|i| (i + 1) as f64 / fps).collect();
    plot_lines(
        &dir.join("acceleration.png"),
        &PlotSpec::new("Mean joint acceleration", "time (s)", "acceleration (m/s²)"),
        &[
            Series {
                name: "prediction".into(),
                x: x.clone(),
                y: ap,
            },
            Series {
                name: "ground truth".into(),
                x,
                y: ag,
            },
        ],
    )?;
    let cfg = m::PsklConfig {
        fps,
        ..Default::default()
    };
    let spectrum = |t: &m::Track<'_>| -> Result<m::PowerSpectrum> {
        let s = m::Sequences::new(t.name(), t.data(), &t.shape())?;
        Ok(m::mean_power_spectrum(&s, &cfg)?.normalised(cfg.eps)?)
    };
    let (sp, sg) = (spectrum(&p)?, spectrum(&g)?);
    plot_power_spectra(
        &dir.join("power_spectra_joints.png"),
        "Joint acceleration power spectra",
        &[("prediction", &sp), ("ground truth", &sg)],
    )?;
    if let Some((pm, gm)) = r.markers {
        let (sp, sg) = (
            spectrum(&pm.track("prediction markers")?)?,
            spectrum(&gm.track("ground-truth markers")?)?,
        );
        plot_power_spectra(
            &dir.join("power_spectra_markers.png"),
            "Marker acceleration power spectra",
            &[("prediction", &sp), ("ground truth", &sg)],
        )?;
    }
    Ok(())
}
