//! LEMO's multi-stage fitting (`lemo-prox-fitting.md`): the stage configurations with LEMO's
//! presets, the optimisers (Adam as torch's, L-BFGS with a strong-Wolfe line search), the
//! objective, Stage 1 (per frame), Stages 2 and 3 (sliding windows with the smoothness and
//! infilling priors), and the pipeline with its outputs.

pub mod amass;
pub mod config;
mod error;
pub mod infill;
pub mod objective;
pub mod optim;
pub mod output;
pub mod params;
pub mod reference;
pub mod pipeline;
pub mod problem;
pub mod stage1;
pub mod temporal;
pub mod windows;

pub use config::{FitConfig, Preset};
pub use error::{FitError, Result};
pub use params::{MotionParams, PoseParam};
pub use pipeline::{PipelineOptions, Progress, StageResult};
pub use problem::{AssetPaths, Problem};
