//! SDF grid: PROX files, trilinear sampling against torch grid_sample, mesh SDFs against analytic
//! distances.
#![allow(clippy::unwrap_used)]
// The torch reference test compares every sampling case from one Python run; kept as one scenario.
#![allow(clippy::too_many_lines)]

use glam::DVec3;
use lemo_io::{Array, read_npy, write_npy};
use lemo_scene::mesh_sdf::{MeshSdfOptions, mesh_sdf};
use lemo_scene::scenes::{Layout, SolidBox, SyntheticScene, uv_sphere};
use lemo_scene::{SceneError, SdfGrid};
use lemo_testkit::Rng;
use tch::{Device, Kind, Tensor};

fn random_grid(rng: &mut Rng) -> SdfGrid {
    let dims = [5, 6, 7];
    let values = (0..dims[0] * dims[1] * dims[2])
        .map(|_| rng.uniform_in(-1.0, 1.0) as f32)
        .collect();
    SdfGrid::new([-1.0, 0.5, -0.2], [2.0, 1.7, 3.1], dims, values).unwrap()
}

#[test]
fn python_trilinear_sampling_matches_torch_grid_sample() {
    let mut rng = Rng(7);
    let grid = random_grid(&mut rng);
    let n = 400;
    let mut pts = Vec::with_capacity(n * 3);
    for _ in 0..n {
        for a in 0..3 {
            // Mostly inside, some outside the box (border padding).
            let ext = grid.max[a] - grid.min[a];
            pts.push(rng.uniform_in(grid.min[a] - 0.2 * ext, grid.max[a] + 0.2 * ext));
        }
    }
    let weights: Vec<f64> = (0..n).map(|_| rng.uniform_in(-1.0, 1.0)).collect();
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write_npy(
        d.join("grid.npy"),
        &Array::f32(&grid.dims, grid.values.clone()),
    )
    .unwrap();
    write_npy(
        d.join("box.npy"),
        &Array::f64(&[2, 3], [grid.min, grid.max].concat()),
    )
    .unwrap();
    write_npy(d.join("points.npy"), &Array::f64(&[n, 3], pts.clone())).unwrap();
    write_npy(d.join("weights.npy"), &Array::f64(&[n], weights.clone())).unwrap();
    lemo_testkit::run_py_paths(&lemo_testkit::reference_script!("sdf_grid_sample.py"), &[d]);
    let want = read_npy(d.join("values.npy")).unwrap().to_f64().unwrap();
    let want_grad = read_npy(d.join("grad.npy")).unwrap().to_f64().unwrap();

    // tch, float64
    let sampler = grid.to_tensor(Device::Cpu, Kind::Double);
    let p = Tensor::from_slice(&pts)
        .reshape([n as i64, 3])
        .set_requires_grad(true);
    let v = sampler.sample(&p).unwrap();
    assert_eq!(v.size(), vec![n as i64]);
    (&v * Tensor::from_slice(&weights))
        .sum(Kind::Double)
        .backward();
    let got: Vec<f64> = Vec::try_from(&v).unwrap();
    let got_grad: Vec<f64> = Vec::try_from(&p.grad().reshape([-1])).unwrap();
    for i in 0..n {
        assert!(
            (got[i] - want[i]).abs() < 1e-6,
            "value {i}: {} vs {}",
            got[i],
            want[i]
        );
        // pure-Rust sampler
        let r = grid.sample([pts[3 * i], pts[3 * i + 1], pts[3 * i + 2]]);
        assert!(
            (r - want[i]).abs() < 1e-6,
            "rust value {i}: {r} vs {}",
            want[i]
        );
    }
    for i in 0..3 * n {
        assert!(
            (got_grad[i] - want_grad[i]).abs() < 1e-6,
            "grad {i}: {} vs {}",
            got_grad[i],
            want_grad[i]
        );
    }
    // libtorch's grid_sampler_3d path (used on GPUs) agrees too.
    let p2 = Tensor::from_slice(&pts)
        .reshape([n as i64, 3])
        .set_requires_grad(true);
    let v2 = sampler.sample_grid_sample(&p2).unwrap();
    (&v2 * Tensor::from_slice(&weights))
        .sum(Kind::Double)
        .backward();
    let got2: Vec<f64> = Vec::try_from(&v2).unwrap();
    let got2_grad: Vec<f64> = Vec::try_from(&p2.grad().reshape([-1])).unwrap();
    for i in 0..n {
        assert!((got2[i] - want[i]).abs() < 1e-6, "grid_sampler value {i}");
    }
    for i in 0..3 * n {
        assert!(
            (got2_grad[i] - want_grad[i]).abs() < 1e-6,
            "grid_sampler grad {i}"
        );
    }
    // The fused penetration sum equals the grid_sample formulation, value and gradient.
    let p3 = Tensor::from_slice(&pts)
        .reshape([n as i64, 3])
        .set_requires_grad(true);
    let pen = sampler.penetration_sum(&p3).unwrap();
    pen.backward();
    let p4 = Tensor::from_slice(&pts)
        .reshape([n as i64, 3])
        .set_requires_grad(true);
    let s4 = sampler.sample_grid_sample(&p4).unwrap();
    let pen4 = -s4.clamp_max(0.0).sum(Kind::Double);
    pen4.backward();
    assert!((pen.double_value(&[]) - pen4.double_value(&[])).abs() < 1e-9);
    assert!(pen.double_value(&[]) > 0.0);
    let (g3, g4): (Vec<f64>, Vec<f64>) = (
        Vec::try_from(&p3.grad().reshape([-1])).unwrap(),
        Vec::try_from(&p4.grad().reshape([-1])).unwrap(),
    );
    for i in 0..3 * n {
        assert!((g3[i] - g4[i]).abs() < 1e-9, "penetration grad {i}");
    }
    // Points shaped [T, V, 3] keep their leading shape.
    let pv = Tensor::from_slice(&pts[..24]).reshape([2, 4, 3]);
    assert_eq!(sampler.sample(&pv).unwrap().size(), vec![2, 4]);
    // float32 sampler agrees too (within float32 rounding).
    let s32 = grid.to_tensor(Device::Cpu, Kind::Float);
    let v32: Vec<f32> = Vec::try_from(
        &s32.sample(
            &Tensor::from_slice(&pts)
                .reshape([n as i64, 3])
                .to_kind(Kind::Float),
        )
        .unwrap(),
    )
    .unwrap();
    for i in 0..n {
        assert!((f64::from(v32[i]) - want[i]).abs() < 1e-5, "f32 value {i}");
    }
    // Pure-Rust gradient equals torch's for points inside the box (weights = e_i).
    for i in 0..n {
        let q = [pts[3 * i], pts[3 * i + 1], pts[3 * i + 2]];
        let inside = (0..3).all(|a| q[a] > grid.min[a] && q[a] < grid.max[a]);
        if inside {
            let g = grid.gradient(q);
            for a in 0..3 {
                assert!(
                    (g[a] * weights[i] - want_grad[3 * i + a]).abs() < 1e-6,
                    "rust gradient {i}/{a}"
                );
            }
        }
    }
}

