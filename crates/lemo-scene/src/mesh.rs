//! Triangle meshes: PLY (ascii, binary little/big endian) and OBJ readers, PLY/OBJ writers,
//! manifold checks (reported as warnings) and vertex normals.
//!
//! Polygons with more than three corners are fan-triangulated. Properties other than the vertex
//! position and the face index list are read past and ignored.

use std::collections::HashMap;
use std::path::Path;

use glam::DVec3;

use crate::{Result, SceneError};

/// An indexed triangle mesh.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TriMesh {
    pub vertices: Vec<DVec3>,
    pub faces: Vec<[u32; 3]>,
}

/// Problems found in a mesh that do not stop it from being used.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct MeshReport {
    /// Undirected edges shared by more than two faces.
    pub non_manifold_edges: usize,
    /// Edges with exactly one face (the mesh is open there).
    pub boundary_edges: usize,
    /// Faces with a repeated vertex index (dropped on read).
    pub degenerate_faces: usize,
    /// Human-readable warnings (also logged with `tracing::warn!`).
    pub warnings: Vec<String>,
}

impl MeshReport {
    pub fn is_closed_manifold(&self) -> bool {
        self.non_manifold_edges == 0 && self.boundary_edges == 0
    }
}

impl TriMesh {
    /// Checks indices and finiteness; `what` names the mesh in errors.
    pub fn new(vertices: Vec<DVec3>, faces: Vec<[u32; 3]>, what: &str) -> Result<TriMesh> {
        if let Some(i) = vertices.iter().position(|v| !v.is_finite()) {
            return Err(crate::invalid(
                what,
                format!("vertex {i} is not finite: {:?}", vertices[i]),
            ));
        }
        let n = vertices.len();
        if let Some((fi, f)) = faces
            .iter()
            .enumerate()
            .find(|(_, f)| f.iter().any(|&i| i as usize >= n))
        {
            return Err(crate::invalid(
                what,
                format!("face {fi} {f:?} indexes past the {n} vertices"),
            ));
        }
        Ok(TriMesh { vertices, faces })
    }

