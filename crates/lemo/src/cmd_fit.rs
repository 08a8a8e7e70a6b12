//! `lemo fit`: LEMO's multi-stage fitting of recordings in the PROX layout, with per-stage
//! outputs, resume, sharding over a list of recordings, and (for recordings with ground truth,
//! e.g. from `lemo synth`) metrics after every stage and a report.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use lemo_body::{BodyModel, LoadOptions};
use lemo_fit::output::{file_checksum, write_csv};
use lemo_fit::pipeline::{self, PipelineOptions, Progress, StageResult};
use lemo_fit::{AssetPaths, FitConfig, Preset, Problem};
use lemo_io::Npz;
use lemo_metrics as m;
use lemo_metrics::report::{MetricsTable, PlotSpec, Series, plot_lines};
use serde_json::{Value, json};
use tch::Device;

use crate::cmd_metrics::{FlatArray, forward_amass, recording_scores};

/// The body model, the configuration and the priors (shared by `fit` and `fit-amass`).
#[derive(Args, Debug)]
pub struct BodyArgs {
    /// SMPL-X-layout body model (.npz).
    #[arg(long)]
    pub model: PathBuf,
    /// Body assets: SSM2.json, SSM2_withhand.json, body_segments/, foot_verts/ (default: the
    /// model's folder).
    #[arg(long)]
    pub body_assets: Option<PathBuf>,
    /// Stage configuration (.toml or .json); default: the preset.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Preset used without --config: lemo (LEMO's settings) or demo (few iterations).
    #[arg(long, default_value = "lemo")]
    pub preset: String,
    /// Smoothness-prior encoder weights (LEMO's Enc_last_model.npz or .safetensors).
    #[arg(long, required = true)]
    pub smooth_weights: Vec<PathBuf>,
    /// Its statistics (preprocess_stats_smooth_withHand_global_markers.npz).
    #[arg(long)]
    pub smooth_stats: PathBuf,
    /// Pose prior (VPoser v1 layout, .safetensors/.npz): body pose as its 32-d latent.
    #[arg(long)]
    pub pose_prior: Option<PathBuf>,
}

impl BodyArgs {
    /// `--config`, else the preset.
    fn config(&self) -> anyhow::Result<FitConfig> {
        Ok(match &self.config {
            Some(p) => FitConfig::load(p)?,
            None => Preset::from_name(&self.preset).with_context(|| format!("--preset {}: expected lemo or demo", self.preset))?.config()?,
        })
    }

    fn asset_paths(&self, infill_weights: Option<PathBuf>, infill_stats: Option<PathBuf>) -> AssetPaths {
        AssetPaths {
            model: self.model.clone(),
            body_assets: self.body_assets.clone().unwrap_or_else(|| self.model.parent().map(Path::to_path_buf).unwrap_or_default()),
            smooth_weights: self.smooth_weights.clone(),
            smooth_stats: self.smooth_stats.clone(),
            pose_prior: self.pose_prior.clone(),
            infill_weights,
            infill_stats,
        }
    }
}

#[derive(Args, Debug)]
pub struct FitArgs {
    /// Recording folder(s) in the PROX layout (`<BASE>/recordings/<rec>`); repeatable.
    #[arg(long)]
    pub recording: Vec<PathBuf>,
    /// A text file listing recording folders, one per line (for cluster job arrays, with --shard).
    #[arg(long)]
    pub recording_list: Option<PathBuf>,
    /// Fit only recordings I, I+N, I+2N, … of the list (0-based `I/N`, e.g. `$SLURM_ARRAY_TASK_ID/8`).
    #[arg(long)]
    pub shard: Option<String>,
    #[command(flatten)]
    pub body: BodyArgs,
    /// Infilling prior weights (.safetensors/.npz) and statistics (`_stats.npz`), for Stage 3.
    #[arg(long)]
    pub infill_weights: Option<PathBuf>,
    #[arg(long)]
    pub infill_stats: Option<PathBuf>,
    /// Output folder (one --recording: the results go here; several, or a list: one sub-folder each).
    #[arg(long)]
    pub out: PathBuf,
    /// Stages to run, comma-separated.
    #[arg(long, default_value = "1,2,3")]
    pub stages: String,
    #[arg(long, default_value = "cpu", value_parser = ["cpu", "cuda"])]
    pub device: String,
    /// Continue an interrupted run: finished stages and windows are kept.
    #[arg(long)]
    pub resume: bool,
    /// Skip the evaluation against ground truth (done when the recording has it).
    #[arg(long)]
    pub no_eval: bool,
    /// Hide progress bars.
    #[arg(long)]
    pub quiet: bool,
    /// Also write a rerun recording of the fit (scene, body meshes, markers, contacts,
    /// keypoints); needs a `lemo` built with the `viz` feature (`cargo xtask fit --viz`).
    #[arg(long)]
    pub rrd: Option<PathBuf>,
}