#[test]
fn samples_sit_at_voxel_positions() {
    let mut rng = Rng(3);
    let grid = random_grid(&mut rng);
    for (i, j, k) in [(0, 0, 0), (4, 5, 6), (2, 3, 1)] {
        let p = grid.voxel_position(i, j, k);
        assert!((grid.sample(p) - f64::from(grid.values[grid.index(i, j, k)])).abs() < 1e-6);
    }
}

#[test]
fn prox_files_round_trip_and_dim_mismatch_is_an_error() {
    let mut rng = Rng(11);
    let dir = tempfile::tempdir().unwrap();
    let cube = SdfGrid::new(
        [0.0; 3],
        [1.0, 2.0, 3.0],
        [4; 3],
        (0..64).map(|_| rng.uniform_in(-1.0, 1.0) as f32).collect(),
    )
    .unwrap();
    cube.save_prox(dir.path(), "Room").unwrap();
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("Room.json")).unwrap())
            .unwrap();
    assert_eq!(json["dim"], serde_json::json!(4));
    assert_eq!(SdfGrid::load_prox(dir.path(), "Room").unwrap(), cube);
    // A flat npy (as PROX ships) reads the same.
    write_npy(
        dir.path().join("Room_sdf.npy"),
        &Array::f32(&[64], cube.values.clone()),
    )
    .unwrap();
    assert_eq!(SdfGrid::load_prox(dir.path(), "Room").unwrap(), cube);
    // dims disagree
    write_npy(
        dir.path().join("Room_sdf.npy"),
        &Array::f32(&[5, 5, 5], vec![0.0; 125]),
    )
    .unwrap();
    let err = SdfGrid::load_prox(dir.path(), "Room").unwrap_err();
    assert!(matches!(err, SceneError::DimMismatch { .. }), "{err}");
    let msg = err.to_string();
    assert!(
        msg.contains("Room.json") && msg.contains("Room_sdf.npy"),
        "{msg}"
    );
    // bad JSON fields
    std::fs::write(
        dir.path().join("Room.json"),
        r#"{"min": [0,0], "max": [1,1,1], "dim": 4}"#,
    )
    .unwrap();
    let msg = SdfGrid::load_prox(dir.path(), "Room")
        .unwrap_err()
        .to_string();
    assert!(msg.contains("Room.json") && msg.contains("`min`"), "{msg}");
    std::fs::write(
        dir.path().join("Room.json"),
        r#"{"min": [0,0,0], "max": [1,1,1]}"#,
    )
    .unwrap();
    assert!(
        SdfGrid::load_prox(dir.path(), "Room")
            .unwrap_err()
            .to_string()
            .contains("`dim`")
    );
    // NaN in the values
    std::fs::write(
        dir.path().join("Room.json"),
        r#"{"min": [0,0,0], "max": [1,1,1], "dim": 2}"#,
    )
    .unwrap();
    write_npy(
        dir.path().join("Room_sdf.npy"),
        &Array::f32(&[8], vec![0.0, 1.0, f32::NAN, 0.0, 0.0, 0.0, 0.0, 0.0]),
    )
    .unwrap();
    assert!(
        SdfGrid::load_prox(dir.path(), "Room")
            .unwrap_err()
            .to_string()
            .contains("non-finite")
    );
    // missing file
    assert!(
        SdfGrid::load_prox(dir.path(), "Nope")
            .unwrap_err()
            .to_string()
            .contains("Nope.json")
    );
}

