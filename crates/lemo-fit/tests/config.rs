//! Stage configurations: presets parse, the `lemo` preset reproduces LEMO's PROX Stage 2/3 YAML
//! files, and bad files are reported with the file and the field.
#![allow(clippy::unwrap_used)]

use std::collections::BTreeMap;
use std::path::Path;

use lemo_fit::config::{OptimizerConfig, Stage3Init};
use lemo_fit::{FitConfig, Preset};

/// The `key: value` and `key:\n    - value` entries of LEMO's flat YAML files.
fn read_yaml(path: &Path) -> BTreeMap<String, String> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut out = BTreeMap::new();
    let mut last_key: Option<String> = None;
    for line in text.lines() {
        let l = line.split('#').next().unwrap_or("");
        if l.trim().is_empty() {
            continue;
        }
        if let Some(v) = l.trim().strip_prefix("- ") {
            if let Some(k) = &last_key {
                out.entry(k.clone()).or_insert_with(|| v.trim().to_string());
            }
            continue;
        }
        if let Some((k, v)) = l.split_once(':') {
            let k = k.trim().to_string();
            if !v.trim().is_empty() {
                out.insert(
                    k.clone(),
                    v.trim().trim_matches('\'').trim_matches('"').to_string(),
                );
            }
            last_key = Some(k);
        }
    }
    out
}

fn num(m: &BTreeMap<String, String>, k: &str) -> f64 {
    m.get(k)
        .unwrap_or_else(|| panic!("yaml key {k}"))
        .parse()
        .unwrap_or_else(|_| panic!("yaml {k}"))
}

#[test]
fn presets_parse_and_lemo_matches_the_reference_yaml() {
    let demo = Preset::Demo.config().unwrap();
    assert!(demo.stage2.optimizer != Preset::Lemo.config().unwrap().stage2.optimizer);
    let cfg = Preset::Lemo.config().unwrap();
    let shared = lemo_testkit::lemo_fixtures();
    let s2 = read_yaml(&shared.join("PROXD_temp_S2.yaml"));
    let s3 = read_yaml(&shared.join("PROXD_temp_S3.yaml"));
    for (stage, y) in [(&cfg.stage2.weights, &s2), (&cfg.stage3.weights, &s3)] {
        assert_eq!(stage.data, num(y, "data_weights"));
        assert_eq!(stage.pose, num(y, "body_pose_prior_weights"));
        assert_eq!(stage.hand, num(y, "hand_pose_prior_weights"));
        assert_eq!(stage.expression, num(y, "expr_weights"));
        assert_eq!(stage.jaw, num(y, "jaw_pose_prior_weights"));
        assert_eq!(stage.penetration, num(y, "sdf_penetration_weights"));
        assert_eq!(stage.friction_normal, num(y, "friction_normal_weights"));
        assert_eq!(stage.friction_tangent, num(y, "friction_tangent_weights"));
        assert_eq!(stage.smooth, num(y, "motion_prior_smooth_weights"));
        assert!((stage.bend - 3.17 * stage.pose).abs() < 1e-9);
    }
    for (opt, kp, win, y) in [
        (
            &cfg.stage2.optimizer,
            &cfg.stage2.keypoints,
            &cfg.stage2.window,
            &s2,
        ),
        (
            &cfg.stage3.optimizer,
            &cfg.stage3.keypoints,
            &cfg.stage3.window,
            &s3,
        ),
    ] {
        assert_eq!(
            *opt,
            OptimizerConfig::Adam {
                lr: num(y, "lr"),
                iterations: num(y, "maxiters") as usize,
                lr_steps: vec![],
                cosine: None,
                lr_scale: Default::default(),
                beta2: lemo_fit::config::ADAM_BETA2,
            }
        );
        assert_eq!(kp.hand_weight, num(y, "hand_joints_weights"));
        assert_eq!(kp.face_weight, num(y, "face_joints_weights"));
        assert_eq!(kp.ignore_body, vec![1, 9, 12]);
        assert_eq!(win.frames, num(y, "batch_size") as usize);
        assert_eq!((win.stride, win.frozen), (70, 15));
    }
    assert_eq!(
        cfg.stage3.infill.rec_weight,
        num(&s3, "motion_infill_rec_weights")
    );
    assert_eq!(
        cfg.stage3.infill.contact_weight,
        num(&s3, "motion_infill_contact_weights")
    );
    assert_eq!(cfg.stage3.init, Stage3Init::Stage2);
    assert_eq!(cfg.stage1.rho_px, num(&s2, "rho"));
    // PROX-D's 7-phase schedule; AMASS schedules of docs/method.md §7
    assert_eq!(cfg.stage1.phases.len(), 7);
    assert_eq!(cfg.stage1.phases[6].contact, 1e4);
    assert_eq!(cfg.amass_perframe.first_frame.lr_at(0), 0.1);
    assert_eq!(cfg.amass_perframe.first_frame.lr_at(60), 0.1);
    assert_eq!(cfg.amass_perframe.first_frame.lr_at(61), 0.01);
    assert_eq!(cfg.amass_perframe.later_frames.lr_at(99), 0.003);
    assert_eq!(cfg.amass_temporal.optimizer.lr_at(61), 0.005);
    assert_eq!(
        (cfg.amass_temporal.foot, cfg.amass_temporal.smooth),
        (0.03, 1e6)
    );
}

