/// Errors of the fitting crate.
#[derive(Debug, thiserror::Error)]
pub enum FitError {
    #[error("{what} is not finite ({value})")]
    NonFinite { what: String, value: f64 },
}

pub type Result<T, E = FitError> = std::result::Result<T, E>;
