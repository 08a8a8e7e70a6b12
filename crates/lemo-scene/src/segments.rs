//! Body vertex sets of the scene terms (docs/method.md §2.7).
//!
//! * `body_segments/<part>.json` (`{"verts_ind": [...], "faces_ind": [...]}`, PROX/LEMO format).
//! * Friction set = L_Leg ∪ R_Leg ∪ gluteus (feet soles and buttocks; 307 SMPL-X vertices).
//! * PROX contact set = L_Leg, R_Leg, L_Hand, R_Hand, gluteus, back, thighs (1,121 SMPL-X vertices);
//!   parts whose file is absent are left out (the Anny fixtures have no hand segments).
//! * Foot parts for the contact-aware foot term, in LEMO's order left heel, right heel, left toe,
//!   right toe: from `foot_verts/<side>_<part>.json` (same JSON format) when the folder has them,
//!   or, for the SMPL-X topology, the explicit lists of docs/method.md §2.7 ([`SMPLX_FOOT_PARTS`]):
//!   LEMO's `foot_verts_id/*.npy` masks index the leg vertex list in CPython set-iteration order,
//!   which those lists resolve.

use std::path::Path;

use crate::{Result, SceneError};

/// The parts of LEMO's foot contact labels, in label order.
pub const FOOT_PART_NAMES: [&str; 4] = ["left_heel", "right_heel", "left_toe", "right_toe"];
/// Segments of the friction set.
pub const FRICTION_PARTS: [&str; 3] = ["L_Leg", "R_Leg", "gluteus"];
/// Segments of PROX's contact set.
pub const CONTACT_PARTS: [&str; 7] = [
    "L_Leg", "R_Leg", "L_Hand", "R_Hand", "gluteus", "back", "thighs",
];

const SMPLX_LEFT_HEEL: [i64; 32] = [
    5839, 5840, 5902, 8868, 8881, 8882, 8883, 8884, 8888, 8889, 8890, 8891, 8904, 8907, 8908, 8911,
    8912, 8913, 8914, 8915, 8916, 8917, 8919, 8920, 8921, 8922, 8923, 8924, 8925, 8929, 8930, 8934,
];
const SMPLX_LEFT_TOE: [i64; 57] = [
    5781, 5789, 5790, 5791, 5792, 5793, 5794, 5797, 5805, 5806, 5807, 5808, 5813, 5814, 5815, 5816,
    5817, 5818, 5824, 5827, 5830, 5831, 5832, 5842, 5843, 5844, 5847, 5850, 5851, 5854, 5855, 5861,
    5862, 5864, 5865, 5869, 5906, 5907, 5908, 5909, 5910, 5911, 5912, 5913, 5914, 5915, 5916, 5917,
    8866, 8879, 8897, 8898, 8899, 8900, 8906, 8909, 8910,
];
const SMPLX_RIGHT_HEEL: [i64; 34] = [
    8668, 8669, 8670, 8671, 8676, 8677, 8678, 8679, 8689, 8690, 8693, 8694, 8695, 8696, 8697, 8698,
    8699, 8700, 8701, 8702, 8703, 8704, 8705, 8706, 8707, 8708, 8709, 8710, 8711, 8712, 8713, 8714,
    8715, 8716,
];
const SMPLX_RIGHT_TOE: [i64; 49] = [
    8485, 8488, 8500, 8501, 8502, 8507, 8508, 8509, 8510, 8511, 8512, 8521, 8522, 8523, 8524, 8525,
    8526, 8527, 8530, 8533, 8534, 8536, 8537, 8538, 8544, 8545, 8546, 8548, 8549, 8555, 8556, 8558,
    8559, 8563, 8600, 8601, 8602, 8603, 8605, 8606, 8607, 8608, 8609, 8610, 8611, 8654, 8655, 8685,
    8686,
];

/// SMPL-X foot parts (sorted ids), in [`FOOT_PART_NAMES`] order.
pub const SMPLX_FOOT_PARTS: [&[i64]; 4] = [
    &SMPLX_LEFT_HEEL,
    &SMPLX_RIGHT_HEEL,
    &SMPLX_LEFT_TOE,
    &SMPLX_RIGHT_TOE,
];

/// Reads one segment file's `verts_ind` (sorted, unique), checked against `num_vertices`.
pub fn load_segment(path: &Path, num_vertices: usize) -> Result<Vec<i64>> {
    segment_ids(path, &crate::read_json(path)?, num_vertices)
}

