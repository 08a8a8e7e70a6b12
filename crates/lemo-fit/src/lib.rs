//! LEMO's multi-stage fitting. So far: the stage configurations with LEMO's presets, and the
//! optimisers (Adam as torch's, L-BFGS with a strong-Wolfe line search).

pub mod config;
mod error;
pub mod optim;

pub use config::{FitConfig, Preset};
pub use error::{FitError, Result};
