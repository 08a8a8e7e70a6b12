//! Reading one `.npy` array (a file, or an entry of an `.npz` archive) with every size that comes
//! from the file checked before anything is allocated: the header length, each dimension, the
//! element count (checked arithmetic, and small enough for any tensor library), the byte count
//! against what the file holds. The data is then read incrementally, so a file that claims more
//! than it holds costs no more memory than it holds.
//!
//! The header is parsed here (a Python dict literal with `descr`, `fortran_order` and `shape`),
//! with a bounded nesting depth, and the data is decoded here: no third-party code sees a size
//! before it is checked.

use std::io::Read;
use std::path::Path;

use crate::{Array, Data, IoError, Result};

/// The longest `.npy` header accepted (numpy's own reader refuses more than 10 000 bytes unless
/// told otherwise; this leaves room for long shapes).
pub const MAX_HEADER_BYTES: usize = 1 << 16;

/// The largest element count (and product of the non-zero dimensions) of an array: what an `i64`
/// holds, so that every shape read can become a tensor shape.
pub const MAX_ELEMENTS: u64 = i64::MAX as u64;

/// The most bytes an `.npz` entry may hold after its array (numpy writes none).
pub const MAX_TRAILING_BYTES: u64 = 1 << 20;

/// Nesting depth of the header's Python literal beyond which it is refused.
const MAX_DEPTH: usize = 8;

/// What a header's `descr` names.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Elem {
    Float(usize),
    Int(usize),
    Uint(usize),
    Bool,
    /// Unicode strings of this many UTF-32 code units.
    Unicode(usize),
    /// Byte strings of this many bytes.
    Bytes(usize),
    /// A pickled object array (not read).
    Object,
}

impl Elem {
    /// Bytes per element.
    fn size(self) -> usize {
        match self {
            Elem::Float(n) | Elem::Int(n) | Elem::Uint(n) | Elem::Bytes(n) => n,
            Elem::Unicode(n) => 4 * n,
            Elem::Bool => 1,
            Elem::Object => 0,
        }
    }
}

/// A parsed `.npy` header.
struct Header {
    elem: Elem,
    big_endian: bool,
    fortran: bool,
    shape: Vec<usize>,
    /// Bytes of the magic, version, length field and header.
    consumed: u64,
}

/// A Python literal of a `.npy` header.
#[derive(Debug)]
enum Lit {
    Str(String),
    Bool(bool),
    Int(u64),
    Seq(Vec<Lit>),
    Dict(Vec<(Lit, Lit)>),
}

fn fmt_err(path: &Path, key: &str, message: impl std::fmt::Display) -> IoError {
    IoError::Format {
        path: path.to_path_buf(),
        message: format!("entry `{key}`: {message}"),
    }
}

/// Reads one array from `r`. `available` is how many bytes the file (or archive entry) holds
/// from `r`'s position, when known. `Ok(None)` for an object (pickled) array, whose data is not
/// read.
pub(crate) fn read_array(
    r: &mut dyn Read,
    available: Option<u64>,
    path: &Path,
    key: &str,
) -> Result<Option<Array>> {
    let h = read_header(r, path, key)?;
    if h.elem == Elem::Object {
        return Ok(None);
    }
    let count = element_count(&h.shape, path, key)?;
    let item = h.elem.size() as u64;
    let nbytes = count
        .checked_mul(item)
        .filter(|&n| usize::try_from(n).is_ok())
        .ok_or_else(|| fmt_err(path, key, format!("shape {:?} is too large", h.shape)))?;
    if let Some(av) = available.map(|a| a.saturating_sub(h.consumed))
        && nbytes > av
    {
        return Err(fmt_err(
            path,
            key,
            format!(
                "shape {:?} of {item}-byte elements needs {nbytes} data bytes, the file holds {av} (truncated?)",
                h.shape
            ),
        ));
    }
    let mut bytes = Vec::new();
    r.take(nbytes)
        .read_to_end(&mut bytes)
        .map_err(|e| fmt_err(path, key, e))?;
    if (bytes.len() as u64) < nbytes {
        return Err(fmt_err(
            path,
            key,
            format!(
                "data ends after {} of the {nbytes} bytes that shape {:?} needs (truncated?)",
                bytes.len(),
                h.shape
            ),
        ));
    }
    let data = decode(&bytes, h.elem, h.big_endian);
    let data = if h.fortran && h.shape.len() > 1 {
        data.permute(&crate::fortran_to_c(&h.shape))
    } else {
        data
    };
    Ok(Some(Array {
        shape: h.shape,
        data,
    }))
}

