//! LEMO's multi-stage fitting. So far: the stage configurations with LEMO's presets, and the
//! optimisers (Adam as torch's, L-BFGS with a strong-Wolfe line search), and the sliding windows of
//! the temporal stages.

pub mod config;
mod error;
pub mod optim;
pub mod windows;

pub use config::{FitConfig, Preset};
pub use error::{FitError, Result};
