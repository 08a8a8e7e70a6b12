//! NumPy `.npy` / `.npz` reading and writing with errors that name the file, the key and what was
//! expected, plus atomic file writes.
//!
//! Arrays are read eagerly into [`Array`]: a shape and typed data in C order (Fortran-ordered
//! arrays are transposed on read). Object arrays (pickles, e.g. SMPL-X's `joint2num`) are not read:
//! they are listed in [`Npz::skipped`], and asking for one is an error, never a silent absence.
//! Every size a file states is checked before anything is allocated ([`read`]): a hostile header
//! gives an error naming the file and the entry, not a crash.
//!
//! ```
//! use lemo_io::{Array, Dim, Npz, NpzWriter};
//! let dir = std::env::temp_dir().join(format!("lemo-io-doc-{}", std::process::id()));
//! std::fs::create_dir_all(&dir)?;
//! let path = dir.join("a.npz");
//! let mut w = NpzWriter::new();
//! w.add("trans", Array::f64(&[2, 3], vec![0.0, 0.1, 0.9, 0.0, 0.2, 0.9]));
//! w.write(&path)?; // atomic: the file appears whole or not at all
//! let (shape, values) = Npz::open(&path)?.f64("trans", &[Dim::Any, Dim::Is(3)])?;
//! assert_eq!((shape, values[4]), (vec![2, 3], 0.2));
//! // errors name the file, the key and what was expected
//! let e = Npz::open(&path)?.f64("trans", &[Dim::Any, Dim::Is(4)]).unwrap_err().to_string();
//! assert!(e.contains("a.npz") && e.contains("`trans`"));
//! # std::fs::remove_dir_all(&dir)?;
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use std::collections::BTreeMap;
use std::fmt;
use std::fs;
use std::io::{self, Read, Seek, Write};
use std::path::{Path, PathBuf};

use npyz::{DType, WriterBuilder};

mod atomic;
pub mod axes;
pub mod read;
pub use atomic::{
    ABORT_AT_WRITE_ENV, copy_atomic, remove_stale_temp_files, write_atomic, write_atomic_bytes,
};
pub use axes::UpAxis;

/// Errors of this crate. Every variant names the file and, where there is one, the key.
#[derive(Debug, thiserror::Error)]
pub enum IoError {
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: io::Error },
    #[error("{path}: not a valid .npy/.npz file: {message}")]
    Format { path: PathBuf, message: String },
    #[error("{path}: missing key `{key}` (keys found: {found})")]
    MissingKey {
        path: PathBuf,
        key: String,
        found: String,
    },
    #[error("{path}: key `{key}` has shape {found:?}, expected {expected}")]
    ShapeMismatch {
        path: PathBuf,
        key: String,
        expected: String,
        found: Vec<usize>,
    },
    #[error("{path}: key `{key}` has dtype {found}, expected {expected}")]
    DType {
        path: PathBuf,
        key: String,
        expected: String,
        found: String,
    },
    #[error("{path}: key `{key}` holds a non-finite value ({value}) at flat index {index}")]
    NonFinite {
        path: PathBuf,
        key: String,
        index: usize,
        value: f64,
    },
    #[error("{path}: key `{key}`: {message}")]
    Invalid {
        path: PathBuf,
        key: String,
        message: String,
    },
}

pub type Result<T, E = IoError> = std::result::Result<T, E>;

/// Typed array storage, C order.
#[derive(Clone, Debug, PartialEq)]
pub enum Data {
    F64(Vec<f64>),
    F32(Vec<f32>),
    I64(Vec<i64>),
    U64(Vec<u64>),
    Bool(Vec<bool>),
    /// Unicode (`<U…`) or byte (`|S…`) strings, decoded (bytes as UTF-8, lossily).
    Str(Vec<String>),
}

