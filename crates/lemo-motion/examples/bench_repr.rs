//! Benchmark: building both LEMO representations (`global_markers` and `local_markers_4chan`
//! with smoothed facing, each normalised and padded) for all LEMO clips of the shipped motion
//! fixtures, Rust vs the numpy reference (tests/reference/repr_ref.py), same machine, same run.
//!
//! ```text
//! LEMO_PYTHON=… LIBTORCH=… cargo run --release -p lemo-motion --example bench_repr
//! ```
//! The body is evaluated once (lemo-body, f64) outside the timed part; both sides time only the
//! representations over 20 passes: the best wall time of a pass, and the mean thread CPU time of
//! a pass (Linux `/proc/thread-self/schedstat` here, `time.thread_time()` in Python), which is
//! robust on a shared, loaded machine.
// The benchmark is one linear script (set up, time Rust, time numpy, report); kept whole.
#![allow(clippy::too_many_lines)]

#[path = "../tests/common_body/mod.rs"]
mod common_body;

use std::path::Path;
use std::time::Instant;

use lemo_io::{Array, NpzWriter};
use lemo_motion::amass::read_amass;
use lemo_motion::clips::lemo_clips;
use lemo_motion::repr::{
    Facing, GlobalMarkerStats, LocalMarkerStats, Points, global_markers, local_markers_4chan,
};