/// Reads the rest of an `.npz` entry after its array, so that the archive's CRC-32 of the entry
/// is checked (the zip reader checks it at the entry's end): a damaged entry is an error, not
/// silently different values. At most [`MAX_TRAILING_BYTES`] may follow the array.
pub(crate) fn check_entry_end(r: &mut dyn Read, path: &Path, key: &str) -> Result<()> {
    let rest = std::io::copy(&mut r.take(MAX_TRAILING_BYTES + 1), &mut std::io::sink())
        .map_err(|e| fmt_err(path, key, format!("{e} (the archive is damaged)")))?;
    if rest > MAX_TRAILING_BYTES {
        return Err(fmt_err(
            path,
            key,
            format!("more than {MAX_TRAILING_BYTES} bytes follow the array"),
        ));
    }
    Ok(())
}

/// The number of elements of `shape`, checked: every dimension and the product of the non-zero
/// ones at most [`MAX_ELEMENTS`].
fn element_count(shape: &[usize], path: &Path, key: &str) -> Result<u64> {
    let too_big = || {
        fmt_err(
            path,
            key,
            format!("shape {shape:?} has more than {MAX_ELEMENTS} elements"),
        )
    };
    let (mut count, mut span) = (1u64, 1u64);
    for &d in shape {
        let d = d as u64;
        count = count.checked_mul(d).ok_or_else(too_big)?;
        span = span.checked_mul(d.max(1)).ok_or_else(too_big)?;
        if span > MAX_ELEMENTS {
            return Err(too_big());
        }
    }
    Ok(count)
}

/// Reads the magic, the version, the header length (at most [`MAX_HEADER_BYTES`]) and the header.
fn read_header(r: &mut dyn Read, path: &Path, key: &str) -> Result<Header> {
    let mut pre = [0u8; 8];
    r.read_exact(&mut pre)
        .map_err(|_| fmt_err(path, key, "too short for a .npy header"))?;
    if &pre[..6] != b"\x93NUMPY" {
        return Err(fmt_err(path, key, "no .npy magic (\\x93NUMPY)"));
    }
    let len = match pre[6] {
        1 => {
            let mut b = [0u8; 2];
            r.read_exact(&mut b)
                .map_err(|_| fmt_err(path, key, "header length missing"))?;
            usize::from(u16::from_le_bytes(b))
        }
        2 | 3 => {
            let mut b = [0u8; 4];
            r.read_exact(&mut b)
                .map_err(|_| fmt_err(path, key, "header length missing"))?;
            u32::from_le_bytes(b) as usize
        }
        v => return Err(fmt_err(path, key, format!("unsupported .npy version {v}"))),
    };
    if len > MAX_HEADER_BYTES {
        return Err(fmt_err(
            path,
            key,
            format!("header length {len} exceeds {MAX_HEADER_BYTES} bytes"),
        ));
    }
    let mut text = vec![0u8; len];
    r.read_exact(&mut text)
        .map_err(|_| fmt_err(path, key, format!("file ends inside the {len}-byte header")))?;
    let text =
        std::str::from_utf8(&text).map_err(|_| fmt_err(path, key, "header is not UTF-8 text"))?;
    let consumed = (if pre[6] == 1 { 10 } else { 12 } + len) as u64;
    interpret(text, consumed, path, key)
}

/// The header dict's three fields.
fn interpret(text: &str, consumed: u64, path: &Path, key: &str) -> Result<Header> {
    let mut p = LitParser {
        s: text.as_bytes(),
        pos: 0,
    };
    let lit = p
        .value(0)
        .and_then(|v| p.end().map(|()| v))
        .map_err(|m| fmt_err(path, key, format!("header: {m}")))?;
    let Lit::Dict(items) = lit else {
        return Err(fmt_err(path, key, "header is not a dict"));
    };
    let (mut descr, mut fortran, mut shape) = (None, None, None);
    for (k, v) in items {
        let slot = match &k {
            Lit::Str(s) if s == "descr" => &mut descr,
            Lit::Str(s) if s == "fortran_order" => &mut fortran,
            Lit::Str(s) if s == "shape" => &mut shape,
            other => {
                return Err(fmt_err(path, key, format!("unknown header key {other:?}")));
            }
        };
        if slot.replace(v).is_some() {
            return Err(fmt_err(
                path,
                key,
                format!("header key {k:?} appears twice"),
            ));
        }
    }
    let missing = |f: &str| fmt_err(path, key, format!("header has no `{f}`"));
    let (elem, big_endian) = parse_descr(descr.ok_or_else(|| missing("descr"))?, path, key)?;
    let fortran = match fortran.ok_or_else(|| missing("fortran_order"))? {
        Lit::Bool(b) => b,
        other => return Err(fmt_err(path, key, format!("fortran_order {other:?}"))),
    };
    let shape = match shape.ok_or_else(|| missing("shape"))? {
        Lit::Seq(dims) => dims
            .into_iter()
            .map(|d| match d {
                Lit::Int(n) if n <= MAX_ELEMENTS => Ok(n as usize),
                other => Err(fmt_err(
                    path,
                    key,
                    format!("shape entry {other:?} is not a dimension in 0..={MAX_ELEMENTS}"),
                )),
            })
            .collect::<Result<Vec<usize>>>()?,
        other => {
            return Err(fmt_err(
                path,
                key,
                format!("shape {other:?} is not a tuple"),
            ));
        }
    };
    Ok(Header {
        elem,
        big_endian,
        fortran,
        shape,
        consumed,
    })
}