fn parse_shard(s: &str) -> anyhow::Result<(usize, usize)> {
    let (i, n) = s.split_once('/').with_context(|| format!("--shard {s}: expected I/N, e.g. 0/8"))?;
    let (i, n): (usize, usize) = (i.trim().parse().with_context(|| format!("--shard {s}: I is not a number"))?, n.trim().parse().with_context(|| format!("--shard {s}: N is not a number"))?);
    if n == 0 || i >= n {
        bail!("--shard {s}: need 0 <= I < N");
    }
    Ok((i, n))
}

/// The recordings this process fits (list order, then the shard), and whether they get one output
/// sub-folder each (several recordings, or a list).
pub fn recordings(a: &FitArgs) -> anyhow::Result<(Vec<PathBuf>, bool)> {
    let mut all = a.recording.clone();
    if let Some(list) = &a.recording_list {
        let text = std::fs::read_to_string(list).with_context(|| format!("reading {}", list.display()))?;
        let base = list.parent().unwrap_or(Path::new("."));
        for line in text.lines().map(str::trim).filter(|l| !l.is_empty() && !l.starts_with('#')) {
            let p = PathBuf::from(line);
            all.push(if p.is_absolute() { p } else { base.join(p) });
        }
    }
    if all.is_empty() {
        bail!("no recording: give --recording DIR or --recording-list FILE");
    }
    let several = all.len() > 1 || a.recording_list.is_some();
    let mine = match &a.shard {
        Some(s) => {
            let (i, n) = parse_shard(s)?;
            all.into_iter().enumerate().filter(|(k, _)| k % n == i).map(|(_, p)| p).collect()
        }
        None => all,
    };
    Ok((mine, several))
}

fn parse_stages(s: &str) -> anyhow::Result<Vec<u8>> {
    s.split(',')
        .map(|x| match x.trim() {
            "1" => Ok(1),
            "2" => Ok(2),
            "3" => Ok(3),
            o => bail!("--stages {s}: `{o}` is not a stage (1, 2 or 3)"),
        })
        .collect()
}

pub fn run(a: FitArgs) -> anyhow::Result<()> {
    if a.rrd.is_some() && !cfg!(feature = "viz") {
        bail!("--rrd: this lemo was built without the `viz` feature (cargo build --release -p lemo --features viz, or cargo xtask fit --viz)");
    }
    let (recs, several) = recordings(&a)?;
    let stages = parse_stages(&a.stages)?;
    let cfg = a.body.config()?;
    let device = if a.device == "cuda" {
        if !tch::Cuda::is_available() {
            bail!("--device cuda: libtorch sees no CUDA device");
        }
        Device::Cuda(0)
    } else {
        Device::Cpu
    };
    let paths = a.body.asset_paths(a.infill_weights.clone(), a.infill_stats.clone());
    if stages.contains(&3) && paths.infill_weights.is_none() {
        bail!("stage 3 needs the infilling prior: give --infill-weights and --infill-stats (or --stages 1,2)");
    }
    for rec in &recs {
        let name = rec.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "recording".into());
        let out = if several { a.out.join(&name) } else { a.out.clone() };
        fit_one(rec, &out, &cfg, &paths, &stages, device, &a).with_context(|| format!("fitting {}", rec.display()))?;
    }
    Ok(())
}

fn progress_bar(quiet: bool, len: u64, label: &str) -> ProgressBar {
    if quiet {
        return ProgressBar::hidden();
    }
    let pb = ProgressBar::new(len);
    pb.set_style(ProgressStyle::with_template("{prefix:>8} [{bar:30}] {pos}/{len} {msg} ({elapsed})").unwrap_or_else(|_| ProgressStyle::default_bar()).progress_chars("=> "));
    pb.set_prefix(label.to_string());
    pb
}

