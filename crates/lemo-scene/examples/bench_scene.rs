//! Scene benchmark driver (used by bench/bench_scene.py): prints one JSON object.
//!
//! `bench_scene [--dim 256] [--frames 100] [--vertices 13718] [--repeats 10] [--threads 2]
//! [--torch-threads 1] [--dump DIR]`
//!
//! 1. Exact SDF grid (`dim`³) of a ≈10k-triangle mesh (the synthetic room plus a UV sphere), with
//!    `threads` worker threads; one run (it is the long part).
//! 2. Penetration + friction (both terms) forward and backward on `frames` × `vertices` random
//!    world vertices (307 friction vertices), float32, `threads` intra-op threads: the median and
//!    the fastest of `repeats` runs after two warm-up runs.
//!    `--dump DIR` writes the loss inputs (`grid.npy`, `box.npy`, `verts.npy`, `ids.npy`) for the
//!    PyTorch reference timing.
#![allow(clippy::unwrap_used)]
// A benchmark driver: one linear script of timed steps.
#![allow(clippy::too_many_lines)]

use std::time::Instant;

use lemo_io::{Array, write_npy};
use lemo_scene::losses::{FrictionConfig, PenetrationConfig, friction, penetration};
use lemo_scene::mesh_sdf::{MeshSdfOptions, mesh_sdf, padded_bounds};
use lemo_scene::scenes::{Layout, SyntheticScene, uv_sphere};
use tch::{Device, Kind, Tensor};

