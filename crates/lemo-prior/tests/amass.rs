//! The AMASS path: the shipped clips laid out as a small AMASS tree (two used sub-datasets, one
//! unused, both genders) are split by sub-dataset, posed on the model of each file's gender and
//! streamed into shards that equal the in-memory dataset of the same clips; training reads the
//! shards and resumes exactly.
#![allow(clippy::unwrap_used)]
#![allow(clippy::too_many_lines)]

use std::path::{Path, PathBuf};

use lemo_motion::Gender;
use lemo_motion::amass::{read_amass, write_smplx_g};
use lemo_prior::amass::{AmassSpec, GenderModels, SplitLists, build, discover};
use lemo_prior::checkpoint::NamedTensors;
use lemo_prior::dataset::{Augment, DatasetSpec};
use lemo_prior::shards::{ShardSet, ShardSplit, read_split};
use lemo_prior::train::{
    Dataset, PriorKind, RunDir, Start, TrainConfig, TrainData, TrainOptions, train,
};
use tch::Device;

fn fixtures() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../fixtures")
}

/// Copies a shipped motion into `to` with the given gender.
fn place(name: &str, gender: Gender, to: &Path) {
    let mut m = read_amass(&fixtures().join("motion").join(name)).unwrap();
    m.gender = gender;
    std::fs::create_dir_all(to.parent().unwrap()).unwrap();
    write_smplx_g(to, &m).unwrap();
}

/// ROOT/CMU (training, male and female), ROOT/TotalCapture (test, male), ROOT/KIT (unused), and
/// a subject's shape.npz that is not a motion. Returns the training and test file paths.
fn tree(root: &Path) -> (Vec<PathBuf>, PathBuf) {
    let a = root.join("CMU/01/01_playground_poses.npz");
    let b = root.join("CMU/131/131_01_poses.npz");
    let t = root.join("TotalCapture/s1/131_03_poses.npz");
    place("cmu_01_playground.npz", Gender::Female, &a);
    place("cmu_131_01_walk.npz", Gender::Male, &b);
    place("cmu_131_03_walk.npz", Gender::Male, &t);
    place(
        "cmu_131_02_walk.npz",
        Gender::Male,
        &root.join("KIT/3/x_poses.npz"),
    );
    std::fs::write(root.join("CMU/131/shape.npz"), b"not a motion").unwrap();
    (vec![a, b], t)
}

fn split() -> SplitLists {
    SplitLists {
        train: vec!["CMU".into()],
        test: vec!["TotalCapture".into(), "SFU".into()],
    }
}