fn fit_one(rec: &Path, out: &Path, cfg: &FitConfig, paths: &AssetPaths, stages: &[u8], device: Device, a: &FitArgs) -> anyhow::Result<()> {
    let started = std::time::Instant::now();
    let problem = Problem::load(rec, paths, device)?;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let eval = if a.no_eval { None } else { Evaluator::new(&problem, &paths.model)? };
    let mut table_rows: Vec<(String, Value)> = Vec::new();
    if let Some(ev) = &eval {
        // the recording's initial per-frame fits, as a reference row
        if problem.rec.fits.iter().all(Option::is_some) {
            let init = lemo_fit::stage1::initial_params(&problem)?;
            let dir = out.join("input");
            lemo_fit::output::write_stage(&dir, &problem, &init)?;
            table_rows.push(("input fits".into(), ev.metrics(&dir.join("motion.npz"))?));
        }
    }
    let opts = PipelineOptions { out: out.to_path_buf(), stages: stages.to_vec(), resume: a.resume };
    let mut bar: Option<(u8, ProgressBar)> = None;
    let quiet = a.quiet;
    let mut eval_error: Option<anyhow::Error> = None;
    let mut on_progress = |p: Progress| {
        let (stage, len, pos, msg) = match p {
            Progress::Frame { frame, frames } => (1u8, frames as u64, frame as u64 + 1, String::new()),
            Progress::Step { stage, window, windows, step, steps } => (stage, (windows * steps) as u64, (window * steps + step) as u64, format!("window {}/{}", window + 1, windows)),
            Progress::StageDone { stage, reused } => {
                if let Some((_, b)) = bar.take() {
                    b.finish_and_clear();
                }
                // the metrics table right after the stage
                if let Some(ev) = &eval {
                    let motion = pipeline::stage_dir(out, stage).join("motion.npz");
                    match ev.metrics(&motion) {
                        Ok(mv) => {
                            let name = if reused { format!("stage {stage} (reused)") } else { format!("stage {stage}") };
                            match single_table(&name, &mv) {
                                Ok(t) => eprintln!("\n{t}"),
                                Err(e) => eval_error = Some(e),
                            }
                            table_rows.push((format!("stage {stage}"), mv));
                        }
                        Err(e) => eval_error = Some(e),
                    }
                }
                return;
            }
        };
        if bar.as_ref().is_none_or(|(s, _)| *s != stage) {
            if let Some((_, b)) = bar.take() {
                b.finish();
            }
            bar = Some((stage, progress_bar(quiet, len, &format!("stage {stage}"))));
        }
        if let Some((_, b)) = &bar {
            b.set_position(pos);
            b.set_message(msg);
        }
    };
    let results = pipeline::run(&problem, cfg, &opts, &mut on_progress)?;
    if let Some(e) = eval_error {
        return Err(e.context("evaluating against the ground truth"));
    }
    for r in &results {
        write_losses(r)?;
    }
    let contacts: Option<Vec<[bool; 4]>> = results.iter().find(|r| r.stage == 3).map(|r| stitched_contacts(r, problem.frames));
    #[cfg(feature = "viz")]
    if let Some(p) = &a.rrd {
        let p = if several_outputs(out, &a.out) { out.join(p.file_name().unwrap_or_default()) } else { p.clone() };
        crate::viz::write_rrd(&p, &problem, &results, contacts.as_deref())?;
        tracing::info!(rrd = %p.display(), "wrote the rerun recording");
    }
    if let Some(last) = results.last() {
        std::fs::copy(last.dir.join("motion.npz"), out.join("fit.npz")).with_context(|| format!("copying the final motion into {}", out.display()))?;
    }
    write_metadata(out, rec, cfg, paths, &results, started.elapsed().as_secs_f64())?;
    if let Some(ev) = &eval {
        let metrics = json!({"recording": rec.display().to_string(), "stages": table_rows.iter().map(|(n, v)| json!({"name": n, "metrics": v})).collect::<Vec<_>>()});
        lemo_io::write_atomic_bytes(&out.join("metrics.json"), serde_json::to_string_pretty(&metrics)?.as_bytes())?;
        write_report(out, &problem, ev, &table_rows, &results, contacts.as_deref())?;
        eprintln!("\n{}", metrics_table(&table_rows)?.to_markdown(3));
    }
    tracing::info!(out = %out.display(), seconds = started.elapsed().as_secs_f64(), "fit finished");
    Ok(())
}

/// Whether `out` is a per-recording sub-folder of `base`.
#[cfg(feature = "viz")]
fn several_outputs(out: &Path, base: &Path) -> bool {
    out != base
}

