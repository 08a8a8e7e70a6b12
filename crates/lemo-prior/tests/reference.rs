//! Reference tests: the Rust networks, losses, Adam step, rotations and E_smooth against the PyTorch
//! re-expression in `tests/reference/nets_ref.py` (run with `$LEMO_PYTHON`).
#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::Command;

use lemo_prior::checkpoint::NamedTensors;
use lemo_prior::energy::SmoothEnergy;
use lemo_prior::nets::{InfillAe, SmoothPrior, VPoserV1};
use lemo_prior::train::{Adam, infill_loss, smooth_loss, trainable};
use tch::nn::VarStore;
use tch::{Device, Tensor};

fn lemo_dir() -> PathBuf {
    lemo_testkit::lemo_fixtures()
}

fn run_ref(args: &[&str]) -> NamedTensors {
    let py = lemo_testkit::python().expect("the set-up venv's python (torch + numpy)");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/reference/nets_ref.py");
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("ref.npz");
    let status = Command::new(py)
        .arg(&script)
        .args(args)
        .arg(&out)
        .status()
        .expect("running the python reference");
    assert!(status.success(), "reference script failed: {args:?}");
    NamedTensors::read(&out).expect("reading reference output")
}

fn rel_err(a: &Tensor, b: &Tensor) -> f64 {
    assert_eq!(a.size(), b.size(), "shape");
    let a = a.to_kind(tch::Kind::Double);
    let b = b.to_kind(tch::Kind::Double);
    let diff = (&a - &b).abs().max().double_value(&[]);
    let scale = b.abs().max().double_value(&[]).max(1e-30);
    diff / scale
}

fn get<'a>(nt: &'a NamedTensors, k: &str) -> &'a Tensor {
    nt.get(k)
        .unwrap_or_else(|| panic!("reference output lacks {k}"))
}

/// Loads reference tensors named `<prefix><param>` into `vs`.
fn load_prefixed(vs: &mut VarStore, nt: &NamedTensors, prefix: &str) {
    let sub = NamedTensors {
        paths: nt.paths.clone(),
        tensors: nt.with_prefix(prefix),
        metadata: Default::default(),
    };
    sub.load_into(vs, "test", |_| false)
        .expect("loading reference weights");
}

fn check_step(
    vs: &VarStore,
    nt: &NamedTensors,
    loss: &lemo_prior::train::Loss,
    names: &[&str],
    tol: f64,
) {
    let ref_loss = get(nt, "train.loss");
    for (i, (name, v)) in loss.values().iter().enumerate() {
        let r = ref_loss.double_value(&[i as i64]);
        let rel = (v - r).abs() / r.abs().max(1e-30);
        assert!(
            rel < tol,
            "{} {name}: rust {v} vs torch {r} (rel {rel:e})",
            names[0]
        );
    }
    let params = trainable(vs);
    let before: std::collections::BTreeMap<String, Tensor> = params
        .iter()
        .map(|(k, t)| (k.clone(), t.detach().copy()))
        .collect();
    Adam::zero_grad(&params);
    loss.total.backward();
    let mut max_g = 0.0f64;
    for (k, p) in &params {
        let e = rel_err(&p.grad(), get(nt, &format!("grad.{k}")));
        max_g = max_g.max(e);
        assert!(e < tol, "{} gradient of {k}: rel err {e:e}", names[0]);
    }
    let mut adam = Adam::new(1e-4);
    adam.update(&params);
    let mut max_p = 0.0f64;
    for (k, p) in &params {
        let after = get(nt, &format!("after.{k}"));
        let e = rel_err(p, after);
        max_p = max_p.max(e);
        assert!(
            e < tol,
            "{} parameter {k} after Adam: rel err {e:e}",
            names[0]
        );
        // the update itself (≈ lr per entry) must match too, to 1% of lr
        let d = (p.detach() - &before[k]) - (after - &before[k]);
        let md = d.abs().max().double_value(&[]);
        assert!(
            md < 1e-6,
            "{} Adam update of {k} differs by {md:e}",
            names[0]
        );
    }
    eprintln!(
        "{}: max rel err gradients {max_g:e}, parameters {max_p:e}",
        names[0]
    );
}

#[test]
fn python_smoothness_prior_matches_pytorch_with_lemo_weights() {
    tch::set_num_threads(2);
    let wdir = lemo_dir().join("smooth_prior");
    let nt = run_ref(&["smooth", wdir.to_str().expect("utf-8 path")]);
    let mut vs = VarStore::new(Device::Cpu);
    let prior = SmoothPrior::new(&vs.root(), 64).expect("net");
    lemo_prior::checkpoint::load_var_store(
        &mut vs,
        &[
            wdir.join("Enc_last_model.safetensors"),
            wdir.join("Dec_last_model.safetensors"),
        ],
        "smooth",
    )
    .expect("LEMO weights load");
    assert_eq!(lemo_prior::nets::num_parameters(&vs), 286_560 + 249_579);
    for case in ["real", "odd"] {
        let x = get(&nt, &format!("{case}.x"));
        let (rec, z) = tch::no_grad(|| prior.forward(x)).expect("forward");
        let ez = rel_err(&z, get(&nt, &format!("{case}.z")));
        let er = rel_err(&rec, get(&nt, &format!("{case}.rec")));
        eprintln!("smooth {case} {:?}: rel err z {ez:e}, rec {er:e}", x.size());
        assert!(ez < 1e-5 && er < 1e-5, "smooth {case}: z {ez:e} rec {er:e}");
    }
    let loss = smooth_loss(&prior, get(&nt, "train.x")).expect("loss");
    check_step(&vs, &nt, &loss, &["smooth"], 1e-5);
}

