//! Sweep driver for `cargo xtask bench converge` (docs/performance.md, "converge"): the
//! objective of the benchmark's first Stage 2 or Stage 3 window after a given number of Adam
//! steps, for Adam variants, without the benchmark's 900-step reference. The same recording,
//! weights and start as `bench_converge` (the `demo` preset's Stage 1, computed once and kept as
//! `stage1.npz` in `--out`); the objective is read against the steps, so the figures do not depend
//! on the machine's load (the seconds printed do).
//!
//! usage: sweep_converge `[--out DIR] --stage 2|3 SPEC…`, each SPEC a comma-separated list of
//! `key=value`: `steps` (300), `sched` (`cos`: 10-step warm-up and cosine decay, or `const`),
//! `peak` (0.05), `floor` (0.0005), `warm` (10), `b2` (0.999), `lag` (1: the smoothness term's
//! gradient recomputed every `lag` steps and linearised in between), and the `lr_scale` groups
//! `transl`, `global_orient`, `body_pose`, `hand_pose`, `face` (1). Prints, per SPEC, the
//! objective every 50 steps and at the end, and its terms; writes the final parameters as
//! `stage<N>_<SPEC>.npz` into `--out`.
#![allow(clippy::unwrap_used)]

#[path = "common/bench_recording.rs"]
mod bench_recording;

use std::path::{Path, PathBuf};
use std::time::Instant;

use lemo_fit::config::{CosineSchedule, LrScale};
use lemo_fit::objective::{Targets, Weights};
use lemo_fit::optim::Adam;
use lemo_fit::temporal::WindowObjective;
use lemo_fit::{Preset, Stage};
use tch::{Kind, Tensor};

type Error = Box<dyn std::error::Error>;

/// One Adam variant.
#[derive(Clone, Debug)]
struct Spec {
    text: String,
    steps: usize,
    constant: bool,
    peak: f64,
    floor: f64,
    warm: usize,
    beta2: f64,
    lag: usize,
    lr_scale: LrScale,
}

fn parse_spec(text: &str) -> Result<Spec, Error> {
    let mut s = Spec {
        text: text.into(),
        steps: 300,
        constant: false,
        peak: 0.05,
        floor: 0.0005,
        warm: 10,
        beta2: 0.999,
        lag: 1,
        lr_scale: LrScale::default(),
    };
    for kv in text.split(',') {
        let (k, v) = kv
            .split_once('=')
            .ok_or_else(|| format!("`{kv}` in `{text}` is not key=value"))?;
        let num = || -> Result<f64, Error> {
            v.parse::<f64>()
                .map_err(|e| format!("`{kv}` in `{text}`: {e}").into())
        };
        match k {
            "steps" => s.steps = num()? as usize,
            "sched" => match v {
                "cos" => s.constant = false,
                "const" => s.constant = true,
                _ => return Err(format!("`{kv}`: sched is cos or const").into()),
            },
            "peak" => s.peak = num()?,
            "floor" => s.floor = num()?,
            "warm" => s.warm = num()? as usize,
            "b2" => s.beta2 = num()?,
            "lag" => s.lag = (num()? as usize).max(1),
            "transl" => s.lr_scale.transl = num()?,
            "global_orient" => s.lr_scale.global_orient = num()?,
            "body_pose" => s.lr_scale.body_pose = num()?,
            "hand_pose" => s.lr_scale.hand_pose = num()?,
            "face" => s.lr_scale.face = num()?,
            _ => return Err(format!("`{kv}` in `{text}`: unknown key").into()),
        }
    }
    if s.steps == 0 || s.warm > s.steps {
        return Err(format!("`{text}`: steps must be positive and at least warm").into());
    }
    Ok(s)
}

impl Spec {
    fn lr(&self, it: usize) -> f64 {
        if self.constant {
            return self.peak;
        }
        CosineSchedule {
            warmup: self.warm,
            final_lr: self.floor,
        }
        .lr_at(self.peak, it, self.steps)
    }
}

/// The smoothness term's value and its gradients w.r.t. the markers and joints it reads.
struct SmoothGrad {
    value: f64,
    markers: Tensor,
    joints: Tensor,
}

