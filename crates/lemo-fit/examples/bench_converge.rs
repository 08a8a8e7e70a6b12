//! Benchmark: time to objective (docs/performance.md, "converge"). One 100-frame window of
//! Stage 2 and one of Stage 3 (`--preset lemo`'s weights, LEMO's encoder, the shipped infilling
//! prior) on a synthetic RGB-D recording of a training motion (CMU 131_02 behind a counter),
//! both from the same Stage 1 result (the `demo` preset's Stage 1, run here). The reference is
//! LEMO's optimiser, Adam for 900 steps at lr 0.005; every other strategy runs from the same start
//! until it reaches the reference's final objective or spends its own plan, at most a third of
//! the reference's evaluations (one that needs more cannot reach the 3× goal). The objective is
//! logged against wall time; the final parameters' objectives are recomputed by the PyTorch
//! reference (`tests/reference/objective_ref.py`, the real `smplx` model).
//!
//! Writes `converge.json`, `converge_stage2.png` / `converge_stage3.png` (objective vs seconds,
//! every strategy) and `<stage>_<strategy>.npz` (final parameters) into `--out DIR` (default
//! `target/bench/converge`).
//!
//! usage: bench_converge `[--out DIR] [--iterations 900] [--stages 2,3] [--only NAME,…]` (the
//! reference always runs)   (needs $LEMO_PYTHON)
#![allow(clippy::unwrap_used)]
// Scenario tests and benchmark drivers read top to bottom; their length is not split up.
#![allow(clippy::too_many_lines)]

#[path = "common/bench_recording.rs"]
mod bench_recording;
#[path = "../tests/common/reference.rs"]
mod reference;

use std::path::{Path, PathBuf};
use std::time::Instant;

use lemo_fit::config::{CosineSchedule, LrScale, OptimizerConfig};
use lemo_fit::objective::InfillTargets;
use lemo_fit::optim::{Adam, Lbfgs, LbfgsConfig};
use lemo_fit::temporal::{TemporalStage, WindowObjective};
use lemo_fit::{AssetPaths, MotionParams, Preset, Problem, Stage};

type Error = Box<dyn std::error::Error>;

/// An Adam learning-rate schedule over a run of `n` steps.
#[derive(Clone, Copy, Debug)]
enum Schedule {
    /// The same learning rate throughout (LEMO: 0.005; its Stage 2 and 3 `lr_steps` are empty).
    Constant(f64),
    /// Ten steps of linear warm-up to `peak`, then a cosine decay to `floor` at the last step.
    Cosine { peak: f64, floor: f64 },
    /// `first`, then half of it after a third of the steps, a quarter after two thirds.
    Step { first: f64 },
}

impl Schedule {
    fn lr(self, it: usize, n: usize) -> f64 {
        match self {
            Schedule::Constant(lr) => lr,
            Schedule::Cosine { peak, floor } => CosineSchedule {
                warmup: 10,
                final_lr: floor,
            }
            .lr_at(peak, it, n),
            Schedule::Step { first } => {
                if it < n / 3 {
                    first
                } else if it < 2 * n / 3 {
                    first / 2.0
                } else {
                    first / 4.0
                }
            }
        }
    }
}

/// How a strategy moves the parameters.
#[derive(Clone, Debug)]
enum Plan {
    /// Adam for `iterations` steps with the learning rate `schedule`, Adam's `beta2` and the
    /// per-group multipliers `lr_scale`.
    Adam {
        iterations: usize,
        schedule: Schedule,
        beta2: f64,
        lr_scale: LrScale,
    },
    /// L-BFGS with a strong-Wolfe line search, at most `evaluations` objective evaluations.
    Lbfgs { evaluations: usize, history: usize },
    /// A preset's own optimiser of the stage (Adam: its steps and its schedule).
    Preset(Preset),
    /// Adam as `OptimizerConfig` gives it (what `Preset` becomes for a stage).
    Configured(OptimizerConfig),
}

#[derive(Clone, Debug)]
struct Strategy {
    name: &'static str,
    what: &'static str,
    plan: Plan,
}

/// LEMO's learning rate.
const LEMO_LR: f64 = 0.005;
/// torch's default second-moment decay.
const BETA2: f64 = 0.999;

fn adam(iterations: usize, schedule: Schedule) -> Plan {
    Plan::Adam {
        iterations,
        schedule,
        beta2: BETA2,
        lr_scale: LrScale::default(),
    }
}

