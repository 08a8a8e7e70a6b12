//! What a fit writes besides its parameters: loss curves (CSV and PNG) per stage, the metadata
//! (configuration, checksums of the inputs), and, with ground truth, the metrics after every
//! stage (`metrics.json`) and `report.md` with its pictures.

use std::path::Path;

use lemo_eval::plot::{PlotSpec, Series, plot_lines};
use lemo_eval::{GroundTruth, Metrics, pictures, views};
use serde::Serialize;
use serde_json::json;

use crate::config::FitConfig;
use crate::error::{FitError, Result};
use crate::output::{file_checksum, write_csv};
use crate::pipeline::{Stage, StageResult};
use crate::problem::{AssetPaths, Problem};

/// Where each input of a fit came from, as (input, source) lines: report.md's "Inputs" section
/// and `inputs` in metadata.json. Ground truth is named as read by evaluation only.
pub fn input_sources(problem: &Problem, cfg: &FitConfig) -> Vec<(String, String)> {
    let rec = &problem.rec;
    let l = &rec.layout;
    let rel = |p: &Path| p.strip_prefix(&l.base).unwrap_or(p).display().to_string();
    let observed = problem.observed.iter().filter(|o| **o).count();
    let mut out = vec![(
        "2D keypoints".to_string(),
        format!(
            "OpenPose JSON in `{}/`, a person in {observed} of {} frames",
            rel(&l.keypoints_dir()),
            problem.frames
        ),
    )];
    out.push((
        "camera and scene".into(),
        format!(
            "`{}`, `{}`, `{}`, `{}/`",
            rel(&l.calibration()),
            rel(&l.cam2world()),
            rel(&l.scene_mesh()),
            rel(&l.sdf_dir())
        ),
    ));
    let depth = match &rec.depth {
        Some(d) => format!(
            "`{}/` and `{}/` with `{}`: person point clouds in {} of {} frames (Stage 1's scan-to-mesh, mesh-to-scan and initial translation)",
            rel(&l.depth_dir()),
            rel(&l.person_mask_dir()),
            rel(&l.ir_calibration()),
            d.available.iter().filter(|a| **a).count(),
            problem.frames
        ),
        None => {
            "none: Stage 1 ran PROX's RGB configuration (depth from the keypoints alone)".into()
        }
    };
    out.push(("depth".into(), depth));
    let fits = rec.fits.iter().filter(|f| f.is_some()).count();
    let use_of_fits = match (fits, cfg.stage1.source) {
        (0, _) => "none in the recording".to_string(),
        (_, crate::config::Stage1Source::Import) => format!("{fits} frames, imported as Stage 1"),
        (_, crate::config::Stage1Source::Fit) if cfg.stage1.fit_anchor_weight > 0.0 => format!(
            "{fits} frames, used only as the depth pull of Stage 1 (fit_anchor_weight {})",
            cfg.stage1.fit_anchor_weight
        ),
        _ => format!(
            "{fits} frames in `{}/`, not used by the fit",
            rel(&l.fits_dir())
        ),
    };
    out.push(("initial per-frame fits".into(), use_of_fits));
    let masks = match problem.marker_mask().1 {
        crate::masks::MaskSource::Recording => format!("`{}`", rel(&l.mask_markers())),
        crate::masks::MaskSource::Stage1 => {
            "computed from the Stage 1 fit by LEMO's rule (`stage1/mask_markers.npy`)".into()
        }
        crate::masks::MaskSource::None => "none (every marker counted as visible)".into(),
    };
    out.push(("marker occlusion masks".into(), masks));
    out.push((
        "ground truth".into(),
        format!(
            "`{}`: read by the evaluation only, never by the fit",
            rel(&l.ground_truth())
        ),
    ));
    out
}

/// The metrics of one row of the fit's table (the initial fits or a stage).
#[derive(Clone, Debug, Serialize)]
pub struct StageMetrics {
    pub name: String,
    pub metrics: Metrics,
}

/// `metrics.json`: the recording and the metrics of every row.
#[derive(Clone, Debug, Serialize)]
pub struct FitMetrics<'a> {
    pub recording: String,
    pub stages: &'a [StageMetrics],
}