#[test]
fn python_infilling_prior_matches_pytorch_with_random_weights() {
    tch::set_num_threads(2);
    let nt = run_ref(&["infill"]);
    let mut vs = VarStore::new(Device::Cpu);
    let ae = InfillAe::new(&vs.root());
    assert_eq!(lemo_prior::nets::num_parameters(&vs), 4_114_219);
    load_prefixed(&mut vs, &nt, "init.");
    for case in ["real", "odd"] {
        let x = get(&nt, &format!("{case}.x"));
        let rec = tch::no_grad(|| ae.forward(x)).expect("forward");
        let er = rel_err(&rec, get(&nt, &format!("{case}.rec")));
        let (z, _) = tch::no_grad(|| ae.enc.forward(x)).expect("encode");
        let ez = rel_err(&z, get(&nt, &format!("{case}.z")));
        eprintln!("infill {case} {:?}: rel err z {ez:e}, rec {er:e}", x.size());
        assert!(ez < 1e-5 && er < 1e-5, "infill {case}: z {ez:e} rec {er:e}");
    }
    let loss = infill_loss(
        &ae,
        get(&nt, "train.x"),
        get(&nt, "train.y"),
        lemo_prior::train::INFILL_WEIGHTS[2],
    )
    .expect("loss");
    check_step(&vs, &nt, &loss, &["infill"], 1e-5);
}

#[test]
fn python_vposer_v1_matches_pytorch() {
    tch::set_num_threads(2);
    let nt = run_ref(&["vposer"]);
    let mut vs = VarStore::new(Device::Cpu);
    let vp = VPoserV1::new(&vs.root());
    load_prefixed(&mut vs, &nt, "init.");
    let dec = tch::no_grad(|| vp.decode(get(&nt, "z"))).expect("decode");
    let em = rel_err(&dec.matrot, get(&nt, "matrot"));
    assert!(em < 1e-5, "matrot rel err {em:e}");
    // axis-angle from the quaternion route vs the reference's log map (f64), where the log map is
    // well conditioned (angle < 3.0 rad); everywhere: Rodrigues(aa) gives the matrix back, angle <= π
    let aa = dec.body_pose.reshape([7, 21, 3]).to_kind(tch::Kind::Double);
    let ref_aa = get(&nt, "aa")
        .reshape([7, 21, 3])
        .to_kind(tch::Kind::Double);
    let ang = ref_aa.norm_scalaropt_dim(2.0, [-1], false);
    let ok = ang.lt(3.0).unsqueeze(-1).to_kind(tch::Kind::Double);
    let ea = ((&aa - &ref_aa) * &ok).abs().max().double_value(&[]);
    assert!(
        ok.sum(tch::Kind::Double).double_value(&[]) > 100.0,
        "too few generic rotations"
    );
    assert!(ea < 1e-4, "axis-angle max abs err {ea:e}");
    let back = lemo_body::rotation::axis_angle_to_matrix(&aa);
    let eb = (&back - dec.matrot.to_kind(tch::Kind::Double))
        .abs()
        .max()
        .double_value(&[]);
    assert!(eb < 1e-5, "Rodrigues(aa) vs matrot {eb:e}");
    let max_ang = aa
        .norm_scalaropt_dim(2.0, [-1], false)
        .max()
        .double_value(&[]);
    assert!(
        max_ang <= std::f64::consts::PI + 1e-6,
        "angle {max_ang} > π"
    );
    let (mu, sigma) = tch::no_grad(|| vp.encode(get(&nt, "pose"), false)).expect("encode");
    let (e_mu, e_s) = (
        rel_err(&mu, get(&nt, "mu")),
        rel_err(&sigma, get(&nt, "sigma")),
    );
    eprintln!("vposer: matrot {em:e}, aa {ea:e}, rodrigues {eb:e}, mu {e_mu:e}, sigma {e_s:e}");
    assert!(
        e_mu < 1e-5 && e_s < 1e-5,
        "encoder: mu {e_mu:e} sigma {e_s:e}"
    );
}

#[test]
fn python_e_smooth_matches_pytorch_pipeline_with_lemo_encoder() {
    tch::set_num_threads(2);
    let lemo = lemo_dir();
    let wdir = lemo.join("smooth_prior");
    let stats = lemo.join("preprocess_stats/preprocess_stats_smooth_withHand_global_markers.npz");
    let nt = run_ref(&[
        "energy",
        wdir.to_str().expect("utf-8"),
        stats.to_str().expect("utf-8"),
    ]);
    let energy = SmoothEnergy::load(
        &[wdir.join("Enc_last_model.safetensors")],
        &stats,
        Device::Cpu,
    )
    .expect("load");
    let markers = get(&nt, "markers").detach().copy().set_requires_grad(true);
    let e = energy.energy(&markers, get(&nt, "joints")).expect("energy");
    let ev = e.double_value(&[]);
    let er = get(&nt, "e_smooth").double_value(&[]);
    let rel = (ev - er).abs() / er;
    e.backward();
    let eg = rel_err(&markers.grad(), get(&nt, "grad"));
    eprintln!("E_smooth rust {ev:e} torch {er:e} (rel {rel:e}); gradient rel err {eg:e}");
    assert!(rel < 1e-5, "E_smooth {ev} vs {er}");
    assert!(eg < 1e-4, "gradient rel err {eg:e}");
}
