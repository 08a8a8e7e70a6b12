//! Structure-aware mutators: each takes a valid file and returns a damaged variant that keeps
//! enough structure to get past the first checks of its parser (a number replaced by an
//! interesting one, a line repeated, an `.npy` shape made huge inside a well-formed zip, …).

use lemo_testkit::Rng;

/// Numbers that break arithmetic: zero, signs, huge and tiny magnitudes, powers of two at the
/// integer widths, non-finite spellings, and values just past common bounds.
pub const INTERESTING: &[&str] = &[
    "0",
    "-0",
    "1",
    "-1",
    "2",
    "7",
    "-7",
    "0.5",
    "1e-300",
    "1e300",
    "-1e300",
    "1.7976931348623157e308",
    "1e20",
    "NaN",
    "nan",
    "inf",
    "-inf",
    "Infinity",
    "255",
    "256",
    "65535",
    "65536",
    "2147483647",
    "2147483648",
    "4294967295",
    "4294967296",
    "9223372036854775807",
    "9223372036854775808",
    "18446744073709551615",
    "18446744073709551616",
    "1000000000000",
    "99999999999999999999999999",
    "0x10",
    "1e",
    "--1",
    "",
];

/// Integers for `.npy` shapes and counts.
pub const INTERESTING_DIMS: &[u64] = &[
    0,
    1,
    2,
    3,
    255,
    65536,
    1 << 31,
    1 << 32,
    (1 << 32) + 1,
    1 << 40,
    1 << 62,
    1 << 63,
    u64::MAX,
    1_000_000_000_000,
];

/// `.npy` dtype strings: the supported ones and others numpy writes.
pub const DESCRS: &[&str] = &[
    "<f8",
    "<f4",
    ">f8",
    "<i8",
    "<i4",
    "<i2",
    "|i1",
    "<u8",
    "<u4",
    "|u1",
    "|b1",
    "<U5",
    "|S3",
    "|O",
    "<f2",
    "<c16",
    "<M8[ns]",
    "<U0",
    "<U1000000000",
    "<f16",
    "",
    "f8",
    "<V8",
];

fn pick<'a, T>(rng: &mut Rng, v: &'a [T]) -> &'a T {
    &v[rng.next_u64() as usize % v.len()]
}

fn below(rng: &mut Rng, n: usize) -> usize {
    if n == 0 {
        0
    } else {
        rng.next_u64() as usize % n
    }
}

fn chance(rng: &mut Rng, p: f64) -> bool {
    rng.uniform() < p
}

/// Whether `tok` reads as a number (the tokens a number mutation replaces).
fn numeric(tok: &str) -> bool {
    let t = tok.trim_matches(|c: char| c == ',' || c == '[' || c == ']');
    !t.is_empty() && t.parse::<f64>().is_ok()
}

/// Splits text into alternating runs of separators and tokens (concatenating gives the text).
fn tokens(text: &str) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    let mut cur = String::new();
    let mut cur_sep = false;
    for c in text.chars() {
        let sep = c.is_whitespace() || ",:=[]{}()\"'".contains(c);
        if sep != cur_sep && !cur.is_empty() {
            out.push(std::mem::take(&mut cur));
        }
        cur_sep = sep;
        cur.push(c);
    }
    if !cur.is_empty() {
        out.push(cur);
    }
    out
}