/// Stage 1's final loss per frame and phase as `losses.csv`, and the final losses as
/// `losses.png`.
fn write_frame_losses(r: &StageResult) -> Result<()> {
    if r.frame_losses.is_empty() {
        return Ok(());
    }
    let phases = r.frame_losses.iter().map(Vec::len).max().unwrap_or(0);
    let header: Vec<String> = std::iter::once("frame".to_string())
        .chain((0..phases).map(|k| format!("phase{k}")))
        .collect();
    let rows: Vec<Vec<String>> = r
        .frame_losses
        .iter()
        .enumerate()
        .map(|(t, l)| {
            std::iter::once(t.to_string())
                .chain(
                    (0..phases).map(|k| l.get(k).map(|v| format!("{v:.6e}")).unwrap_or_default()),
                )
                .collect()
        })
        .collect();
    write_csv(&r.dir.join("losses.csv"), &header, &rows)?;
    let finals = Series {
        name: "final loss".into(),
        x: (0..rows.len()).map(|t| t as f64).collect(),
        y: r.frame_losses
            .iter()
            .map(|l| l.last().copied().unwrap_or(0.0))
            .collect(),
    };
    if finals.y.iter().any(|&v| v > 0.0) {
        let spec = PlotSpec::new("Stage 1: final loss per frame", "frame", "loss").log_y(true);
        plot_lines(&r.dir.join("losses.png"), &spec, &[finals])?;
    }
    Ok(())
}

/// A temporal stage's loss terms per Adam step (windows one after another) as `losses.csv` and
/// `losses.png`.
fn write_window_losses(r: &StageResult) -> Result<()> {
    let Some(first) = r.windows.iter().find(|w| !w.terms.is_empty()) else {
        return Ok(());
    };
    let terms = first.terms.clone();
    let header: Vec<String> = ["window", "iteration"]
        .iter()
        .map(|s| s.to_string())
        .chain(terms.iter().cloned())
        .collect();
    let mut rows = Vec::new();
    let mut per_term: Vec<Series> = terms
        .iter()
        .map(|t| Series {
            name: t.clone(),
            x: Vec::new(),
            y: Vec::new(),
        })
        .collect();
    let mut step = 0usize;
    for w in &r.windows {
        for (i, vals) in w.iterations.iter().enumerate() {
            let mut row = vec![w.index.to_string(), i.to_string()];
            for (k, t) in terms.iter().enumerate() {
                let v = w
                    .terms
                    .iter()
                    .position(|x| x == t)
                    .and_then(|j| vals.get(j))
                    .copied()
                    .unwrap_or(0.0);
                row.push(format!("{v:.6e}"));
                per_term[k].x.push(step as f64);
                per_term[k].y.push(v);
            }
            rows.push(row);
            step += 1;
        }
    }
    write_csv(&r.dir.join("losses.csv"), &header, &rows)?;
    let shown: Vec<Series> = per_term
        .into_iter()
        .filter(|s| s.y.iter().any(|&v| v > 0.0))
        .collect();
    if !shown.is_empty() {
        let title = format!(
            "Stage {}: loss terms (windows one after another)",
            r.stage.number()
        );
        let spec = PlotSpec::new(&title, "Adam step", "weighted term").log_y(true);
        plot_lines(&r.dir.join("losses.png"), &spec, &shown)?;
    }
    Ok(())
}

/// A stage's `losses.csv` and `losses.png`.
pub fn write_losses(r: &StageResult) -> Result<()> {
    if r.stage == Stage::One {
        write_frame_losses(r)
    } else {
        write_window_losses(r)
    }
}

/// Per-frame contact labels of Stage 3 (the last window covering a frame wins; frames of windows
/// without occlusion have none: false).
pub fn stitched_contacts(r: &StageResult, frames: usize) -> Vec<[bool; 4]> {
    let mut out = vec![[false; 4]; frames];
    for w in &r.windows {
        for (i, c) in w.contacts.iter().enumerate() {
            if let Some(o) = out.get_mut(w.window.start + i) {
                *o = *c;
            }
        }
    }
    out
}

