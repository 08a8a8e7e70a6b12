//! Structure-aware fuzzing of every parser of the project (test-only; docs/reliability.md).
//!
//! * [`mutate`]: seeded mutators that damage valid files while keeping their structure — numbers
//!   replaced by interesting ones, lines repeated or dropped, `.npy` shapes, dtypes and header
//!   lengths changed inside well-formed `.npz` archives, JSON values retyped or nested deeply.
//! * [`seeds`]: the valid files they start from (cuts of the shipped fixtures, files of the
//!   project's writers).
//! * [`targets`]: one target per parser (`.npy`, `.npz`, AMASS motions, PROX-D fits, marker masks,
//!   BVH, ASF, AMC, OpenPose keypoints, calibration, cam2world, SDF grids, PLY ascii and binary,
//!   OBJ, stage configurations in TOML and JSON, prior weights, smoothness-prior statistics), each
//!   with its property: the reader returns a result that passes the target's checks (finite,
//!   within bounds) or an error that names the file — never a panic, a crash, a hang or a
//!   silently wrong result.
//! * [`harness`]: the cases of a target run in a child process under a 2 GiB address-space cap,
//!   so that an allocation abort or a stack overflow is counted, not fatal to the test run.
//!
//! `cargo xtask test` runs a fixed number of cases per target (`tests/fuzz.rs`); `cargo xtask
//! fuzz --seconds N` runs the same targets for a time budget.
//!
//! ```
//! use lemo_fuzz::mutate::mutate_text;
//! let mut rng = lemo_testkit::Rng(3);
//! let damaged = mutate_text(&mut rng, "Frames: 2\nFrame Time: 0.033\n0 0 0\n");
//! assert!(damaged.len() < 10_000);
//! ```

pub mod harness;
pub mod mutate;
pub mod seeds;
pub mod targets;
