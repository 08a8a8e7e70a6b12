//! (Test support, shared by `tests/objective_reference.rs` and `examples/bench_stage2.rs`.)
//! Export of an objective evaluation's inputs for an external reference implementation (the
//! project's PyTorch reference, `tests/reference/objective_ref.py`, used by the reference test and
//! by `examples/bench_stage2.rs`): the parameters, keypoints, camera, scene SDF, vertex sets,
//! infilling targets and, per case, the term weights as JSON.
#![allow(dead_code)]

use std::path::Path;

use lemo_io::{Array, NpzWriter};
use serde_json::json;
use tch::{Kind, Tensor};

use lemo_fit::objective::{DataTerm, InfillTargets, Weights};
use lemo_fit::params::{MotionParams, PARAM_NAMES, PoseParam};
use lemo_fit::{FitError, Problem, Result};

fn arr(t: &Tensor) -> Result<Array> {
    let s: Vec<usize> = t.size().iter().map(|&d| d as usize).collect();
    Ok(match t.kind() {
        Kind::Int64 => Array::i64(&s, Vec::try_from(&t.reshape([-1]))?),
        _ => Array::f64(
            &s,
            Vec::try_from(&t.detach().to_kind(Kind::Double).reshape([-1]))?,
        ),
    })
}

fn weights_json(w: &Weights, used: &[usize]) -> serde_json::Value {
    json!({
        "data": w.data,
        "data_term": match w.data_term { DataTerm::Gmof { .. } => "gmof", DataTerm::L1Mean => "l1" },
        "rho": match w.data_term { DataTerm::Gmof { rho_px } => rho_px, DataTerm::L1Mean => 0.0 },
        "kp_weights": used.iter().map(|&k| w.keypoint_weights[k]).collect::<Vec<_>>(),
        "pose": w.pose, "shape": w.shape, "hand": w.hand, "expression": w.expression, "jaw": w.jaw, "bend": w.bend,
        "penetration": w.penetration,
        "friction": w.friction.map(|f| json!({"normal": f.normal_weight, "tangent": f.tangent_weight, "threshold": f.contact_threshold_m, "min_speed": f.tangent_min_speed_m_per_frame})),
        "smooth": w.smooth,
        "infill_rec": w.infill_rec,
        "infill_contact": w.infill_contact.map(|f| json!({"weight": f.weight, "threshold": f.speed_threshold_mps, "fps": f.fps})),
    })
}

/// Writes `path` (an `.npz`) for the cases `(name, weights, infilling targets)`, all evaluated at
/// `p` (axis-angle body pose; the PROX contact term is not exported). Every case must weight the
/// same keypoint slots; at most one set of infilling targets is exported.
pub fn write_case(
    problem: &Problem,
    p: &MotionParams,
    cases: &[(&str, &Weights, Option<&InfillTargets>)],
    smooth_dir: &Path,
    smooth_stats: &Path,
    path: &Path,
) -> Result<()> {
    let bad = |m: &str| FitError::Config {
        field: "reference case".into(),
        message: m.into(),
    };
    if p.pose_param != PoseParam::AxisAngle {
        return Err(bad("the reference takes axis-angle body poses"));
    }
    let Some((_, w0, _)) = cases.first() else {
        return Err(bad("no case"));
    };
    let used: Vec<usize> = w0
        .keypoint_weights
        .iter()
        .enumerate()
        .filter(|(_, w)| **w > 0.0)
        .map(|(k, _)| k)
        .collect();
    for (n, w, _) in cases {
        let u: Vec<usize> = w
            .keypoint_weights
            .iter()
            .enumerate()
            .filter(|(_, w)| **w > 0.0)
            .map(|(k, _)| k)
            .collect();
        if u != used {
            return Err(bad(&format!("case {n} weights other keypoint slots")));
        }
        if w.contact.is_some() {
            return Err(bad(&format!(
                "case {n}: the PROX contact term is not exported"
            )));
        }
    }
    let index = problem.mapper.smplx_index();
    let mut w = NpzWriter::new();
    for (n, t) in PARAM_NAMES.iter().zip(p.tensors()) {
        w.add(n, arr(t)?);
    }
    let grid = problem.rec.scene_sdf()?;
    w.add(
        "keypoints",
        arr(&problem.keypoints.narrow(0, 0, p.frames() as i64))?,
    )
    .add(
        "kp_slots",
        Array::i64(&[used.len()], used.iter().map(|&k| k as i64).collect()),
    )
    .add(
        "kp_joints",
        Array::i64(&[used.len()], used.iter().map(|&k| index[k]).collect()),
    )
    .add(
        "c2w_r",
        Array::f64(
            &[3, 3],
            problem.cam2world.r.iter().flatten().copied().collect(),
        ),
    )
    .add("c2w_t", Array::f64(&[3], problem.cam2world.t.to_vec()))
    .add(
        "sdf",
        Array::f64(
            &grid.dims,
            grid.values.iter().map(|&v| f64::from(v)).collect(),
        ),
    )
    .add("sdf_min", Array::f64(&[3], grid.min.to_vec()))
    .add("sdf_max", Array::f64(&[3], grid.max.to_vec()))
    .add("markers81", arr(&problem.body.markers81)?)
    .add("markers67", arr(&problem.body.markers67)?)
    .add("friction_ids", arr(&problem.body.friction)?);
    if let Some(t) = cases.iter().find_map(|c| c.2) {
        w.add("infill_markers", arr(&t.markers)?)
            .add("infill_occluded", arr(&t.occluded.to_kind(Kind::Double))?)
            .add("infill_contacts", arr(&t.contacts)?);
    }
    for (k, f) in problem.body.foot_parts.iter().enumerate() {
        w.add(&format!("foot{k}"), arr(f)?);
    }
    let vertex_ids = lemo_body::vertex_ids_path(problem.body.model.path());
    let config = json!({
        "model": problem.body.model.path().display().to_string(),
        "vertex_ids": vertex_ids.display().to_string(),
        "smooth_dir": smooth_dir.display().to_string(),
        "smooth_stats": smooth_stats.display().to_string(),
        "fx": problem.intrinsics.fx, "fy": problem.intrinsics.fy, "cx": problem.intrinsics.cx, "cy": problem.intrinsics.cy,
        "cases": cases.iter().map(|(n, w, _)| json!({"name": n, "weights": weights_json(w, &used)})).collect::<Vec<_>>(),
    });
    w.add("config", Array::string(&config.to_string()));
    w.write(path)?;
    Ok(())
}