#[test]
fn json_round_trip() {
    let cfg = Preset::Lemo.config().unwrap();
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("c.json");
    std::fs::write(&p, serde_json::to_string_pretty(&cfg).unwrap()).unwrap();
    assert_eq!(FitConfig::load(&p).unwrap(), cfg);
    let p = dir.path().join("c.toml");
    std::fs::write(&p, cfg.to_toml()).unwrap();
    assert_eq!(FitConfig::load(&p).unwrap(), cfg);
}

#[test]
fn bad_configurations_name_the_file_and_field() {
    let dir = tempfile::tempdir().unwrap();
    let base = Preset::Lemo.toml();
    let write = |name: &str, text: String| {
        let p = dir.path().join(name);
        std::fs::write(&p, text).unwrap();
        p
    };
    // unknown key
    let p = write(
        "typo.toml",
        base.replacen("friction_normal = 10", "friction_normall = 10", 1),
    );
    let e = FitConfig::load(&p).unwrap_err().to_string();
    assert!(
        e.contains("typo.toml") && e.contains("friction_normall"),
        "{e}"
    );
    // negative weight
    let p = write(
        "neg.toml",
        base.replacen("penetration = 0.003", "penetration = -0.003", 1),
    );
    let e = FitConfig::load(&p).unwrap_err().to_string();
    assert!(
        e.contains("neg.toml") && e.contains("stage2.weights.penetration"),
        "{e}"
    );
    // the depth anchor: a zero ρ and a negative weight, by stage; a valid one round-trips
    let p = write(
        "anchor.toml",
        "extends = \"demo\"\n[stage3.depth_anchor]\nweight = 3000\nrho_m = 0\n".into(),
    );
    let e = FitConfig::load(&p).unwrap_err().to_string();
    assert!(
        e.contains("anchor.toml") && e.contains("stage3.depth_anchor.rho_m"),
        "{e}"
    );
    let p = write(
        "anchor2.toml",
        "extends = \"lemo\"\n[stage2.depth_anchor]\nweight = -1\nrho_m = 0.05\n".into(),
    );
    let e = FitConfig::load(&p).unwrap_err().to_string();
    assert!(e.contains("stage2.depth_anchor.weight"), "{e}");
    let p = write(
        "anchor3.toml",
        "extends = \"lemo\"\n[stage2.depth_anchor]\nweight = 3000\nrho_m = 0.05\n".into(),
    );
    let cfg = FitConfig::load(&p).unwrap();
    assert_eq!(
        cfg.stage2.depth_anchor.as_ref().map(|d| d.weight),
        Some(3000.0)
    );
    assert!(cfg.stage3.depth_anchor.is_none());
    let back = FitConfig::from_toml(&cfg.to_toml(), &p).unwrap();
    assert_eq!(back, cfg);
    // frozen frames outside the previous window
    let p = write("win.toml", base.replacen("frozen = 15", "frozen = 40", 1));
    let e = FitConfig::load(&p).unwrap_err().to_string();
    assert!(
        e.contains("stage2.window.frozen") && e.contains("40"),
        "{e}"
    );
    // learning-rate schedule must increase
    let p = write(
        "lr.toml",
        base.replacen(
            "{ after = 80, lr = 0.003 }",
            "{ after = 10, lr = 0.003 }",
            1,
        ),
    );
    let e = FitConfig::load(&p).unwrap_err().to_string();
    assert!(
        e.contains("amass_perframe.first_frame.lr_steps[1].after"),
        "{e}"
    );
    // wrong type, missing section, unknown extension
    let p = write(
        "type.toml",
        base.replacen("iterations = 900", "iterations = \"many\"", 1),
    );
    assert!(
        FitConfig::load(&p)
            .unwrap_err()
            .to_string()
            .contains("type.toml")
    );
    let p = write("json.json", "{\"stage1\": {}}".into());
    let e = FitConfig::load(&p).unwrap_err().to_string();
    assert!(
        e.contains("json.json") && e.contains("missing field"),
        "{e}"
    );
    let p = write("c.yaml", "x: 1".into());
    assert!(
        FitConfig::load(&p)
            .unwrap_err()
            .to_string()
            .contains("expected a .toml or .json")
    );
}