fn max_error(grid: &SdfGrid, exact: impl Fn(DVec3) -> f64) -> (f64, usize) {
    let mut worst: f64 = 0.0;
    let mut sign_errors = 0;
    for i in 0..grid.dims[0] {
        for j in 0..grid.dims[1] {
            for k in 0..grid.dims[2] {
                let p = DVec3::from_array(grid.voxel_position(i, j, k));
                let want = exact(p);
                let got = f64::from(grid.values[grid.index(i, j, k)]);
                worst = worst.max((got - want).abs());
                if want.abs() > 1e-3 && got.signum() != want.signum() {
                    sign_errors += 1;
                }
            }
        }
    }
    (worst, sign_errors)
}

#[test]
fn box_mesh_sdf_equals_analytic_distance() {
    // Box faces fall exactly on grid planes: the jittered rays must still get the sign right.
    let b = SolidBox::new([-0.5, -0.3, -0.2], [0.5, 0.3, 0.4]);
    let dims = [33, 29, 31];
    let grid = mesh_sdf(
        &b.mesh(),
        [-1.0, -0.8, -0.7],
        [1.0, 0.8, 0.8],
        dims,
        MeshSdfOptions { threads: 2 },
    )
    .unwrap();
    let voxel = grid.spacing().iter().cloned().fold(f64::INFINITY, f64::min);
    let (worst, sign_errors) = max_error(&grid, |p| b.sdf(p));
    assert_eq!(sign_errors, 0);
    // The distance is exact (float32 storage).
    assert!(worst < 1e-5 && worst < voxel, "max error {worst}");
}