/// One text-level mutation of `text`.
fn mutate_text_once(rng: &mut Rng, text: &str) -> String {
    let lines: Vec<&str> = text.split_inclusive('\n').collect();
    match below(rng, 10) {
        // a number replaced by an interesting one (most often: numbers carry the sizes)
        0..=3 => {
            let mut toks = tokens(text);
            let nums: Vec<usize> = (0..toks.len()).filter(|&i| numeric(&toks[i])).collect();
            if let Some(&i) = nums.get(below(rng, nums.len())) {
                toks[i] = pick(rng, INTERESTING).to_string();
            }
            toks.concat()
        }
        // a word replaced by another word of the file (keywords in the wrong place)
        4 => {
            let mut toks = tokens(text);
            let words: Vec<usize> = (0..toks.len())
                .filter(|&i| !toks[i].trim().is_empty() && !numeric(&toks[i]))
                .collect();
            if words.len() >= 2 {
                let a = words[below(rng, words.len())];
                let b = words[below(rng, words.len())];
                toks[a] = toks[b].clone();
            }
            toks.concat()
        }
        // a line deleted, repeated or swapped
        5 if !lines.is_empty() => {
            let mut l: Vec<&str> = lines.clone();
            let i = below(rng, l.len());
            match below(rng, 3) {
                0 => {
                    l.remove(i);
                }
                1 => {
                    let n = 1 + below(rng, 3);
                    for _ in 0..n {
                        l.insert(i, lines[i]);
                    }
                }
                _ => {
                    let j = below(rng, l.len());
                    l.swap(i, j);
                }
            }
            l.concat()
        }
        // a block of lines repeated many times (counts that disagree with the content)
        6 if lines.len() > 2 => {
            let a = below(rng, lines.len());
            let b = (a + 1 + below(rng, 8)).min(lines.len());
            let times = 1 + below(rng, 50);
            let mut out: String = lines[..b].concat();
            for _ in 0..times {
                out.push_str(&lines[a..b].concat());
            }
            out.push_str(&lines[b..].concat());
            out
        }
        // truncated
        7 => {
            let cut = below(rng, text.len() + 1);
            let mut end = cut;
            while !text.is_char_boundary(end) {
                end -= 1;
            }
            text[..end].to_string()
        }
        // stray characters
        8 => {
            let mut pos = below(rng, text.len() + 1);
            while !text.is_char_boundary(pos) {
                pos -= 1;
            }
            let junk = pick(
                rng,
                &[
                    "{", "}", "[", "]", "\"", ",", ":", "\n", "-", "e", "\u{fffd}", "\0", " 1",
                ],
            );
            format!("{}{junk}{}", &text[..pos], &text[pos..])
        }
        // a value nested deeply (parsers that recurse must bound their depth)
        9 if chance(rng, 0.3) => {
            let mut toks = tokens(text);
            let nums: Vec<usize> = (0..toks.len()).filter(|&i| numeric(&toks[i])).collect();
            if let Some(&i) = nums.get(below(rng, nums.len())) {
                let n = 1 + below(rng, 20_000);
                let (open, close) = *pick(rng, &[("[", "]"), ("(", ")"), ("{\"a\": ", "}")]);
                toks[i] = format!("{}{}{}", open.repeat(n), toks[i], close.repeat(n));
            }
            toks.concat()
        }
        // a token repeated (e.g. a channel list longer than its count)
        _ => {
            let mut toks = tokens(text);
            if !toks.is_empty() {
                let i = below(rng, toks.len());
                let t = toks[i].clone();
                toks.insert(i, format!("{t} "));
            }
            toks.concat()
        }
    }
}

/// One to four text-level mutations.
pub fn mutate_text(rng: &mut Rng, text: &str) -> String {
    let mut t = text.to_string();
    for _ in 0..1 + below(rng, 4) {
        t = mutate_text_once(rng, &t);
    }
    t
}

/// A JSON document mutated as a value (numbers made interesting, keys dropped, types changed,
/// arrays resized, nesting deepened), then sometimes as text.
pub fn mutate_json(rng: &mut Rng, text: &str) -> String {
    let Ok(mut v) = serde_json::from_str::<serde_json::Value>(text) else {
        return mutate_text(rng, text);
    };
    for _ in 0..1 + below(rng, 3) {
        let n = count_nodes(&v);
        let target = below(rng, n);
        let mut k = 0;
        mutate_node(rng, &mut v, target, &mut k);
    }
    let out = v.to_string();
    if chance(rng, 0.3) {
        mutate_text(rng, &out)
    } else {
        out
    }
}

fn count_nodes(v: &serde_json::Value) -> usize {
    1 + match v {
        serde_json::Value::Array(a) => a.iter().map(count_nodes).sum(),
        serde_json::Value::Object(o) => o.values().map(count_nodes).sum(),
        _ => 0,
    }
}

fn interesting_json(rng: &mut Rng) -> serde_json::Value {
    use serde_json::json;
    match below(rng, 9) {
        0 => json!(0),
        1 => json!(-1),
        2 => json!(1e300),
        3 => json!(-1e300),
        4 => json!(4294967296u64),
        5 => json!(u64::MAX),
        6 => json!(1e-300),
        7 => json!(0.5),
        _ => json!(1_000_000_000_000u64),
    }
}

