//! PSKL benchmark driver (used by bench/bench_pskl.py): reads two datasets, times PSKL, prints JSON.
//!
//! `bench_pskl A.npy B.npy [--fps 30] [--repeats 5] [--threads 0]`; arrays `[N, T, M, 3]` (f32 or f64).
//! Reports the fastest and the median of the repeats for the whole computation (accelerations, FFTs,
//! averaging, normalisation, both KL directions), excluding file reading.

use std::time::Instant;

use lemo_metrics::{PsklConfig, Sequences, pskl};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut files = Vec::new();
    let (mut fps, mut repeats, mut threads) = (30.0, 5usize, 0usize);
    let mut i = 0;
    while i < args.len() {
        match args[i].as_str() {
            "--fps" => {
                fps = args.get(i + 1).ok_or("--fps needs a value")?.parse()?;
                i += 1;
            }
            "--repeats" => {
                repeats = args.get(i + 1).ok_or("--repeats needs a value")?.parse()?;
                i += 1;
            }
            "--threads" => {
                threads = args.get(i + 1).ok_or("--threads needs a value")?.parse()?;
                i += 1;
            }
            f => files.push(f.to_string()),
        }
        i += 1;
    }
    if files.len() != 2 || repeats == 0 {
        return Err("usage: bench_pskl A.npy B.npy [--fps 30] [--repeats 5] [--threads 0]".into());
    }
    let t_load = Instant::now();
    let load = |p: &str| -> Result<(Vec<usize>, Vec<f64>), Box<dyn std::error::Error>> {
        let a = lemo_io::read_npy(p)?;
        let v = a.to_f64().ok_or_else(|| format!("{p}: not numeric"))?;
        Ok((a.shape, v))
    };
    let (sa, a) = load(&files[0])?;
    let (sb, b) = load(&files[1])?;
    let load_s = t_load.elapsed().as_secs_f64();
    let a = Sequences::new(&files[0], &a, &sa)?;
    let b = Sequences::new(&files[1], &b, &sb)?;
    let cfg = PsklConfig {
        fps,
        threads,
        ..Default::default()
    };
    let mut times = Vec::new();
    let mut result = None;
    for _ in 0..repeats {
        let t0 = Instant::now();
        let r = pskl(&a, &b, &cfg)?;
        times.push(t0.elapsed().as_secs_f64());
        result = Some(r);
    }
    let r = result.ok_or("no repeat ran")?;
    times.sort_by(f64::total_cmp);
    let threads_used = if threads == 0 {
        std::thread::available_parallelism()
            .map(|t| t.get())
            .unwrap_or(1)
    } else {
        threads
    };
    println!(
        "{}",
        serde_json::json!({
            "pskl_ab": r.pskl_ab, "pskl_ba": r.pskl_ba,
            "min_s": times[0], "median_s": times[times.len() / 2], "repeats": repeats,
            "threads": threads_used, "load_s": load_s,
            "shape_a": sa, "shape_b": sb,
        })
    );
    Ok(())
}