fn strategies(iterations: usize) -> Vec<Strategy> {
    let third = (iterations / 3).max(1);
    let cosine = |peak| Schedule::Cosine {
        peak,
        floor: 0.0005,
    };
    vec![
        Strategy {
            name: "adam900",
            what: "LEMO: Adam, lr 0.005, 900 steps (the reference)",
            plan: adam(iterations, Schedule::Constant(LEMO_LR)),
        },
        Strategy {
            name: "adam-lemo-third",
            what: "LEMO's Adam (lr 0.005) stopped after a third of the steps",
            plan: adam(third, Schedule::Constant(LEMO_LR)),
        },
        Strategy {
            name: "adam-cosine",
            what: "Adam, 10 warm-up steps to lr 0.02, cosine decay to 0.0005 over a third of the steps",
            plan: adam(third, cosine(0.02)),
        },
        Strategy {
            name: "adam-cosine-0.05",
            what: "Adam, 10 warm-up steps to lr 0.05, cosine decay to 0.0005 over a third of the steps",
            plan: adam(third, cosine(0.05)),
        },
        Strategy {
            name: "adam-cosine-0.1",
            what: "Adam, 10 warm-up steps to lr 0.1, cosine decay to 0.0005 over a third of the steps",
            plan: adam(third, cosine(0.1)),
        },
        Strategy {
            name: "adam-cosine-0.05-b2",
            what: "adam-cosine-0.05 with Adam's beta2 0.99 instead of 0.999",
            plan: Plan::Adam {
                iterations: third,
                schedule: cosine(0.05),
                beta2: 0.99,
                lr_scale: LrScale::default(),
            },
        },
        Strategy {
            name: "adam-0.02",
            what: "Adam, lr 0.02 throughout, a third of the steps",
            plan: adam(third, Schedule::Constant(0.02)),
        },
        Strategy {
            name: "adam-step",
            what: "Adam, lr 0.02 / 0.01 / 0.005 for a third of the steps each, a third of the steps in all",
            plan: adam(third, Schedule::Step { first: 0.02 }),
        },
        Strategy {
            name: "lemo-fast",
            what: "the lemo-fast preset: Adam, 10 warm-up steps to lr 0.05, cosine decay to 0.0005, 250 (Stage 2) / 280 (Stage 3) steps, learning rate x0.1 for the translation, x0.3 for the global rotation, x8 for the hands, beta2 0.99",
            plan: Plan::Preset(Preset::LemoFast),
        },
        Strategy {
            name: "lbfgs",
            what: "L-BFGS with strong Wolfe line search, history 20, at most a third of the reference's steps in evaluations",
            plan: Plan::Lbfgs {
                evaluations: third,
                history: 20,
            },
        },
    ]
}

/// The objective after every evaluation, against the seconds since the start.
#[derive(Default)]
struct Curve {
    seconds: Vec<f64>,
    objective: Vec<f64>,
}

impl Curve {
    fn push(&mut self, t0: Instant, v: f64) {
        self.seconds.push(t0.elapsed().as_secs_f64());
        self.objective.push(v);
    }
    /// The first time the objective reached `target` (the reference's final objective).
    fn seconds_to(&self, target: f64) -> Option<f64> {
        self.objective
            .iter()
            .position(|&v| v <= target)
            .map(|i| self.seconds[i])
    }
}

struct Outcome {
    curve: Curve,
    final_objective: f64,
    seconds: f64,
    evaluations: usize,
    params: MotionParams,
    /// Stage 3's infilling targets of the window (the same for every strategy).
    targets: Option<InfillTargets>,
}

fn total(obj: &WindowObjective<'_>) -> Result<f64, Error> {
    Ok(tch::no_grad(|| obj.energy())?.total.double_value(&[]))
}

/// `iterations` steps of `adam` with the learning rate `lr_at(it)`, logging every evaluation into
/// `curve`; stops early once `reached` says so. Returns the evaluations made.
fn run_adam(
    obj: &WindowObjective<'_>,
    (mut adam, iterations): (Adam, usize),
    lr_at: &dyn Fn(usize) -> f64,
    reached: &dyn Fn(f64) -> bool,
    (t0, curve): (Instant, &mut Curve),
) -> Result<usize, Error> {
    let mut evaluations = 0;
    for it in 0..iterations {
        let v = obj.evaluate()?.total.double_value(&[]);
        evaluations += 1;
        curve.push(t0, v);
        if !v.is_finite() {
            return Err(format!("non-finite objective at step {it}").into());
        }
        if reached(v) {
            break;
        }
        adam.lr = lr_at(it);
        adam.update(&obj.named);
    }
    Ok(evaluations)
}

