//! Benchmarks of the priors (figures for docs/performance.md):
//! 1. smoothness-prior training throughput (clips/s), Rust `train()` vs the PyTorch reference
//!    (`py/bench_train.py`, same sizes, same threads), run alternately in the same process run;
//! 2. encoder forward + backward on a 100-frame window (`[1,1,245,115]`) in achieved GFLOP/s,
//!    next to a 2048² f32 matmul in libtorch.
//!
//! usage: cargo run --release -p lemo-prior --example bench_prior -- `[BATCH STEPS T THREADS REPEATS]`
//! (defaults 2 3 120 2 4; needs $LEMO_PYTHON for the PyTorch side)

use std::process::Command;
use std::time::Instant;

use lemo_prior::nets::SmoothPrior;
use lemo_prior::train::{Dataset, PriorKind, RunDir, Start, TrainConfig, TrainOptions, train};
use tch::nn::VarStore;
use tch::{Device, Kind, Tensor};

fn arg(i: usize, d: i64) -> i64 {
    std::env::args()
        .nth(i)
        .and_then(|s| s.parse().ok())
        .unwrap_or(d)
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

/// (training-step throughput, whole-run throughput) of the Rust side, clips/s: the steps alone,
/// as the PyTorch side is timed, and the `train` call with its final checkpoint write.
fn rust_train(batch: i64, steps: i64, t: i64) -> (f64, f64) {
    let data = Dataset {
        train: Tensor::randn([batch * (steps + 1), 1, 243, t], (Kind::Float, Device::Cpu)) * 0.05,
        // no test clips: the timed run does training steps only
        test: Tensor::zeros([0, 1, 243, t], (Kind::Float, Device::Cpu)),
    };
    let mut cfg = TrainConfig::lemo(PriorKind::Smooth);
    cfg.batch_size = batch as usize;
    cfg.max_steps = Some((steps + 1) as u64);
    cfg.checkpoint_every = 1_000_000;
    cfg.test_every = 1_000_000;
    let dir = tempfile::tempdir().expect("tempdir");
    let run = RunDir {
        dir: dir.path().to_path_buf(),
    };
    // the first step is the warm-up; time the rest through the per-run throughput of a second call
    let s1 = train(
        &{
            let mut c = cfg.clone();
            c.max_steps = Some(1);
            c
        },
        &data,
        None,
        &run,
        &TrainOptions::quiet(Device::Cpu, Start::Fresh),
    )
    .expect("warm-up");
    let _ = s1;
    let s = train(
        &cfg,
        &data,
        None,
        &run,
        &TrainOptions::quiet(Device::Cpu, Start::Resume),
    )
    .expect("train");
    (
        s.clips_per_s,
        (s.steps_this_run * batch as u64) as f64 / s.seconds,
    )
}

fn torch_train(batch: i64, steps: i64, t: i64, threads: i64) -> Option<f64> {
    let py = lemo_testkit::python().ok()?;
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/py/bench_train.py");
    let out = Command::new(py)
        .args([
            script,
            &batch.to_string(),
            &steps.to_string(),
            &t.to_string(),
            &threads.to_string(),
        ])
        .output()
        .ok()?;
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).ok()?;
    v["clips_per_s"].as_f64()
}

fn main() {
    let (batch, steps, t, threads, reps) =
        (arg(1, 2), arg(2, 3), arg(3, 120), arg(4, 2), arg(5, 4));
    tch::set_num_threads(threads as i32);
    let mut r = Vec::new();
    let mut whole = Vec::new();
    let mut p = Vec::new();
    // alternate which side runs first, so that a drift of the machine's load favours neither
    for i in 0..reps {
        if i % 2 == 0 {
            let (x, w) = rust_train(batch, steps, t);
            r.push(x);
            whole.push(w);
        }
        if let Some(x) = torch_train(batch, steps, t, threads) {
            p.push(x);
        }
        if i % 2 == 1 {
            let (x, w) = rust_train(batch, steps, t);
            r.push(x);
            whole.push(w);
        }
    }
    // best of the repetitions (the machine is shared: the fastest run is the least disturbed one)
    let best = |v: &[f64]| v.iter().copied().fold(f64::NAN, f64::max);
    let (rm, pm) = (best(&r), best(&p));
    println!(
        "training (smooth prior, batch {batch}, {steps} timed steps, T = {t}, {threads} threads, best of {reps}): rust {rm:.3} clips/s {r:?}; pytorch {pm:.3} clips/s {p:?}; ratio {:.3}; rust whole train() call with its checkpoint write {:.3} clips/s {whole:?}, ratio {:.3}",
        rm / pm,
        best(&whole),
        best(&whole) / pm
    );

    // encoder forward + backward on a 100-frame window: velocity image [1,1,245,115]
    let vs = VarStore::new(Device::Cpu);
    let prior = SmoothPrior::encoder_only(&vs.root(), 64).expect("enc");
    let x = Tensor::randn([1, 1, 245, 115], (Kind::Float, Device::Cpu));
    let pairs: i64 = [
        (1, 32),
        (32, 32),
        (32, 64),
        (64, 64),
        (64, 64),
        (64, 64),
        (64, 64),
        (64, 64),
        (64, 64),
        (64, 64),
    ]
    .iter()
    .map(|(a, b)| a * b)
    .sum();
    let fwd_flop = (2 * pairs * 9 * 245 * 115) as f64;
    let run = |with_weights: bool| {
        let mut times = Vec::new();
        for _ in 0..3 {
            let xi = x.copy().set_requires_grad(true);
            for v in vs.trainable_variables() {
                let _ = v.shallow_clone().set_requires_grad(with_weights);
            }
            let t0 = Instant::now();
            let z = prior.encode(&xi).expect("enc");
            let e = lemo_prior::energy::latent_time_diff_sq(&z);
            e.backward();
            times.push(t0.elapsed().as_secs_f64());
        }
        median(times)
    };
    let t_in = run(false); // fitting: gradient to the input only (frozen encoder)
    let t_all = run(true); // training: gradients to input and weights
    let gf_in = 2.0 * fwd_flop / t_in / 1e9;
    let gf_all = 3.0 * fwd_flop / t_all / 1e9;
    let a = Tensor::randn([2048, 2048], (Kind::Float, Device::Cpu));
    let b = Tensor::randn([2048, 2048], (Kind::Float, Device::Cpu));
    let _ = a.matmul(&b);
    let mut mt = Vec::new();
    for _ in 0..3 {
        let t0 = Instant::now();
        let c = a.matmul(&b);
        let _ = c.sum(Kind::Float).double_value(&[]);
        mt.push(t0.elapsed().as_secs_f64());
    }
    let gf_mm = 2.0 * 2048f64.powi(3) / median(mt) / 1e9;
    println!(
        "encoder [1,1,245,115] forward {:.1} GFLOP: fwd+bwd(input) {:.3} s = {gf_in:.1} GFLOP/s; fwd+bwd(input+weights) {:.3} s = {gf_all:.1} GFLOP/s; matmul 2048^2 f32 {gf_mm:.1} GFLOP/s ({threads} threads)",
        fwd_flop / 1e9,
        t_in,
        t_all
    );
}
