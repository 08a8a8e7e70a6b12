//! LEMO's multi-stage fitting (docs/method.md §5, §6): the stage configurations with LEMO's
//! presets, the optimisers (Adam as torch's, L-BFGS with a strong-Wolfe line search), the
//! objective, Stage 1 (per frame), Stages 2 and 3 (sliding windows with the smoothness and
//! infilling priors), and the pipeline with its outputs.
//!
//! ```
//! use lemo_fit::windows::plan_windows;
//! use lemo_fit::{Preset, Stage};
//! let cfg = Preset::Lemo.config()?; // LEMO's settings, validated
//! assert_eq!((cfg.stage2.window.frames, cfg.stage2.window.stride), (100, 70));
//! let windows = plan_windows(240, &cfg.stage2.window)?;
//! assert_eq!(windows.last().map(|w| w.end()), Some(240)); // the tail window ends on the last frame
//! assert_eq!("3".parse::<Stage>()?, Stage::Three);
//! # Ok::<(), lemo_fit::FitError>(())
//! ```

pub mod amass;
pub mod batch;
pub mod config;
mod error;
pub mod infill;
pub mod masks;
pub mod objective;
pub mod optim;
pub mod outdir;
pub mod output;
pub mod params;
pub mod pipeline;
pub mod problem;
pub mod recording;
pub mod report;
pub mod scan;
pub mod stage1;
pub mod temporal;
pub mod windows;

pub use config::{FitConfig, Preset};
pub use error::{FitError, Result};
pub use params::{MotionParams, PoseParam};
pub use pipeline::{PipelineOptions, Progress, Stage, StageResult};
pub use problem::{AssetPaths, Problem};