/// Reads a vertex list (sorted, unique) checked against `num_vertices`: a plain JSON list of ids,
/// as LEMO's `body_segments/body_mask.json` (the head), or a segment file with `verts_ind`.
pub fn load_vertex_list(path: &Path, num_vertices: usize) -> Result<Vec<i64>> {
    let json = crate::read_json(path)?;
    if json.get("verts_ind").is_some() {
        return segment_ids(path, &json, num_vertices);
    }
    let arr = json.as_array().ok_or_else(|| {
        field_err(
            path,
            "(vertex list)",
            "expected a list of vertex ids or an object with `verts_ind`".into(),
        )
    })?;
    checked_ids(path, "(vertex list)", arr, num_vertices)
}

/// `verts_ind` of a parsed segment file.
fn segment_ids(path: &Path, json: &serde_json::Value, num_vertices: usize) -> Result<Vec<i64>> {
    let arr = json
        .get("verts_ind")
        .and_then(|v| v.as_array())
        .ok_or_else(|| field_err(path, "verts_ind", "missing or not a list".into()))?;
    checked_ids(path, "verts_ind", arr, num_vertices)
}

fn field_err(path: &Path, field: &str, message: String) -> SceneError {
    SceneError::Field {
        path: path.to_path_buf(),
        field: field.into(),
        message,
    }
}

/// The ids of a JSON list (sorted, unique), each an integer in `0..num_vertices`.
fn checked_ids(
    path: &Path,
    field: &str,
    arr: &[serde_json::Value],
    num_vertices: usize,
) -> Result<Vec<i64>> {
    let mut ids = Vec::with_capacity(arr.len());
    for v in arr {
        let i = v
            .as_i64()
            .ok_or_else(|| field_err(path, field, format!("not an integer: {v}")))?;
        if i < 0 || i as usize >= num_vertices {
            return Err(field_err(
                path,
                field,
                format!("vertex id {i} outside 0..{num_vertices}"),
            ));
        }
        ids.push(i);
    }
    ids.sort_unstable();
    ids.dedup();
    Ok(ids)
}

fn union(dir: &Path, parts: &[&str], num_vertices: usize, require_all: bool) -> Result<Vec<i64>> {
    let mut all = Vec::new();
    for p in parts {
        let path = dir.join(format!("{p}.json"));
        if !path.exists() && !require_all {
            continue;
        }
        all.extend(load_segment(&path, num_vertices)?);
    }
    all.sort_unstable();
    all.dedup();
    if all.is_empty() {
        return Err(SceneError::Missing {
            path: dir.to_path_buf(),
            what: format!("body segments {}", parts.join(", ")),
        });
    }
    Ok(all)
}

/// The vertex sets of one body model.
#[derive(Clone, Debug, PartialEq)]
pub struct ContactVertexSets {
    /// Friction vertices (sorted).
    pub friction: Vec<i64>,
    /// PROX contact vertices (sorted).
    pub contact: Vec<i64>,
    /// Foot parts in [`FOOT_PART_NAMES`] order.
    pub foot_parts: Vec<Vec<i64>>,
}

impl ContactVertexSets {
    /// `segments_dir` = a `body_segments` folder; `foot_dir` = a `foot_verts` folder, or `None` for
    /// the built-in SMPL-X lists (only valid for 10,475-vertex models).
    pub fn load(
        segments_dir: &Path,
        foot_dir: Option<&Path>,
        num_vertices: usize,
    ) -> Result<ContactVertexSets> {
        let friction = union(segments_dir, &FRICTION_PARTS, num_vertices, true)?;
        let contact = union(segments_dir, &CONTACT_PARTS, num_vertices, false)?;
        let foot_parts = match foot_dir {
            Some(d) => FOOT_PART_NAMES
                .iter()
                .map(|n| load_segment(&d.join(format!("{n}.json")), num_vertices))
                .collect::<Result<_>>()?,
            None => {
                if num_vertices != 10475 {
                    return Err(crate::invalid(
                        "foot vertex sets",
                        format!(
                            "the built-in lists are SMPL-X vertex ids (10475 vertices); this model has {num_vertices}: give a foot_verts folder"
                        ),
                    ));
                }
                SMPLX_FOOT_PARTS.iter().map(|p| p.to_vec()).collect()
            }
        };
        Ok(ContactVertexSets {
            friction,
            contact,
            foot_parts,
        })
    }
}