/// CPU time of the whole process (all threads), ms, from /proc/self/stat (10 ms ticks); 0 elsewhere.
fn process_cpu_ms() -> f64 {
    let s = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let rest = s.rsplit(')').next().unwrap_or("");
    // after ")": state (not numeric, dropped), ppid, …, utime (index 10), stime (index 11)
    let f: Vec<f64> = rest
        .split_whitespace()
        .filter_map(|x| x.parse().ok())
        .collect();
    (f.get(10).copied().unwrap_or(0.0) + f.get(11).copied().unwrap_or(0.0)) * 10.0
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (mut dim, mut frames, mut nverts, mut repeats, mut threads) =
        (256usize, 100i64, 13718i64, 10usize, 2usize);
    let mut torch_threads = 1usize;
    let mut dump: Option<std::path::PathBuf> = None;
    let mut i = 0;
    while i < args.len() {
        let val = args
            .get(i + 1)
            .ok_or_else(|| format!("{} needs a value", args[i]))?;
        match args[i].as_str() {
            "--dim" => dim = val.parse()?,
            "--frames" => frames = val.parse()?,
            "--vertices" => nverts = val.parse()?,
            "--repeats" => repeats = val.parse()?,
            "--threads" => threads = val.parse()?,
            "--torch-threads" => torch_threads = val.parse()?,
            "--dump" => dump = Some(val.into()),
            other => return Err(format!("unknown argument {other}").into()),
        }
        i += 2;
    }
    if frames < 2 || nverts < 307 || repeats == 0 || threads == 0 || dim < 2 {
        return Err(
            "need --frames >= 2, --vertices >= 307, --repeats >= 1, --threads >= 1, --dim >= 2"
                .into(),
        );
    }

    // 1. SDF of a ~10k-triangle mesh.
    let scene = SyntheticScene::build("room", &Layout::default())?;
    let mut mesh = scene.mesh();
    mesh.append(&uv_sphere([0.0, 0.0, 1.0], 0.4, 68, 72));
    let (min, max) = padded_bounds(&mesh, 0.3);
    let t0 = Instant::now();
    let grid = mesh_sdf(&mesh, min, max, [dim; 3], MeshSdfOptions { threads })?;
    let sdf_seconds = t0.elapsed().as_secs_f64();

    // 2. Loss forward + backward.
    // libtorch's OpenMP workers spin between parallel regions and compete with the sampler's
    // threads for the cores; its elementwise work here is small, so it runs on `torch_threads`.
    tch::set_num_threads(torch_threads as i32);
    tch::manual_seed(0);
    let mut sdf = grid.to_tensor(Device::Cpu, Kind::Float);
    sdf.threads = threads;
    // Body-like point sets: per frame, 13,718 points in a 0.5 × 0.35 × 1.7 m box (a standing
    // person's extent) walking through the room, its lower part inside the furniture at times.
    let offsets = Tensor::rand([1, nverts, 3], (Kind::Float, Device::Cpu))
        * Tensor::from_slice(&[0.5f32, 0.35, 1.7])
        - Tensor::from_slice(&[0.25f32, 0.175, 0.05]);
    let s = Tensor::linspace(0.0, 1.0, frames, (Kind::Float, Device::Cpu)).reshape([frames, 1, 1]);
    let start = Tensor::from_slice(&[-1.6f32, -1.8, 0.0]);
    let end = Tensor::from_slice(&[1.6f32, 2.2, 0.0]);
    let path = &start + (&end - &start) * s;
    let jitter = Tensor::randn([frames, nverts, 3], (Kind::Float, Device::Cpu)) * 0.002;
    let verts = (offsets + path + jitter).detach();
    let ids =
        Tensor::arange_start_step(0, 307 * 40, 40, (Kind::Int64, Device::Cpu)).remainder(nverts);
    let pen = PenetrationConfig::default();
    let fric = FrictionConfig::lemo_s2();
    if let Some(d) = &dump {
        std::fs::create_dir_all(d)?;
        write_npy(
            d.join("grid.npy"),
            &Array::f32(&grid.dims, grid.values.clone()),
        )?;
        write_npy(d.join("box.npy"), &Array::f64(&[2, 3], [min, max].concat()))?;
        let v: Vec<f32> = Vec::try_from(&verts.reshape([-1]))?;
        write_npy(
            d.join("verts.npy"),
            &Array::f32(&[frames as usize, nverts as usize, 3], v),
        )?;
        let iv: Vec<i64> = Vec::try_from(&ids)?;
        write_npy(d.join("ids.npy"), &Array::i64(&[iv.len()], iv))?;
    }
    if std::env::var_os("LEMO_BENCH_BREAKDOWN").is_some() {
        for _ in 0..3 {
            let t = Instant::now();
            let s = sdf.sample(&verts)?;
            let a = t.elapsed().as_secs_f64() * 1e3;
            let x = verts.copy().set_requires_grad(true);
            let t = Instant::now();
            let s2 = sdf.sample(&x)?;
            let b = t.elapsed().as_secs_f64() * 1e3;
            let t = Instant::now();
            let l = penetration(&sdf, &x, &pen)?;
            let c = t.elapsed().as_secs_f64() * 1e3;
            let t = Instant::now();
            l.backward();
            let d = t.elapsed().as_secs_f64() * 1e3;
            let t = Instant::now();
            let f = friction(&sdf, &x, &ids, &fric)?;
            (f.normal + f.tangent).backward();
            let e = t.elapsed().as_secs_f64() * 1e3;
            eprintln!(
                "sample no-grad {a:.1} ms, with grad {b:.1}, penetration fwd {c:.1}, bwd {d:.1}, friction fwd+bwd {e:.1}"
            );
            drop((s, s2));
        }
    }
    let mut times = Vec::with_capacity(repeats);
    let mut value = 0.0;
    let mut cpu0 = 0.0;
    for r in 0..repeats + 2 {
        if r == 2 {
            cpu0 = process_cpu_ms();
        }
        let x = verts.copy().set_requires_grad(true);
        let t = Instant::now();
        let f = friction(&sdf, &x, &ids, &fric)?;
        let loss = penetration(&sdf, &x, &pen)? + f.normal + f.tangent;
        loss.backward();
        let ms = t.elapsed().as_secs_f64() * 1e3;
        value = loss.double_value(&[]);
        if r >= 2 {
            times.push(ms);
        }
    }
    let cpu_ms_per_run = (process_cpu_ms() - cpu0) / repeats as f64;
    times.sort_by(f64::total_cmp);
    let penetrating = sdf
        .sample(&verts)?
        .lt(0.0)
        .to_kind(Kind::Float)
        .mean(Kind::Float)
        .double_value(&[]);
    println!(
        "{}",
        serde_json::json!({
            "sdf": { "dim": dim, "faces": mesh.faces.len(), "threads": threads, "seconds": sdf_seconds },
            "loss": { "frames": frames, "vertices": nverts, "friction_vertices": 307, "threads": threads, "torch_threads": torch_threads,
                      "median_ms": times[times.len() / 2], "min_ms": times[0], "repeats": repeats,
                      "cpu_ms_per_run_all_threads": cpu_ms_per_run,
                      "value": value, "penetrating_fraction": penetrating },
        })
    );
    Ok(())
}