    /// Reads a `.ply` or `.obj` file (by extension) and checks it.
    pub fn load(path: &Path) -> Result<(TriMesh, MeshReport)> {
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase);
        let mesh = match ext.as_deref() {
            Some("ply") => read_ply(path)?,
            Some("obj") => read_obj(path)?,
            _ => {
                return Err(SceneError::Field {
                    path: path.to_path_buf(),
                    field: "extension".into(),
                    message: "expected a .ply or .obj mesh".into(),
                });
            }
        };
        let (mesh, degenerate) = mesh.drop_degenerate();
        let mut report = mesh.check();
        report.degenerate_faces = degenerate;
        if degenerate > 0 {
            report.warnings.push(format!(
                "{degenerate} degenerate faces (repeated vertex) dropped"
            ));
        }
        for w in &report.warnings {
            tracing::warn!("{}: {w}", path.display());
        }
        Ok((mesh, report))
    }

    fn drop_degenerate(self) -> (TriMesh, usize) {
        let before = self.faces.len();
        let faces: Vec<[u32; 3]> = self
            .faces
            .into_iter()
            .filter(|f| f[0] != f[1] && f[1] != f[2] && f[0] != f[2])
            .collect();
        let dropped = before - faces.len();
        (
            TriMesh {
                vertices: self.vertices,
                faces,
            },
            dropped,
        )
    }

    /// Edge-manifoldness and boundary check.
    pub fn check(&self) -> MeshReport {
        let mut edges: HashMap<(u32, u32), u32> = HashMap::with_capacity(self.faces.len() * 2);
        for f in &self.faces {
            for e in 0..3 {
                let (a, b) = (f[e], f[(e + 1) % 3]);
                *edges.entry((a.min(b), a.max(b))).or_insert(0) += 1;
            }
        }
        let non_manifold_edges = edges.values().filter(|&&c| c > 2).count();
        let boundary_edges = edges.values().filter(|&&c| c == 1).count();
        let mut warnings = Vec::new();
        if non_manifold_edges > 0 {
            warnings.push(format!(
                "non-manifold mesh: {non_manifold_edges} edges are shared by more than two faces"
            ));
        }
        if boundary_edges > 0 {
            warnings.push(format!(
                "open mesh: {boundary_edges} boundary edges (inside/outside may be ill-defined)"
            ));
        }
        MeshReport {
            non_manifold_edges,
            boundary_edges,
            degenerate_faces: 0,
            warnings,
        }
    }

    /// Appends `other` (re-indexing its faces).
    pub fn append(&mut self, other: &TriMesh) {
        let off = self.vertices.len() as u32;
        self.vertices.extend_from_slice(&other.vertices);
        self.faces.extend(
            other
                .faces
                .iter()
                .map(|f| [f[0] + off, f[1] + off, f[2] + off]),
        );
    }

    /// Applies `x ↦ R·x + t` (R row-major 3×3).
    pub fn transformed(&self, r: &[[f64; 3]; 3], t: [f64; 3]) -> TriMesh {
        let vertices = self
            .vertices
            .iter()
            .map(|v| {
                DVec3::new(
                    r[0][0] * v.x + r[0][1] * v.y + r[0][2] * v.z + t[0],
                    r[1][0] * v.x + r[1][1] * v.y + r[1][2] * v.z + t[1],
                    r[2][0] * v.x + r[2][1] * v.y + r[2][2] * v.z + t[2],
                )
            })
            .collect();
        TriMesh {
            vertices,
            faces: self.faces.clone(),
        }
    }

    /// Axis-aligned bounds (min, max); zeros for an empty mesh.
    pub fn bounds(&self) -> (DVec3, DVec3) {
        if self.vertices.is_empty() {
            return (DVec3::ZERO, DVec3::ZERO);
        }
        let mut lo = DVec3::splat(f64::INFINITY);
        let mut hi = DVec3::splat(f64::NEG_INFINITY);
        for v in &self.vertices {
            lo = lo.min(*v);
            hi = hi.max(*v);
        }
        (lo, hi)
    }

    /// Area-weighted vertex normals (unit; zero for isolated vertices).
    pub fn vertex_normals(&self) -> Vec<DVec3> {
        let mut n = vec![DVec3::ZERO; self.vertices.len()];
        for f in &self.faces {
            let [a, b, c] = f.map(|i| self.vertices[i as usize]);
            let fn_ = (b - a).cross(c - a);
            for &i in f {
                n[i as usize] += fn_;
            }
        }
        n.into_iter().map(|v| v.normalize_or_zero()).collect()
    }

    /// Writes a binary little-endian PLY (float32 positions, int32 indices), atomically.
    pub fn write_ply(&self, path: &Path) -> Result<()> {
        let mut bytes = format!(
            "ply\nformat binary_little_endian 1.0\ncomment written by lemo-scene\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nelement face {}\nproperty list uchar int vertex_indices\nend_header\n",
            self.vertices.len(),
            self.faces.len()
        )
        .into_bytes();
        for v in &self.vertices {
            for c in [v.x, v.y, v.z] {
                bytes.extend_from_slice(&(c as f32).to_le_bytes());
            }
        }
        for f in &self.faces {
            bytes.push(3);
            for &i in f {
                bytes.extend_from_slice(&(i as i32).to_le_bytes());
            }
        }
        Ok(lemo_io::write_atomic_bytes(path, &bytes)?)
    }

    /// Writes an ascii PLY, atomically.
    pub fn write_ply_ascii(&self, path: &Path) -> Result<()> {
        use std::fmt::Write;
        let mut s = format!(
            "ply\nformat ascii 1.0\nelement vertex {}\nproperty double x\nproperty double y\nproperty double z\nelement face {}\nproperty list uchar int vertex_indices\nend_header\n",
            self.vertices.len(),
            self.faces.len()
        );
        for v in &self.vertices {
            let _ = writeln!(s, "{:e} {:e} {:e}", v.x, v.y, v.z);
        }
        for f in &self.faces {
            let _ = writeln!(s, "3 {} {} {}", f[0], f[1], f[2]);
        }
        Ok(lemo_io::write_atomic_bytes(path, s.as_bytes())?)
    }

    /// Writes a Wavefront OBJ, atomically.
    pub fn write_obj(&self, path: &Path) -> Result<()> {
        use std::fmt::Write;
        let mut s = String::from("# written by lemo-scene\n");
        for v in &self.vertices {
            let _ = writeln!(s, "v {:e} {:e} {:e}", v.x, v.y, v.z);
        }
        for f in &self.faces {
            let _ = writeln!(s, "f {} {} {}", f[0] + 1, f[1] + 1, f[2] + 1);
        }
        Ok(lemo_io::write_atomic_bytes(path, s.as_bytes())?)
    }
}