/// The element type and byte order of a `descr` string such as `<f8`, `|b1`, `<U7`, `|O`.
fn parse_descr(descr: Lit, path: &Path, key: &str) -> Result<(Elem, bool)> {
    let unsupported = |found: String| IoError::DType {
        path: path.to_path_buf(),
        key: key.to_string(),
        expected: "bool, int, uint, float32/64 or string".to_string(),
        found,
    };
    let Lit::Str(s) = descr else {
        return Err(unsupported(format!("a structured dtype {descr:?}")));
    };
    let (big, rest) = match s.as_bytes().first() {
        Some(b'>') => (true, &s[1..]),
        Some(b'<' | b'|' | b'=') => (false, &s[1..]),
        _ => (false, s.as_str()),
    };
    let mut chars = rest.chars();
    let code = chars.next().ok_or_else(|| unsupported(s.clone()))?;
    let size: Option<usize> = chars.as_str().parse().ok();
    let elem = match (code, size) {
        ('O', _) => Elem::Object,
        ('f', Some(n @ (4 | 8))) => Elem::Float(n),
        ('i', Some(n @ (1 | 2 | 4 | 8))) => Elem::Int(n),
        ('u', Some(n @ (1 | 2 | 4 | 8))) => Elem::Uint(n),
        ('b', Some(1)) | ('?', None) => Elem::Bool,
        ('U', Some(n)) if (1..=1 << 20).contains(&n) => Elem::Unicode(n),
        ('S' | 'a', Some(n)) if (1..=1 << 22).contains(&n) => Elem::Bytes(n),
        _ => return Err(unsupported(s.clone())),
    };
    Ok((elem, big))
}

/// Decodes `bytes` (a whole number of elements) into typed data.
fn decode(bytes: &[u8], elem: Elem, big: bool) -> Data {
    fn words<const N: usize>(bytes: &[u8], big: bool) -> impl Iterator<Item = [u8; N]> + '_ {
        bytes.chunks_exact(N).map(move |c| {
            let mut a = [0u8; N];
            a.copy_from_slice(c);
            if big {
                a.reverse();
            }
            a
        })
    }
    match elem {
        Elem::Float(8) => Data::F64(words::<8>(bytes, big).map(f64::from_le_bytes).collect()),
        Elem::Float(_) => Data::F32(words::<4>(bytes, big).map(f32::from_le_bytes).collect()),
        Elem::Int(8) => Data::I64(words::<8>(bytes, big).map(i64::from_le_bytes).collect()),
        Elem::Int(4) => Data::I64(
            words::<4>(bytes, big)
                .map(|w| i64::from(i32::from_le_bytes(w)))
                .collect(),
        ),
        Elem::Int(2) => Data::I64(
            words::<2>(bytes, big)
                .map(|w| i64::from(i16::from_le_bytes(w)))
                .collect(),
        ),
        Elem::Int(_) => Data::I64(bytes.iter().map(|&b| i64::from(b as i8)).collect()),
        Elem::Uint(8) => Data::U64(words::<8>(bytes, big).map(u64::from_le_bytes).collect()),
        Elem::Uint(4) => Data::I64(
            words::<4>(bytes, big)
                .map(|w| i64::from(u32::from_le_bytes(w)))
                .collect(),
        ),
        Elem::Uint(2) => Data::I64(
            words::<2>(bytes, big)
                .map(|w| i64::from(u16::from_le_bytes(w)))
                .collect(),
        ),
        Elem::Uint(_) => Data::I64(bytes.iter().map(|&b| i64::from(b)).collect()),
        Elem::Bool => Data::Bool(bytes.iter().map(|&b| b != 0).collect()),
        Elem::Unicode(n) => Data::Str(
            bytes
                .chunks_exact(4 * n)
                .map(|c| {
                    words::<4>(c, big)
                        .map(|w| char::from_u32(u32::from_le_bytes(w)).unwrap_or('\u{fffd}'))
                        .collect::<String>()
                        .trim_end_matches('\0')
                        .to_string()
                })
                .collect(),
        ),
        Elem::Bytes(n) => Data::Str(
            bytes
                .chunks_exact(n)
                .map(|c| {
                    String::from_utf8_lossy(c)
                        .trim_end_matches('\0')
                        .to_string()
                })
                .collect(),
        ),
        Elem::Object => Data::F64(Vec::new()),
    }
}