impl Data {
    fn len(&self) -> usize {
        match self {
            Data::F64(v) => v.len(),
            Data::F32(v) => v.len(),
            Data::I64(v) => v.len(),
            Data::U64(v) => v.len(),
            Data::Bool(v) => v.len(),
            Data::Str(v) => v.len(),
        }
    }

    fn dtype_name(&self) -> &'static str {
        match self {
            Data::F64(_) => "float64",
            Data::F32(_) => "float32",
            Data::I64(_) => "int64",
            Data::U64(_) => "uint64",
            Data::Bool(_) => "bool",
            Data::Str(_) => "str",
        }
    }

    fn permute(&self, perm: &[usize]) -> Data {
        fn p<T: Clone>(v: &[T], perm: &[usize]) -> Vec<T> {
            perm.iter().map(|&i| v[i].clone()).collect()
        }
        match self {
            Data::F64(v) => Data::F64(p(v, perm)),
            Data::F32(v) => Data::F32(p(v, perm)),
            Data::I64(v) => Data::I64(p(v, perm)),
            Data::U64(v) => Data::U64(p(v, perm)),
            Data::Bool(v) => Data::Bool(p(v, perm)),
            Data::Str(v) => Data::Str(p(v, perm)),
        }
    }
}

/// One array: shape plus data.
#[derive(Clone, Debug, PartialEq)]
pub struct Array {
    pub shape: Vec<usize>,
    pub data: Data,
}

impl Array {
    pub fn f32(shape: &[usize], data: Vec<f32>) -> Array {
        debug_assert_eq!(shape.iter().product::<usize>(), data.len());
        Array {
            shape: shape.to_vec(),
            data: Data::F32(data),
        }
    }
    pub fn f64(shape: &[usize], data: Vec<f64>) -> Array {
        debug_assert_eq!(shape.iter().product::<usize>(), data.len());
        Array {
            shape: shape.to_vec(),
            data: Data::F64(data),
        }
    }
    pub fn i64(shape: &[usize], data: Vec<i64>) -> Array {
        debug_assert_eq!(shape.iter().product::<usize>(), data.len());
        Array {
            shape: shape.to_vec(),
            data: Data::I64(data),
        }
    }
    pub fn bool(shape: &[usize], data: Vec<bool>) -> Array {
        debug_assert_eq!(shape.iter().product::<usize>(), data.len());
        Array {
            shape: shape.to_vec(),
            data: Data::Bool(data),
        }
    }
    /// A 0-d string array (as numpy writes `np.array("male")`).
    pub fn string(s: &str) -> Array {
        Array {
            shape: vec![],
            data: Data::Str(vec![s.to_string()]),
        }
    }
    /// A 0-d float64 scalar.
    pub fn scalar(x: f64) -> Array {
        Array {
            shape: vec![],
            data: Data::F64(vec![x]),
        }
    }

    pub fn len(&self) -> usize {
        self.data.len()
    }
    pub fn is_empty(&self) -> bool {
        self.data.len() == 0
    }
    pub fn dtype_name(&self) -> &'static str {
        self.data.dtype_name()
    }

    /// Numeric values as f64 (bools as 0/1); `None` for strings.
    pub fn to_f64(&self) -> Option<Vec<f64>> {
        Some(match &self.data {
            Data::F64(v) => v.clone(),
            Data::F32(v) => v.iter().map(|&x| f64::from(x)).collect(),
            Data::I64(v) => v.iter().map(|&x| x as f64).collect(),
            Data::U64(v) => v.iter().map(|&x| x as f64).collect(),
            Data::Bool(v) => v.iter().map(|&x| if x { 1.0 } else { 0.0 }).collect(),
            Data::Str(_) => return None,
        })
    }

    /// Integer values as i64 (floats only when integral); `None` otherwise.
    pub fn to_i64(&self) -> Option<Vec<i64>> {
        Some(match &self.data {
            Data::I64(v) => v.clone(),
            Data::U64(v) => v
                .iter()
                .map(|&x| i64::try_from(x).ok())
                .collect::<Option<_>>()?,
            Data::Bool(v) => v.iter().map(|&x| i64::from(x)).collect(),
            Data::F64(v) => v
                .iter()
                .map(|&x| (x.fract() == 0.0).then_some(x as i64))
                .collect::<Option<_>>()?,
            Data::F32(v) => v
                .iter()
                .map(|&x| (x.fract() == 0.0).then_some(x as i64))
                .collect::<Option<_>>()?,
            Data::Str(_) => return None,
        })
    }
}

