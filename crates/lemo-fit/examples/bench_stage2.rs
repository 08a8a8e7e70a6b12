//! Benchmark: one Adam iteration of Stage 2 on a 100-frame window (objective with every Stage-2
//! term, backward, frozen-frame gradient zeroing, Adam update) against the PyTorch reference
//! objective (`tests/reference/objective_ref.py --bench`, the real `smplx` model) + torch.optim.Adam,
//! same inputs, same machine, same run, 2 threads each.
//!
//! usage: bench_stage2 `[ITERATIONS=10]` `[REPETITIONS=3]`   (needs $LEMO_PYTHON)
#![allow(clippy::unwrap_used)]
// Scenario tests and benchmark drivers read top to bottom; their length is not split up.
#![allow(clippy::too_many_lines)]

#[path = "common/bench_recording.rs"]
mod bench_recording;
#[path = "../tests/common/reference.rs"]
mod reference;

use std::time::Instant;

use lemo_fit::objective::{Targets, energy};
use lemo_fit::optim::Adam;
use lemo_fit::temporal::TemporalStage;
use lemo_fit::{Preset, Problem};
use tch::Device;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // `cargo xtask bench fit -- 10 3` passes the `--` on
    let args: Vec<usize> = std::env::args()
        .skip(1)
        .filter(|a| a != "--")
        .map(|a| a.parse())
        .collect::<Result<_, _>>()?;
    let iters = args.first().copied().unwrap_or(10);
    let reps = args.get(1).copied().unwrap_or(3);
    tch::set_num_threads(2);
    let repo = bench_recording::repo();
    let lemo = repo.join("fixtures/lemo");
    let dir = tempfile::tempdir()?;
    let synth = bench_recording::synthesize_recording(dir.path(), 100)?;
    let assets = bench_recording::assets(bench_recording::Infill::Without);
    let problem = Problem::load(&synth.layout.recording_dir(), &assets, Device::Cpu)?;
    let cfg = Preset::Lemo.config()?;
    let s = &cfg.stage2;
    let stage = TemporalStage {
        name: "stage2".into(),
        window: s.window.clone(),
        optimizer: s.optimizer.clone(),
        weights: s.weights.clone(),
        friction: s.friction.clone(),
        keypoints: s.keypoints.clone(),
        infill: None,
        depth_anchor: None,
    };
    let weights = stage.objective_weights(&problem);
    let init = lemo_fit::stage1::initial_params(&problem)?;
    let case = dir.path().join("case.npz");
    reference::write_case(
        &problem,
        &init,
        &[("stage2", &weights, None)],
        reference::Extras::default(),
        &lemo.join("smooth_prior"),
        &assets.smooth_stats,
        &case,
    )?;
    let script = repo.join("crates/lemo-fit/tests/reference/objective_ref.py");

    let rust_once = || -> Result<f64, Box<dyn std::error::Error>> {
        let (p, named) = init.with_leaves(|n| n != "betas");
        let mut adam = Adam::new(0.005);
        let mut t0 = Instant::now();
        for it in 0..iters + 2 {
            if it == 2 {
                t0 = Instant::now();
            }
            Adam::zero_grad(&named);
            let e = energy(&problem, &p, &problem.keypoints, &weights, Targets::NONE)?;
            e.total.backward();
            for t in named.values() {
                let g = t.grad();
                if g.defined() {
                    let _ = tch::no_grad(|| g.narrow(0, 0, 15).zero_());
                }
            }
            adam.update(&named);
        }
        Ok(t0.elapsed().as_secs_f64() / iters as f64)
    };
    let torch_once = || -> Result<f64, Box<dyn std::error::Error>> {
        let out = dir.path().join("bench.npz");
        let n = iters.to_string();
        lemo_testkit::run_script(
            &script,
            &[
                case.as_os_str(),
                out.as_os_str(),
                "--bench".as_ref(),
                n.as_ref(),
            ],
        )?;
        Ok(lemo_io::Npz::open(&out)?.scalar("seconds_per_iteration")?)
    };
    let (mut rs, mut ts) = (Vec::new(), Vec::new());
    for r in 0..reps {
        // alternate which side runs first
        if r % 2 == 0 {
            rs.push(rust_once()?);
            ts.push(torch_once()?);
        } else {
            ts.push(torch_once()?);
            rs.push(rust_once()?);
        }
    }
    let best = |v: &[f64]| v.iter().copied().fold(f64::INFINITY, f64::min);
    let fmt = |v: &[f64]| {
        v.iter()
            .map(|x| format!("{:.3}", x))
            .collect::<Vec<_>>()
            .join(", ")
    };
    println!(
        "Stage 2 Adam iteration, 100-frame window, {} vertices, {iters} timed iterations",
        problem.body.model.num_vertices()
    );
    println!("rust    s/iteration: {}", fmt(&rs));
    println!("pytorch s/iteration: {}", fmt(&ts));
    println!("speed-up (best/best): {:.2}x", best(&ts) / best(&rs));
    Ok(())
}