fn write_losses(r: &StageResult) -> anyhow::Result<()> {
    if r.stage == 1 {
        if r.frame_losses.is_empty() {
            return Ok(());
        }
        let phases = r.frame_losses.iter().map(Vec::len).max().unwrap_or(0);
        let header: Vec<String> = std::iter::once("frame".to_string()).chain((0..phases).map(|k| format!("phase{k}"))).collect();
        let rows: Vec<Vec<String>> = r.frame_losses.iter().enumerate().map(|(t, l)| std::iter::once(t.to_string()).chain((0..phases).map(|k| l.get(k).map(|v| format!("{v:.6e}")).unwrap_or_default())).collect()).collect();
        write_csv(&r.dir.join("losses.csv"), &header, &rows)?;
        let series = vec![Series { name: "final loss".into(), x: (0..rows.len()).map(|t| t as f64).collect(), y: r.frame_losses.iter().map(|l| l.last().copied().unwrap_or(0.0)).collect() }];
        let pts: Vec<Series> = series.into_iter().filter(|s| s.y.iter().any(|&v| v > 0.0)).collect();
        if !pts.is_empty() {
            plot_lines(&r.dir.join("losses.png"), &PlotSpec::new("Stage 1: final loss per frame", "frame", "loss").log_y(true), &pts)?;
        }
        return Ok(());
    }
    let Some(first) = r.windows.iter().find(|w| !w.terms.is_empty()) else { return Ok(()) };
    let terms = first.terms.clone();
    let header: Vec<String> = ["window", "iteration"].iter().map(|s| s.to_string()).chain(terms.iter().cloned()).collect();
    let mut rows = Vec::new();
    let mut per_term: Vec<Series> = terms.iter().map(|t| Series { name: t.clone(), x: Vec::new(), y: Vec::new() }).collect();
    let mut step = 0usize;
    for w in &r.windows {
        for (i, vals) in w.iterations.iter().enumerate() {
            let mut row = vec![w.index.to_string(), i.to_string()];
            for (k, t) in terms.iter().enumerate() {
                let v = w.terms.iter().position(|x| x == t).and_then(|j| vals.get(j)).copied().unwrap_or(0.0);
                row.push(format!("{v:.6e}"));
                per_term[k].x.push(step as f64);
                per_term[k].y.push(v);
            }
            rows.push(row);
            step += 1;
        }
    }
    write_csv(&r.dir.join("losses.csv"), &header, &rows)?;
    let shown: Vec<Series> = per_term.into_iter().filter(|s| s.y.iter().any(|&v| v > 0.0)).collect();
    if !shown.is_empty() {
        let spec = PlotSpec::new(&format!("Stage {}: loss terms (windows one after another)", r.stage), "Adam step", "weighted term").log_y(true);
        plot_lines(&r.dir.join("losses.png"), &spec, &shown)?;
    }
    Ok(())
}