/// Runs `plan` from `like`; stops early once the objective is at or below `target`.
fn run_strategy(
    problem: &Problem,
    stage: &TemporalStage,
    weights: &lemo_fit::objective::Weights,
    (win, like): (lemo_fit::windows::Window, &MotionParams),
    plan: &Plan,
    target: Option<f64>,
) -> Result<Outcome, Error> {
    let obj = WindowObjective::new(problem, stage, weights, win, like)?;
    let reached = |v: f64| target.is_some_and(|t| v <= t);
    let mut curve = Curve::default();
    let t0 = Instant::now();
    let mut evaluations = 0;
    match plan {
        Plan::Adam {
            iterations,
            schedule,
            beta2,
            lr_scale,
        } => {
            let lr_at = |it| schedule.lr(it, *iterations);
            let mut adam = Adam::new(lr_at(0));
            adam.beta2 = *beta2;
            adam.lr_scale = lr_scale.by_param();
            evaluations = run_adam(
                &obj,
                (adam, *iterations),
                &lr_at,
                &reached,
                (t0, &mut curve),
            )?;
        }
        Plan::Configured(opt) => {
            let (OptimizerConfig::Adam { iterations, .. }, Some(adam)) = (opt, opt.adam()) else {
                return Err("a preset's temporal stage does not run Adam".into());
            };
            let lr_at = |it| opt.lr_at(it);
            evaluations = run_adam(
                &obj,
                (adam, *iterations),
                &lr_at,
                &reached,
                (t0, &mut curve),
            )?;
        }
        Plan::Preset(p) => return Err(format!("{} not resolved for the stage", p.name()).into()),
        Plan::Lbfgs {
            evaluations: budget,
            history,
        } => {
            let params: Vec<tch::Tensor> = obj.named.values().map(|t| t.shallow_clone()).collect();
            // one iteration per call, so that the budget is kept (the history persists)
            let mut opt = Lbfgs::new(LbfgsConfig {
                max_iter: 1,
                history_size: *history,
                tolerance_grad: 1e-9,
                tolerance_change: 1e-12,
                line_search: true,
                ..LbfgsConfig::default()
            });
            while evaluations < *budget {
                let mut done = false;
                opt.step(&params, &mut || {
                    let v = obj.evaluate()?.total.double_value(&[]);
                    evaluations += 1;
                    curve.push(t0, v);
                    done |= reached(v) || evaluations >= *budget;
                    Ok(v)
                })?;
                if done {
                    break;
                }
            }
        }
    }
    let seconds = t0.elapsed().as_secs_f64();
    let final_objective = total(&obj)?;
    curve.push(t0, final_objective);
    let params = obj.params.copy();
    Ok(Outcome {
        curve,
        final_objective,
        seconds,
        evaluations,
        params,
        targets: obj.targets,
    })
}

/// MPJPE (mm, 22 body joints) of a window's parameters against the recording's ground truth.
fn window_mpjpe_mm(
    problem: &Problem,
    gt: &lemo_eval::GroundTruth,
    win: lemo_fit::windows::Window,
    p: &MotionParams,
) -> Result<f64, Error> {
    let posed = tch::no_grad(|| lemo_fit::objective::pose(problem, p))?;
    let pred = lemo_motion::posed::tensor_f64(&posed.joints_world.narrow(1, 0, 22))?;
    let j = &gt.motion.joints;
    let truth: Vec<f64> = (win.start..win.start + win.len)
        .flat_map(|t| j.frame(t)[..22 * 3].to_vec())
        .collect();
    let a = lemo_metrics::Track::new("window", &pred, &[win.len, 22, 3], 3)?;
    let b = lemo_metrics::Track::new("ground truth", &truth, &[win.len, 22, 3], 3)?;
    Ok(lemo_metrics::mpjpe(&a, &b)?.mean_m * 1e3)
}

