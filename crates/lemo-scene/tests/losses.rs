//! Every loss and its gradient against the PyTorch reference (tests/reference/losses_ref.py).
#![allow(clippy::unwrap_used)]
// The reference test checks every loss in one pass over one Python run; kept as one scenario.
#![allow(clippy::too_many_lines)]

use glam::DVec3;
use lemo_io::{Array, read_npy, write_npy};
use lemo_scene::SdfGrid;
use lemo_scene::losses::*;
use lemo_testkit::Rng;
use tch::{Device, Kind, Tensor};

const T: usize = 6;
const V: usize = 40;
const J: usize = 12;

struct Inputs {
    grid: SdfGrid,
    verts: Vec<f64>,
    joints: Vec<f64>,
    fric_ids: Vec<i64>,
    parts: Vec<Vec<i64>>,
    labels: Vec<f64>,
    faces: Vec<i64>,
    contact_ids: Vec<i64>,
    scene_pts: Vec<DVec3>,
    scene_nrm: Vec<DVec3>,
}

fn make_inputs(seed: u64) -> Inputs {
    let mut r = Rng(seed);
    let dims = [6, 7, 5];
    let values = (0..6 * 7 * 5)
        .map(|_| r.uniform_in(-0.05, 0.05) as f32)
        .collect();
    let grid = SdfGrid::new([0.0, 0.0, 0.0], [1.0, 1.2, 0.8], dims, values).unwrap();
    // Random walks: ~1 cm per frame, so speeds straddle the thresholds.
    let mut verts = vec![0.0; T * V * 3];
    for v in 0..V {
        let mut p = [
            r.uniform_in(0.1, 0.9),
            r.uniform_in(0.1, 1.1),
            r.uniform_in(0.1, 0.7),
        ];
        for t in 0..T {
            for a in 0..3 {
                p[a] += r.uniform_in(-0.012, 0.012);
                verts[(t * V + v) * 3 + a] = p[a];
            }
        }
    }
    let mut joints = vec![0.0; T * J * 3];
    for j in 0..J {
        let mut p = [
            r.uniform_in(-1.0, 1.0),
            r.uniform_in(-1.0, 1.0),
            r.uniform_in(0.0, 0.2),
        ];
        for t in 0..T {
            for a in 0..3 {
                p[a] += r.uniform_in(-0.01, 0.01);
                joints[(t * J + j) * 3 + a] = p[a];
            }
        }
    }
    let fric_ids: Vec<i64> = (0..V as i64).filter(|i| i % 3 != 1).collect();
    let parts = vec![
        vec![0, 1, 2, 3, 4],
        vec![5, 6, 7],
        vec![8, 9, 10, 11, 12, 13],
        vec![20, 21, 22],
    ];
    let labels = (0..(T - 1) * 4)
        .map(|_| {
            if r.uniform_in(0.0, 1.0) < 0.7 {
                1.0
            } else {
                0.0
            }
        })
        .collect();
    let mut faces = Vec::new();
    for _ in 0..60 {
        let a = (r.next_u64() % V as u64) as i64;
        let b = (a + 1 + (r.next_u64() % (V as u64 - 2)) as i64) % V as i64;
        let mut c = (r.next_u64() % V as u64) as i64;
        while c == a || c == b {
            c = (c + 1) % V as i64;
        }
        faces.extend_from_slice(&[a, b, c]);
    }
    let contact_ids = (0..V as i64).filter(|i| i % 2 == 0).collect();
    let scene_pts = (0..150)
        .map(|_| {
            DVec3::new(
                r.uniform_in(0.0, 1.0),
                r.uniform_in(0.0, 1.2),
                r.uniform_in(0.0, 0.8),
            )
        })
        .collect();
    let scene_nrm = (0..150)
        .map(|_| {
            DVec3::new(
                r.uniform_in(-1.0, 1.0),
                r.uniform_in(-1.0, 1.0),
                r.uniform_in(-1.0, 1.0),
            )
            .normalize()
        })
        .collect();
    Inputs {
        grid,
        verts,
        joints,
        fric_ids,
        parts,
        labels,
        faces,
        contact_ids,
        scene_pts,
        scene_nrm,
    }
}

fn flat(v: &[DVec3]) -> Vec<f64> {
    v.iter().flat_map(|p| p.to_array()).collect()
}

fn compare(dir: &std::path::Path, name: &str, val: &Tensor, x: &Tensor) {
    let want = read_npy(dir.join(format!("{name}_val.npy")))
        .unwrap()
        .to_f64()
        .unwrap()[0];
    let want_g = read_npy(dir.join(format!("{name}_grad.npy")))
        .unwrap()
        .to_f64()
        .unwrap();
    let _ = x.grad().f_zero_();
    val.backward();
    let got = val.double_value(&[]);
    assert!(
        (got - want).abs() <= 1e-5 * want.abs().max(1.0),
        "{name}: value {got} vs reference {want}"
    );
    let g: Vec<f64> = Vec::try_from(&x.grad().reshape([-1])).unwrap();
    assert_eq!(g.len(), want_g.len());
    let scale = want_g.iter().fold(1.0f64, |m, v| m.max(v.abs()));
    for (i, (a, b)) in g.iter().zip(&want_g).enumerate() {
        assert!(
            (a - b).abs() <= 1e-5 * scale,
            "{name}: grad[{i}] {a} vs reference {b}"
        );
    }
}