fn parse_err(path: &Path, line: usize, message: impl Into<String>) -> SceneError {
    SceneError::Parse {
        path: path.to_path_buf(),
        line,
        message: message.into(),
    }
}

fn fan(poly: &[u32], faces: &mut Vec<[u32; 3]>) {
    for k in 1..poly.len().saturating_sub(1) {
        faces.push([poly[0], poly[k], poly[k + 1]]);
    }
}

/// Reads a Wavefront OBJ (`v` and `f` records; `f` corners may be `v`, `v/vt`, `v/vt/vn`, `v//vn`,
/// negative indices count from the end).
pub fn read_obj(path: &Path) -> Result<TriMesh> {
    let text = crate::read_text(path)?;
    let mut vertices = Vec::new();
    let mut faces = Vec::new();
    for (ln, line) in text.lines().enumerate() {
        let ln = ln + 1;
        let line = line.split('#').next().unwrap_or("").trim();
        let mut it = line.split_whitespace();
        match it.next() {
            Some("v") => {
                let mut c = [0.0; 3];
                for (k, o) in c.iter_mut().enumerate() {
                    let tok = it.next().ok_or_else(|| {
                        parse_err(path, ln, format!("vertex needs 3 coordinates, found {k}"))
                    })?;
                    *o = tok.parse::<f64>().map_err(|_| {
                        parse_err(path, ln, format!("bad vertex coordinate `{tok}`"))
                    })?;
                    if !o.is_finite() {
                        return Err(parse_err(
                            path,
                            ln,
                            format!("non-finite vertex coordinate `{tok}`"),
                        ));
                    }
                }
                vertices.push(DVec3::from_array(c));
            }
            Some("f") => {
                let mut poly = Vec::with_capacity(4);
                for tok in it {
                    let idx = tok.split('/').next().unwrap_or("");
                    let i: i64 = idx
                        .parse()
                        .map_err(|_| parse_err(path, ln, format!("bad face index `{tok}`")))?;
                    let n = vertices.len() as i64;
                    let abs = if i > 0 {
                        i - 1
                    } else if i < 0 {
                        n + i
                    } else {
                        -1
                    };
                    if abs < 0 || abs >= n {
                        return Err(parse_err(
                            path,
                            ln,
                            format!("face index {i} out of range (1..={n} vertices so far)"),
                        ));
                    }
                    poly.push(abs as u32);
                }
                if poly.len() < 3 {
                    return Err(parse_err(
                        path,
                        ln,
                        format!("face needs at least 3 corners, found {}", poly.len()),
                    ));
                }
                fan(&poly, &mut faces);
            }
            _ => {}
        }
    }
    TriMesh::new(vertices, faces, &path.display().to_string())
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn parse(s: &str) -> Option<Scalar> {
        Some(match s {
            "char" | "int8" => Scalar::I8,
            "uchar" | "uint8" => Scalar::U8,
            "short" | "int16" => Scalar::I16,
            "ushort" | "uint16" => Scalar::U16,
            "int" | "int32" => Scalar::I32,
            "uint" | "uint32" => Scalar::U32,
            "float" | "float32" => Scalar::F32,
            "double" | "float64" => Scalar::F64,
            _ => return None,
        })
    }
    fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }
    fn read(self, b: &[u8], little: bool) -> f64 {
        macro_rules! rd {
            ($t:ty, $n:expr) => {{
                let mut a = [0u8; $n];
                a.copy_from_slice(&b[..$n]);
                (if little {
                    <$t>::from_le_bytes(a)
                } else {
                    <$t>::from_be_bytes(a)
                }) as f64
            }};
        }
        match self {
            Scalar::I8 => f64::from(b[0] as i8),
            Scalar::U8 => f64::from(b[0]),
            Scalar::I16 => rd!(i16, 2),
            Scalar::U16 => rd!(u16, 2),
            Scalar::I32 => rd!(i32, 4),
            Scalar::U32 => rd!(u32, 4),
            Scalar::F32 => rd!(f32, 4),
            Scalar::F64 => rd!(f64, 8),
        }
    }
}