/// The PyTorch reference objective of `p` (the window's parameters) with `weights`.
#[allow(clippy::too_many_arguments)]
fn reference_objective(
    problem: &Problem,
    p: &MotionParams,
    (weights, targets): (&lemo_fit::objective::Weights, Option<&InfillTargets>),
    assets: &AssetPaths,
    smooth_dir: &Path,
    dir: &Path,
    name: &str,
) -> Result<f64, Error> {
    // without targets (a window with no occluded marker) the infilling terms are absent
    let mut weights = weights.clone();
    if targets.is_none() {
        weights.infill_rec = 0.0;
        weights.infill_contact = None;
    }
    let weights = &weights;
    let case = dir.join(format!("{name}_case.npz"));
    let out = dir.join(format!("{name}_ref.npz"));
    reference::write_case(
        problem,
        p,
        &[("case", weights, targets)],
        reference::Extras::default(),
        smooth_dir,
        &assets.smooth_stats,
        &case,
    )?;
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/reference/objective_ref.py");
    lemo_testkit::run_script(&script, &[case.as_os_str(), out.as_os_str()])?;
    Ok(lemo_io::Npz::open(&out)?.scalar("case.total")?)
}

struct Args {
    out: PathBuf,
    iterations: usize,
    stages: Vec<Stage>,
    /// Strategy names to run besides the reference (all when empty).
    only: Vec<String>,
}

fn parse_args(repo: &Path) -> Result<Args, Error> {
    let mut a = Args {
        out: repo.join("target/bench/converge"),
        iterations: 900,
        stages: vec![Stage::Two, Stage::Three],
        only: Vec::new(),
    };
    let mut it = std::env::args().skip(1).filter(|a| a != "--");
    while let Some(k) = it.next() {
        let mut v = || it.next().ok_or_else(|| format!("{k} needs a value"));
        match k.as_str() {
            "--out" => a.out = PathBuf::from(v()?),
            "--iterations" => a.iterations = v()?.parse()?,
            "--stages" => {
                a.stages = v()?
                    .split(',')
                    .map(|s| match s {
                        "2" => Ok(Stage::Two),
                        "3" => Ok(Stage::Three),
                        _ => Err(format!("--stages: `{s}` is not 2 or 3")),
                    })
                    .collect::<Result<_, _>>()?;
            }
            "--only" => a.only = v()?.split(',').map(str::to_string).collect(),
            _ => {
                return Err(format!(
                    "unknown argument `{k}` (--out, --iterations, --stages, --only)"
                )
                .into());
            }
        }
    }
    let known: Vec<&str> = strategies(a.iterations).iter().map(|s| s.name).collect();
    if let Some(bad) = a.only.iter().find(|n| !known.contains(&n.as_str())) {
        return Err(format!("--only: no strategy `{bad}` (known: {})", known.join(", ")).into());
    }
    if a.iterations < 3 {
        return Err("--iterations must be at least 3".into());
    }
    Ok(a)
}