#[test]
fn python_losses_and_gradients_match_pytorch_reference() {
    for seed in [1u64, 2] {
        let inp = make_inputs(seed);
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        let pen = PenetrationConfig { weight: 0.003 };
        let fric = FrictionConfig::lemo_s2();
        let foot = FootContactConfig {
            weight: 0.1,
            speed_threshold_mps: 0.1,
            fps: 30.0,
        };
        let heur = HeuristicFootConfig {
            weight: 0.7,
            floor_z_m: 0.02,
            joint_ids: vec![1, 3, 4, 7, 10],
            ..Default::default()
        };
        let cont = ContactConfig {
            weight: 2.0,
            rho_m: 0.05,
            angle_deg: 45.0,
            max_distance_m: 0.15,
        };
        write_npy(
            d.join("grid.npy"),
            &Array::f32(&inp.grid.dims, inp.grid.values.clone()),
        )
        .unwrap();
        write_npy(
            d.join("box.npy"),
            &Array::f64(&[2, 3], [inp.grid.min, inp.grid.max].concat()),
        )
        .unwrap();
        write_npy(
            d.join("verts.npy"),
            &Array::f64(&[T, V, 3], inp.verts.clone()),
        )
        .unwrap();
        write_npy(
            d.join("joints.npy"),
            &Array::f64(&[T, J, 3], inp.joints.clone()),
        )
        .unwrap();
        write_npy(
            d.join("fric_ids.npy"),
            &Array::i64(&[inp.fric_ids.len()], inp.fric_ids.clone()),
        )
        .unwrap();
        for (k, p) in inp.parts.iter().enumerate() {
            write_npy(
                d.join(format!("part{k}.npy")),
                &Array::i64(&[p.len()], p.clone()),
            )
            .unwrap();
        }
        write_npy(
            d.join("labels.npy"),
            &Array::f64(&[T - 1, 4], inp.labels.clone()),
        )
        .unwrap();
        write_npy(
            d.join("faces.npy"),
            &Array::i64(&[inp.faces.len() / 3, 3], inp.faces.clone()),
        )
        .unwrap();
        write_npy(
            d.join("contact_ids.npy"),
            &Array::i64(&[inp.contact_ids.len()], inp.contact_ids.clone()),
        )
        .unwrap();
        write_npy(
            d.join("scene_pts.npy"),
            &Array::f64(&[inp.scene_pts.len(), 3], flat(&inp.scene_pts)),
        )
        .unwrap();
        write_npy(
            d.join("scene_nrm.npy"),
            &Array::f64(&[inp.scene_nrm.len(), 3], flat(&inp.scene_nrm)),
        )
        .unwrap();
        let cfg = serde_json::json!({
            "pen_w": pen.weight, "fric_thresh": fric.contact_threshold_m, "fric_min_speed": fric.tangent_min_speed_m_per_frame,
            "fric_wt": fric.tangent_weight, "fric_wn": fric.normal_weight, "fps": foot.fps, "foot_thresh": foot.speed_threshold_mps,
            "foot_w": foot.weight, "heur_ids": heur.joint_ids, "heur_floor": heur.floor_z_m, "heur_height": heur.height_threshold_m,
            "heur_speed": heur.speed_threshold_mps, "heur_w": heur.weight, "contact_angle": cont.angle_deg,
            "contact_maxd": cont.max_distance_m, "contact_rho": cont.rho_m, "contact_w": cont.weight,
        });
        std::fs::write(d.join("cfg.json"), cfg.to_string()).unwrap();
        lemo_testkit::run_py_paths(&lemo_testkit::reference_script!("losses_ref.py"), &[d]);

        let sdf = inp.grid.to_tensor(Device::Cpu, Kind::Double);
        let x = Tensor::from_slice(&inp.verts)
            .reshape([T as i64, V as i64, 3])
            .set_requires_grad(true);
        let ids = Tensor::from_slice(&inp.fric_ids);
        compare(d, "pen", &penetration(&sdf, &x, &pen).unwrap(), &x);
        let fr = friction(&sdf, &x, &ids, &fric).unwrap();
        // The masks select something in these inputs (otherwise the test would be weak).
        assert!(
            fr.tangent.double_value(&[]) > 0.0 && fr.normal.double_value(&[]) > 0.0,
            "seed {seed}"
        );
        compare(d, "fric_t", &fr.tangent, &x);
        compare(
            d,
            "fric_n",
            &friction(&sdf, &x, &ids, &fric).unwrap().normal,
            &x,
        );
        let parts: Vec<Tensor> = inp.parts.iter().map(|p| Tensor::from_slice(p)).collect();
        let labels = Tensor::from_slice(&inp.labels).reshape([T as i64 - 1, 4]);
        let f = foot_contact(&x, &parts, &labels, &foot).unwrap();
        assert!(f.double_value(&[]) > 0.0);
        compare(d, "foot", &f, &x);
        let jx = Tensor::from_slice(&inp.joints)
            .reshape([T as i64, J as i64, 3])
            .set_requires_grad(true);
        let h = heuristic_foot(&jx, &heur).unwrap();
        assert!(h.double_value(&[]) > 0.0);
        compare(d, "heur", &h, &jx);
        let scene = ContactScene::new(inp.scene_pts.clone(), inp.scene_nrm.clone()).unwrap();
        let faces = Tensor::from_slice(&inp.faces).reshape([-1, 3]);
        let c = contact(
            &x,
            &faces,
            &Tensor::from_slice(&inp.contact_ids),
            &scene,
            &cont,
        )
        .unwrap();
        assert!(c.double_value(&[]) > 0.0);
        compare(d, "contact", &c, &x);
    }
}