/// Sizes and counts are bounded in the configuration itself: a window the priors cannot take is
/// refused at load (not after Stage 1), and counts that would run for days are refused.
#[test]
fn sizes_and_counts_are_bounded_at_load() {
    let dir = tempfile::tempdir().unwrap();
    let base = Preset::Lemo.toml();
    let write = |name: &str, text: String| {
        let p = dir.path().join(name);
        std::fs::write(&p, text).unwrap();
        p
    };
    for frames in [8, 9] {
        let text = base
            .replacen("frames = 100", &format!("frames = {frames}"), 1)
            .replacen("stride = 70", "stride = 4", 1)
            .replacen("frozen = 15", "frozen = 2", 1);
        let p = write("short.toml", text);
        let e = FitConfig::load(&p).unwrap_err().to_string();
        assert!(
            e.contains("short.toml") && e.contains("stage2.window.frames"),
            "{frames}: {e}"
        );
    }
    let p = write(
        "long.toml",
        base.replacen("iterations = 900", "iterations = 1000000000000", 1),
    );
    let e = FitConfig::load(&p).unwrap_err().to_string();
    assert!(e.contains("long.toml") && e.contains("iterations"), "{e}");
    let p = write(
        "hist.toml",
        base.replacen("history_size = 100", "history_size = 1000000000", 1),
    );
    let e = FitConfig::load(&p).unwrap_err().to_string();
    assert!(e.contains("stage1.optimizer.history_size"), "{e}");
    let p = write(
        "steps.toml",
        base.replacen("steps = 30", "steps = 100000", 1),
    );
    let e = FitConfig::load(&p).unwrap_err().to_string();
    assert!(e.contains("stage1.optimizer.steps"), "{e}");
}

/// Window sizes near `usize::MAX` are refused with the field named, not an overflow panic (a case
/// the `config_toml` fuzz target found: `frozen + stride` wrapped).
#[test]
fn huge_window_counts_do_not_overflow() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("huge.toml");
    let text = Preset::Lemo
        .toml()
        .replacen("frozen = 15", "frozen = 18446744073709551615", 1);
    std::fs::write(&p, text).unwrap();
    let e = FitConfig::load(&p).unwrap_err().to_string();
    assert!(
        e.contains("huge.toml") && e.contains("stage2.window.frozen"),
        "{e}"
    );
}