/// Per-frame contact labels of Stage 3 (the last window covering a frame wins; frames of windows
/// without occlusion have none: false).
fn stitched_contacts(r: &StageResult, frames: usize) -> Vec<[bool; 4]> {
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

fn write_metadata(out: &Path, rec: &Path, cfg: &FitConfig, paths: &AssetPaths, results: &[StageResult], seconds: f64) -> anyhow::Result<()> {
    let sum = |p: &Path| file_checksum(p).map(|c| json!({"path": p.display().to_string(), "fnv1a64": c}));
    let mut weights = vec![];
    for p in paths.smooth_weights.iter().chain([&paths.smooth_stats]).chain(paths.pose_prior.iter()).chain(paths.infill_weights.iter()).chain(paths.infill_stats.iter()) {
        weights.push(sum(p)?);
    }
    let v = json!({
        "lemo_version": env!("CARGO_PKG_VERSION"),
        "recording": rec.display().to_string(),
        "model": sum(&paths.model)?,
        "weights": weights,
        "config": serde_json::to_value(cfg)?,
        "stages": results.iter().map(|r| json!({"stage": r.stage, "dir": r.dir.display().to_string(), "reused": r.reused, "windows": r.windows.len()})).collect::<Vec<_>>(),
        "seconds": seconds,
    });
    lemo_io::write_atomic_bytes(&out.join("metadata.json"), serde_json::to_string_pretty(&v)?.as_bytes())?;
    Ok(())
}

// ------------------------------------------------------------------------------------------------
// evaluation against ground truth

/// The ground truth of a synthetic recording, posed once.
struct Evaluator {
    model: BodyModel,
    gt_joints: FlatArray,
    /// Frames with at least one occluded marker.
    occluded_frames: Vec<bool>,
    rec: lemo_scene::prox::recording::ProxRecording,
    fps: f64,
}

const BODY_JOINTS: usize = 22;

fn leading(a: &FlatArray, n: usize) -> FlatArray {
    let (s, d) = a;
    let (t, j) = (s[0], s[1]);
    let data = (0..t).flat_map(|f| d[(f * j) * 3..(f * j + n) * 3].iter().copied()).collect();
    (vec![t, n, 3], data)
}

impl Evaluator {
    fn new(problem: &Problem, model_path: &Path) -> anyhow::Result<Option<Evaluator>> {
        let Some(gt) = problem.rec.ground_truth() else { return Ok(None) };
        let model = BodyModel::load(model_path, &LoadOptions { flat_hand_mean: true, ..LoadOptions::default() })?;
        let (gt_joints, _) = forward_amass(&Npz::open(&gt)?, &gt, &model)?;
        if gt_joints.0[0] != problem.frames {
            bail!("{}: {} frames, the recording has {}", gt.display(), gt_joints.0[0], problem.frames);
        }
        let vis = problem.visibility(0, problem.frames);
        let occluded_frames = (0..problem.frames).map(|t| vis[t * 67..(t + 1) * 67].iter().any(|v| !v)).collect();
        Ok(Some(Evaluator { model, gt_joints, occluded_frames, rec: problem.rec.clone(), fps: problem.fps }))
    }

    fn metrics(&self, motion: &Path) -> anyhow::Result<Value> {
        let (joints, vertices) = forward_amass(&Npz::open(motion)?, motion, &self.model)?;
        let name = motion.display().to_string();
        let pj = leading(&joints, BODY_JOINTS);
        let gj = leading(&self.gt_joints, BODY_JOINTS);
        let p = m::Track::new(&name, &pj.1, &pj.0, 3)?;
        let g = m::Track::new("ground truth", &gj.1, &gj.0, 3)?;
        let e = m::mpjpe(&p, &g)?;
        let occ: Vec<f64> = e.per_frame_m.iter().zip(&self.occluded_frames).filter(|(_, o)| **o).map(|(x, _)| *x).collect();
        let sp = m::Sequences::new(&name, p.data(), &p.shape())?;
        let sg = m::Sequences::new("ground truth", g.data(), &g.shape())?;
        let ps = m::pskl(&sp, &sg, &m::PsklConfig { fps: self.fps, ..Default::default() })?;
        let (j2d, nc) = recording_scores(&self.rec, &name, &joints, &vertices, 0.0)?;
        let all_p = m::Track::new(&name, &joints.1, &joints.0, 3)?;
        let all_g = m::Track::new("ground truth", &self.gt_joints.1, &self.gt_joints.0, 3)?;
        let sk = m::foot_skating_vs_gt(&all_p, &all_g, &m::SkatingConfig { fps: self.fps, ..Default::default() })?;
        Ok(json!({
            "mpjpe_mm": e.mean_m * 1e3,
            "mpjpe_occluded_frames_mm": (!occ.is_empty()).then(|| occ.iter().sum::<f64>() / occ.len() as f64 * 1e3),
            "occluded_frames": occ.len(),
            "accel_error_mps2": m::acceleration_error(&p, &g, self.fps)?.mean,
            "accel_mps2": m::mean_acceleration(&p, self.fps)?.mean,
            "accel_gt_mps2": m::mean_acceleration(&g, self.fps)?.mean,
            "pskl_fit_gt": ps.pskl_ab,
            "pskl_gt_fit": ps.pskl_ba,
            "joint_error_2d_px": j2d["mean_px"],
            "non_collision": nc["score"],
            "skating_ratio": sk.pred.ratio,
            "skating_ratio_gt": sk.gt.ratio,
        }))
    }
}

const COLUMNS: [(&str, &str); 9] = [
    ("MPJPE mm", "mpjpe_mm"),
    ("MPJPE occl. mm", "mpjpe_occluded_frames_mm"),
    ("accel err m/s²", "accel_error_mps2"),
    ("PSKL fit‖GT", "pskl_fit_gt"),
    ("PSKL GT‖fit", "pskl_gt_fit"),
    ("2DJE px", "joint_error_2d_px"),
    ("NonColl", "non_collision"),
    ("skating", "skating_ratio"),
    ("skating GT", "skating_ratio_gt"),
];

fn metrics_table(rows: &[(String, Value)]) -> anyhow::Result<MetricsTable> {
    let cols: Vec<&str> = COLUMNS.iter().map(|c| c.0).collect();
    let mut t = MetricsTable::new(&cols);
    for (name, v) in rows {
        t.push(name, COLUMNS.iter().map(|c| v[c.1].as_f64()).collect())?;
    }
    Ok(t)
}

fn single_table(name: &str, v: &Value) -> anyhow::Result<String> {
    Ok(metrics_table(&[(name.to_string(), v.clone())])?.to_markdown(3))
}

fn write_report(out: &Path, problem: &Problem, ev: &Evaluator, rows: &[(String, Value)], results: &[StageResult], contacts: Option<&[[bool; 4]]>) -> anyhow::Result<()> {
    let mut md = String::new();
    md.push_str(&format!("# Fit of `{}`\n\n{} frames at {} fps.\n\n", problem.recording_dir.display(), problem.frames, problem.fps));
    md.push_str("Metrics against the ground truth (MPJPE over the 22 body joints; \"occl.\" = frames with an occluded marker; PSKL of the body joints' accelerations against the ground truth's; 2DJE against the OpenPose keypoints; NonColl in the scene SDF):\n\n");
    md.push_str(&metrics_table(rows)?.to_markdown(3));
    md.push('\n');
    let mut images: Vec<(String, String)> = Vec::new();
    // top view
    let mut series = Vec::new();
    if let Some(outline) = scene_footprint(problem, &ev.gt_joints) {
        series.push(outline);
    }
    series.push(pelvis_xy("ground truth", &ev.gt_joints));
    let mut last_joints = None;
    for r in results {
        let (j, _) = forward_amass(&Npz::open(r.dir.join("motion.npz"))?, &r.dir.join("motion.npz"), &ev.model)?;
        series.push(pelvis_xy(&format!("stage {}", r.stage), &j));
        last_joints = Some((r.stage, j));
    }
    plot_lines(&out.join("top_view.png"), &PlotSpec::new("Top view: scene footprint and pelvis trajectories (world x–y)", "x (m)", "y (m)"), &series)?;
    images.push(("Top view of the scene and the pelvis trajectories".into(), "top_view.png".into()));
    // camera views of the last stage for three frames
    if let Some((stage, j)) = &last_joints {
        for f in sample_frames(problem) {
            let file = format!("camera_frame{f:04}.png");
            if camera_view(&out.join(&file), problem, j, f, *stage)? {
                images.push((format!("Frame {f}: OpenPose keypoints and the stage-{stage} body joints, camera view"), file));
            }
        }
    }
    if let Some(c) = contacts {
        let names = ["left heel", "right heel", "left toe", "right toe"];
        let series: Vec<Series> = (0..4).map(|k| Series { name: names[k].into(), x: (0..c.len()).map(|t| t as f64).collect(), y: c.iter().map(|l| if l[k] { 1.0 + 1.5 * k as f64 } else { 1.5 * k as f64 }).collect() }).collect();
        plot_lines(&out.join("contacts.png"), &PlotSpec::new("Stage 3: predicted foot contacts (high = contact)", "frame", "part"), &series)?;
        images.push(("Foot contacts predicted by the infilling prior".into(), "contacts.png".into()));
    }
    for r in results {
        let p = r.dir.join("losses.png");
        if p.exists() {
            let rel = format!("stage{}/losses.png", r.stage);
            images.push((format!("Stage {} losses", r.stage), rel));
        }
    }
    for (caption, file) in &images {
        md.push_str(&format!("\n## {caption}\n\n![{caption}]({file})\n"));
    }
    lemo_io::write_atomic_bytes(&out.join("report.md"), md.as_bytes())?;
    Ok(())
}

/// The convex outline (x–y) of the scene's geometry more than 10 cm above the lowest body joint of
/// `joints` (world; the floor itself is left out).
fn scene_footprint(problem: &Problem, joints: &FlatArray) -> Option<Series> {
    let (mesh, _) = problem.rec.scene_mesh().ok()?;
    let floor = joints.1.chunks_exact(3).map(|c| c[2]).fold(f64::INFINITY, f64::min);
    let mut pts: Vec<(f64, f64)> = mesh.vertices.iter().filter(|v| v.z > floor + 0.1).map(|v| (v.x, v.y)).collect();
    if pts.len() < 3 {
        return None;
    }
    pts.sort_by(|a, b| a.partial_cmp(b).unwrap_or(std::cmp::Ordering::Equal));
    pts.dedup();
    // Andrew's monotone chain
    let cross = |o: (f64, f64), a: (f64, f64), b: (f64, f64)| (a.0 - o.0) * (b.1 - o.1) - (a.1 - o.1) * (b.0 - o.0);
    let mut hull: Vec<(f64, f64)> = Vec::new();
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &(f64, f64)>> = if pass == 0 { Box::new(pts.iter()) } else { Box::new(pts.iter().rev()) };
        for &p in iter {
            while hull.len() >= start + 2 && cross(hull[hull.len() - 2], hull[hull.len() - 1], p) <= 0.0 {
                hull.pop();
            }
            hull.push(p);
        }
        hull.pop();
    }
    if let Some(&first) = hull.first() {
        hull.push(first);
    }
    Some(Series { name: "scene (outline above the floor)".into(), x: hull.iter().map(|p| p.0).collect(), y: hull.iter().map(|p| p.1).collect() })
}