#[test]
fn amass_tree_streams_into_shards_equal_to_the_in_memory_dataset() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("amass");
    let (train_files, test_file) = tree(&root);
    let anny = fixtures().join("anny/anny_smplx55_tpose.npz");
    // a second copy of the model stands in for the other gender's: the manifest says which
    // model each file was posed on
    let female = dir.path().join("female.npz");
    std::fs::copy(&anny, &female).unwrap();

    let found = discover(&root, &split()).unwrap();
    let paths: Vec<&Path> = found.files.iter().map(|f| f.path.as_path()).collect();
    assert_eq!(
        paths,
        [&train_files[0], &train_files[1], &test_file]
            .map(PathBuf::as_path)
            .to_vec()
    );
    assert_eq!(found.unused, ["KIT"]);
    assert_eq!(found.missing, ["SFU"]);

    let out = dir.path().join("shards");
    let spec = AmassSpec {
        kind: PriorKind::Infill,
        root: root.clone(),
        split: split(),
        models: GenderModels {
            neutral: None,
            male: Some(anny.clone()),
            female: Some(female.clone()),
        },
        markers: Some(fixtures().join("anny/SSM2.json")),
        out: out.clone(),
        shard_samples: 2,
        stride: 120,
        augment: Augment::default(),
    };
    let summary = build(&spec).unwrap();
    let set = ShardSet::open(&out, PriorKind::Infill).unwrap();
    assert_eq!(set.manifest.sample_shape, [4, 208, 119]);
    assert_eq!((summary.train, summary.test), (set.manifest.train, 2));
    assert!(summary.shards >= 2, "{summary:?}");
    let files = set.manifest.sources["files"].as_array().unwrap();
    let model_of = |i: usize| PathBuf::from(files[i]["model"].as_str().unwrap());
    assert_eq!(files[0]["gender"], "female");
    assert_eq!(model_of(0), female);
    assert_eq!(files[1]["gender"], "male");
    assert_eq!(model_of(1), anny);
    assert_eq!(files[2]["split"], "test");

    // the same clips built in memory (the test file's two clips are its test split)
    let mem_out = dir.path().join("mem.npz");
    let mut motions = train_files.clone();
    motions.push(test_file.clone());
    lemo_prior::dataset::build(&DatasetSpec {
        kind: PriorKind::Infill,
        motions,
        model: anny.clone(),
        markers: Some(fixtures().join("anny/SSM2.json")),
        out: mem_out.clone(),
        test_clips: 2,
        stride: 120,
        augment: Augment::default(),
    })
    .unwrap();
    let mem = Dataset::load(&mem_out, PriorKind::Infill).unwrap();
    assert!(
        read_split(&set, ShardSplit::Train)
            .unwrap()
            .equal(&mem.train)
    );
    assert!(read_split(&set, ShardSplit::Test).unwrap().equal(&mem.test));
    let a = lemo_motion::repr::LocalMarkerStats::load(&out.join("stats.npz")).unwrap();
    let b = lemo_motion::repr::LocalMarkerStats::load(&dir.path().join("mem_stats.npz")).unwrap();
    assert_eq!(a, b);

    // the epoch order is a permutation, a function of (seed, epoch)
    let n = set.train_len();
    let mut o = set.epoch_order(3, 1);
    assert_eq!(o, set.epoch_order(3, 1));
    o.sort_unstable();
    assert_eq!(o, (0..n).collect::<Vec<_>>());
    // a batch gathers the samples it names, across shards
    let idx: Vec<i64> = (0..n).rev().collect();
    let batch = set.train_batch(&idx).unwrap();
    assert!(batch.get(0).equal(&mem.train.get(n - 1)));

    // training reads the shards; 2 + 2 resumed steps equal 4 steps
    let cfg = TrainConfig {
        batch_size: 2,
        epochs: 4,
        max_steps: Some(4),
        checkpoint_every: 2,
        test_every: 2,
        ..TrainConfig::lemo(PriorKind::Infill)
    };
    let whole = RunDir {
        dir: dir.path().join("whole"),
    };
    train(
        &cfg,
        &set,
        None,
        &whole,
        &TrainOptions::quiet(Device::Cpu, Start::Fresh),
    )
    .unwrap();
    let parts = RunDir {
        dir: dir.path().join("parts"),
    };
    let half = TrainConfig {
        max_steps: Some(2),
        ..cfg.clone()
    };
    train(
        &half,
        &set,
        None,
        &parts,
        &TrainOptions::quiet(Device::Cpu, Start::Fresh),
    )
    .unwrap();
    let s = train(
        &cfg,
        &ShardSet::open(&out, PriorKind::Infill).unwrap(),
        None,
        &parts,
        &TrainOptions::quiet(Device::Cpu, Start::Resume),
    )
    .unwrap();
    assert_eq!((s.steps, s.steps_this_run), (4, 2));
    assert!(s.last_test.iter().all(|(_, v)| v.is_finite()));
    let (wa, wb) = (
        NamedTensors::read(&whole.weights()).unwrap(),
        NamedTensors::read(&parts.weights()).unwrap(),
    );
    for (k, t) in &wa.tensors {
        assert!(t.equal(&wb.tensors[k]), "{k} differs after resume");
    }
}

#[test]
fn amass_errors_name_what_is_wrong() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("amass");
    tree(&root);
    let anny = fixtures().join("anny/anny_smplx55_tpose.npz");
    let spec = |out: &str, models: GenderModels| AmassSpec {
        kind: PriorKind::Smooth,
        root: root.clone(),
        split: split(),
        models,
        markers: Some(fixtures().join("anny/SSM2_withhand.json")),
        out: dir.path().join(out),
        shard_samples: 8,
        stride: 120,
        augment: Augment::default(),
    };
    // no model for the female file, and no neutral one to fall back to
    let e = build(&spec(
        "a",
        GenderModels {
            male: Some(anny.clone()),
            ..GenderModels::default()
        },
    ))
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("01_playground_poses.npz") && e.contains("gender female"),
        "{e}"
    );
    // a folder that holds anything is refused, and left as it was
    let used = dir.path().join("b");
    std::fs::create_dir_all(&used).unwrap();
    std::fs::write(used.join("keep.txt"), "earlier").unwrap();
    let neutral = GenderModels {
        neutral: Some(anny.clone()),
        ..GenderModels::default()
    };
    let e = build(&spec("b", neutral.clone())).unwrap_err().to_string();
    assert!(e.contains("is not empty"), "{e}");
    assert_eq!(
        std::fs::read_to_string(used.join("keep.txt")).unwrap(),
        "earlier"
    );
    // a split whose test sub-datasets are not in the tree
    let e = discover(
        &root,
        &SplitLists {
            train: vec!["CMU".into()],
            test: vec!["SFU".into()],
        },
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("SFU") && e.contains("TotalCapture"), "{e}");
    // a sub-dataset on both lists
    let both = SplitLists {
        train: vec!["CMU".into()],
        test: vec!["CMU".into()],
    };
    assert!(
        discover(&root, &both)
            .unwrap_err()
            .to_string()
            .contains("both")
    );
    // a shard folder of another kind, or with a shard missing
    let out = dir.path().join("c");
    build(&spec("c", neutral)).unwrap();
    let e = ShardSet::open(&out, PriorKind::Infill)
        .unwrap_err()
        .to_string();
    assert!(e.contains("holds smooth samples"), "{e}");
    std::fs::remove_file(out.join("train-00000.npz")).unwrap();
    let e = ShardSet::open(&out, PriorKind::Smooth)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("train-00000.npz") && e.contains("missing"),
        "{e}"
    );
}
