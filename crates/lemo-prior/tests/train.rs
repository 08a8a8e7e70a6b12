//! Training loop behaviour: exact resume (parameters, Adam state, data order, masks), NaN stop that
//! keeps the last good checkpoint, real-mask schedule, bad input.
#![allow(clippy::unwrap_used)]
// Scenario tests and benchmark drivers read top to bottom; their length is not split up.
#![allow(clippy::too_many_lines)]

use std::path::Path;

use lemo_prior::PriorError;
use lemo_prior::checkpoint::NamedTensors;
use lemo_prior::train::{
    Dataset, MaskPool, PriorKind, RunDir, Start, TrainConfig, TrainOptions, train,
};
use tch::{Device, Kind, Tensor};

fn infill_data(n: i64, w: i64) -> Dataset {
    tch::manual_seed(11);
    let mk = |n: i64| {
        let t = Tensor::randn([n, 4, 208, w], (Kind::Float, Device::Cpu));
        let c = Tensor::rand([n, 4, w], (Kind::Float, Device::Cpu))
            .gt(0.5)
            .to_kind(Kind::Float);
        t.select(1, 0).narrow(1, 204, 4).copy_(&c);
        t
    };
    Dataset {
        train: mk(n),
        test: mk(3),
    }
}

fn write_masks(dir: &Path) {
    // 2 sequences of 250 frames: 2 windows each; the second sequence never occluded (dropped)
    let mut a = vec![1.0f64; 250 * 67];
    for t in 0..250 {
        for k in [16usize, 30, 2, 5, 47, 60, 10, 11, 12, 13, 14, 15] {
            if t % 3 == 0 {
                a[t * 67 + k] = 0.0;
            }
        }
    }
    for (name, data) in [("s1", a), ("s2", vec![1.0f64; 250 * 67])] {
        let d = dir.join(name);
        std::fs::create_dir_all(&d).expect("mkdir");
        lemo_io::write_npy(
            d.join("mask_markers.npy"),
            &lemo_io::Array::f64(&[250, 67], data),
        )
        .expect("npy");
    }
}

fn cfg(kind: PriorKind) -> TrainConfig {
    let mut c = TrainConfig::lemo(kind);
    c.batch_size = 2;
    c.epochs = 2;
    c.checkpoint_every = 2;
    c.test_every = 2;
    c.random_mask_epochs = 0; // epoch 1 uses the real masks
    c.seed = 5;
    c
}

fn weights(run: &RunDir) -> NamedTensors {
    NamedTensors::read(&run.checkpoint()).expect("checkpoint")
}

#[test]
fn resume_continues_exactly() {
    tch::set_num_threads(2);
    let data = infill_data(4, 20);
    let mdir = tempfile::tempdir().expect("tempdir");
    write_masks(mdir.path());
    let pool = MaskPool::load(mdir.path()).expect("masks");
    assert_eq!(pool.windows.size(), [2, 120, 67]);

    let a = RunDir {
        dir: tempfile::tempdir().expect("tempdir").keep(),
    };
    let c = cfg(PriorKind::Infill);
    let sa = train(
        &c,
        &data,
        Some(&pool),
        &a,
        &TrainOptions::quiet(Device::Cpu, Start::Fresh),
    )
    .expect("run A");
    assert_eq!(sa.steps, 4);

    let b = RunDir {
        dir: tempfile::tempdir().expect("tempdir").keep(),
    };
    let mut c2 = c.clone();
    c2.max_steps = Some(2);
    let sb1 = train(
        &c2,
        &data,
        Some(&pool),
        &b,
        &TrainOptions::quiet(Device::Cpu, Start::Fresh),
    )
    .expect("run B part 1");
    assert_eq!(sb1.steps, 2);
    let sb2 = train(
        &c,
        &data,
        Some(&pool),
        &b,
        &TrainOptions::quiet(Device::Cpu, Start::Resume),
    )
    .expect("run B resumed");
    assert_eq!((sb2.steps, sb2.steps_this_run), (4, 2));

    let (wa, wb) = (weights(&a), weights(&b));
    assert_eq!(wa.tensors.len(), wb.tensors.len());
    assert!(wa.tensors.keys().any(|k| k.starts_with("adam.m.")));
    for (k, t) in &wa.tensors {
        assert!(
            t.equal(&wb.tensors[k]),
            "{k} differs between the straight and the resumed run"
        );
    }
    assert_eq!(sa.last_test, sb2.last_test);
    assert_eq!(wb.metadata["step"], "4");
    // the trained weights differ from the initial ones (training happened)
    let (_, fresh) = (
        0,
        lemo_prior::train::build_net(&c, Device::Cpu)
            .expect("net")
            .0,
    );
    let v = fresh.variables();
    assert!(!v["enc_blc1.main.0.weight"].equal(&wa.tensors["enc_blc1.main.0.weight"]));
    // log written at steps 2 and 4, in both runs
    let log = std::fs::read_to_string(a.log()).expect("log");
    assert_eq!(log.lines().count(), 2);
    assert!(a.weights().exists());
}