#[test]
fn sphere_mesh_sdf_equals_analytic_distance_within_one_voxel() {
    let (c, r) = ([0.1, -0.2, 0.3], 0.6);
    let mesh = uv_sphere(c, r, 48, 96);
    let report = mesh.check();
    assert!(report.is_closed_manifold(), "{report:?}");
    let dims = [40; 3];
    let grid = mesh_sdf(
        &mesh,
        [-0.9, -1.2, -0.7],
        [1.1, 0.8, 1.3],
        dims,
        MeshSdfOptions { threads: 2 },
    )
    .unwrap();
    let voxel = grid.spacing()[0];
    let cc = DVec3::from_array(c);
    let (worst, sign_errors) = max_error(&grid, |p| (p - cc).length() - r);
    assert_eq!(sign_errors, 0);
    assert!(worst < voxel, "max error {worst} >= voxel {voxel}");
    // The tessellation error of the sphere is what remains: small against the voxel.
    assert!(worst < 0.01, "max error {worst}");
    // One thread gives the same grid.
    let g1 = mesh_sdf(
        &mesh,
        [-0.9, -1.2, -0.7],
        [1.1, 0.8, 1.3],
        dims,
        MeshSdfOptions { threads: 1 },
    )
    .unwrap();
    assert_eq!(g1, grid);
}

#[test]
fn overlapping_parts_are_inside_once() {
    // Two overlapping boxes: winding 2 in the overlap still counts as inside.
    let a = SolidBox::new([-0.5, -0.5, -0.5], [0.2, 0.5, 0.5]);
    let b = SolidBox::new([-0.2, -0.3, -0.3], [0.5, 0.3, 0.3]);
    let mut mesh = a.mesh();
    mesh.append(&b.mesh());
    let grid = mesh_sdf(
        &mesh,
        [-1.0; 3],
        [1.0; 3],
        [21; 3],
        MeshSdfOptions::default(),
    )
    .unwrap();
    for i in 0..21 {
        for j in 0..21 {
            for k in 0..21 {
                let p = DVec3::from_array(grid.voxel_position(i, j, k));
                let exact = a.sdf(p).min(b.sdf(p));
                let got = f64::from(grid.values[grid.index(i, j, k)]);
                if exact.abs() > 1e-6 {
                    assert_eq!(got < 0.0, exact < 0.0, "sign at {p}");
                }
                if exact > 0.0 {
                    assert!(
                        (got - exact).abs() < 1e-5,
                        "outside distance at {p}: {got} vs {exact}"
                    );
                }
            }
        }
    }
}

#[test]
fn synthetic_scenes_build_with_consistent_mesh_and_grid() {
    for name in lemo_scene::scenes::SCENE_NAMES {
        let scene = SyntheticScene::build(name, &Layout::default()).unwrap();
        let mesh = scene.mesh();
        assert_eq!(mesh.faces.len(), 12 * scene.boxes.len());
        let grid = scene.sdf_grid(24, 0.3).unwrap();
        // Outside the union, the analytic grid equals the mesh distance.
        let bvh = lemo_scene::bvh::Bvh::build(&mesh);
        for (i, j, k) in [(3, 4, 5), (12, 12, 20), (20, 2, 23)] {
            let p = DVec3::from_array(grid.voxel_position(i, j, k));
            let g = f64::from(grid.values[grid.index(i, j, k)]);
            if g > 0.0 {
                let d = bvh.closest(p, None).unwrap().0.dist_sq.sqrt();
                assert!((g - d).abs() < 1e-5, "{name} at {p}: {g} vs {d}");
            }
        }
        // The floor top is at z = 0: just below is inside, just above outside.
        assert!(scene.sdf(DVec3::new(0.0, 0.0, -0.05)) < 0.0);
        assert!(scene.sdf(DVec3::new(0.0, 0.0, 0.05)) > 0.0);
    }
    assert!(
        SyntheticScene::build("castle", &Layout::default())
            .unwrap_err()
            .to_string()
            .contains("castle")
    );
}