fn main() -> Result<(), Error> {
    let repo = bench_recording::repo();
    let args = parse_args(&repo)?;
    tch::set_num_threads(2);
    std::fs::create_dir_all(&args.out)?;
    let lemo = repo.join("fixtures/lemo");
    let setup = bench_recording::converge_setup(None)?;
    let (problem, assets, work) = (&setup.problem, &setup.assets, &setup.work);
    let gt = lemo_eval::GroundTruth::for_recording(&problem.rec, &assets.model)?
        .ok_or("the synthetic recording has no ground truth")?;
    let (start, stage1_seconds, occluded_frames) =
        (&setup.start, setup.stage1_seconds, setup.occluded_frames);
    let cfg = Preset::Lemo.config()?;
    let mut stage_reports = Vec::new();
    for stage_id in &args.stages {
        let stage = lemo_fit::pipeline::temporal_stage(&cfg, *stage_id);
        let weights = stage.objective_weights(problem);
        let win = lemo_fit::windows::plan_windows(problem.frames, &stage.window)?[0];
        let like = start.narrow(win.start, win.len);
        let start_mpjpe_mm = window_mpjpe_mm(problem, &gt, win, &like)?;
        let mut rows = Vec::new();
        let mut series = Vec::new();
        let mut target: Option<(f64, f64)> = None; // (objective, seconds) of the reference
        let mut has_targets = false;
        let mut start_objective = f64::NAN;
        let chosen = strategies(args.iterations)
            .into_iter()
            .enumerate()
            .filter(|(i, s)| {
                *i == 0 || args.only.is_empty() || args.only.iter().any(|n| n == s.name)
            })
            .map(|(_, s)| s);
        for s in chosen {
            eprintln!("{}: {} ...", stage.name, s.name);
            let plan = match &s.plan {
                Plan::Preset(p) => Plan::Configured(
                    lemo_fit::pipeline::temporal_stage(&p.config()?, *stage_id).optimizer,
                ),
                other => other.clone(),
            };
            let out = run_strategy(
                problem,
                &stage,
                &weights,
                (win, &like),
                &plan,
                target.map(|t| t.0),
            )?;
            let (goal, _) = *target.get_or_insert((out.final_objective, out.seconds));
            has_targets = out.targets.is_some();
            if start_objective.is_nan() {
                // every strategy's first evaluation is at the start parameters
                start_objective = out.curve.objective[0];
            }
            let npz = args.out.join(format!("{}_{}.npz", stage.name, s.name));
            let mut w = lemo_io::NpzWriter::new();
            out.params.add_to(&mut w)?;
            w.write(&npz)?;
            let reference_objective = reference_objective(
                problem,
                &out.params,
                (&weights, out.targets.as_ref()),
                assets,
                &lemo.join("smooth_prior"),
                work.path(),
                &format!("{}_{}", stage.name, s.name),
            )?;
            let row = serde_json::json!({
                "name": s.name,
                "description": s.what,
                "seconds_to_adam900_objective": out.curve.seconds_to(goal),
                "final_objective": out.final_objective,
                "final_objective_pytorch": reference_objective,
                "seconds": out.seconds,
                "evaluations": out.evaluations,
                "mpjpe_mm": window_mpjpe_mm(problem, &gt, win, &out.params)?,
                "params": npz.file_name().map(|n| n.to_string_lossy().to_string()),
                "curve": {"seconds": &out.curve.seconds, "objective": &out.curve.objective},
            });
            eprintln!(
                "{}: {} evaluations, {:.1} s, objective {:.5} (PyTorch {:.5}), MPJPE {:.1} mm",
                s.name,
                out.evaluations,
                out.seconds,
                out.final_objective,
                reference_objective,
                row["mpjpe_mm"].as_f64().unwrap_or(f64::NAN)
            );
            rows.push(row);
            series.push(lemo_eval::plot::Series {
                name: s.name.into(),
                x: out.curve.seconds,
                y: out.curve.objective,
            });
        }
        let (goal, goal_s) = target.ok_or("no strategy ran")?;
        // the best candidate (the reference itself left out)
        let best = rows
            .iter()
            .skip(1)
            .filter_map(|r| r["seconds_to_adam900_objective"].as_f64())
            .reduce(f64::min);
        let png = args.out.join(format!("converge_{}.png", stage.name));
        lemo_eval::plot::plot_lines(
            &png,
            &lemo_eval::plot::PlotSpec::new(
                &format!("{}: objective of one 100-frame window", stage.name),
                "seconds",
                "objective",
            )
            .log_y(true),
            &series,
        )?;
        stage_reports.push(serde_json::json!({
            "stage": stage.name,
            "infilling_targets": has_targets,
            "window": {"start": win.start, "frames": win.len, "frozen": win.frozen},
            "start_objective": start_objective,
            "start_mpjpe_mm": start_mpjpe_mm,
            "adam900_objective": goal,
            "adam900_objective_pytorch": rows[0]["final_objective_pytorch"],
            "adam900_seconds": goal_s,
            "speedup": best.map(|b| goal_s / b),
            "strategies": rows,
            "plot": png.file_name().map(|n| n.to_string_lossy().to_string()),
        }));
    }
    let report = serde_json::json!({
        "recording": "cmu_131_02_walk, frames 0..100, counter scene, lemo synth defaults (RGB-D, no frame dropout)",
        "start": "the demo preset's Stage 1",
        "frames_with_occluded_markers": occluded_frames,
        "stage1_seconds": stage1_seconds,
        "preset": "lemo",
        "iterations": args.iterations,
        "threads": tch::get_num_threads(),
        "stages": stage_reports,
    });
    let path = args.out.join("converge.json");
    lemo_io::write_atomic_bytes(&path, serde_json::to_string_pretty(&report)?.as_bytes())?;
    println!("{}", serde_json::to_string_pretty(&report)?);
    println!("wrote {}", path.display());
    Ok(())
}