/// An expected dimension: a fixed size or any size.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Dim {
    Any,
    Is(usize),
}

/// Formats an expected shape like `[N, 3]`, with names for free dimensions.
pub fn describe_shape(dims: &[Dim]) -> String {
    let parts: Vec<String> = dims
        .iter()
        .enumerate()
        .map(|(i, d)| match d {
            Dim::Is(n) => n.to_string(),
            Dim::Any => ["N", "M", "K", "L"]
                .get(i)
                .map_or("_".to_string(), |s| s.to_string()),
        })
        .collect();
    format!("[{}]", parts.join(", "))
}

fn shape_matches(shape: &[usize], dims: &[Dim]) -> bool {
    shape.len() == dims.len()
        && shape.iter().zip(dims).all(|(&s, d)| match d {
            Dim::Any => true,
            Dim::Is(n) => s == *n,
        })
}

/// The arrays of one `.npz` file (or one `.npy` file, under the key `arr_0`).
#[derive(Clone, Debug)]
pub struct Npz {
    pub path: PathBuf,
    pub arrays: BTreeMap<String, Array>,
    /// Keys of object (pickled) arrays that were not read.
    pub skipped: Vec<String>,
}

impl Npz {
    /// Reads every non-object array of an `.npz` file.
    pub fn open(path: impl AsRef<Path>) -> Result<Npz> {
        let path = path.as_ref().to_path_buf();
        let file = fs::File::open(&path).map_err(|source| IoError::Io {
            path: path.clone(),
            source,
        })?;
        Self::from_reader(io::BufReader::new(file), &path)
    }

    /// Reads an `.npz` archive from any seekable reader; `path` is used in messages.
    pub fn from_reader<R: Read + Seek>(reader: R, path: &Path) -> Result<Npz> {
        let fmt = |message: String| IoError::Format {
            path: path.to_path_buf(),
            message,
        };
        let mut archive =
            zip::ZipArchive::new(reader).map_err(|e| fmt(format!("not a zip archive ({e})")))?;
        let mut arrays = BTreeMap::new();
        let mut skipped = Vec::new();
        for i in 0..archive.len() {
            let mut entry = archive
                .by_index(i)
                .map_err(|e| fmt(format!("zip entry {i}: {e}")))?;
            let Some(name) = entry.name().strip_suffix(".npy").map(str::to_string) else {
                continue;
            };
            if arrays.contains_key(&name) || skipped.contains(&name) {
                return Err(fmt(format!("entry `{name}` appears twice")));
            }
            let declared = entry.size();
            match read::read_array(&mut entry, Some(declared), path, &name)? {
                Some(a) => {
                    read::check_entry_end(&mut entry, path, &name)?;
                    arrays.insert(name, a);
                }
                None => skipped.push(name),
            }
        }
        Ok(Npz {
            path: path.to_path_buf(),
            arrays,
            skipped,
        })
    }

    pub fn keys(&self) -> impl Iterator<Item = &str> {
        self.arrays.keys().map(String::as_str)
    }

    /// Whether the file has `key`, object (pickled) arrays included: an optional key that is
    /// present but unreadable is an error at [`Npz::get`], not silently absent.
    pub fn contains(&self, key: &str) -> bool {
        self.arrays.contains_key(key) || self.skipped.iter().any(|k| k == key)
    }