/// `metadata.json`: the version, the recording, FNV-1a checksums of the model, weights and
/// statistics, the configuration, the stages and the wall time.
pub fn write_metadata(
    out: &Path,
    rec: &Path,
    cfg: &FitConfig,
    paths: &AssetPaths,
    (results, inputs): (&[StageResult], &[(String, String)]),
    seconds: f64,
) -> Result<()> {
    let sum =
        |p: &Path| file_checksum(p).map(|c| json!({"path": p.display().to_string(), "fnv1a64": c}));
    let mut weights = vec![];
    for p in paths
        .smooth_weights
        .iter()
        .chain([&paths.smooth_stats])
        .chain(paths.pose_prior.iter())
        .chain(paths.infill_weights.iter())
        .chain(paths.infill_stats.iter())
    {
        weights.push(sum(p)?);
    }
    let stages: Vec<_> = results
        .iter()
        .map(|r| json!({"stage": r.stage.number(), "dir": r.dir.display().to_string(), "reused": r.reused, "windows": r.windows.len()}))
        .collect();
    let v = json!({
        "lemo_version": env!("CARGO_PKG_VERSION"),
        "recording": rec.display().to_string(),
        "model": sum(&paths.model)?,
        "weights": weights,
        "config": serde_json::to_value(cfg).map_err(|e| json_err(out, &e))?,
        "stages": stages,
        "inputs": inputs.iter().map(|(k, v)| json!({"input": k, "source": v})).collect::<Vec<_>>(),
        "seconds": seconds,
    });
    write_json(&out.join("metadata.json"), &v)
}