/// Mutates the `target`-th node (pre-order) of `v`; `k` counts nodes visited.
fn mutate_node(rng: &mut Rng, v: &mut serde_json::Value, target: usize, k: &mut usize) {
    use serde_json::Value;
    if *k == target {
        *v = match below(rng, 7) {
            0 | 1 => interesting_json(rng),
            2 => Value::Null,
            3 => Value::String("x".into()),
            4 => Value::Array(vec![v.clone(); 1 + below(rng, 3)]),
            5 => match v {
                Value::Array(a) if !a.is_empty() => {
                    let mut a = a.clone();
                    a.truncate(below(rng, a.len()));
                    Value::Array(a)
                }
                Value::Object(o) if !o.is_empty() => {
                    let mut o = o.clone();
                    let key = o
                        .keys()
                        .nth(below(rng, o.len()))
                        .cloned()
                        .unwrap_or_default();
                    o.remove(&key);
                    Value::Object(o)
                }
                _ => Value::Bool(true),
            },
            _ => {
                let mut deep = v.clone();
                for _ in 0..below(rng, 300) {
                    deep = Value::Array(vec![deep]);
                }
                deep
            }
        };
        *k += count_nodes(v);
        return;
    }
    *k += 1;
    match v {
        Value::Array(a) => {
            for x in a {
                if *k > target {
                    return;
                }
                mutate_node(rng, x, target, k);
            }
        }
        Value::Object(o) => {
            for x in o.values_mut() {
                if *k > target {
                    return;
                }
                mutate_node(rng, x, target, k);
            }
        }
        _ => {}
    }
}

/// The parts of a `.npy` file: header fields and data.
#[derive(Clone, Debug)]
pub struct NpyParts {
    pub descr: String,
    pub fortran: bool,
    pub shape: Vec<u64>,
    pub data: Vec<u8>,
}

impl NpyParts {
    /// The file's bytes (version 1 header).
    pub fn bytes(&self) -> Vec<u8> {
        let dims: Vec<String> = self.shape.iter().map(u64::to_string).collect();
        let tuple = if dims.len() == 1 {
            format!("({},)", dims[0])
        } else {
            format!("({})", dims.join(", "))
        };
        let f = if self.fortran { "True" } else { "False" };
        let dict = format!(
            "{{'descr': '{}', 'fortran_order': {f}, 'shape': {tuple}, }}\n",
            self.descr
        );
        let mut out = b"\x93NUMPY\x01\x00".to_vec();
        out.extend((dict.len() as u16).to_le_bytes());
        out.extend(dict.as_bytes());
        out.extend(&self.data);
        out
    }
}

/// A damaged `.npy`: the shape, dtype, order, header text, length field or data mutated.
pub fn mutate_npy(rng: &mut Rng, parts: &NpyParts) -> Vec<u8> {
    let mut p = parts.clone();
    match below(rng, 8) {
        0 | 1 => {
            if p.shape.is_empty() || chance(rng, 0.2) {
                p.shape.push(*pick(rng, INTERESTING_DIMS));
            } else {
                let i = below(rng, p.shape.len());
                p.shape[i] = *pick(rng, INTERESTING_DIMS);
            }
        }
        2 => {
            p.descr = pick(rng, DESCRS).to_string();
        }
        3 => {
            p.fortran = !p.fortran;
            if chance(rng, 0.5) {
                p.shape.reverse();
            }
        }
        4 => {
            let cut = below(rng, p.data.len() + 1);
            p.data.truncate(cut);
        }
        5 => {
            let mut b = p.bytes();
            let i = below(rng, b.len());
            b[i] ^= 1 << below(rng, 8);
            return b;
        }
        6 => {
            // the header text mutated as text, the length field kept consistent
            let b = p.bytes();
            let len = usize::from(u16::from_le_bytes([b[8], b[9]]));
            let text = String::from_utf8_lossy(&b[10..10 + len]).into_owned();
            let t = mutate_text(rng, &text);
            let mut out = b[..8].to_vec();
            out.extend((t.len().min(65535) as u16).to_le_bytes());
            out.extend(t.as_bytes());
            out.extend(&b[10 + len..]);
            return out;
        }
        _ => {
            // the version and the length field
            let mut b = p.bytes();
            if chance(rng, 0.5) {
                b[6] = *pick(rng, &[0u8, 2, 3, 4, 255]);
            } else {
                b[8] = 0xff;
                b[9] = 0xff;
            }
            return b;
        }
    }
    p.bytes()
}

/// An `.npz` of named entries (each entry's bytes), stored or deflated.
pub fn zip_entries(entries: &[(String, Vec<u8>)], deflate: bool) -> Vec<u8> {
    use std::io::Write;
    let mut cursor = std::io::Cursor::new(Vec::new());
    let method = if deflate {
        zip::CompressionMethod::Deflated
    } else {
        zip::CompressionMethod::Stored
    };
    {
        let mut z = zip::ZipWriter::new(&mut cursor);
        for (name, bytes) in entries {
            let opts = zip::write::FileOptions::default().compression_method(method);
            if z.start_file(name.as_str(), opts).is_err() || z.write_all(bytes).is_err() {
                break;
            }
        }
        let _ = z.finish();
    }
    cursor.into_inner()
}