fn pelvis_xy(name: &str, joints: &FlatArray) -> Series {
    let (s, d) = joints;
    let j = s[1];
    Series { name: name.into(), x: (0..s[0]).map(|t| d[t * j * 3]).collect(), y: (0..s[0]).map(|t| d[t * j * 3 + 1]).collect() }
}

fn sample_frames(problem: &Problem) -> Vec<usize> {
    let n = problem.frames;
    let mut v = vec![n / 6, n / 2, 5 * n / 6];
    v.dedup();
    v
}

/// OpenPose limbs as three polylines (legs, arms + shoulders, head–neck–hip).
const LIMBS: [&[usize]; 3] = [&[11, 10, 9, 8, 12, 13, 14], &[4, 3, 2, 1, 5, 6, 7], &[0, 1, 8]];

fn camera_view(path: &Path, problem: &Problem, joints: &FlatArray, frame: usize, stage: u8) -> anyhow::Result<bool> {
    let Some(kp) = problem.rec.keypoints[frame].keypoints() else { return Ok(false) };
    let (s, d) = joints;
    let nj = s[1];
    let pts: Vec<[f64; 3]> = d[frame * nj * 3..(frame + 1) * nj * 3].chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
    let mapped = problem.mapper.map_frame(&pts);
    let w2c = problem.cam2world.inverse();
    let mut series = Vec::new();
    for (li, limb) in LIMBS.iter().enumerate() {
        let obs: Vec<[f64; 2]> = limb.iter().filter(|&&k| kp.points[k][2] > 0.0).map(|&k| [kp.points[k][0], kp.points[k][1]]).collect();
        let fit: Vec<[f64; 2]> = limb.iter().filter_map(|&k| mapped[k].and_then(|p| problem.intrinsics.project(w2c.apply(p)))).collect();
        let label = ["legs", "arms", "spine"][li];
        if obs.len() >= 2 {
            series.push(Series { name: format!("keypoints {label}"), x: obs.iter().map(|p| p[0]).collect(), y: obs.iter().map(|p| -p[1]).collect() });
        }
        if fit.len() >= 2 {
            series.push(Series { name: format!("stage {stage} {label}"), x: fit.iter().map(|p| p[0]).collect(), y: fit.iter().map(|p| -p[1]).collect() });
        }
    }
    if series.is_empty() {
        return Ok(false);
    }
    plot_lines(path, &PlotSpec::new(&format!("Frame {frame} in the camera (pixels, y up = image up)"), "u (px)", "−v (px)"), &series)?;
    Ok(true)
}