#[test]
fn non_finite_loss_stops_and_keeps_the_last_checkpoint() {
    tch::set_num_threads(2);
    let data = infill_data(4, 12);
    let run = RunDir {
        dir: tempfile::tempdir().expect("tempdir").keep(),
    };
    let mut c = cfg(PriorKind::Infill);
    c.lr = 1e30; // the first update blows the weights up; the second loss is not finite
    c.checkpoint_every = 1;
    let err = train(
        &c,
        &data,
        None,
        &run,
        &TrainOptions::quiet(Device::Cpu, Start::Fresh),
    )
    .expect_err("must stop");
    match &err {
        PriorError::NonFiniteLoss {
            step, checkpoint, ..
        } => {
            assert_eq!(*step, 1);
            assert!(
                checkpoint.contains("checkpoint.safetensors"),
                "{checkpoint}"
            );
        }
        e => panic!("wrong error: {e}"),
    }
    assert!(err.to_string().contains("last good checkpoint"));
    let nt = NamedTensors::read(&run.checkpoint()).expect("kept");
    assert_eq!(nt.metadata["step"], "1");
    for (k, t) in &nt.tensors {
        assert!(
            t.isfinite().all().int64_value(&[]) == 1,
            "{k} not finite in the kept checkpoint"
        );
    }
}

#[test]
fn smooth_and_pose_priors_train_and_bad_input_is_rejected() {
    tch::set_num_threads(2);
    // smoothness prior: two steps on tiny clips (T = 10); loss decreases on a repeated batch
    tch::manual_seed(2);
    let clip = (Tensor::arange(10, (Kind::Float, Device::Cpu)) * 0.01)
        .expand([2, 1, 243, 10], false)
        + Tensor::randn([2, 1, 243, 10], (Kind::Float, Device::Cpu)) * 0.01;
    let data = Dataset {
        train: clip.copy(),
        test: clip.narrow(0, 0, 1).copy(),
    };
    let run = RunDir {
        dir: tempfile::tempdir().expect("tempdir").keep(),
    };
    let mut c = cfg(PriorKind::Smooth);
    c.epochs = 3;
    c.lr = 1e-3;
    c.test_every = 1;
    let s = train(
        &c,
        &data,
        None,
        &run,
        &TrainOptions::quiet(Device::Cpu, Start::Fresh),
    )
    .expect("smooth");
    let log = std::fs::read_to_string(run.log()).expect("log");
    let tests: Vec<f64> = log
        .lines()
        .map(|l| {
            serde_json::from_str::<serde_json::Value>(l).expect("json")["test"]["loss"]
                .as_f64()
                .expect("f64")
        })
        .collect();
    assert_eq!(tests.len(), 3);
    assert!(tests[2] < tests[0], "test loss did not decrease: {tests:?}");
    assert_eq!(
        s.last_train.iter().map(|(k, _)| *k).collect::<Vec<_>>(),
        ["loss", "rec_v", "z_smooth"]
    );

    // pose prior
    let poses = Tensor::randn([16, 63], (Kind::Float, Device::Cpu)) * 0.3;
    let data = Dataset {
        train: poses.copy(),
        test: poses.narrow(0, 0, 4).copy(),
    };
    // a run folder that does not exist yet is created
    let run = RunDir {
        dir: tempfile::tempdir()
            .expect("tempdir")
            .keep()
            .join("runs/new"),
    };
    let mut c = cfg(PriorKind::Pose);
    c.batch_size = 8;
    let s = train(
        &c,
        &data,
        None,
        &run,
        &TrainOptions::quiet(Device::Cpu, Start::Fresh),
    )
    .expect("pose");
    assert_eq!(s.steps, 4);
    assert!(s.last_test.iter().all(|(_, v)| v.is_finite()));

    // bad input
    let bad = Dataset {
        train: Tensor::zeros([4, 1, 201, 10], (Kind::Float, Device::Cpu)),
        test: Tensor::zeros([1, 1, 201, 10], (Kind::Float, Device::Cpu)),
    };
    let e = train(
        &cfg(PriorKind::Smooth),
        &bad,
        None,
        &run,
        &TrainOptions::quiet(Device::Cpu, Start::Fresh),
    )
    .expect_err("201 rows");
    assert!(e.to_string().contains("243"), "{e}");
    let mut c = cfg(PriorKind::Smooth);
    c.batch_size = 0;
    assert!(c.validate().is_err());
    let small = Dataset {
        train: Tensor::zeros([1, 63], (Kind::Float, Device::Cpu)),
        test: Tensor::zeros([1, 63], (Kind::Float, Device::Cpu)),
    };
    assert!(
        train(
            &cfg(PriorKind::Pose),
            &small,
            None,
            &run,
            &TrainOptions::quiet(Device::Cpu, Start::Fresh)
        )
        .is_err()
    );
    // resume from a checkpoint of another prior kind
    let e = train(
        &cfg(PriorKind::Infill),
        &infill_data(4, 12),
        None,
        &run,
        &TrainOptions::quiet(Device::Cpu, Start::Resume),
    )
    .expect_err("kind");
    assert!(e.to_string().contains("pose"), "{e}");
}