/// The objective at the current parameters with its gradient in the leaves: every term but the
/// smoothness prior's through autograd; the smoothness prior through its gradient at the markers
/// and joints (`fresh`: recomputed now, else `last`'s linearisation). Returns the objective
/// (the smoothness term's value from the last recomputation).
fn evaluate(
    obj: &WindowObjective<'_>,
    (keypoints, without_smooth, smooth_weight): (&Tensor, &Weights, f64),
    fresh: bool,
    last: &mut Option<SmoothGrad>,
) -> Result<f64, Error> {
    let problem = obj.problem;
    Adam::zero_grad(&obj.named);
    let targets = Targets {
        infill: obj.targets.as_ref(),
        scan: None,
        stage1_depth: None,
    };
    let posed = lemo_fit::objective::pose(problem, &obj.params)?;
    let e = lemo_fit::objective::energy_posed(
        problem,
        &obj.params,
        &posed,
        keypoints,
        without_smooth,
        targets,
    )?;
    let markers = posed
        .vertices_world
        .index_select(1, &problem.body.markers81);
    let joints = &posed.joints_world;
    if fresh || last.is_none() {
        let m = markers.detach().set_requires_grad(true);
        let j = joints.detach().set_requires_grad(true);
        let es = problem.smooth.energy(&m, &j)? * smooth_weight;
        let g = Tensor::run_backward(&[&es], &[&m, &j], false, false);
        let grad_j = if g[1].defined() {
            g[1].shallow_clone()
        } else {
            j.zeros_like()
        };
        *last = Some(SmoothGrad {
            value: es.double_value(&[]),
            markers: g[0].shallow_clone(),
            joints: grad_j,
        });
    }
    let s = last.as_ref().ok_or("no smoothness gradient")?;
    let linear = (&markers * &s.markers).sum(Kind::Float) + (joints * &s.joints).sum(Kind::Float);
    (&e.total + linear).backward();
    lemo_fit::temporal::freeze_gradients(&obj.named, obj.window.frozen);
    Ok(e.total.double_value(&[]) + s.value)
}

struct Args {
    out: PathBuf,
    stage: Stage,
    specs: Vec<Spec>,
}

fn parse_args(repo: &Path) -> Result<Args, Error> {
    let mut a = Args {
        out: repo.join("target/bench/converge-sweep"),
        stage: Stage::Two,
        specs: Vec::new(),
    };
    let mut it = std::env::args().skip(1).filter(|a| a != "--");
    while let Some(k) = it.next() {
        match k.as_str() {
            "--out" => a.out = PathBuf::from(it.next().ok_or("--out needs a value")?),
            "--stage" => {
                a.stage = match it.next().as_deref() {
                    Some("2") => Stage::Two,
                    Some("3") => Stage::Three,
                    _ => return Err("--stage is 2 or 3".into()),
                }
            }
            spec => a.specs.push(parse_spec(spec)?),
        }
    }
    if a.specs.is_empty() {
        return Err("usage: sweep_converge [--out DIR] --stage 2|3 SPEC...".into());
    }
    Ok(a)
}

fn main() -> Result<(), Error> {
    let repo = bench_recording::repo();
    let args = parse_args(&repo)?;
    tch::set_num_threads(2);
    std::fs::create_dir_all(&args.out)?;
    let setup = bench_recording::converge_setup(Some(&args.out.join("stage1.npz")))?;
    let (problem, start) = (&setup.problem, &setup.start);
    let cfg = Preset::Lemo.config()?;
    let stage = lemo_fit::pipeline::temporal_stage(&cfg, args.stage);
    let weights = stage.objective_weights(problem);
    let mut without_smooth = weights.clone();
    without_smooth.smooth = 0.0;
    let win = lemo_fit::windows::plan_windows(problem.frames, &stage.window)?[0];
    let like = start.narrow(win.start, win.len);
    let keypoints = problem
        .keypoints
        .narrow(0, win.start as i64, win.len as i64);
    for spec in &args.specs {
        let obj = WindowObjective::new(problem, &stage, &weights, win, &like)?;
        let mut adam = Adam::new(spec.lr(0));
        adam.beta2 = spec.beta2;
        adam.lr_scale = spec.lr_scale.by_param();
        let mut last = None;
        let mut marks = Vec::new();
        let t0 = Instant::now();
        for it in 0..spec.steps {
            let v = evaluate(
                &obj,
                (&keypoints, &without_smooth, weights.smooth),
                it % spec.lag == 0,
                &mut last,
            )?;
            if it % 50 == 0 {
                marks.push(format!("{it}:{v:.3}"));
            }
            adam.lr = spec.lr(it);
            adam.update(&obj.named);
        }
        let seconds = t0.elapsed().as_secs_f64();
        let end = tch::no_grad(|| obj.energy())?;
        let terms: Vec<String> = end
            .values()
            .iter()
            .filter(|(_, v)| *v != 0.0)
            .map(|(n, v)| format!("{n}={v:.4}"))
            .collect();
        println!(
            "{} | {}: final {:.5} | {:.1} s ({:.3} s/step) | {} | {}",
            spec.text,
            stage.name,
            end.total.double_value(&[]),
            seconds,
            seconds / spec.steps as f64,
            marks.join(" "),
            terms.join(" ")
        );
        let name = format!("{}_{}.npz", stage.name, spec.text.replace([',', '='], "_"));
        let mut w = lemo_io::NpzWriter::new();
        obj.params.add_to(&mut w)?;
        w.write(args.out.join(name))?;
    }
    Ok(())
}