#[derive(Debug)]
enum Prop {
    One {
        name: String,
        ty: Scalar,
    },
    List {
        name: String,
        count: Scalar,
        item: Scalar,
    },
}

#[derive(Debug)]
struct Element {
    name: String,
    count: usize,
    props: Vec<Prop>,
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum PlyFormat {
    Ascii,
    Binary { little: bool },
}

/// Reads a PLY mesh: `vertex` (x, y, z) and `face` (`vertex_indices` or `vertex_index` list).
pub fn read_ply(path: &Path) -> Result<TriMesh> {
    let bytes = std::fs::read(path).map_err(|source| SceneError::File {
        path: path.to_path_buf(),
        source,
    })?;
    // Header: ascii lines up to `end_header`.
    let mut pos = 0usize;
    let mut line_no = 0usize;
    let next_line = |pos: &mut usize, line_no: &mut usize| -> Option<(usize, String)> {
        if *pos >= bytes.len() {
            return None;
        }
        let end = bytes[*pos..]
            .iter()
            .position(|&b| b == b'\n')
            .map_or(bytes.len(), |e| *pos + e);
        let s = String::from_utf8_lossy(&bytes[*pos..end])
            .trim_end_matches('\r')
            .to_string();
        *pos = (end + 1).min(bytes.len());
        *line_no += 1;
        Some((*line_no, s))
    };
    let (_, magic) =
        next_line(&mut pos, &mut line_no).ok_or_else(|| parse_err(path, 1, "empty file"))?;
    if magic.trim() != "ply" {
        return Err(parse_err(
            path,
            1,
            format!("not a PLY file (first line `{}`)", magic.trim()),
        ));
    }
    let mut format = None;
    let mut elements: Vec<Element> = Vec::new();
    let header_end_line;
    loop {
        let (ln, line) = next_line(&mut pos, &mut line_no)
            .ok_or_else(|| parse_err(path, line_no, "header has no `end_header`"))?;
        let toks: Vec<&str> = line.split_whitespace().collect();
        match toks.first().copied() {
            Some("format") => {
                format = Some(match toks.get(1).copied() {
                    Some("ascii") => PlyFormat::Ascii,
                    Some("binary_little_endian") => PlyFormat::Binary { little: true },
                    Some("binary_big_endian") => PlyFormat::Binary { little: false },
                    other => {
                        return Err(parse_err(path, ln, format!("unknown PLY format {other:?}")));
                    }
                });
            }
            Some("element") => {
                let (Some(name), Some(count)) = (
                    toks.get(1),
                    toks.get(2).and_then(|c| c.parse::<usize>().ok()),
                ) else {
                    return Err(parse_err(path, ln, format!("bad element line `{line}`")));
                };
                elements.push(Element {
                    name: name.to_string(),
                    count,
                    props: Vec::new(),
                });
            }
            Some("property") => {
                let el = elements
                    .last_mut()
                    .ok_or_else(|| parse_err(path, ln, "property before any element"))?;
                let bad = || parse_err(path, ln, format!("bad property line `{line}`"));
                if toks.get(1) == Some(&"list") {
                    let count = toks.get(2).and_then(|s| Scalar::parse(s)).ok_or_else(bad)?;
                    let item = toks.get(3).and_then(|s| Scalar::parse(s)).ok_or_else(bad)?;
                    let name = toks.get(4).ok_or_else(bad)?.to_string();
                    el.props.push(Prop::List { name, count, item });
                } else {
                    let ty = toks.get(1).and_then(|s| Scalar::parse(s)).ok_or_else(bad)?;
                    let name = toks.get(2).ok_or_else(bad)?.to_string();
                    el.props.push(Prop::One { name, ty });
                }
            }
            Some("end_header") => {
                header_end_line = ln;
                break;
            }
            Some("comment") | Some("obj_info") | None => {}
            Some(other) => {
                return Err(parse_err(
                    path,
                    ln,
                    format!("unknown header keyword `{other}`"),
                ));
            }
        }
    }
    let format =
        format.ok_or_else(|| parse_err(path, header_end_line, "header has no `format` line"))?;
    let vert_el = elements
        .iter()
        .position(|e| e.name == "vertex")
        .ok_or_else(|| SceneError::Missing {
            path: path.to_path_buf(),
            what: "PLY element `vertex`".into(),
        })?;
    let xyz: Vec<usize> = ["x", "y", "z"]
        .iter()
        .map(|n| {
            elements[vert_el]
                .props
                .iter()
                .position(|p| matches!(p, Prop::One { name, .. } if name == n))
                .ok_or_else(|| SceneError::Missing {
                    path: path.to_path_buf(),
                    what: format!("PLY vertex property `{n}`"),
                })
        })
        .collect::<Result<_>>()?;
    let face_prop = |e: &Element| {
        e.props.iter().position(|p| matches!(p, Prop::List { name, .. } if name == "vertex_indices" || name == "vertex_index"))
    };

    let mut vertices = Vec::new();
    let mut faces = Vec::new();
    match format {
        PlyFormat::Ascii => {
            let body = String::from_utf8_lossy(&bytes[pos..]).into_owned();
            let mut lines = body
                .lines()
                .enumerate()
                .map(|(i, l)| (i + header_end_line + 1, l))
                .filter(|(_, l)| !l.trim().is_empty());
            for el in &elements {
                let fprop = if el.name == "face" {
                    face_prop(el)
                } else {
                    None
                };
                for k in 0..el.count {
                    let (ln, line) = lines.next().ok_or_else(|| {
                        parse_err(
                            path,
                            line_no,
                            format!(
                                "file ends inside element `{}` ({k} of {} read)",
                                el.name, el.count
                            ),
                        )
                    })?;
                    let toks: Vec<&str> = line.split_whitespace().collect();
                    let mut t = 0usize;
                    let num = |t: &mut usize| -> Result<f64> {
                        let tok = toks
                            .get(*t)
                            .ok_or_else(|| parse_err(path, ln, "too few values on the line"))?;
                        *t += 1;
                        tok.parse::<f64>()
                            .map_err(|_| parse_err(path, ln, format!("bad number `{tok}`")))
                    };
                    let mut vals = [0.0; 3];
                    for (pi, p) in el.props.iter().enumerate() {
                        match p {
                            Prop::One { .. } => {
                                let v = num(&mut t)?;
                                if el.name == "vertex"
                                    && let Some(a) = xyz.iter().position(|&x| x == pi)
                                {
                                    if !v.is_finite() {
                                        return Err(parse_err(
                                            path,
                                            ln,
                                            "non-finite vertex coordinate",
                                        ));
                                    }
                                    vals[a] = v;
                                }
                            }
                            Prop::List { .. } => {
                                let n = num(&mut t)?;
                                if n < 0.0 || n.fract() != 0.0 {
                                    return Err(parse_err(
                                        path,
                                        ln,
                                        format!("bad list length {n}"),
                                    ));
                                }
                                let mut poly = Vec::with_capacity(n as usize);
                                for _ in 0..n as usize {
                                    let i = num(&mut t)?;
                                    if i < 0.0 || i.fract() != 0.0 {
                                        return Err(parse_err(
                                            path,
                                            ln,
                                            format!("bad vertex index {i}"),
                                        ));
                                    }
                                    poly.push(i as u32);
                                }
                                if fprop == Some(pi) {
                                    if poly.len() < 3 {
                                        return Err(parse_err(
                                            path,
                                            ln,
                                            format!(
                                                "face needs at least 3 corners, found {}",
                                                poly.len()
                                            ),
                                        ));
                                    }
                                    if let Some(&bad) = poly
                                        .iter()
                                        .find(|&&i| i as usize >= elements[vert_el].count)
                                    {
                                        return Err(parse_err(
                                            path,
                                            ln,
                                            format!(
                                                "vertex index {bad} out of range ({} vertices)",
                                                elements[vert_el].count
                                            ),
                                        ));
                                    }
                                    fan(&poly, &mut faces);
                                }
                            }
                        }
                    }
                    if el.name == "vertex" {
                        vertices.push(DVec3::from_array(vals));
                    }
                }
            }
        }
        PlyFormat::Binary { little } => {
            let mut off = pos;
            let data = &bytes;
            let eof = |what: &str| SceneError::Parse {
                path: path.to_path_buf(),
                line: header_end_line,
                message: format!(
                    "binary data ends early while reading {what} (header ends at line {header_end_line})"
                ),
            };
            for el in &elements {
                let fprop = if el.name == "face" {
                    face_prop(el)
                } else {
                    None
                };
                for _ in 0..el.count {
                    let mut vals = [0.0; 3];
                    for (pi, p) in el.props.iter().enumerate() {
                        match p {
                            Prop::One { ty, .. } => {
                                let s = ty.size();
                                if off + s > data.len() {
                                    return Err(eof(&format!("element `{}`", el.name)));
                                }
                                let v = ty.read(&data[off..], little);
                                off += s;
                                if el.name == "vertex"
                                    && let Some(a) = xyz.iter().position(|&x| x == pi)
                                {
                                    if !v.is_finite() {
                                        return Err(crate::invalid(
                                            path.display().to_string(),
                                            format!(
                                                "non-finite vertex coordinate in vertex {}",
                                                vertices.len()
                                            ),
                                        ));
                                    }
                                    vals[a] = v;
                                }
                            }
                            Prop::List { count, item, .. } => {
                                if off + count.size() > data.len() {
                                    return Err(eof(&format!("element `{}`", el.name)));
                                }
                                let n = count.read(&data[off..], little);
                                off += count.size();
                                if n < 0.0 {
                                    return Err(crate::invalid(
                                        path.display().to_string(),
                                        format!("negative list length {n} at byte {off}"),
                                    ));
                                }
                                let n = n as usize;
                                if off + n * item.size() > data.len() {
                                    return Err(eof(&format!("element `{}`", el.name)));
                                }
                                if fprop == Some(pi) {
                                    let mut poly = Vec::with_capacity(n);
                                    for k in 0..n {
                                        let i = item.read(&data[off + k * item.size()..], little);
                                        if i < 0.0 || i as usize >= elements[vert_el].count {
                                            return Err(crate::invalid(
                                                path.display().to_string(),
                                                format!(
                                                    "face {} has vertex index {i} out of range ({} vertices)",
                                                    faces.len(),
                                                    elements[vert_el].count
                                                ),
                                            ));
                                        }
                                        poly.push(i as u32);
                                    }
                                    if poly.len() < 3 {
                                        return Err(crate::invalid(
                                            path.display().to_string(),
                                            format!("a face has {} corners (need 3)", poly.len()),
                                        ));
                                    }
                                    fan(&poly, &mut faces);
                                }
                                off += n * item.size();
                            }
                        }
                    }
                    if el.name == "vertex" {
                        vertices.push(DVec3::from_array(vals));
                    }
                }
            }
        }
    }
    TriMesh::new(vertices, faces, &path.display().to_string())
}