#[test]
fn dataset_from_arrays_and_npz() {
    let img = |x: f64| lemo_io::Array::f64(&[1, 243, 12], vec![x; 243 * 12]);
    let ds =
        Dataset::from_arrays(&[img(0.0), img(1.0)], &[img(2.0)], PriorKind::Smooth).expect("ok");
    assert_eq!(ds.train.size(), [2, 1, 243, 12]);
    assert_eq!(ds.test.double_value(&[0, 0, 5, 5]), 2.0);
    let bad = lemo_io::Array::f64(&[1, 243, 11], vec![0.0; 243 * 11]);
    assert!(Dataset::from_arrays(&[img(0.0), bad], &[img(2.0)], PriorKind::Smooth).is_err());
    assert!(Dataset::from_arrays(&[img(0.0)], &[img(f64::NAN)], PriorKind::Smooth).is_err());
    assert!(Dataset::from_arrays(&[img(0.0)], &[img(0.0)], PriorKind::Infill).is_err());
    // .npz round trip, and a missing key names the file
    let dir = tempfile::tempdir().expect("tempdir");
    let p = dir.path().join("d.npz");
    lemo_io::NpzWriter::new()
        .add("train", lemo_io::Array::f32(&[3, 63], vec![0.1; 189]))
        .add("test", lemo_io::Array::f32(&[1, 63], vec![0.2; 63]))
        .write(&p)
        .expect("write");
    let ds = Dataset::load(&p, PriorKind::Pose).expect("load");
    assert_eq!(ds.train.size(), [3, 63]);
    let e = Dataset::load(&p, PriorKind::Smooth).expect_err("wrong kind");
    assert!(e.to_string().contains("d.npz"), "{e}");
    let p2 = dir.path().join("e.npz");
    lemo_io::NpzWriter::new()
        .add("train", lemo_io::Array::f32(&[3, 63], vec![0.1; 189]))
        .write(&p2)
        .expect("write");
    assert!(
        Dataset::load(&p2, PriorKind::Pose)
            .expect_err("no test")
            .to_string()
            .contains("test")
    );
}

