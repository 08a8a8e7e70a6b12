//! The optimisers against torch.optim (reference script tests/reference/optim_ref.py).
#![allow(clippy::unwrap_used)]

use std::path::PathBuf;

use lemo_fit::optim::{Adam, Lbfgs, LbfgsConfig};
use lemo_io::Npz;
use tch::{Kind, Tensor};

fn t(npz: &Npz, key: &str) -> Tensor {
    let a = npz.get(key).unwrap();
    let shape: Vec<i64> = a.shape.iter().map(|&d| d as i64).collect();
    Tensor::from_slice(&a.to_f64().unwrap()).reshape(shape)
}

fn reference() -> (tempfile::TempDir, Npz) {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("optim.npz");
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/reference/optim_ref.py");
    lemo_testkit::run_script(&script, &[out.as_os_str()]).expect("reference script");
    let npz = Npz::open(&out).unwrap();
    (dir, npz)
}

#[test]
fn python_adam_follows_torch_step_for_step() {
    let (_dir, r) = reference();
    adam_follows(&r, Adam::new(0.05), "adam_traj");
    // per-parameter multipliers are torch's parameter groups with their own lr
    let mut groups = Adam::new(0.05);
    groups.lr_scale = [("b".to_string(), 3.0)].into();
    adam_follows(&r, groups, "adam_groups_traj");
}

/// 30 steps of `opt` on the reference's quartic stay within 1e-12 of torch's trajectory `key`.
fn adam_follows(r: &Npz, mut opt: Adam, key: &str) {
    let a = t(r, "adam_a0").set_requires_grad(true);
    let b = t(r, "adam_b0").set_requires_grad(true);
    let target = t(r, "adam_target");
    let traj = t(r, key);
    let params: std::collections::BTreeMap<String, Tensor> = [
        ("a".to_string(), a.shallow_clone()),
        ("b".to_string(), b.shallow_clone()),
    ]
    .into();
    for i in 0..30 {
        Adam::zero_grad(&params);
        let loss = (&a - &target).pow_tensor_scalar(4).sum(Kind::Double)
            + b.square().sum(Kind::Double) * a.sum(Kind::Double).square();
        loss.backward();
        opt.update(&params);
        let now = Tensor::cat(&[a.detach().reshape([-1]), b.detach().reshape([-1])], 0);
        let err = (now - traj.get(i)).abs().max().double_value(&[]);
        assert!(err < 1e-12, "{key}, step {i}: {err:e}");
    }
}

#[test]
fn python_lbfgs_reaches_torchs_solutions() {
    let (_dir, r) = reference();
    // Rosenbrock from (−1.2, 1)
    let x = Tensor::from_slice(&[-1.2f64, 1.0]).set_requires_grad(true);
    let params = [x.shallow_clone()];
    let mut opt = Lbfgs::new(LbfgsConfig {
        max_iter: 200,
        ..LbfgsConfig::default()
    });
    let mut closure = || {
        let mut g = x.grad();
        if g.defined() {
            let _ = g.zero_();
        }
        let (x0, x1) = (x.get(0), x.get(1));
        let loss = (-&x0 + 1.0).square() + (x1 - x0.square()).square() * 100.0;
        loss.backward();
        Ok(loss.double_value(&[]))
    };
    opt.step(&params, &mut closure).unwrap();
    let want = t(&r, "rosen_x");
    let err = (x.detach() - &want).abs().max().double_value(&[]);
    assert!(
        err < 1e-6,
        "rosenbrock: {:?} vs {:?}",
        Vec::<f64>::try_from(x.detach()).unwrap(),
        Vec::<f64>::try_from(&want).unwrap()
    );
    // both stop on the loss-change tolerance (1e-9), i.e. within ~1e-4 of the optimum (1, 1)
    assert!((x.double_value(&[0]) - 1.0).abs() < 1e-4 && (x.double_value(&[1]) - 1.0).abs() < 1e-4);
    assert!(opt.evals < 250, "{} evaluations", opt.evals);

    // least squares: the normal-equation solution
    let a = t(&r, "ls_A");
    let y = t(&r, "ls_y");
    let w = Tensor::zeros([8], (Kind::Double, tch::Device::Cpu)).set_requires_grad(true);
    let params = [w.shallow_clone()];
    let mut opt = Lbfgs::new(LbfgsConfig {
        max_iter: 100,
        ..LbfgsConfig::default()
    });
    let mut closure = || {
        let mut g = w.grad();
        if g.defined() {
            let _ = g.zero_();
        }
        let loss = (a.matmul(&w) - &y).square().sum(Kind::Double);
        loss.backward();
        Ok(loss.double_value(&[]))
    };
    opt.step(&params, &mut closure).unwrap();
    let err = (w.detach() - t(&r, "ls_w")).abs().max().double_value(&[]);
    assert!(err < 1e-8, "least squares: {err:e}");
}

