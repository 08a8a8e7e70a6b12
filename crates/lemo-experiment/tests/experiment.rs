//! A 2-recording × 4-method suite (three fits and a regression denoiser) end to end: the tables are the rows' means, the rows are the
//! metrics of the written motions, a second run reuses every cell, and a recording that fails is
//! reported as failed while the others still count.
#![allow(clippy::unwrap_used)]
// a scenario test reads top to bottom
#![allow(clippy::too_many_lines)]

mod common;

use std::collections::BTreeMap;
use std::path::Path;

use common::{TWO_RECORDINGS, repo, suite_text, write};
use lemo_experiment::Method;
use lemo_experiment::results::{Status, read_jsonl};
use lemo_experiment::run::{RunOptions, run};
use lemo_fit::Preset;
use lemo_fit::config::{OptimizerConfig, WindowConfig};
use serde_json::Value;

/// A small configuration: the demo preset with few steps.
fn small_config(dir: &Path) -> std::path::PathBuf {
    let mut cfg = Preset::Demo.config().unwrap();
    cfg.stage1.optimizer = OptimizerConfig::Lbfgs {
        lr: 1.0,
        max_iter: 10,
        steps: 4,
        tolerance_grad: 1e-5,
        tolerance_change: 1e-9,
        history_size: 100,
    };
    let win = WindowConfig {
        frames: 24,
        stride: 20,
        frozen: 4,
    };
    cfg.stage2.window = win.clone();
    cfg.stage3.window = win;
    for o in [&mut cfg.stage2.optimizer, &mut cfg.stage3.optimizer] {
        *o = OptimizerConfig::Adam {
            lr: 0.005,
            iterations: 6,
            lr_steps: vec![],
            cosine: None,
            lr_scale: Default::default(),
            beta2: lemo_fit::config::ADAM_BETA2,
        };
    }
    cfg.stage3.infill.finetune_steps = 2;
    let path = dir.join("small.toml");
    std::fs::write(&path, cfg.to_toml()).unwrap();
    path
}

/// The value a table column reads off a JSONL row, by the schema's field names.
fn field(row: &Value, header: &str) -> Option<f64> {
    let path: &[&str] = match header {
        "2DJE (px)" => &["metrics", "joint_error_2d", "mean_px"],
        "PSKL-M (F,R)" => &["reference_pskl", "markers", "pskl_ab"],
        "PSKL-M (R,F)" => &["reference_pskl", "markers", "pskl_ba"],
        "PSKL-J (F,R)" => &["reference_pskl", "joints", "pskl_ab"],
        "PSKL-J (R,F)" => &["reference_pskl", "joints", "pskl_ba"],
        "NonColl" => &["metrics", "non_collision", "score"],
        "MPJPE (mm)" => &["metrics", "joints", "mpjpe_mm"],
        "MPJPE occl. (mm)" => &["metrics", "joints", "mpjpe_occluded_frames_mm"],
        "accel err (m/s²)" => &["metrics", "joints", "accel_error_mps2"],
        "skating" => &["metrics", "skating", "pred", "ratio"],
        "ground pen." => &["metrics", "ground_penetration", "pred", "frequency"],
        "contact P" => &["metrics", "contact", "precision"],
        "contact R" => &["metrics", "contact", "recall"],
        "PSKL-J (F,GT)" => &["metrics", "joints", "pskl_pred_gt"],
        "s / recording" => &["seconds"],
        other => panic!("a column the test does not know: {other}"),
    };
    if header == "ground pen."
        && row["metrics"]["ground_penetration"]["points"].as_str() != Some("vertices")
    {
        return None; // the column counts vertices only
    }
    path.iter()
        .try_fold(row, |v, k| v.get(k))
        .and_then(Value::as_f64)
}

/// The "All methods" table of tables.md: method → header → printed cell.
fn main_table(md: &str) -> BTreeMap<String, BTreeMap<String, String>> {
    let section = md
        .split("## All methods")
        .nth(1)
        .unwrap()
        .split("\n## ")
        .next()
        .unwrap();
    // the first table of the section (the ground truth's follows it)
    let lines: Vec<&str> = section
        .lines()
        .skip_while(|l| !l.starts_with('|'))
        .take_while(|l| l.starts_with('|'))
        .collect();
    let cells = |l: &str| -> Vec<String> {
        l.trim_matches('|')
            .split('|')
            .map(|c| c.trim().replace("**", ""))
            .collect()
    };
    let headers = cells(lines[0]);
    let mut out = BTreeMap::new();
    for l in &lines[2..] {
        let c = cells(l);
        let row: BTreeMap<String, String> = headers
            .iter()
            .skip(1)
            .cloned()
            .zip(c.iter().skip(1).cloned())
            .collect();
        out.insert(c[0].clone(), row);
    }
    out
}