// ------------------------------------------------------------------------------------------------
// AMASS mode

#[derive(Args, Debug)]
pub struct FitAmassArgs {
    /// AMASS-style motion (.npz, SMPL-X G or SMPL+H G keys, Z-up): the ground truth whose markers
    /// are observed.
    #[arg(long)]
    pub motion: PathBuf,
    /// Fit this many of the motion's LEMO clips (4 s at 30 fps), from the first.
    #[arg(long, default_value_t = 1)]
    pub clips: usize,
    #[command(flatten)]
    pub body: BodyArgs,
    /// Infilling prior weights (.safetensors/.npz) and statistics (`_stats.npz`).
    #[arg(long)]
    pub infill_weights: PathBuf,
    #[arg(long)]
    pub infill_stats: PathBuf,
    /// Output folder: clip_<i>/perframe.npz, temporal.npz (AMASS SMPL-X G), metrics.json.
    #[arg(long)]
    pub out: PathBuf,
}

/// Marker / joint scores of a fitted clip against the ground truth's first `n` frames.
fn amass_scores(body: &lemo_fit::problem::BodyAssets, fit: &lemo_motion::SmplxMotion, gt: &lemo_motion::SmplxMotion, occluded: &[usize]) -> anyhow::Result<Value> {
    use lemo_body::BodyParams;
    use tch::{Kind, Tensor};
    let n = fit.num_frames();
    let pose = |m: &lemo_motion::SmplxMotion| -> anyhow::Result<(Vec<f64>, Vec<f64>)> {
        let rows = |v: &[f64], w: usize| Tensor::from_slice(&v[..n * w]).to_kind(Kind::Float).reshape([n as i64, w as i64]);
        let nb = body.model.num_betas().min(m.betas.len());
        let out = tch::no_grad(|| {
            body.model.forward(&BodyParams {
                betas: Some(Tensor::from_slice(&m.betas[..nb]).to_kind(Kind::Float).reshape([1, nb as i64])),
                global_orient: Some(rows(&m.global_orient, 3)),
                body_pose: Some(rows(&m.body_pose, 63)),
                transl: Some(rows(&m.transl, 3)),
                ..Default::default()
            })
        })?;
        let f = |t: &Tensor| Vec::<f64>::try_from(&t.to_kind(Kind::Double).reshape([-1])).map_err(anyhow::Error::from);
        Ok((f(&out.joints.narrow(1, 0, 22))?, f(&out.vertices.index_select(1, &body.markers67))?))
    };
    let (pj, pm) = pose(fit)?;
    let (gj, gm) = pose(gt)?;
    let p = m::Track::new("fit joints", &pj, &[n, 22, 3], 3)?;
    let g = m::Track::new("gt joints", &gj, &[n, 22, 3], 3)?;
    let mut visible = vec![true; n * 67];
    for t in 0..n {
        for &k in occluded {
            visible[t * 67 + k] = false;
        }
    }
    let pmk = m::Track::new("fit markers", &pm, &[n, 67, 3], 3)?;
    let gmk = m::Track::new("gt markers", &gm, &[n, 67, 3], 3)?;
    let split = m::split_position_error(&pmk, &gmk, &visible, "22 lower-body markers")?;
    let sp = m::Sequences::new("fit", p.data(), &p.shape())?;
    let sg = m::Sequences::new("gt", g.data(), &g.shape())?;
    let ps = m::pskl(&sp, &sg, &m::PsklConfig { fps: fit.fps, ..Default::default() })?;
    Ok(json!({
        "mpjpe_mm": m::mpjpe(&p, &g)?.mean_m * 1e3,
        "markers": serde_json::to_value(split)?,
        "accel_error_mps2": m::acceleration_error(&p, &g, fit.fps)?.mean,
        "pskl_fit_gt": ps.pskl_ab,
        "pskl_gt_fit": ps.pskl_ba,
    }))
}

