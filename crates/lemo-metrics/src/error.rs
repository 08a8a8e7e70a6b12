//! The crate's error type and the input checks shared by every metric.

use thiserror::Error;

/// Every way a metric can refuse its input. `input` names the argument (or the file and key, when the
/// caller passes such a name in), so the message says which array was wrong.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum MetricsError {
    #[error("{input}: expected shape {expected}, found {found:?}")]
    ShapeMismatch {
        input: String,
        expected: String,
        found: Vec<usize>,
    },

    #[error("{input}: {len} values do not fill the shape {shape:?} (needs {needed})")]
    LengthMismatch {
        input: String,
        shape: Vec<usize>,
        len: usize,
        needed: usize,
    },

    #[error("{input}: {frames} frames, but this metric needs at least {min}")]
    TooFewFrames {
        input: String,
        frames: usize,
        min: usize,
    },

    #[error("{input}: non-finite value {value} at flat index {index}")]
    NonFinite {
        input: String,
        index: usize,
        value: f64,
    },

    #[error("{input}: empty input ({what})")]
    Empty { input: String, what: String },

    #[error("parameter {name}: {message}")]
    InvalidParameter { name: String, message: String },

    #[error("{input}: index {index} out of range (must be < {bound})")]
    IndexOutOfRange {
        input: String,
        index: usize,
        bound: usize,
    },
}

pub type Result<T> = std::result::Result<T, MetricsError>;

/// Fails on the first NaN or infinity in `values`.
pub fn check_finite(input: &str, values: &[f64]) -> Result<()> {
    match values.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(MetricsError::NonFinite {
            input: input.to_string(),
            index,
            value: values[index],
        }),
        None => Ok(()),
    }
}

/// Checks that `data.len()` equals the product of `shape`.
pub fn check_len(input: &str, data_len: usize, shape: &[usize]) -> Result<()> {
    let needed: usize = shape.iter().product();
    if data_len != needed {
        return Err(MetricsError::LengthMismatch {
            input: input.to_string(),
            shape: shape.to_vec(),
            len: data_len,
            needed,
        });
    }
    Ok(())
}

/// A positive finite parameter (fps, thresholds in m or m/s).
pub fn check_positive(name: &str, value: f64) -> Result<()> {
    if !(value.is_finite() && value > 0.0) {
        return Err(MetricsError::InvalidParameter {
            name: name.to_string(),
            message: format!("must be finite and > 0, got {value}"),
        });
    }
    Ok(())
}

/// A finite parameter of any sign (floor height, thresholds that may be zero).
pub fn check_finite_param(name: &str, value: f64) -> Result<()> {
    if !value.is_finite() {
        return Err(MetricsError::InvalidParameter {
            name: name.to_string(),
            message: format!("must be finite, got {value}"),
        });
    }
    Ok(())
}
