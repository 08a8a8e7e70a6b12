//! The person point cloud of one Kinect frame (`lemo_scene::prox::scan`): a 512×424 depth image
//! of a wall 2 m away (every pixel valid), Kinect-like IR and colour distortion, a 300×300 pixel
//! person rectangle on the 1920×1080 mask; plus reading the two PNGs. Prints the median and the
//! fastest of 20 runs, single-threaded (on a shared machine the fastest is the least disturbed).
//!
//! `cargo xtask bench scan` (or `cargo run --release -p lemo-scene --example bench_scan`)

use std::time::Instant;

use lemo_scene::prox::images::{DepthImage, PersonMask};
use lemo_scene::prox::kinect::{
    Distortion, KinectCalibration, RigidRodrigues, Sensor, SensorCalibration,
};
use lemo_scene::prox::scan::{PersonScanner, person_scan};

const RUNS: usize = 20;

/// (median ms, fastest ms, the last result).
type Timing = (f64, f64, usize);

fn median_ms(mut f: impl FnMut() -> lemo_scene::Result<usize>) -> lemo_scene::Result<Timing> {
    let mut times = Vec::with_capacity(RUNS);
    let mut n = 0;
    for _ in 0..RUNS {
        let t0 = Instant::now();
        n = std::hint::black_box(f()?);
        times.push(t0.elapsed().as_secs_f64() * 1e3);
    }
    times.sort_by(f64::total_cmp);
    Ok((times[RUNS / 2], times[0], n))
}

fn main() -> lemo_scene::Result<()> {
    let k = Distortion {
        k1: 0.0905,
        k2: -0.268,
        p1: 0.0012,
        p2: -0.0009,
        k3: 0.095,
    };
    let cal = KinectCalibration {
        ir: SensorCalibration::new(
            Sensor::Ir,
            (512, 424),
            [365.4, 365.2, 257.1, 205.3],
            k,
            RigidRodrigues {
                rvec: [0.0; 3],
                t_m: [0.0; 3],
            },
        ),
        color: SensorCalibration::new(
            Sensor::Color,
            (1920, 1080),
            [1060.53, 1060.38, 951.30, 536.77],
            Distortion {
                k1: 0.02,
                k2: -0.03,
                ..Distortion::ZERO
            },
            RigidRodrigues {
                rvec: [0.003, -0.004, 0.002],
                t_m: [-0.052, 0.001, 0.0005],
            },
        ),
    };
    let depth = DepthImage::from_depth_m(512, 424, &vec![2.0f32; 512 * 424])?;
    let person: Vec<bool> = (0..1920 * 1080)
        .map(|i| (800..1100).contains(&(i % 1920)) && (400..700).contains(&(i / 1920)))
        .collect();
    let mask = PersonMask::from_person_pixels(1920, 1080, &person)?;
    let scanner = PersonScanner::new(&cal);
    let (scan_ms, scan_min, points) = median_ms(|| Ok(scanner.scan(&depth, &mask)?.len()))?;
    println!(
        "PersonScanner::scan: median {scan_ms:.2} ms, fastest {scan_min:.2} ms per 512x424 frame ({points} points kept)"
    );
    let (setup_ms, setup_min, _) = median_ms(|| Ok(person_scan(&depth, &mask, &cal)?.len()))?;
    println!(
        "person_scan (rays computed each call): median {setup_ms:.2} ms, fastest {setup_min:.2} ms"
    );

    let dir = std::env::temp_dir().join(format!("lemo-bench-scan-{}", std::process::id()));
    let (dp, mp) = (dir.join("depth.png"), dir.join("mask.png"));
    depth.write(&dp)?;
    mask.write(&mp)?;
    let (depth_ms, _, _) = median_ms(|| Ok(DepthImage::read(&dp, 512, 424)?.eighth_mm.len()))?;
    let (mask_ms, _, _) = median_ms(|| Ok(PersonMask::read(&mp, 1920, 1080)?.values.len()))?;
    println!(
        "read Depth PNG: median {depth_ms:.2} ms; read BodyIndexColor PNG: median {mask_ms:.2} ms"
    );
    std::fs::remove_dir_all(&dir).ok();
    Ok(())
}
