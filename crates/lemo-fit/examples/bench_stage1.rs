//! Benchmark: a PROX-D Stage-1 frame, the `lemo` preset's 7 phases with their weights (keypoints,
//! priors, penetration, scan-to-mesh and mesh-to-scan on a synthetic Kinect frame), against a
//! PyTorch formulation of the same terms (`tests/reference/objective_ref.py --bench`: the real
//! `smplx` model, brute-force nearest neighbours), same inputs, same machine, same run, 2 threads.
//!
//! Both sides take the same fixed number of Adam steps per phase (lr 0.005), so that the work is
//! equal whatever each optimizer would decide; the camera-visible vertices are those of the start
//! (Stage 1 recomputes them per optimizer call; the renderer has its own benchmark,
//! `cargo xtask bench render`). The PROX contact term is not in the reference and is off on both
//! sides (PROX-D has none).
//!
//! usage: bench_stage1 `[STEPS_PER_PHASE=10]` `[REPETITIONS=3]` `[RUST_THREADS=2]`   (needs
//! $LEMO_PYTHON; Stage 1 itself runs libtorch on 1 thread, docs/performance.md)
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
use lemo_fit::scan::{DepthAvailability, FrameScan, visibility};
use lemo_fit::{MotionParams, Preset, Problem};
use tch::{Device, Kind};

/// The frame benchmarked.
const FRAME: usize = 5;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<usize> = std::env::args()
        .skip(1)
        .filter(|a| a != "--")
        .map(|a| a.parse())
        .collect::<Result<_, _>>()?;
    let steps = args.first().copied().unwrap_or(10);
    let reps = args.get(1).copied().unwrap_or(3);
    let threads = args.get(2).copied().unwrap_or(2);
    tch::set_num_threads(2);
    let repo = bench_recording::repo();
    let lemo = repo.join("fixtures/lemo");
    let dir = tempfile::tempdir()?;
    let synth = bench_recording::synthesize_recording(dir.path(), FRAME + 2)?;
    let assets = bench_recording::assets(bench_recording::Infill::Without);
    let problem = Problem::load(&synth.layout.recording_dir(), &assets, Device::Cpu)?;
    let cfg = Preset::Lemo.config()?;
    let s1 = &cfg.stage1;
    let scan = problem
        .frame_scan(FRAME, s1.max_scan_points)?
        .ok_or("the synthetic frame has no depth points")?;
    // the start: the scan-initialised mean pose, as Stage 1's first phase sees it
    let init = lemo_fit::stage1::initial_params(&problem)?.narrow(FRAME, 1);
    let mean = scan.mean_m();
    let p0 = MotionParams {
        transl: tch::Tensor::from_slice(&[mean[0] as f32, mean[1] as f32, mean[2] as f32])
            .reshape([1, 3]),
        ..init.copy()
    };
    let posed = tch::no_grad(|| lemo_fit::objective::pose(&problem, &p0))?;
    let flat = Vec::<f64>::try_from(&posed.vertices.to_kind(Kind::Double).reshape([-1]))?;
    let verts: Vec<[f64; 3]> = flat.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
    let body = &problem.body;
    let vis = visibility(&verts, &body.faces, &body.head, &problem.intrinsics)?;
    let weights: Vec<(String, lemo_fit::objective::Weights)> = s1
        .schedule(DepthAvailability::Present)
        .iter()
        .enumerate()
        .map(|(k, ph)| {
            let mut w = lemo_fit::stage1::phase_weights(&problem, s1, ph);
            w.contact = None;
            (format!("phase{k}"), w)
        })
        .collect();
    let cases: Vec<(&str, &lemo_fit::objective::Weights, _)> =
        weights.iter().map(|(n, w)| (n.as_str(), w, None)).collect();
    let case = dir.path().join("case.npz");
    reference::write_case(
        &problem,
        &p0,
        &cases,
        reference::Extras {
            scan: Some((&scan, &vis)),
            init: None,
        },
        &lemo.join("smooth_prior"),
        &assets.smooth_stats,
        &case,
    )?;
    let script = repo.join("crates/lemo-fit/tests/reference/objective_ref.py");
    let kp = problem.keypoints.narrow(0, FRAME as i64, 1);

    let rust_once = |scan: &FrameScan| -> Result<f64, Box<dyn std::error::Error>> {
        tch::set_num_threads(threads as i32);
        let t0 = Instant::now();
        for (_, w) in &weights {
            let (p, named) = p0.with_leaves(|n| n != "betas");
            let mut adam = Adam::new(0.005);
            let targets = Targets {
                infill: None,
                scan: Some((scan, &vis)),
                stage1_depth: None,
            };
            for _ in 0..steps {
                Adam::zero_grad(&named);
                let e = energy(&problem, &p, &kp, w, targets)?;
                e.total.backward();
                adam.update(&named);
            }
        }
        let seconds = t0.elapsed().as_secs_f64();
        tch::set_num_threads(2);
        Ok(seconds)
    };
    let torch_once = || -> Result<f64, Box<dyn std::error::Error>> {
        let out = dir.path().join("bench.npz");
        let n = steps.to_string();
        lemo_testkit::run_script(
            &script,
            &[
                case.as_os_str(),
                out.as_os_str(),
                "--bench".as_ref(),
                n.as_ref(),
            ],
        )?;
        Ok(lemo_io::Npz::open(&out)?.scalar("seconds_all_cases")?)
    };
    let (mut rs, mut ts) = (Vec::new(), Vec::new());
    for r in 0..reps {
        if r % 2 == 0 {
            rs.push(rust_once(&scan)?);
            ts.push(torch_once()?);
        } else {
            ts.push(torch_once()?);
            rs.push(rust_once(&scan)?);
        }
    }
    let best = |v: &[f64]| v.iter().copied().fold(f64::INFINITY, f64::min);
    let fmt = |v: &[f64]| {
        v.iter()
            .map(|x| format!("{x:.3}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let (sample, _) = scan.scan_to_mesh_points();
    println!(
        "PROX-D Stage-1 frame: {} phases x {steps} Adam steps, {} vertices ({} visible), {} scan points ({} for scan-to-mesh)",
        weights.len(),
        body.model.num_vertices(),
        vis.visible.len(),
        scan.len(),
        sample.len()
    );
    println!("rust    s/frame ({threads} threads): {}", fmt(&rs));
    println!("pytorch s/frame: {}", fmt(&ts));
    println!("speed-up (best/best): {:.2}x", best(&ts) / best(&rs));
    Ok(())
}
