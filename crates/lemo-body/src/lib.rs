//! Differentiable SMPL-X body model in tch (batched, f32 by default, f64 available), rotation
//! conversions, and body-surface marker sets.
//!
//! The maths follows the `smplx` package (`lbs`): shape and expression blend shapes, a joint
//! regressor, pose blend shapes from `R − I` of joints 1…54, forward kinematics and linear blend
//! skinning; then `smplx`'s extra vertex joints and face landmarks; `transl` is added last.
//! Skinning runs on groups of vertices that share few joints (exact, since the other weights are
//! zero), and all-zero pose blend shapes (the Anny body) are skipped.

mod error;
pub mod markers;
mod model;
pub mod rotation;

pub use error::{BodyError, Result};
pub use markers::MarkerSet;
pub use model::{
    read_vertex_ids, vertex_ids_path, BodyModel, BodyOutput, BodyParams, LoadOptions, Shaped, JOINT_NAMES, NUM_BODY_JOINTS,
    NUM_HAND_JOINTS, NUM_JOINTS, SMPLX_NUM_VERTICES, SMPLX_VERTEX_JOINT_IDS, VERTEX_JOINT_NAMES,
};