#[test]
fn lemo_fast_extends_lemo_and_changes_only_the_temporal_optimisers() {
    let lemo = Preset::Lemo.config().unwrap();
    let fast = Preset::LemoFast.config().unwrap();
    assert_eq!(Preset::from_name("lemo-fast"), Some(Preset::LemoFast));
    for (opt, steps) in [(&fast.stage2.optimizer, 250), (&fast.stage3.optimizer, 280)] {
        let OptimizerConfig::Adam {
            lr,
            iterations,
            lr_steps,
            cosine,
            ..
        } = opt
        else {
            panic!("adam");
        };
        assert_eq!((*lr, *iterations), (0.05, steps));
        assert!(lr_steps.is_empty());
        let c = cosine.as_ref().unwrap();
        assert_eq!((c.warmup, c.final_lr), (10, 0.0005));
        // warm-up, peak, decay to the floor
        assert!((opt.lr_at(0) - 0.005).abs() < 1e-12);
        assert!((opt.lr_at(9) - 0.05).abs() < 1e-12);
        assert!((opt.lr_at(steps - 1) - 0.0005).abs() < 1e-3 * 0.05);
        assert!(opt.lr_at(steps / 2) < 0.05 && opt.lr_at(steps / 2) > 0.0005);
        // the groups' own rates and beta2
        let adam = opt.adam().unwrap();
        let by = adam.lr_scale;
        assert_eq!(
            (by["transl"], by["global_orient"], by["pose"]),
            (0.1, 0.3, 1.0)
        );
        assert_eq!((by["left_hand_pose"], by["right_hand_pose"]), (8.0, 8.0));
        assert_eq!(adam.beta2, 0.99);
    }
    // everything else is lemo's
    let mut same = fast.clone();
    same.stage2.optimizer = lemo.stage2.optimizer.clone();
    same.stage3.optimizer = lemo.stage3.optimizer.clone();
    assert_eq!(same, lemo);
}

#[test]
fn extends_merges_tables_and_bad_schedules_name_the_field() {
    let dir = tempfile::tempdir().unwrap();
    let write = |name: &str, text: &str| {
        let p = dir.path().join(name);
        std::fs::write(&p, text).unwrap();
        p
    };
    // one value changed; the rest of its table and the other stages kept
    let p = write(
        "mine.toml",
        "extends = \"lemo-fast\"\n[stage2.window]\nstride = 60\n",
    );
    let c = FitConfig::load(&p).unwrap();
    let fast = Preset::LemoFast.config().unwrap();
    assert_eq!((c.stage2.window.stride, c.stage2.window.frames), (60, 100));
    assert_eq!(c.stage2.optimizer, fast.stage2.optimizer);
    assert_eq!(c.stage3, fast.stage3);
    // an optimiser of another kind replaces the preset's whole (L-BFGS keys would not fit Adam)
    let p = write(
        "adam_stage1.toml",
        "extends = \"lemo\"\n[stage1.optimizer]\nkind = \"adam\"\nlr = 0.01\niterations = 50\n",
    );
    let c = FitConfig::load(&p).unwrap();
    assert_eq!(
        c.stage1.optimizer,
        OptimizerConfig::Adam {
            lr: 0.01,
            iterations: 50,
            lr_steps: vec![],
            cosine: None,
            lr_scale: Default::default(),
            beta2: lemo_fit::config::ADAM_BETA2,
        }
    );
    // an unknown preset, an unknown key, a schedule that is not one
    let p = write("bad_base.toml", "extends = \"lemo-slow\"\n");
    let e = FitConfig::load(&p).unwrap_err().to_string();
    assert!(
        e.contains("bad_base.toml") && e.contains("lemo-slow") && e.contains("lemo-fast"),
        "{e}"
    );
    let p = write(
        "typo.toml",
        "extends = \"lemo\"\n[stage2.window]\nstrid = 60\n",
    );
    let e = FitConfig::load(&p).unwrap_err().to_string();
    assert!(e.contains("typo.toml") && e.contains("strid"), "{e}");
    let adam = |extra: &str| {
        format!(
            "extends = \"lemo\"\n[stage2.optimizer]\nkind = \"adam\"\nlr = 0.05\niterations = 100\n{extra}\n"
        )
    };
    for (name, extra, field) in [
        (
            "both.toml",
            "lr_steps = [{ after = 5, lr = 0.01 }]\ncosine = { warmup = 1, final_lr = 0.001 }",
            "stage2.optimizer.cosine",
        ),
        (
            "up.toml",
            "cosine = { warmup = 1, final_lr = 0.1 }",
            "stage2.optimizer.cosine.final_lr",
        ),
        (
            "long.toml",
            "cosine = { warmup = 101, final_lr = 0.001 }",
            "stage2.optimizer.cosine.warmup",
        ),
    ] {
        let e = FitConfig::load(&write(name, &adam(extra)))
            .unwrap_err()
            .to_string();
        assert!(e.contains(name) && e.contains(field), "{e}");
    }
}