    fn keys_list(&self) -> String {
        let mut all: Vec<&str> = self.keys().collect();
        all.extend(self.skipped.iter().map(String::as_str));
        if all.is_empty() {
            "none".to_string()
        } else {
            all.join(", ")
        }
    }

    /// The array under `key`, or an error listing the keys present (or saying that it is an
    /// object array, which is never read).
    pub fn get(&self, key: &str) -> Result<&Array> {
        if self.skipped.iter().any(|k| k == key) {
            return Err(IoError::DType {
                path: self.path.clone(),
                key: key.to_string(),
                expected: "a numeric, bool or string array".to_string(),
                found: "an object (pickled) array".to_string(),
            });
        }
        self.arrays.get(key).ok_or_else(|| IoError::MissingKey {
            path: self.path.clone(),
            key: key.to_string(),
            found: self.keys_list(),
        })
    }

    /// Checks `key`'s shape against `dims`.
    pub fn check_shape(&self, key: &str, dims: &[Dim]) -> Result<&Array> {
        let a = self.get(key)?;
        if !shape_matches(&a.shape, dims) {
            return Err(IoError::ShapeMismatch {
                path: self.path.clone(),
                key: key.to_string(),
                expected: describe_shape(dims),
                found: a.shape.clone(),
            });
        }
        Ok(a)
    }

    /// Numeric data of `key` as f64, shape-checked and checked to be finite.
    pub fn f64(&self, key: &str, dims: &[Dim]) -> Result<(Vec<usize>, Vec<f64>)> {
        let a = self.check_shape(key, dims)?;
        let v = a
            .to_f64()
            .ok_or_else(|| self.dtype_err(key, "a numeric dtype", a))?;
        self.check_finite(key, &v)?;
        Ok((a.shape.clone(), v))
    }

    /// Integer data of `key`, shape-checked.
    pub fn i64(&self, key: &str, dims: &[Dim]) -> Result<(Vec<usize>, Vec<i64>)> {
        let a = self.check_shape(key, dims)?;
        let v = a
            .to_i64()
            .ok_or_else(|| self.dtype_err(key, "an integer dtype", a))?;
        Ok((a.shape.clone(), v))
    }

    /// A scalar number (0-d, or any array of exactly one element).
    pub fn scalar(&self, key: &str) -> Result<f64> {
        let a = self.get(key)?;
        if a.len() != 1 {
            return Err(IoError::ShapeMismatch {
                path: self.path.clone(),
                key: key.to_string(),
                expected: "a scalar".to_string(),
                found: a.shape.clone(),
            });
        }
        let v = a
            .to_f64()
            .ok_or_else(|| self.dtype_err(key, "a number", a))?;
        self.check_finite(key, &v)?;
        Ok(v[0])
    }

    /// A string scalar: a `<U`/`|S` array of one element.
    pub fn string(&self, key: &str) -> Result<String> {
        let a = self.get(key)?;
        match &a.data {
            Data::Str(v) if v.len() == 1 => Ok(v[0].clone()),
            _ => Err(self.dtype_err(key, "a string scalar", a)),
        }
    }

    fn dtype_err(&self, key: &str, expected: &str, a: &Array) -> IoError {
        IoError::DType {
            path: self.path.clone(),
            key: key.to_string(),
            expected: expected.to_string(),
            found: format!("{} {:?}", a.dtype_name(), a.shape),
        }
    }

    /// Errors on the first NaN or infinity in `values`.
    pub fn check_finite(&self, key: &str, values: &[f64]) -> Result<()> {
        check_finite(&self.path, key, values)
    }
}

/// Errors on the first NaN or infinity in `values`, naming `path` and `key`.
pub fn check_finite(path: &Path, key: &str, values: &[f64]) -> Result<()> {
    match values.iter().position(|x| !x.is_finite()) {
        Some(index) => Err(IoError::NonFinite {
            path: path.to_path_buf(),
            key: key.to_string(),
            index,
            value: values[index],
        }),
        None => Ok(()),
    }
}