#[test]
fn lbfgs_reports_a_non_finite_objective() {
    let x = Tensor::from_slice(&[1.0f64]).set_requires_grad(true);
    let params = [x.shallow_clone()];
    let mut opt = Lbfgs::new(LbfgsConfig::default());
    let mut closure = || Ok(f64::NAN);
    let e = opt.step(&params, &mut closure).unwrap_err().to_string();
    assert!(e.contains("not finite"), "{e}");
}

#[test]
fn adam_rolls_back_and_halves_the_step_after_a_non_finite_loss() {
    use lemo_fit::optim::{MAX_NAN_RETRIES, adam_with_rollback};
    use std::collections::BTreeMap;
    // minimise (x - 3)²; the loss is NaN wherever x > 6, which Adam's first step of 8 from 0
    // overshoots and a step of 4 does not
    let x = Tensor::from_slice(&[0.0f64]).set_requires_grad(true);
    let named: BTreeMap<String, Tensor> = [("x".to_string(), x.shallow_clone())].into();
    let mut eval = |_: usize| -> lemo_fit::Result<f64> {
        let v = x.double_value(&[0]);
        if v > 6.0 {
            return Ok(f64::NAN);
        }
        let e = (&x - 3.0).square().sum(tch::Kind::Double);
        e.backward();
        Ok(e.double_value(&[]))
    };
    let out = adam_with_rollback(
        lemo_fit::optim::Adam::new(8.0),
        &named,
        40,
        &|_| 8.0,
        &mut eval,
        &mut |_| {},
        &|it| format!("it {it}"),
    )
    .unwrap();
    assert_eq!((out.retries, out.lr_scale), (1, 0.5), "{out:?}");
    let v = x.double_value(&[0]);
    assert!(v.is_finite() && v <= 6.0, "x = {v}");
    // a loss that is never finite fails, naming the step, after the bounded retries
    let y = Tensor::from_slice(&[0.0f64]).set_requires_grad(true);
    let named: BTreeMap<String, Tensor> = [("y".to_string(), y.shallow_clone())].into();
    let mut calls = 0;
    let mut bad = |it: usize| -> lemo_fit::Result<f64> {
        calls += 1;
        if it == 0 {
            let e = (&y - 1.0).square().sum(tch::Kind::Double);
            e.backward();
            return Ok(e.double_value(&[]));
        }
        Ok(f64::INFINITY)
    };
    let e = adam_with_rollback(
        lemo_fit::optim::Adam::new(0.1),
        &named,
        5,
        &|_| 0.1,
        &mut bad,
        &mut |_| {},
        &|it| format!("window 7, iteration {it}"),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("window 7, iteration 1"), "{e}");
    assert_eq!(calls, 2 + MAX_NAN_RETRIES);
}

/// A non-finite objective during an L-BFGS step (Stage 1) is rolled back with a halved learning
/// rate instead of ending the fit: f(x) = (x − 1)² is NaN for x ≥ 2; from x = 0 the first trial
/// step reaches x = lr, so lr 4 and 2 land in the NaN region and lr 1 lands on the minimum.
#[test]
fn lbfgs_rolls_back_a_non_finite_step() {
    let x = Tensor::from_slice(&[0.0f64]).set_requires_grad(true);
    let params = vec![x.shallow_clone()];
    let mut closure = || -> lemo_fit::Result<f64> {
        let mut g = x.grad();
        if g.defined() {
            let _ = g.zero_();
        }
        let v = x.double_value(&[0]);
        let loss = (&x - 1.0).square().sum(Kind::Double);
        loss.backward();
        Ok(if v >= 2.0 {
            f64::NAN
        } else {
            loss.double_value(&[])
        })
    };
    let cfg = LbfgsConfig {
        lr: 4.0,
        max_iter: 5,
        ..LbfgsConfig::default()
    };
    let out = lemo_fit::optim::lbfgs_with_rollback(&params, &cfg, 5, &mut closure, "test").unwrap();
    assert_eq!(out.retries, 2, "{out:?}");
    assert_eq!(out.lr_scale, 0.25);
    assert!(
        (x.double_value(&[0]) - 1.0).abs() < 1e-6,
        "{}",
        x.double_value(&[0])
    );
    // always NaN: the error names the objective after the bounded retries
    let mut nan = || -> lemo_fit::Result<f64> { Ok(f64::NAN) };
    let e = lemo_fit::optim::lbfgs_with_rollback(&params, &cfg, 5, &mut nan, "frame 3")
        .unwrap_err()
        .to_string();
    assert!(e.contains("frame 3") && e.contains("roll-backs"), "{e}");
}