fn json_err(path: &Path, e: &serde_json::Error) -> FitError {
    FitError::Json {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

fn write_json(path: &Path, v: &impl Serialize) -> Result<()> {
    let text = serde_json::to_string_pretty(v).map_err(|e| json_err(path, &e))?;
    Ok(lemo_io::write_atomic_bytes(path, text.as_bytes())?)
}

/// `metrics.json` of a fit.
pub fn write_metrics(out: &Path, rec: &Path, rows: &[StageMetrics]) -> Result<()> {
    write_json(
        &out.join("metrics.json"),
        &FitMetrics {
            recording: rec.display().to_string(),
            stages: rows,
        },
    )
}

/// The markdown table of `rows` (the columns printed after every stage).
pub fn metrics_markdown(rows: &[StageMetrics]) -> Result<String> {
    let rows: Vec<(String, Metrics)> = rows
        .iter()
        .map(|r| (r.name.clone(), r.metrics.clone()))
        .collect();
    Ok(lemo_eval::report::summary_table(&rows)?.to_markdown(3))
}

/// `report.md` with the metrics table, the top view, camera views of the last stage, Stage 3's
/// contacts and every stage's losses.
pub fn write_report(
    out: &Path,
    gt: &GroundTruth,
    (rows, inputs): (&[StageMetrics], &[(String, String)]),
    results: &[StageResult],
    contacts: Option<&[[bool; 4]]>,
) -> Result<()> {
    let rec = &gt.recording;
    let mut md = format!(
        "# Fit of `{}`\n\n{} frames at {} fps.\n\n",
        rec.layout.recording_dir().display(),
        rec.frames.len(),
        gt.options.fps.unwrap_or(30.0)
    );
    md.push_str("Metrics against the ground truth (MPJPE over the 22 body joints; \"occl.\" = frames with an occluded marker; PSKL of the body joints' accelerations against the ground truth's; 2DJE against the OpenPose keypoints; NonColl in the scene SDF):\n\n");
    md.push_str(&metrics_markdown(rows)?);
    md.push_str("\n## Inputs\n\n| input | source |\n|---|---|\n");
    for (k, v) in inputs {
        md.push_str(&format!("| {k} | {v} |\n"));
    }
    let images = write_pictures(out, gt, results, contacts)?;
    for (caption, file) in &images {
        md.push_str(&format!("\n## {caption}\n\n![{caption}]({file})\n"));
    }
    Ok(lemo_io::write_atomic_bytes(
        &out.join("report.md"),
        md.as_bytes(),
    )?)
}

/// The rendered top view with the ground truth's and every stage's pelvis path.
fn top_view_picture(
    out: &Path,
    gt: &GroundTruth,
    stages: &[(String, lemo_eval::EvalMotion)],
) -> Result<(String, String)> {
    let mut tracks = vec![views::Track {
        name: "ground truth",
        joints_world: &gt.motion.joints,
    }];
    tracks.extend(stages.iter().map(|(name, m)| views::Track {
        name,
        joints_world: &m.joints,
    }));
    let drawn = views::top_view(&out.join("top_view.png"), &gt.recording, &tracks)?;
    let legend = tracks.iter().map(|t| t.name).collect::<Vec<_>>().join(", ");
    let caption = format!(
        "Top view of the scene (grey by height, brighter is higher) and the pelvis paths, a dot at the first frame: {legend}{}",
        if drawn.without_text {
            " (no font: colours in this order)"
        } else {
            ""
        }
    );
    Ok((caption, "top_view.png".into()))
}

/// Frames picked for the strip and the close-ups.
const STRIP_FRAMES: usize = 5;
const STRIP_CELL_WIDTH_PX: usize = 320;
const CLOSE_UP_WIDTH_PX: usize = 720;

/// The strip of frames per stage (ground truth on top) and, for three frames, the last stage's
/// body beside the ground truth's, over the recording's image.
fn body_pictures(
    out: &Path,
    gt: &GroundTruth,
    stages: &[(String, lemo_eval::EvalMotion)],
) -> Result<Vec<(String, String)>> {
    let rec = &gt.recording;
    let faces = gt.model.face_triples();
    let mesh = |v, colour| views::BodyMesh {
        vertices_world: v,
        faces,
        colour,
    };
    let Some(gt_vertices) = gt.motion.vertices.as_ref() else {
        return Ok(Vec::new());
    };
    let mut rows = vec![(
        "ground truth".to_string(),
        mesh(gt_vertices, views::TRUTH_COLOUR),
    )];
    rows.extend(stages.iter().filter_map(|(name, m)| {
        Some((name.clone(), mesh(m.vertices.as_ref()?, views::BODY_COLOUR)))
    }));
    let frames = views::spread_frames(rec.frames.len(), STRIP_FRAMES);
    let mut backdrop = views::Backdrop::Plain;
    let mut grid = Vec::new();
    for (name, body) in &rows {
        let mut row = Vec::new();
        for &t in &frames {
            let (image, b) = views::body_picture(rec, body, t, STRIP_CELL_WIDTH_PX)?;
            backdrop = b;
            row.push(views::Panel {
                label: format!("{name}, frame {t}"),
                image,
            });
        }
        grid.push(row);
    }
    views::write_panels(&out.join("frames.png"), &grid)?;
    let mut images = vec![(
        format!(
            "Frames {frames:?}, one row per stage (ground truth first), body {}",
            backdrop.describe()
        ),
        "frames.png".to_string(),
    )];
    let (Some((last, fit)), Some((_, truth))) = (rows.last(), rows.first()) else {
        return Ok(images);
    };
    if rows.len() < 2 {
        return Ok(images);
    }
    for t in views::spread_frames(rec.frames.len(), 3) {
        let mut row = Vec::new();
        for (label, body) in [(last.as_str(), fit), ("ground truth", truth)] {
            let (image, b) = views::body_picture(rec, body, t, CLOSE_UP_WIDTH_PX)?;
            backdrop = b;
            let label = format!("{label}, frame {t}");
            row.push(views::Panel { label, image });
        }
        let file = format!("camera_frame{t:04}.png");
        views::write_panels(&out.join(&file), &[row])?;
        images.push((
            format!(
                "Frame {t}: {last} beside the ground truth, {}",
                backdrop.describe()
            ),
            file,
        ));
    }
    Ok(images)
}

/// The report's pictures: (caption, file relative to `out`).
fn write_pictures(
    out: &Path,
    gt: &GroundTruth,
    results: &[StageResult],
    contacts: Option<&[[bool; 4]]>,
) -> Result<Vec<(String, String)>> {
    let mut stages = Vec::new();
    for r in results {
        let m = lemo_eval::EvalMotion::load(
            &r.dir.join("motion.npz"),
            &lemo_eval::LoadContext {
                model: Some(&gt.model),
                ..Default::default()
            },
        )?;
        stages.push((r.stage.to_string(), m));
    }
    let mut images = vec![top_view_picture(out, gt, &stages)?];
    images.extend(body_pictures(out, gt, &stages)?);
    if let Some(c) = contacts {
        pictures::contact_timeline(&out.join("contacts.png"), c)?;
        images.push((
            "Foot contacts predicted by the infilling prior".into(),
            "contacts.png".into(),
        ));
    }
    for r in results {
        if r.dir.join("losses.png").exists() {
            images.push((
                format!("Stage {} losses", r.stage.number()),
                format!("{}/losses.png", r.stage.dir_name()),
            ));
        }
    }
    Ok(images)
}
