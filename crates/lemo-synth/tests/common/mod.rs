//! Shared by the tests of `lemo-synth`: a short walk and the options of a recording of it.
#![allow(clippy::unwrap_used, dead_code)]

use std::path::{Path, PathBuf};

use lemo_io::{Array, NpzWriter};
use lemo_synth::{SceneSource, SynthOptions};

pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// A short walk along +y (z-up world), 60 fps, for the Anny body (y-up rest pose).
pub fn write_motion(path: &Path, frames: usize) {
    let mut root_orient = Vec::new();
    let mut pose_body = Vec::new();
    let mut trans = Vec::new();
    for t in 0..frames {
        let ph = t as f64 / 60.0 * 2.0 * std::f64::consts::PI;
        root_orient.extend_from_slice(&[std::f64::consts::FRAC_PI_2, 0.0, 0.0]);
        let mut body = vec![0.0; 63];
        body[0] = 0.4 * ph.sin(); // left hip flexion
        body[3] = -0.4 * ph.sin(); // right hip
        body[9] = 0.3 * (1.0 + ph.cos()); // left knee
        body[12] = 0.3 * (1.0 - ph.cos()); // right knee
        pose_body.extend(body);
        trans.extend_from_slice(&[0.1, -1.0 + 2.0 * t as f64 / frames as f64, 0.9]);
    }
    let mut w = NpzWriter::new();
    w.add("root_orient", Array::f64(&[frames, 3], root_orient))
        .add("pose_body", Array::f64(&[frames, 63], pose_body))
        .add("trans", Array::f64(&[frames, 3], trans))
        .add("betas", Array::f64(&[16], vec![0.0; 16]))
        .add("gender", Array::string("neutral"))
        .add("mocap_frame_rate", Array::scalar(60.0));
    w.write(path).unwrap();
}

pub fn options(dir: &Path, scene: &str) -> SynthOptions {
    let motion = dir.join("walk.npz");
    write_motion(&motion, 60);
    let mut o = SynthOptions::new(
        motion,
        root().join("fixtures/anny/anny_smplx55_tpose.npz"),
        SceneSource::parse(scene).unwrap(),
        dir.join("out"),
    );
    o.markers = Some(root().join("fixtures/anny/SSM2.json"));
    o.sdf_dim = 24;
    o.seed = 3;
    o.frame_dropout = 0.25;
    o.marker_masks = lemo_synth::MarkerMasks::Recording;
    o
}