/// `lr_scale` gives parameter groups their own Adam step: read from a file, mapped onto the
/// fitted parameters' names, left out when uniform, and bad values name their field.
#[test]
fn lr_scale_maps_groups_onto_parameters_and_bad_values_name_the_field() {
    let dir = tempfile::tempdir().unwrap();
    let write = |name: &str, text: &str| {
        let p = dir.path().join(name);
        std::fs::write(&p, text).unwrap();
        p
    };
    let p = write(
        "groups.toml",
        "extends = \"lemo\"\n[stage2.optimizer]\nkind = \"adam\"\nlr = 0.05\niterations = 30\n\
         lr_scale = { transl = 0.1, hand_pose = 8 }\n",
    );
    let c = FitConfig::load(&p).unwrap();
    let OptimizerConfig::Adam { lr_scale, .. } = &c.stage2.optimizer else {
        panic!("adam");
    };
    assert_eq!(
        (lr_scale.transl, lr_scale.global_orient, lr_scale.hand_pose),
        (0.1, 1.0, 8.0)
    );
    let by = c.stage2.optimizer.adam().unwrap().lr_scale;
    assert_eq!(by.len(), lemo_fit::params::PARAM_NAMES.len());
    assert_eq!((by["transl"], by["pose"]), (0.1, 1.0));
    assert_eq!((by["left_hand_pose"], by["right_hand_pose"]), (8.0, 8.0));
    // a uniform scale is plain Adam: no multipliers, and not written back out
    let lemo = Preset::Lemo.config().unwrap();
    assert!(lemo.stage2.optimizer.adam().unwrap().lr_scale.is_empty());
    assert!(!lemo.to_toml().contains("lr_scale"));
    let text = c.to_toml();
    assert!(text.contains("lr_scale"), "{text}");
    assert_eq!(FitConfig::load(&write("back.toml", &text)).unwrap(), c);
    // an unknown group and a non-positive multiplier
    let p = write(
        "typo.toml",
        "extends = \"lemo\"\n[stage2.optimizer]\nkind = \"adam\"\nlr = 0.05\niterations = 30\n\
         lr_scale = { hands = 8 }\n",
    );
    let e = FitConfig::load(&p).unwrap_err().to_string();
    assert!(e.contains("typo.toml") && e.contains("hands"), "{e}");
    let p = write(
        "zero.toml",
        "extends = \"lemo\"\n[stage3.optimizer]\nkind = \"adam\"\nlr = 0.05\niterations = 30\n\
         lr_scale = { transl = 0 }\n",
    );
    let e = FitConfig::load(&p).unwrap_err().to_string();
    assert!(e.contains("stage3.optimizer.lr_scale.transl"), "{e}");
    // Adam's beta2: torch's unless given, and within (0, 1)
    assert_eq!(lemo.stage2.optimizer.adam().unwrap().beta2, 0.999);
    let p = write(
        "b2.toml",
        "extends = \"lemo\"\n[stage2.optimizer]\nkind = \"adam\"\nlr = 0.05\niterations = 30\n\
         beta2 = 0.99\n",
    );
    assert_eq!(
        FitConfig::load(&p)
            .unwrap()
            .stage2
            .optimizer
            .adam()
            .unwrap()
            .beta2,
        0.99
    );
    let p = write(
        "b2_bad.toml",
        &std::fs::read_to_string(&p).unwrap().replace("0.99", "1.0"),
    );
    let e = FitConfig::load(&p).unwrap_err().to_string();
    assert!(e.contains("stage2.optimizer.beta2"), "{e}");
}