#[test]
fn zero_steps_write_the_initialised_network_and_contact_weight_scales_the_bce() {
    tch::set_num_threads(2);
    let data = infill_data(4, 20);
    let run = RunDir {
        dir: tempfile::tempdir().expect("tempdir").keep(),
    };
    let mut c = cfg(PriorKind::Infill);
    // an earlier run left its files in the folder
    train(
        &c,
        &data,
        None,
        &run,
        &TrainOptions::quiet(Device::Cpu, Start::Fresh),
    )
    .expect("earlier run");
    let log_before = std::fs::read_to_string(run.log()).expect("log");
    let weights_before = std::fs::read(run.weights()).expect("weights");
    c.max_steps = Some(0);
    // a fresh run refuses the folder and leaves it as it was
    let e = train(
        &c,
        &data,
        None,
        &run,
        &TrainOptions::quiet(Device::Cpu, Start::Fresh),
    )
    .expect_err("a used folder");
    assert!(matches!(e, lemo_prior::PriorError::RunInUse { .. }), "{e}");
    assert!(e.to_string().contains("checkpoint.safetensors"), "{e}");
    assert!(e.to_string().contains("--replace"), "{e}");
    assert_eq!(std::fs::read_to_string(run.log()).expect("log"), log_before);
    assert_eq!(
        std::fs::read(run.weights()).expect("weights"),
        weights_before
    );
    // a replacing 0-step run deletes the earlier run and writes the initialised network
    let s = train(
        &c,
        &data,
        None,
        &run,
        &TrainOptions::quiet(Device::Cpu, Start::Replace),
    )
    .expect("0-step run");
    assert!(!run.log().exists(), "the earlier run's log is deleted");
    assert_eq!(s.steps, 0);
    let w = NamedTensors::read(&run.weights()).expect("the untrained weights are written");
    assert!(!w.tensors.is_empty());
    assert_eq!(weights(&run).metadata["step"], "0");

    // the contact BCE enters the total with the configured weight
    let mut vs = tch::nn::VarStore::new(Device::Cpu);
    let ae = lemo_prior::nets::InfillAe::new(&vs.root());
    lemo_prior::checkpoint::load_var_store(&mut vs, &[run.weights()], "infill").expect("load");
    let x = data.train.narrow(0, 0, 2).reflection_pad2d([8, 8, 1, 1]);
    let total = |wc: f64| {
        let l = lemo_prior::train::infill_loss(&ae, &x, &x, wc).expect("loss");
        let contact = l.parts.iter().find(|(k, _)| *k == "contact").expect("part");
        (l.total.double_value(&[]), contact.1.double_value(&[]))
    };
    let ((t1, c1), (t10, c10)) = (total(1.0), total(10.0));
    assert_eq!(c1, c10);
    assert!(
        ((t10 - t1) - 9.0 * c1).abs() < 1e-4 * t10,
        "{t1} {t10} {c1}"
    );
    c.contact_weight = -1.0;
    let e = c.validate().expect_err("negative contact weight");
    assert!(e.to_string().contains("contact_weight"), "{e}");
}

#[test]
fn training_subsets_are_seeded_and_checked() {
    let data = infill_data(6, 20);
    let a = data.subset_train(3, 7).expect("subset");
    let b = data.subset_train(3, 7).expect("subset");
    assert_eq!(a.train.size()[0], 3);
    assert!(
        a.train.equal(&b.train),
        "the same seed gives the same subset"
    );
    assert!(a.test.equal(&data.test), "the test split is kept");
    assert!(
        data.subset_train(6, 7)
            .expect("all")
            .train
            .equal(&data.train)
    );
    for n in [0, 7] {
        let e = data.subset_train(n, 7).expect_err("out of range");
        assert!(e.to_string().contains("training split has 6"), "{e}");
    }
}

#[test]
fn lemo_recipe_is_lemos_released_configuration() {
    use lemo_prior::train::{LEMO_EPOCHS, Recipe};
    let s = TrainConfig::recipe(PriorKind::Smooth, Recipe::Lemo);
    assert_eq!((s.batch_size, s.lr, s.epochs), (60, 1e-4, LEMO_EPOCHS));
    assert_eq!((s.checkpoint_every, s.test_every), (1000, 500));
    let i = TrainConfig::recipe(PriorKind::Infill, Recipe::Lemo);
    assert_eq!((i.batch_size, i.lr, i.random_mask_epochs), (120, 1e-4, 20));
    assert_eq!(i.contact_weight, 1.0);
}

#[test]
fn ship_recipe_is_the_shipped_weights_configuration() {
    use lemo_prior::train::Recipe;
    // docs/priors.md, "Shipped weights": the values the weights in fixtures/priors/ were made with
    let p = TrainConfig::recipe(PriorKind::Pose, Recipe::Ship);
    assert_eq!((p.batch_size, p.lr, p.epochs), (128, 1e-3, 300));
    let i = TrainConfig::recipe(PriorKind::Infill, Recipe::Ship);
    assert_eq!((i.batch_size, i.lr, i.epochs), (5, 1e-3, 45));
    assert_eq!((i.random_mask_epochs, i.contact_weight), (10, 10.0));
    let s = TrainConfig::recipe(PriorKind::Smooth, Recipe::Ship);
    assert_eq!(
        (s.batch_size, s.lr, s.epochs, s.z_channels),
        (10, 1e-3, 12, 64)
    );
    for c in [p, i, s] {
        assert_eq!((c.seed, c.checkpoint_every, c.test_every), (0, 1000, 500));
        c.validate().expect("valid");
    }
}
