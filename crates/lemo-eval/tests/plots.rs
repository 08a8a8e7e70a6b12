#![allow(clippy::unwrap_used)]
//! The PNG plots are written whole, as valid PNGs of the requested size. Set LEMO_KEEP_PLOTS=DIR to
//! keep them for a look.
// Scenario tests and benchmark drivers read top to bottom; their length is not split up.
#![allow(clippy::too_many_lines)]

use std::path::PathBuf;

use lemo_eval::EvalError;
use lemo_eval::plot::{PlotSpec, Series, plot_grouped_bars, plot_lines, plot_power_spectra};
use lemo_eval::table::MetricsTable;
use lemo_metrics::*;

fn out_dir() -> (Option<tempfile::TempDir>, PathBuf) {
    match std::env::var("LEMO_KEEP_PLOTS") {
        Ok(d) => {
            std::fs::create_dir_all(&d).unwrap();
            (None, PathBuf::from(d))
        }
        Err(_) => {
            let t = tempfile::tempdir().unwrap();
            let p = t.path().to_path_buf();
            (Some(t), p)
        }
    }
}

fn png_size(path: &std::path::Path) -> (u32, u32) {
    let b = std::fs::read(path).unwrap();
    assert_eq!(
        &b[..8],
        b"\x89PNG\r\n\x1a\n",
        "{} is not a PNG",
        path.display()
    );
    let be = |o: usize| u32::from_be_bytes([b[o], b[o + 1], b[o + 2], b[o + 3]]);
    (be(16), be(20))
}

#[test]
fn plots_are_written() {
    let (_keep, dir) = out_dir();
    let (t, m) = (122, 4);
    let make = |noise: f64| -> Vec<f64> {
        let mut v = Vec::new();
        for n in 0..3 {
            for ti in 0..t {
                for j in 0..m {
                    for c in 0..3 {
                        let s = ti as f64 / 30.0;
                        let x = (2.0 * std::f64::consts::PI * (1.0 + j as f64 * 0.3) * s
                            + n as f64
                            + c as f64)
                            .sin()
                            * 0.1;
                        let jig =
                            ((ti * 7919 + j * 31 + c * 17 + n * 3) % 101) as f64 / 101.0 - 0.5;
                        v.push(x + noise * jig);
                    }
                }
            }
        }
        v
    };
    let (a, b) = (make(0.0), make(0.01));
    let sa = Sequences::new("AMASS", &a, &[3, t, m, 3]).unwrap();
    let sb = Sequences::new("fit", &b, &[3, t, m, 3]).unwrap();
    let cfg = PsklConfig::default();
    let pa = mean_power_spectrum(&sa, &cfg)
        .unwrap()
        .normalised(cfg.eps)
        .unwrap();
    let pb = mean_power_spectrum(&sb, &cfg)
        .unwrap()
        .normalised(cfg.eps)
        .unwrap();
    let spectra = dir.join("power_spectra.png");
    let out = plot_power_spectra(
        &spectra,
        "Acceleration power spectra",
        &[("AMASS", &pa), ("fit", &pb)],
    )
    .unwrap();
    assert_eq!(png_size(&spectra), (900, 560));

    let cats: Vec<String> = OPENPOSE_BODY25_NAMES
        .iter()
        .take(12)
        .map(|s| s.to_string())
        .collect();
    let bars = dir.join("per_joint.png");
    let groups = vec![
        (
            "Stage 1".to_string(),
            (0..12)
                .map(|i| 30.0 + (i as f64 * 1.7).sin() * 10.0)
                .collect(),
        ),
        (
            "Stage 3".to_string(),
            (0..12)
                .map(|i| 20.0 + (i as f64 * 1.3).cos() * 5.0)
                .collect(),
        ),
    ];
    plot_grouped_bars(
        &bars,
        &PlotSpec::new("Per-joint error", "joint", "error (mm)"),
        &cats,
        &groups,
    )
    .unwrap();
    assert_eq!(png_size(&bars).1, 560);

    let tr = Track::new("fit", &b[..t * m * 3], &[t, m, 3], 3).unwrap();
    let acc = mean_acceleration(&tr, 30.0).unwrap();
    let x: Vec<f64> = (0..acc.per_frame.len())
        .map(|i| (i + 1) as f64 / 30.0)
        .collect();
    let lines = dir.join("acceleration.png");
    plot_lines(
        &lines,
        &PlotSpec::new(
            "Mean marker acceleration",
            "time (s)",
            "acceleration (m/s²)",
        ),
        &[Series {
            name: "fit".into(),
            x,
            y: acc.per_frame.clone(),
        }],
    )
    .unwrap();
    assert_eq!(png_size(&lines), (900, 560));
    eprintln!(
        "plots in {} (text drawn: {})",
        dir.display(),
        !out.without_text
    );

    // Bad requests are errors naming the file.
    let e = plot_lines(&dir.join("x.svg"), &PlotSpec::new("t", "x", "y"), &[]).unwrap_err();
    assert!(e.to_string().contains("x.svg"), "{e}");
    let e = plot_lines(
        &dir.join("nope/x.png"),
        &PlotSpec::new("t", "x", "y"),
        &[Series {
            name: "s".into(),
            x: vec![0.0],
            y: vec![1.0],
        }],
    )
    .unwrap_err();
    assert!(e.to_string().contains("does not exist"), "{e}");
    let e = plot_lines(
        &dir.join("y.png"),
        &PlotSpec::new("t", "x", "y"),
        &[Series {
            name: "s".into(),
            x: vec![0.0, 1.0],
            y: vec![1.0],
        }],
    )
    .unwrap_err();
    assert!(e.to_string().contains("y.png"), "{e}");
}

#[test]
fn report_table_markdown() {
    let mut t = MetricsTable::new(&["PSKL-J (P,A)", "MPJPE (mm)"]);
    t.push("Stage 1", vec![Some(0.31234), None]).unwrap();
    t.push("Stage 2 | ours", vec![Some(0.2), Some(41.0)])
        .unwrap();
    assert_eq!(
        t.to_markdown(3),
        "| method | PSKL-J (P,A) | MPJPE (mm) |\n|---|---:|---:|\n| Stage 1 | 0.312 | – |\n| Stage 2 \\| ours | 0.200 | 41.000 |\n"
    );
    assert!(matches!(
        t.push("bad", vec![None]),
        Err(EvalError::Invalid { .. })
    ));
}