fn main() -> anyhow::Result<()> {
    // one torch thread: idle OpenMP workers would otherwise spin on the CPUs the timed part uses
    tch::set_num_threads(1);
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let stats = root.join("fixtures/lemo/preprocess_stats");
    let model = common_body::load_model(&root.join("fixtures/anny/anny_smplx55_tpose.npz"));
    let set = lemo_body::MarkerSet::load(
        root.join("fixtures/anny/SSM2_withhand.json"),
        model.num_vertices(),
    )?;
    let gpath = stats.join("preprocess_stats_smooth_withHand_global_markers.npz");
    let lpath = stats.join("preprocess_stats_infill_local_markers_4chan.npz");
    let gs = GlobalMarkerStats::load(&gpath)?;
    let ls = LocalMarkerStats::load(&lpath)?;
    let mut bodies = Vec::new();
    let mut names: Vec<_> = std::fs::read_dir(root.join("fixtures/motion"))?
        .map(|e| e.map(|e| e.path()))
        .collect::<Result<_, _>>()?;
    names.sort();
    for p in &names {
        for c in lemo_clips(&read_amass(p)?)? {
            bodies.push(common_body::clip_body(&model, &set, &c));
        }
    }
    let m67: Vec<Points> = bodies
        .iter()
        .map(|b| {
            Points::new(
                b.markers.frames,
                67,
                (0..b.markers.frames)
                    .flat_map(|t| b.markers.data[t * 243..t * 243 + 201].to_vec())
                    .collect(),
                "m67",
            )
        })
        .collect::<Result<_, _>>()?;
    let reps: u32 = std::env::var("BENCH_REPS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(20);
    let mut best = f64::INFINITY;
    let mut checksum = 0.0;
    let cpu0 = thread_cpu_s()?;
    for _ in 0..reps {
        let t0 = Instant::now();
        for (b, m) in bodies.iter().zip(&m67) {
            let g = global_markers(&b.markers, b.hips0[0], b.hips0[1], &gs)?;
            let l =
                local_markers_4chan(&b.pelvis, m, b.hips0[0], b.hips0[1], Facing::LEMO_TRAINING)?;
            let pad = l.padded(&ls)?;
            checksum += g.padded.data[0] + pad.data[0];
        }
        best = best.min(t0.elapsed().as_secs_f64());
    }
    let cpu = (thread_cpu_s()? - cpu0) / f64::from(reps);
    // the same work on 2 threads (clips split in halves), as a dataset builder would run it
    let mut best2 = f64::INFINITY;
    for _ in 0..reps {
        let t0 = Instant::now();
        let half = bodies.len().div_ceil(2);
        let sums: Vec<f64> = std::thread::scope(|sc| {
            let hs: Vec<_> = bodies
                .chunks(half)
                .zip(m67.chunks(half))
                .map(|(bs, ms)| {
                    let (gs, ls) = (&gs, &ls);
                    sc.spawn(move || {
                        let mut acc = 0.0;
                        for (b, m) in bs.iter().zip(ms) {
                            let g = global_markers(&b.markers, b.hips0[0], b.hips0[1], gs)
                                .expect("global");
                            let l = local_markers_4chan(
                                &b.pelvis,
                                m,
                                b.hips0[0],
                                b.hips0[1],
                                Facing::LEMO_TRAINING,
                            )
                            .expect("local");
                            acc += g.padded.data[0] + l.padded(ls).expect("pad").data[0];
                        }
                        acc
                    })
                })
                .collect();
            hs.into_iter()
                .map(|h| h.join().unwrap_or(f64::NAN))
                .collect()
        });
        checksum += sums.iter().sum::<f64>();
        best2 = best2.min(t0.elapsed().as_secs_f64());
    }
    if std::env::var_os("BENCH_RUST_ONLY").is_some() {
        println!(
            "rust only: wall best {:.3} ms, thread CPU {:.3} ms per pass",
            best * 1e3,
            cpu * 1e3
        );
        return Ok(());
    }
    let dir = tempfile::tempdir()?;
    let inp = dir.path().join("in.npz");
    let mut w = NpzWriter::new();
    w.add("count", Array::i64(&[], vec![bodies.len() as i64]));
    for (i, b) in bodies.iter().enumerate() {
        w.add(
            &format!("markers81_{i}"),
            Array::f64(&[b.markers.frames, 81, 3], b.markers.data.clone()),
        );
        w.add(
            &format!("pelvis_{i}"),
            Array::f64(
                &[b.pelvis.len(), 3],
                b.pelvis.iter().flat_map(|p| p.to_array()).collect(),
            ),
        );
        w.add(
            &format!("hips0_{i}"),
            Array::f64(&[2, 3], b.hips0.iter().flat_map(|p| p.to_array()).collect()),
        );
    }
    w.write(&inp)?;
    let py = lemo_testkit::python().map_err(|e| anyhow::anyhow!(e))?;
    let script = root.join("crates/lemo-motion/tests/reference/repr_ref.py");
    let out = std::process::Command::new(py)
        .arg(&script)
        .args([
            inp.as_os_str(),
            dir.path().join("out.npz").as_os_str(),
            gpath.as_os_str(),
            lpath.as_os_str(),
        ])
        .args(["--bench", &reps.to_string()])
        .output()?;
    anyhow::ensure!(
        out.status.success(),
        "reference failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    let field = |key: &str| -> anyhow::Result<f64> {
        text.split_whitespace()
            .skip_while(|w| *w != key)
            .nth(1)
            .and_then(|s| s.parse().ok())
            .ok_or_else(|| anyhow::anyhow!("unexpected reference output {text}"))
    };
    let (py_wall, py_cpu) = (
        field("python_seconds_per_pass")?,
        field("python_cpu_seconds_per_pass")?,
    );
    println!(
        "clips: {} (120 frames at 30 fps), {reps} passes (checksum {checksum:.3})",
        bodies.len()
    );
    println!("               rust        python      ratio");
    println!(
        "wall (best)    {:8.3} ms {:8.3} ms {:6.1}x",
        best * 1e3,
        py_wall * 1e3,
        py_wall / best
    );
    println!(
        "thread CPU     {:8.3} ms {:8.3} ms {:6.1}x",
        cpu * 1e3,
        py_cpu * 1e3,
        py_cpu / cpu
    );
    println!(
        "wall, 2 thr.   {:8.3} ms {:8.3} ms {:6.1}x",
        best2 * 1e3,
        py_wall * 1e3,
        py_wall / best2
    );
    Ok(())
}

/// CPU time of this thread in seconds (Linux schedstat: first field, nanoseconds on the CPU).
fn thread_cpu_s() -> anyhow::Result<f64> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat")?;
    let ns: f64 = s
        .split_whitespace()
        .next()
        .and_then(|x| x.parse().ok())
        .ok_or_else(|| anyhow::anyhow!("bad schedstat {s}"))?;
    Ok(ns * 1e-9)
}