/// A damaged `.npz`: one entry's `.npy` damaged (in a well-formed zip), entries repeated,
/// dropped or renamed, or the zip container itself damaged.
pub fn mutate_npz(rng: &mut Rng, entries: &[(String, NpyParts)]) -> Vec<u8> {
    let mut e: Vec<(String, Vec<u8>)> = entries
        .iter()
        .map(|(n, p)| (format!("{n}.npy"), p.bytes()))
        .collect();
    let deflate = chance(rng, 0.3);
    match below(rng, 10) {
        0..=5 if !entries.is_empty() => {
            let i = below(rng, entries.len());
            e[i].1 = mutate_npy(rng, &entries[i].1);
            if chance(rng, 0.3) {
                let j = below(rng, entries.len());
                e[j].1 = mutate_npy(rng, &entries[j].1);
            }
        }
        6 if !e.is_empty() => {
            let i = below(rng, e.len());
            let dup = e[i].clone();
            e.push(dup);
        }
        7 if !e.is_empty() => {
            let i = below(rng, e.len());
            if chance(rng, 0.5) {
                e.remove(i);
            } else {
                e[i].0 = e[i].0.trim_end_matches(".npy").to_string();
            }
        }
        _ => {
            let mut z = zip_entries(&e, deflate);
            for _ in 0..1 + below(rng, 4) {
                let i = below(rng, z.len());
                z[i] = rng.next_u64() as u8;
            }
            if chance(rng, 0.3) {
                let cut = below(rng, z.len());
                z.truncate(cut);
            }
            return z;
        }
    }
    zip_entries(&e, deflate)
}

/// A damaged binary file: byte flips, an interesting 32- or 64-bit integer written somewhere
/// after `protect` bytes, or truncation. A text header of `protect` bytes is mutated as text.
pub fn mutate_binary(rng: &mut Rng, bytes: &[u8], protect: usize) -> Vec<u8> {
    let protect = protect.min(bytes.len());
    let mut b = bytes.to_vec();
    match below(rng, 5) {
        0 => {
            let head = String::from_utf8_lossy(&bytes[..protect]).into_owned();
            let mut out = mutate_text(rng, &head).into_bytes();
            out.extend(&bytes[protect..]);
            return out;
        }
        1 if b.len() > protect => {
            for _ in 0..1 + below(rng, 8) {
                let i = protect + below(rng, b.len() - protect);
                b[i] ^= 1 << below(rng, 8);
            }
        }
        2 if b.len() >= protect + 8 => {
            let i = protect + below(rng, b.len() - protect - 7);
            let v = *pick(rng, INTERESTING_DIMS);
            if chance(rng, 0.5) {
                b[i..i + 4].copy_from_slice(&(v as u32).to_le_bytes());
            } else {
                b[i..i + 8].copy_from_slice(&v.to_le_bytes());
            }
        }
        3 if b.len() >= protect + 8 => {
            let i = protect + below(rng, b.len() - protect - 7);
            let v = *pick(rng, &[f64::NAN, f64::INFINITY, 1e300, -1e300, 1e38, 0.0]);
            if chance(rng, 0.5) {
                b[i..i + 4].copy_from_slice(&(v as f32).to_le_bytes());
            } else {
                b[i..i + 8].copy_from_slice(&v.to_le_bytes());
            }
        }
        _ => {
            let cut = below(rng, b.len() + 1);
            b.truncate(cut);
        }
    }
    b
}

/// A damaged `.safetensors` file: its JSON header mutated as a value (the length field kept
/// consistent), the length field replaced by an interesting count, or the data damaged.
pub fn mutate_safetensors(rng: &mut Rng, bytes: &[u8]) -> Vec<u8> {
    let header_len = bytes
        .get(..8)
        .and_then(|b| b.try_into().ok())
        .map(u64::from_le_bytes)
        .and_then(|n| usize::try_from(n).ok())
        .filter(|&n| n <= bytes.len() - 8);
    let Some(len) = header_len else {
        return mutate_binary(rng, bytes, 0);
    };
    match below(rng, 3) {
        0 => {
            let text = String::from_utf8_lossy(&bytes[8..8 + len]).into_owned();
            let t = mutate_json(rng, &text);
            let mut out = (t.len() as u64).to_le_bytes().to_vec();
            out.extend(t.as_bytes());
            out.extend(&bytes[8 + len..]);
            out
        }
        1 => {
            let mut out = pick(rng, INTERESTING_DIMS).to_le_bytes().to_vec();
            out.extend(&bytes[8..]);
            out
        }
        _ => mutate_binary(rng, bytes, 8 + len),
    }
}