#[test]
fn losses_reject_bad_shapes_and_configs() {
    let inp = make_inputs(3);
    let sdf = inp.grid.to_tensor(Device::Cpu, Kind::Double);
    let x = Tensor::from_slice(&inp.verts).reshape([T as i64, V as i64, 3]);
    let bad_ids = Tensor::from_slice(&[0i64, V as i64]);
    assert!(
        friction(&sdf, &x, &bad_ids, &FrictionConfig::lemo_s3())
            .unwrap_err()
            .to_string()
            .contains("outside")
    );
    assert!(
        friction(
            &sdf,
            &x.reshape([-1, 3]),
            &Tensor::from_slice(&[0i64]),
            &FrictionConfig::lemo_s3()
        )
        .is_err()
    );
    assert!(
        penetration(&sdf, &x, &PenetrationConfig { weight: f64::NAN })
            .unwrap_err()
            .to_string()
            .contains("weight")
    );
    let labels = Tensor::zeros([T as i64, 4], (Kind::Double, Device::Cpu));
    let parts: Vec<Tensor> = (0..4).map(|_| Tensor::from_slice(&[0i64])).collect();
    assert!(
        foot_contact(&x, &parts, &labels, &FootContactConfig::default())
            .unwrap_err()
            .to_string()
            .contains("labels")
    );
    assert!(
        sdf.sample(&Tensor::zeros([4, 2], (Kind::Double, Device::Cpu)))
            .is_err()
    );
    assert!(ContactScene::new(vec![], vec![]).is_err());
    let heur = HeuristicFootConfig {
        joint_ids: vec![99],
        ..Default::default()
    };
    assert!(
        heuristic_foot(
            &Tensor::zeros([3, 5, 3], (Kind::Double, Device::Cpu)),
            &heur
        )
        .is_err()
    );
}

#[test]
fn empty_selections_give_zero_loss_and_finite_gradients() {
    // A body hovering 1 m above a floor: no penetration, no contact, no friction.
    let floor = lemo_scene::scenes::SyntheticScene::build("floor", &Default::default()).unwrap();
    let grid = floor.sdf_grid(16, 0.5).unwrap();
    let sdf = grid.to_tensor(Device::Cpu, Kind::Float);
    let x =
        (Tensor::rand([5, 30, 3], (Kind::Float, Device::Cpu)) * 0.2 + 1.0).set_requires_grad(true);
    let ids = Tensor::arange(30, (Kind::Int64, Device::Cpu));
    let pen = penetration(&sdf, &x, &PenetrationConfig::default()).unwrap();
    let fr = friction(&sdf, &x, &ids, &FrictionConfig::lemo_s2()).unwrap();
    let total = pen + fr.normal + fr.tangent;
    assert_eq!(total.double_value(&[]), 0.0);
    total.backward();
    let g: Vec<f32> = Vec::try_from(&x.grad().reshape([-1])).unwrap();
    assert!(g.iter().all(|v| *v == 0.0));
    // Static vertices exactly on the contact set: zero tangent speed must not give NaN gradients.
    let y = Tensor::zeros([4, 3, 3], (Kind::Float, Device::Cpu)).set_requires_grad(true);
    let fr = friction(
        &sdf,
        &y,
        &Tensor::from_slice(&[0i64, 1, 2]),
        &FrictionConfig::lemo_s2(),
    )
    .unwrap();
    (fr.normal + fr.tangent).backward();
    let g: Vec<f32> = Vec::try_from(&y.grad().reshape([-1])).unwrap();
    assert!(g.iter().all(|v| v.is_finite()));
}
