//! Where the time of a forward + backward pass goes (B = 100, Anny), for tuning.
//! usage: cargo run --release -p lemo-body --example profile_body -- MODEL.npz
use std::time::Instant;

use lemo_body::{BodyModel, BodyParams, LoadOptions};
use tch::{Device, Kind, Tensor};

fn main() {
    tch::set_num_threads(2);
    let path = std::env::args().nth(1).expect("model path");
    let model = BodyModel::load(&path, &LoadOptions::default()).expect("load");
    let o = (Kind::Float, Device::Cpu);
    let b = 100;
    let bp = (Tensor::randn([b, 63], o) * 0.3).set_requires_grad(true);
    let go = (Tensor::randn([b, 3], o) * 0.3).set_requires_grad(true);
    let betas = Tensor::randn([b, 10], o).set_requires_grad(true);
    let run = |grad: bool| {
        let p = BodyParams {
            betas: Some(betas.shallow_clone()),
            body_pose: Some(bp.shallow_clone()),
            global_orient: Some(go.shallow_clone()),
            ..Default::default()
        };
        let t0 = Instant::now();
        let out = model.forward(&p).expect("forward");
        let loss = out.vertices.square().sum(Kind::Float) + out.joints.square().sum(Kind::Float);
        let _ = loss.double_value(&[]);
        let t1 = Instant::now();
        if grad {
            loss.backward();
        }
        let t2 = Instant::now();
        ((t1 - t0).as_secs_f64() * 1e3, (t2 - t1).as_secs_f64() * 1e3)
    };
    for _ in 0..2 {
        run(true);
    }
    let mut f = 0.0;
    let mut bw = 0.0;
    for _ in 0..10 {
        let (a, c) = run(true);
        f += a;
        bw += c;
    }
    println!("forward {:.1} ms, backward {:.1} ms", f / 10.0, bw / 10.0);
    let t0 = Instant::now();
    for _ in 0..10 {
        tch::no_grad(|| run(false));
    }
    println!(
        "forward (no grad) {:.1} ms",
        t0.elapsed().as_secs_f64() * 100.0
    );
}
