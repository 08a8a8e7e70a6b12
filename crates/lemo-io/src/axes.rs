//! The world's up axis, a convention every file format of the project states: AMASS and PROX
//! worlds are Z-up, the SMPL-X / Anny model space is Y-up.

use std::fmt;
use std::str::FromStr;

/// Which world axis points up. The floor is the plane `p[up] = height`; the other two axes span
/// the horizontal plane.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "lowercase")]
pub enum UpAxis {
    X,
    Y,
    Z,
}

impl UpAxis {
    /// The coordinate index of the axis (x 0, y 1, z 2).
    pub fn index(self) -> usize {
        match self {
            UpAxis::X => 0,
            UpAxis::Y => 1,
            UpAxis::Z => 2,
        }
    }

    /// The two horizontal coordinate indices.
    pub fn horizontal(self) -> [usize; 2] {
        match self {
            UpAxis::X => [1, 2],
            UpAxis::Y => [0, 2],
            UpAxis::Z => [0, 1],
        }
    }

    pub fn as_str(self) -> &'static str {
        match self {
            UpAxis::X => "x",
            UpAxis::Y => "y",
            UpAxis::Z => "z",
        }
    }
}

impl fmt::Display for UpAxis {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for UpAxis {
    type Err = String;

    /// `x`, `y` or `z` (either case).
    fn from_str(s: &str) -> Result<UpAxis, String> {
        match s.to_ascii_lowercase().as_str() {
            "x" => Ok(UpAxis::X),
            "y" => Ok(UpAxis::Y),
            "z" => Ok(UpAxis::Z),
            _ => Err(format!("up axis: expected x, y or z, got {s:?}")),
        }
    }
}