/// Body joints `[T, 22, 3]` of a motion file posed on Anny, straight from lemo-motion.
fn joints(path: &Path) -> Vec<f64> {
    let model = lemo_body::BodyModel::load(
        repo().join("fixtures/anny/anny_smplx55_tpose.npz"),
        &lemo_eval::reference::scoring_load_options(),
    )
    .unwrap();
    let m = lemo_motion::amass::read_amass(path).unwrap();
    let out = lemo_motion::posed::forward_motion(&model, &m).unwrap();
    lemo_motion::posed::tensor_f64(&out.joints.narrow(1, 0, 22)).unwrap()
}

/// Body joints `[T, 22, 3]` of a joints-only file (a denoiser's `denoised.npz`).
fn denoised_joints(path: &Path) -> Vec<f64> {
    let npz = lemo_io::Npz::open(path).unwrap();
    let (s, j) = npz
        .f64(
            "joints",
            &[lemo_io::Dim::Any, lemo_io::Dim::Any, lemo_io::Dim::Is(3)],
        )
        .unwrap();
    j.chunks_exact(s[1] * 3)
        .flat_map(|f| f[..22 * 3].iter().copied())
        .collect()
}

#[test]
fn a_small_suite_runs_end_to_end() {
    let dir = tempfile::tempdir().unwrap();
    let config = small_config(dir.path());
    let text = suite_text(
        "",
        &format!("config = \"{}\"", config.display()),
        "\"stage1\", \"l2-smooth\", \"S3-S2\", \"holden\"",
        TWO_RECORDINGS,
    );
    let suite_path = write(dir.path(), "suite.toml", &text);
    let mut suite = lemo_experiment::Suite::load(&suite_path).unwrap();
    let out = dir.path().join("out");
    let opts = RunOptions {
        out: out.clone(),
        methods: suite.methods.clone(),
        shard: None,
        device: tch::Device::Cpu,
    };
    let rows = run(&suite, &opts).unwrap();
    assert_eq!(rows.len(), 8, "2 recordings × 4 methods");
    assert!(rows.iter().all(|r| r.status == Status::Ok), "{rows:?}");
    let outputs = lemo_experiment::write_outputs(&out, &suite).unwrap();
    assert!(outputs.plots.len() >= 4, "{:?}", outputs.plots);

    // every cell of the main table is the mean of its column over the method's rows
    let jsonl: Vec<Value> = std::fs::read_to_string(&outputs.results)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(jsonl.len(), 8);
    let md = std::fs::read_to_string(&outputs.tables).unwrap();
    let table = main_table(&md);
    assert_eq!(table.len(), 4, "{md}");
    for (method, cells) in &table {
        let mine: Vec<&Value> = jsonl.iter().filter(|r| r["method"] == *method).collect();
        assert_eq!(mine.len(), 2, "{method}");
        for (header, cell) in cells {
            let v: Vec<f64> = mine.iter().filter_map(|r| field(r, header)).collect();
            let want = if v.is_empty() {
                "–".to_string()
            } else {
                format!("{:.3}", v.iter().sum::<f64>() / v.len() as f64)
            };
            assert_eq!(cell, &want, "{method} / {header}");
        }
    }
    assert!(
        md.contains("## Table S1") && md.contains("| S3-S2 |"),
        "{md}"
    );
    let s2 = md.split("## Table S2").nth(1).unwrap();
    assert!(s2.contains("| holden |"), "{md}");

    // the rows are the metrics of the written motions: MPJPE and PSKL-J recomputed from the
    // fitted motion files with lemo-motion and lemo-metrics alone
    let reference = joints(&repo().join("fixtures/motion/cmu_131_01_walk.npz"));
    let clips = |j: &[f64], l: usize| -> Vec<f64> {
        let per = l * 22 * 3;
        j.chunks_exact(per).flatten().copied().collect()
    };
    let ref_clips = clips(&reference, 20);
    for r in read_jsonl(&outputs.results).unwrap() {
        let cell = out.join("fits").join(&r.recording).join(r.method.name());
        let fit = match r.method.denoiser() {
            Some(_) => denoised_joints(&cell.join("denoised.npz")),
            None => joints(&cell.join("fit.npz")),
        };
        let gt_dir = out.join("data").join(&r.recording).join("ground_truth");
        let gt_file = std::fs::read_dir(&gt_dir)
            .unwrap()
            .flatten()
            .map(|e| e.path().join("motion.npz"))
            .find(|p| p.exists())
            .unwrap_or_else(|| panic!("no ground truth motion under {}", gt_dir.display()));
        let gt = joints(&gt_file);
        let t = fit.len() / 66;
        let p = lemo_metrics::Track::new("fit", &fit, &[t, 22, 3], 3).unwrap();
        let g = lemo_metrics::Track::new("gt", &gt, &[t, 22, 3], 3).unwrap();
        let mpjpe = lemo_metrics::mpjpe(&p, &g).unwrap().mean_m * 1e3;
        let m = r.metrics.as_ref().unwrap();
        // contact P/R exist for the cells with a Stage 3 (the counter hides recording a's feet,
        // so its window predicts contacts), and for no other
        assert_eq!(
            m.contact.is_some(),
            r.method == Method::S3S2 && r.recording == "a",
            "{}/{}: contact {:?}",
            r.recording,
            r.method,
            m.contact
        );
        assert!(
            (m.joints.mpjpe_mm - mpjpe).abs() < 1e-6,
            "{}: {} vs {mpjpe}",
            r.recording,
            m.joints.mpjpe_mm
        );
        let fc = clips(&fit, 20);
        let sa =
            lemo_metrics::Sequences::new("fit", &fc, &[fc.len() / (20 * 66), 20, 22, 3]).unwrap();
        let sb = lemo_metrics::Sequences::new(
            "ref",
            &ref_clips,
            &[ref_clips.len() / (20 * 66), 20, 22, 3],
        )
        .unwrap();
        let want = lemo_metrics::pskl(&sa, &sb, &lemo_metrics::PsklConfig::default()).unwrap();
        let got = r.reference_pskl.as_ref().unwrap().joints;
        // relative 1e-9: both sides pose in float64 (`scoring_load_options`); in float32,
        // libtorch's run-to-run rounding moved PSKL by 1.4e-4 relative in one CI run
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-9 * b.abs().max(1e-3);
        assert!(
            close(got.pskl_ab, want.pskl_ab) && close(got.pskl_ba, want.pskl_ba),
            "{}/{}: PSKL-J {got:?} in the row, {want:?} recomputed",
            r.recording,
            r.method
        );
    }

    // a second run reuses every cell
    let again = run(&suite, &opts).unwrap();
    let secs = |rs: &[lemo_experiment::results::ResultRow]| -> Vec<Option<f64>> {
        rs.iter().map(|r| r.seconds).collect()
    };
    assert_eq!(secs(&again), secs(&rows));

    // a recording that fails is reported as failed; the others still count
    let mut bad = suite.file.recordings[0].clone();
    bad.id = "c".into();
    bad.scene = "moon".into();
    suite.file.recordings.push(bad);
    let rows = run(&suite, &opts).unwrap();
    let failed: Vec<_> = rows.iter().filter(|r| r.recording == "c").collect();
    assert_eq!(failed.len(), 4);
    assert!(
        failed.iter().all(
            |r| r.status == Status::Failed && r.error.as_deref().unwrap_or("").contains("moon")
        )
    );
    let outputs = lemo_experiment::write_outputs(&out, &suite).unwrap();
    let md = std::fs::read_to_string(&outputs.tables).unwrap();
    assert!(
        md.contains("| S3-S2 (1 of 3 failed) |") && md.contains("## Failed"),
        "{md}"
    );
    // the failed recording changes no mean
    let after = main_table(&md);
    for m in [
        Method::Stage1,
        Method::L2Smooth,
        Method::S3S2,
        Method::Holden,
    ] {
        assert_eq!(
            after[&format!("{m} (1 of 3 failed)")],
            table[m.name()],
            "{m}: the means must be those of the recordings that finished"
        );
    }
}
