//! OpenPose keypoint files (`keypoints/<rec>/<stem>_keypoints.json`).
//!
//! The fitting uses 118 keypoints per frame: 25 BODY_25, 21 left hand, 21 right hand and the 51
//! face points `face_keypoints_2d[17:68]` (contour and pupils dropped), each (x, y, confidence) in
//! pixels. Only the first person (`people[0]`) is used. A frame is *unobserved* (`None`) when the
//! file is missing, lists no person, or holds NaN values (written as `NaN` or `null`); the latter
//! two are reported with a warning.

use std::path::Path;

use crate::{Result, SceneError};

pub const NUM_BODY: usize = 25;
pub const NUM_HAND: usize = 21;
/// Face points kept (of OpenPose's 70).
pub const NUM_FACE: usize = 51;
pub const NUM_KEYPOINTS: usize = NUM_BODY + 2 * NUM_HAND + NUM_FACE;
/// First and one-past-last kept index of the 70 OpenPose face points.
pub const FACE_RANGE: (usize, usize) = (17, 68);

/// One frame's 118 keypoints: (x, y, confidence).
#[derive(Clone, Debug, PartialEq)]
pub struct Keypoints {
    pub points: Vec<[f64; 3]>,
}

/// Outcome of reading one keypoint file.
#[derive(Clone, Debug, PartialEq)]
pub enum KeypointFrame {
    Observed(Keypoints),
    /// Missing file, no person, or invalid values; the reason is for messages.
    Unobserved(String),
}

impl KeypointFrame {
    pub fn keypoints(&self) -> Option<&Keypoints> {
        match self {
            KeypointFrame::Observed(k) => Some(k),
            KeypointFrame::Unobserved(_) => None,
        }
    }
}

fn triples(
    path: &Path,
    person: &serde_json::Value,
    key: &str,
    n: usize,
) -> Result<Option<Vec<[f64; 3]>>> {
    let field = |m: String| SceneError::Field {
        path: path.to_path_buf(),
        field: format!("people[0].{key}"),
        message: m,
    };
    let Some(v) = person.get(key) else {
        return Ok(Some(vec![[0.0; 3]; n])); // OpenPose run without hands/face: no detections
    };
    let arr = v
        .as_array()
        .ok_or_else(|| field(format!("expected a list of numbers, got {v}")))?;
    if arr.is_empty() {
        return Ok(Some(vec![[0.0; 3]; n]));
    }
    if arr.len() != 3 * n {
        return Err(field(format!(
            "expected {} numbers ({n} × 3), got {}",
            3 * n,
            arr.len()
        )));
    }
    let mut out = Vec::with_capacity(n);
    for c in arr.chunks_exact(3) {
        let mut t = [0.0; 3];
        for (o, x) in t.iter_mut().zip(c) {
            if x.is_null() {
                return Ok(None); // NaN written as null
            }
            *o = x
                .as_f64()
                .ok_or_else(|| field(format!("not a number: {x}")))?;
            if !o.is_finite() {
                return Ok(None);
            }
        }
        check_keypoint(&t).map_err(|m| field(format!("point {}: {m}", out.len())))?;
        out.push(t);
    }
    Ok(Some(out))
}

/// The largest pixel coordinate accepted (far outside any image; larger values are garbage).
pub const MAX_PIXEL: f64 = 1e6;

/// Checks one (x, y, confidence) triple: a confidence of at least 0 (OpenPose writes [0, 1]; a
/// negative weight would reward the error), pixel coordinates within ±[`MAX_PIXEL`].
fn check_keypoint(t: &[f64; 3]) -> std::result::Result<(), String> {
    if t[2] < 0.0 {
        return Err(format!("confidence {} is negative", t[2]));
    }
    if t[0].abs() > MAX_PIXEL || t[1].abs() > MAX_PIXEL {
        return Err(format!(
            "pixel ({}, {}) is beyond ±{MAX_PIXEL:e}",
            t[0], t[1]
        ));
    }
    Ok(())
}

/// Reads one OpenPose JSON file. Missing file → `Unobserved`; malformed JSON → error.
pub fn read_keypoints(path: &Path) -> Result<KeypointFrame> {
    if !path.exists() {
        return Ok(KeypointFrame::Unobserved("no keypoint file".into()));
    }
    let text = crate::read_text(path)?;
    let json: serde_json::Value = match serde_json::from_str(&text) {
        Ok(v) => v,
        Err(e) => {
            // Python's json writes NaN / Infinity literals, which are not JSON: read them as null.
            let patched = text
                .replace("-Infinity", "null")
                .replace("Infinity", "null")
                .replace("NaN", "null");
            serde_json::from_str(&patched).map_err(|_| SceneError::Json {
                path: path.to_path_buf(),
                message: e.to_string(),
            })?
        }
    };
    let people = json
        .get("people")
        .and_then(|p| p.as_array())
        .ok_or_else(|| SceneError::Field {
            path: path.to_path_buf(),
            field: "people".into(),
            message: "missing or not a list".into(),
        })?;
    let Some(person) = people.first() else {
        return Ok(KeypointFrame::Unobserved("no person detected".into()));
    };
    let parts = [
        triples(path, person, "pose_keypoints_2d", NUM_BODY)?,
        triples(path, person, "hand_left_keypoints_2d", NUM_HAND)?,
        triples(path, person, "hand_right_keypoints_2d", NUM_HAND)?,
        triples(path, person, "face_keypoints_2d", 70)?,
    ];
    let mut points = Vec::with_capacity(NUM_KEYPOINTS);
    for (i, p) in parts.into_iter().enumerate() {
        let Some(p) = p else {
            return Ok(KeypointFrame::Unobserved("NaN keypoint values".into()));
        };
        if i == 3 {
            points.extend_from_slice(&p[FACE_RANGE.0..FACE_RANGE.1]);
        } else {
            points.extend(p);
        }
    }
    Ok(KeypointFrame::Observed(Keypoints { points }))
}

/// Writes one person's 118 keypoints as an OpenPose JSON file (face contour and pupils written
/// with zero confidence), atomically.
pub fn write_keypoints(path: &Path, kp: &Keypoints) -> Result<()> {
    if kp.points.len() != NUM_KEYPOINTS {
        return Err(crate::invalid(
            path.display().to_string(),
            format!("need {NUM_KEYPOINTS} keypoints, got {}", kp.points.len()),
        ));
    }
    let flat = |s: &[[f64; 3]]| -> Vec<f64> { s.iter().flatten().copied().collect() };
    let mut face = vec![[0.0; 3]; 70];
    face[FACE_RANGE.0..FACE_RANGE.1].copy_from_slice(&kp.points[NUM_BODY + 2 * NUM_HAND..]);
    let v = serde_json::json!({
        "version": 1.3,
        "people": [{
            "person_id": [-1],
            "pose_keypoints_2d": flat(&kp.points[..NUM_BODY]),
            "face_keypoints_2d": flat(&face),
            "hand_left_keypoints_2d": flat(&kp.points[NUM_BODY..NUM_BODY + NUM_HAND]),
            "hand_right_keypoints_2d": flat(&kp.points[NUM_BODY + NUM_HAND..NUM_BODY + 2 * NUM_HAND]),
            "pose_keypoints_3d": [], "face_keypoints_3d": [], "hand_left_keypoints_3d": [], "hand_right_keypoints_3d": []
        }]
    });
    crate::write_json(path, &v)
}

/// Writes a keypoint file with no person (an OpenPose frame without detections).
pub fn write_no_person(path: &Path) -> Result<()> {
    crate::write_json(path, &serde_json::json!({ "version": 1.3, "people": [] }))
}