/// Reads one `.npy` file (sizes checked before allocating, see [`read`]).
pub fn read_npy(path: impl AsRef<Path>) -> Result<Array> {
    let path = path.as_ref();
    let io = |source: io::Error| IoError::Io {
        path: path.to_path_buf(),
        source,
    };
    let file = fs::File::open(path).map_err(io)?;
    let len = file.metadata().map_err(io)?.len();
    let mut r = io::BufReader::new(file);
    read::read_array(&mut r, Some(len), path, "array")?.ok_or_else(|| IoError::DType {
        path: path.to_path_buf(),
        key: "array".to_string(),
        expected: "a numeric, bool or string dtype".to_string(),
        found: "object (pickled)".to_string(),
    })
}

/// For each C-order flat index, the Fortran-order flat index of the same element.
fn fortran_to_c(shape: &[usize]) -> Vec<usize> {
    let n: usize = shape.iter().product();
    let mut f_strides = vec![1usize; shape.len()];
    for i in 1..shape.len() {
        f_strides[i] = f_strides[i - 1] * shape[i - 1];
    }
    let mut out = Vec::with_capacity(n);
    let mut idx = vec![0usize; shape.len()];
    for _ in 0..n {
        out.push(idx.iter().zip(&f_strides).map(|(i, s)| i * s).sum());
        for d in (0..shape.len()).rev() {
            idx[d] += 1;
            if idx[d] < shape[d] {
                break;
            }
            idx[d] = 0;
        }
    }
    out
}

/// Builds an `.npz` file in memory, then writes it atomically.
#[derive(Default, Debug)]
pub struct NpzWriter {
    arrays: Vec<(String, Array)>,
}

impl NpzWriter {
    pub fn new() -> NpzWriter {
        NpzWriter::default()
    }

    pub fn add(&mut self, name: &str, array: Array) -> &mut Self {
        self.arrays.push((name.to_string(), array));
        self
    }

    /// Serialises to zip bytes (stored, no compression, as `np.savez`).
    pub fn to_bytes(&self) -> io::Result<Vec<u8>> {
        let mut cursor = io::Cursor::new(Vec::new());
        {
            let mut zip = zip::ZipWriter::new(&mut cursor);
            // a fixed timestamp keeps files byte-for-byte reproducible
            let opts = zip::write::FileOptions::default()
                .compression_method(zip::CompressionMethod::Stored)
                .last_modified_time(zip::DateTime::default())
                .large_file(true);
            for (name, a) in &self.arrays {
                zip.start_file(format!("{name}.npy"), opts)
                    .map_err(io::Error::other)?;
                let mut buf = Vec::new();
                write_npy_to(&mut buf, a)?;
                zip.write_all(&buf)?;
            }
            zip.finish().map_err(io::Error::other)?;
        }
        Ok(cursor.into_inner())
    }