pub fn run_amass(a: FitAmassArgs) -> anyhow::Result<()> {
    let cfg = a.body.config()?;
    let paths = a.body.asset_paths(Some(a.infill_weights.clone()), Some(a.infill_stats.clone()));
    let device = Device::Cpu;
    let body = lemo_fit::problem::BodyAssets::load(&paths, device, None, true)?;
    let smooth = lemo_prior::energy::SmoothEnergy::load(&paths.smooth_weights, &paths.smooth_stats, device)?;
    let pose_prior = paths.pose_prior.as_ref().map(|p| lemo_fit::problem::PosePrior::load(p, device)).transpose()?;
    let infill = lemo_fit::problem::InfillPrior::load(&a.infill_weights, &a.infill_stats)?;
    let motion = lemo_motion::amass::read_amass(&a.motion)?;
    let clips = lemo_motion::clips::lemo_clips(&motion)?;
    if clips.is_empty() {
        bail!("{}: shorter than one 4 s clip", a.motion.display());
    }
    let fitter = lemo_fit::amass::MarkerFit {
        body: &body,
        smooth: &smooth,
        pose_prior: pose_prior.as_ref(),
        infill: &infill,
        fps: lemo_motion::clips::CLIP_FPS,
        finetune_steps: cfg.stage3.infill.finetune_steps,
        finetune_lr: cfg.stage3.infill.finetune_lr,
        device,
    };
    let mut all = Vec::new();
    for (i, clip) in clips.iter().take(a.clips).enumerate() {
        let started = std::time::Instant::now();
        let r = fitter.fit(clip, &cfg.amass_perframe, &cfg.amass_temporal)?;
        let dir = a.out.join(format!("clip_{i}"));
        std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
        lemo_motion::amass::write_smplx_g(&dir.join("perframe.npz"), &r.perframe)?;
        lemo_motion::amass::write_smplx_g(&dir.join("temporal.npz"), &r.temporal)?;
        let v = json!({
            "clip": i,
            "perframe": amass_scores(&body, &r.perframe, clip, &r.occluded_markers)?,
            "temporal": amass_scores(&body, &r.temporal, clip, &r.occluded_markers)?,
            "finetune_losses": r.finetune_losses,
            "seconds": started.elapsed().as_secs_f64(),
        });
        lemo_io::write_atomic_bytes(&dir.join("metrics.json"), serde_json::to_string_pretty(&v)?.as_bytes())?;
        eprintln!("clip {i}: per-frame MPJPE {:.1} mm, temporal {:.1} mm", v["perframe"]["mpjpe_mm"].as_f64().unwrap_or(f64::NAN), v["temporal"]["mpjpe_mm"].as_f64().unwrap_or(f64::NAN));
        all.push(v);
    }
    let text = serde_json::to_string_pretty(&json!({"motion": a.motion.display().to_string(), "clips": all}))?;
    lemo_io::write_atomic_bytes(&a.out.join("metrics.json"), text.as_bytes())?;
    println!("{text}");
    Ok(())
}
