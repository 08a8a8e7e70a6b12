//! Bad model files and bad parameters give errors that name the file, the key, the expected and
//! the found shape; nothing panics.
#![allow(clippy::unwrap_used)]
// One test walks through the bad-file cases in turn; splitting the scenario would not help.
#![allow(clippy::too_many_lines)]

use std::path::{Path, PathBuf};

use lemo_body::{BodyModel, BodyParams, LoadOptions};
use lemo_io::{Array, Data, Npz, NpzWriter};
use tch::{Device, Kind, Tensor};

fn anny() -> Npz {
    Npz::open(
        PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("../../fixtures/anny/anny_smplx55_tpose.npz"),
    )
    .unwrap()
}

fn write_variant(
    dir: &Path,
    name: &str,
    edit: impl FnOnce(&mut std::collections::BTreeMap<String, Array>),
) -> PathBuf {
    let mut arrays = anny().arrays;
    edit(&mut arrays);
    let mut w = NpzWriter::new();
    for (k, a) in arrays {
        w.add(&k, a);
    }
    let p = dir.join(name);
    w.write(&p).unwrap();
    p
}

fn load_err(p: &Path) -> String {
    BodyModel::load(p, &LoadOptions::default())
        .unwrap_err()
        .to_string()
}

#[test]
fn model_file_errors() {
    let dir = tempfile::tempdir().unwrap();
    let p = write_variant(dir.path(), "no_jreg.npz", |a| {
        a.remove("J_regressor");
    });
    let e = load_err(&p);
    assert!(
        e.contains("no_jreg.npz")
            && e.contains("missing key `J_regressor`")
            && e.contains("v_template"),
        "{e}"
    );

    let p = write_variant(dir.path(), "bad_weights.npz", |a| {
        let w = a.get_mut("weights").unwrap();
        w.shape = vec![13718 * 55 / 5, 5];
    });
    let e = load_err(&p);
    assert!(
        e.contains("bad_weights.npz")
            && e.contains("`weights`")
            && e.contains("[150898, 5]")
            && e.contains("[13718, 55]"),
        "{e}"
    );

    let p = write_variant(dir.path(), "nan.npz", |a| {
        if let Data::F64(v) = &mut a.get_mut("v_template").unwrap().data {
            v[7] = f64::NAN;
        }
    });
    let e = load_err(&p);
    assert!(
        e.contains("nan.npz") && e.contains("`v_template`") && e.contains("non-finite"),
        "{e}"
    );

    let p = write_variant(dir.path(), "faces.npz", |a| {
        a.insert("f".into(), Array::i64(&[1, 3], vec![0, 1, 99_999]));
    });
    let e = load_err(&p);
    assert!(
        e.contains("faces.npz") && e.contains("`f`") && e.contains("99999"),
        "{e}"
    );

    let p = write_variant(dir.path(), "joints.npz", |a| {
        a.insert(
            "kintree_table".into(),
            Array::i64(&[2, 3], vec![-1, 0, 1, 0, 1, 2]),
        );
    });
    let e = load_err(&p);
    assert!(
        e.contains("joints.npz") && e.contains("kintree_table") && e.contains("[2, 55]"),
        "{e}"
    );

    let p = write_variant(dir.path(), "posedirs.npz", |a| {
        a.insert(
            "posedirs".into(),
            Array::f64(&[13718, 3, 7], vec![0.0; 13718 * 21]),
        );
    });
    let e = load_err(&p);
    assert!(
        e.contains("posedirs.npz") && e.contains("7 pose blend columns"),
        "{e}"
    );

    // hand PCA requested but the file's components are missing
    let p = write_variant(dir.path(), "nohands.npz", |a| {
        a.remove("hands_componentsl");
    });
    let e = BodyModel::load(
        &p,
        &LoadOptions {
            hand_pca: Some(6),
            ..LoadOptions::default()
        },
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("nohands.npz") && e.contains("hands_componentsl"),
        "{e}"
    );

    // vertex joint ids beside the model
    let p = write_variant(dir.path(), "ids.npz", |_| {});
    let ids = dir.path().join("ids.vertex_ids.json");
    std::fs::write(&ids, r#"{"nose": 1}"#).unwrap();
    let e = load_err(&p);
    assert!(
        e.contains("ids.vertex_ids.json") && e.contains("missing vertex joint `reye`"),
        "{e}"
    );
    let names = lemo_body::VERTEX_JOINT_NAMES
        .iter()
        .map(|n| format!("\"{n}\": 20000"))
        .collect::<Vec<_>>()
        .join(",");
    std::fs::write(&ids, format!("{{{names}}}")).unwrap();
    let e = load_err(&p);
    assert!(e.contains("20000") && e.contains("out of range"), "{e}");

    let e = load_err(&dir.path().join("absent.npz"));
    assert!(e.contains("absent.npz"), "{e}");
    let e = load_err(&dir.path().join("model.obj"));
    assert!(
        e.contains("model.obj") && e.contains("expected .npz"),
        "{e}"
    );
}

#[test]
fn parameter_errors() {
    let model = BodyModel::load(
        PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("../../fixtures/anny/anny_smplx55_tpose.npz"),
        &LoadOptions::default(),
    )
    .unwrap();
    let o = (Kind::Float, Device::Cpu);
    let e = model
        .forward(&BodyParams {
            betas: Some(Tensor::zeros([1, 11], o)),
            ..Default::default()
        })
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("betas") && e.contains("[1, 11]") && e.contains("≤10"),
        "{e}"
    );
    let e = model
        .forward(&BodyParams {
            body_pose: Some(Tensor::zeros([2, 63], o)),
            transl: Some(Tensor::zeros([3, 3], o)),
            ..Default::default()
        })
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("inconsistent batch sizes") && e.contains("body_pose 2"),
        "{e}"
    );
    let e = model
        .forward(&BodyParams {
            jaw_pose: Some(Tensor::full([1, 3], f64::NAN, o)),
            ..Default::default()
        })
        .unwrap_err()
        .to_string();
    assert!(e.contains("jaw_pose") && e.contains("NaN"), "{e}");
    let e = model
        .forward(&BodyParams {
            global_orient: Some(Tensor::zeros([3], o)),
            ..Default::default()
        })
        .unwrap_err()
        .to_string();
    assert!(e.contains("global_orient") && e.contains("[B, 3]"), "{e}");
}