/// A parser of the Python literals numpy writes in headers: strings, `True` / `False`,
/// non-negative integers (an `L` suffix allowed), tuples, lists and dicts.
struct LitParser<'a> {
    s: &'a [u8],
    pos: usize,
}

impl LitParser<'_> {
    fn skip_ws(&mut self) {
        while self.s.get(self.pos).is_some_and(u8::is_ascii_whitespace) {
            self.pos += 1;
        }
    }

    fn peek(&mut self) -> Option<u8> {
        self.skip_ws();
        self.s.get(self.pos).copied()
    }

    /// Only whitespace is left.
    fn end(&mut self) -> std::result::Result<(), String> {
        match self.peek() {
            None => Ok(()),
            Some(c) => Err(format!("unexpected `{}` after the dict", c as char)),
        }
    }

    fn value(&mut self, depth: usize) -> std::result::Result<Lit, String> {
        if depth > MAX_DEPTH {
            return Err(format!("nested deeper than {MAX_DEPTH} levels"));
        }
        match self.peek() {
            Some(b'\'' | b'"') => self.string().map(Lit::Str),
            Some(b'(') => self.seq(b')', depth).map(Lit::Seq),
            Some(b'[') => self.seq(b']', depth).map(Lit::Seq),
            Some(b'{') => self.dict(depth),
            Some(c) if c.is_ascii_digit() => self.int(),
            Some(_) => self.word(),
            None => Err("ends early".into()),
        }
    }

    fn string(&mut self) -> std::result::Result<String, String> {
        let q = self.s[self.pos];
        let start = self.pos + 1;
        let len = self.s[start..]
            .iter()
            .position(|&c| c == q)
            .ok_or("unterminated string")?;
        self.pos = start + len + 1;
        Ok(String::from_utf8_lossy(&self.s[start..start + len]).into_owned())
    }

    fn int(&mut self) -> std::result::Result<Lit, String> {
        let start = self.pos;
        while self.s.get(self.pos).is_some_and(u8::is_ascii_digit) {
            self.pos += 1;
        }
        let digits = String::from_utf8_lossy(&self.s[start..self.pos]).into_owned();
        if self.s.get(self.pos) == Some(&b'L') {
            self.pos += 1;
        }
        digits
            .parse::<u64>()
            .map(Lit::Int)
            .map_err(|_| format!("integer {digits} is out of range"))
    }

    fn word(&mut self) -> std::result::Result<Lit, String> {
        let rest = &self.s[self.pos..];
        for (w, v) in [(&b"True"[..], true), (&b"False"[..], false)] {
            if rest.starts_with(w) {
                self.pos += w.len();
                return Ok(Lit::Bool(v));
            }
        }
        Err(format!("unexpected `{}`", rest[0] as char))
    }

    /// Items up to `close`, comma-separated, a trailing comma allowed.
    fn seq(&mut self, close: u8, depth: usize) -> std::result::Result<Vec<Lit>, String> {
        self.pos += 1;
        let mut out = Vec::new();
        loop {
            if self.peek() == Some(close) {
                self.pos += 1;
                return Ok(out);
            }
            out.push(self.value(depth + 1)?);
            match self.peek() {
                Some(b',') => self.pos += 1,
                Some(c) if c == close => {}
                _ => return Err(format!("expected `,` or `{}`", close as char)),
            }
        }
    }

    fn dict(&mut self, depth: usize) -> std::result::Result<Lit, String> {
        self.pos += 1;
        let mut out = Vec::new();
        loop {
            if self.peek() == Some(b'}') {
                self.pos += 1;
                return Ok(Lit::Dict(out));
            }
            let k = self.value(depth + 1)?;
            if self.peek() != Some(b':') {
                return Err("expected `:` in the dict".into());
            }
            self.pos += 1;
            let v = self.value(depth + 1)?;
            out.push((k, v));
            match self.peek() {
                Some(b',') => self.pos += 1,
                Some(b'}') => {}
                _ => return Err("expected `,` or `}` in the dict".into()),
            }
        }
    }
}