    /// Writes the archive atomically (temporary file in the same folder, then rename).
    pub fn write(&self, path: impl AsRef<Path>) -> Result<()> {
        let path = path.as_ref();
        let bytes = self.to_bytes().map_err(|source| IoError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        write_atomic_bytes(path, &bytes)
    }
}

/// What [`write_npz_f32_streamed`] hands its `fill`: pushes the next values of an array.
pub type PushValues<'a> = dyn FnMut(&[f32]) -> io::Result<()> + 'a;

/// Writes an `.npz` of float32 arrays whose values are produced piece by piece, atomically:
/// memory stays bounded by the pieces whatever the size of the arrays. `arrays` names each array
/// and its shape; `fill(i, push)` must push exactly the values of array `i` in C order (a count
/// that differs is an error). An error returned by `fill` stops the write and leaves `path`
/// untouched.
pub fn write_npz_f32_streamed(
    path: &Path,
    arrays: &[(String, Vec<usize>)],
    fill: &mut dyn FnMut(usize, &mut PushValues<'_>) -> io::Result<()>,
) -> Result<()> {
    write_atomic(path, |f| {
        let mut zip = zip::ZipWriter::new(f);
        let opts = zip::write::FileOptions::default()
            .compression_method(zip::CompressionMethod::Stored)
            .last_modified_time(zip::DateTime::default())
            .large_file(true);
        for (i, (name, shape)) in arrays.iter().enumerate() {
            zip.start_file(format!("{name}.npy"), opts)
                .map_err(io::Error::other)?;
            zip.write_all(&npy_header_f32(shape))?;
            let expected: usize = shape.iter().product();
            let mut pushed = 0usize;
            let mut push = |vals: &[f32]| -> io::Result<()> {
                pushed += vals.len();
                if pushed > expected {
                    return Err(io::Error::other(format!(
                        "array `{name}` {shape:?}: more than {expected} values"
                    )));
                }
                let bytes: Vec<u8> = vals.iter().flat_map(|v| v.to_le_bytes()).collect();
                zip.write_all(&bytes)
            };
            fill(i, &mut push)?;
            if pushed != expected {
                return Err(io::Error::other(format!(
                    "array `{name}` {shape:?}: {pushed} of {expected} values"
                )));
            }
        }
        zip.finish().map_err(io::Error::other)?;
        Ok(())
    })
}

/// A version-1 `.npy` header of a little-endian float32 array of `shape`, padded to 64 bytes.
fn npy_header_f32(shape: &[usize]) -> Vec<u8> {
    let dims: Vec<String> = shape.iter().map(usize::to_string).collect();
    let tuple = match dims.len() {
        1 => format!("({},)", dims[0]),
        _ => format!("({})", dims.join(", ")),
    };
    let mut text = format!("{{'descr': '<f4', 'fortran_order': False, 'shape': {tuple}, }}");
    let unpadded = 10 + text.len() + 1;
    text.push_str(&" ".repeat((64 - unpadded % 64) % 64));
    text.push('\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend((text.len() as u16).to_le_bytes());
    out.extend(text.as_bytes());
    out
}

/// Writes one array as `.npy`, atomically.
pub fn write_npy(path: impl AsRef<Path>, array: &Array) -> Result<()> {
    let path = path.as_ref();
    let mut buf = Vec::new();
    write_npy_to(&mut buf, array).map_err(|source| IoError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    write_atomic_bytes(path, &buf)
}

fn write_npy_to<W: Write>(w: &mut W, a: &Array) -> io::Result<()> {
    let shape: Vec<u64> = a.shape.iter().map(|&d| d as u64).collect();
    macro_rules! plain {
        ($t:ty, $v:expr) => {{
            let mut wr = npyz::WriteOptions::<$t>::new()
                .default_dtype()
                .shape(&shape)
                .writer(&mut *w)
                .begin_nd()?;
            wr.extend($v.iter().copied())?;
            wr.finish()?;
        }};
    }
    match &a.data {
        Data::F64(v) => plain!(f64, v),
        Data::F32(v) => plain!(f32, v),
        Data::I64(v) => plain!(i64, v),
        Data::U64(v) => plain!(u64, v),
        Data::Bool(v) => plain!(bool, v),
        Data::Str(v) => {
            let width = v
                .iter()
                .map(|s| s.chars().count())
                .max()
                .unwrap_or(0)
                .max(1);
            let dtype = DType::Plain(format!("<U{width}").parse().map_err(io::Error::other)?);
            let mut wr = npyz::WriteOptions::<Vec<char>>::new()
                .dtype(dtype)
                .shape(&shape)
                .writer(&mut *w)
                .begin_nd()?;
            for s in v {
                wr.push(&s.chars().collect::<Vec<char>>())?;
            }
            wr.finish()?;
        }
    }
    Ok(())
}

impl fmt::Display for Dim {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Dim::Any => write!(f, "_"),
            Dim::Is(n) => write!(f, "{n}"),
        }
    }
}

#[cfg(test)]
mod tests;
