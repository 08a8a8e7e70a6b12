//! LEMO's multi-stage fitting. So far: the optimisers (Adam as torch's, L-BFGS with a strong-Wolfe
//! line search).

mod error;
pub mod optim;

pub use error::{FitError, Result};
