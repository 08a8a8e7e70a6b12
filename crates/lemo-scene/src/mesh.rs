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
    let mut lines = HeaderLines {
        bytes: &bytes,
        pos: 0,
        line_no: 0,
    };
    let header = read_ply_header(path, &mut lines)?;
    let layout = PlyLayout::new(path, &header.elements)?;
    let mut body = PlyBody {
        path,
        layout: &layout,
        vertices: Vec::new(),
        faces: Vec::new(),
    };
    match header.format {
        PlyFormat::Ascii => body.read_ascii(&header, &bytes[lines.pos..])?,
        PlyFormat::Binary { little } => body.read_binary(
            &header,
            BinaryCursor {
                path,
                data: &bytes,
                off: lines.pos,
                little,
                end_line: header.end_line,
            },
        )?,
    }
    TriMesh::new(body.vertices, body.faces, &path.display().to_string())
}

/// A parsed PLY header.
struct PlyHeader {
    format: PlyFormat,
    elements: Vec<Element>,
    /// Line number of `end_header`.
    end_line: usize,
}

/// The ascii header lines of a PLY file, read one at a time.
struct HeaderLines<'a> {
    bytes: &'a [u8],
    /// Byte offset of the next line (after the header: of the body).
    pos: usize,
    /// Number of the last line read (1-based).
    line_no: usize,
}

impl HeaderLines<'_> {
    /// The next line (without its `\n` / `\r\n`) and its number.
    fn next_line(&mut self) -> Option<(usize, String)> {
        let bytes = self.bytes;
        if self.pos >= bytes.len() {
            return None;
        }
        let end = bytes[self.pos..]
            .iter()
            .position(|&b| b == b'\n')
            .map_or(bytes.len(), |e| self.pos + e);
        let s = String::from_utf8_lossy(&bytes[self.pos..end])
            .trim_end_matches('\r')
            .to_string();
        self.pos = (end + 1).min(bytes.len());
        self.line_no += 1;
        Some((self.line_no, s))
    }
}

/// Reads the header up to `end_header`: the `ply` magic line, the format and the elements with
/// their properties.
fn read_ply_header(path: &Path, lines: &mut HeaderLines<'_>) -> Result<PlyHeader> {
    let (_, magic) = lines
        .next_line()
        .ok_or_else(|| parse_err(path, 1, "empty file"))?;
    if magic.trim() != "ply" {
        return Err(parse_err(
            path,
            1,
            format!("not a PLY file (first line `{}`)", magic.trim()),
        ));
    }
    let mut format = None;
    let mut elements: Vec<Element> = Vec::new();
    let end_line = loop {
        let (ln, line) = lines
            .next_line()
            .ok_or_else(|| parse_err(path, lines.line_no, "header has no `end_header`"))?;
        if parse_header_line(path, ln, &line, &mut format, &mut elements)? {
            break ln;
        }
    };
    let format = format.ok_or_else(|| parse_err(path, end_line, "header has no `format` line"))?;
    Ok(PlyHeader {
        format,
        elements,
        end_line,
    })
}

/// Applies header line `ln` to the format and elements read so far; `true` at `end_header`.
fn parse_header_line(
    path: &Path,
    ln: usize,
    line: &str,
    format: &mut Option<PlyFormat>,
    elements: &mut Vec<Element>,
) -> Result<bool> {
    let toks: Vec<&str> = line.split_whitespace().collect();
    match toks.first().copied() {
        Some("format") => *format = Some(parse_format(path, ln, &toks)?),
        Some("element") => elements.push(parse_element(path, ln, line, &toks)?),
        Some("property") => {
            let el = elements
                .last_mut()
                .ok_or_else(|| parse_err(path, ln, "property before any element"))?;
            el.props.push(parse_property(path, ln, line, &toks)?);
        }
        Some("end_header") => return Ok(true),
        Some("comment") | Some("obj_info") | None => {}
        Some(other) => {
            return Err(parse_err(
                path,
                ln,
                format!("unknown header keyword `{other}`"),
            ));
        }
    }
    Ok(false)
}

/// A `format <kind> <version>` line.
fn parse_format(path: &Path, ln: usize, toks: &[&str]) -> Result<PlyFormat> {
    Ok(match toks.get(1).copied() {
        Some("ascii") => PlyFormat::Ascii,
        Some("binary_little_endian") => PlyFormat::Binary { little: true },
        Some("binary_big_endian") => PlyFormat::Binary { little: false },
        other => {
            return Err(parse_err(path, ln, format!("unknown PLY format {other:?}")));
        }
    })
}

/// An `element <name> <count>` line (its properties follow).
fn parse_element(path: &Path, ln: usize, line: &str, toks: &[&str]) -> Result<Element> {
    let (Some(name), Some(count)) = (
        toks.get(1),
        toks.get(2).and_then(|c| c.parse::<usize>().ok()),
    ) else {
        return Err(parse_err(path, ln, format!("bad element line `{line}`")));
    };
    Ok(Element {
        name: name.to_string(),
        count,
        props: Vec::new(),
    })
}

/// A `property <type> <name>` or `property list <count type> <item type> <name>` line.
fn parse_property(path: &Path, ln: usize, line: &str, toks: &[&str]) -> Result<Prop> {
    let bad = || parse_err(path, ln, format!("bad property line `{line}`"));
    if toks.get(1) == Some(&"list") {
        let count = toks.get(2).and_then(|s| Scalar::parse(s)).ok_or_else(bad)?;
        let item = toks.get(3).and_then(|s| Scalar::parse(s)).ok_or_else(bad)?;
        let name = toks.get(4).ok_or_else(bad)?.to_string();
        Ok(Prop::List { name, count, item })
    } else {
        let ty = toks.get(1).and_then(|s| Scalar::parse(s)).ok_or_else(bad)?;
        let name = toks.get(2).ok_or_else(bad)?.to_string();
        Ok(Prop::One { name, ty })
    }
}

/// Where the mesh data sits among the elements.
struct PlyLayout {
    /// Record count of the (first) `vertex` element.
    num_vertices: usize,
    /// Slots of the `x`, `y`, `z` properties in that element.
    xyz: Vec<usize>,
}

impl PlyLayout {
    /// Finds the `vertex` element and its `x`, `y`, `z` properties.
    fn new(path: &Path, elements: &[Element]) -> Result<PlyLayout> {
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
        Ok(PlyLayout {
            num_vertices: elements[vert_el].count,
            xyz,
        })
    }

    /// The axis (0, 1, 2) that vertex property slot `pi` holds, if any.
    fn axis(&self, pi: usize) -> Option<usize> {
        self.xyz.iter().position(|&x| x == pi)
    }
}

/// The slot of the face index list (`vertex_indices` or `vertex_index`) of a `face` element;
/// `None` for other elements.
fn face_list_prop(el: &Element) -> Option<usize> {
    if el.name != "face" {
        return None;
    }
    el.props.iter().position(
        |p| matches!(p, Prop::List { name, .. } if name == "vertex_indices" || name == "vertex_index"),
    )
}

/// The mesh being read from a PLY body.
struct PlyBody<'a> {
    path: &'a Path,
    layout: &'a PlyLayout,
    vertices: Vec<DVec3>,
    faces: Vec<[u32; 3]>,
}

impl PlyBody<'_> {
    /// Reads an ascii body: one line per record (blank lines skipped), errors by line number.
    fn read_ascii(&mut self, header: &PlyHeader, body: &[u8]) -> Result<()> {
        let body = String::from_utf8_lossy(body).into_owned();
        let mut lines = body
            .lines()
            .enumerate()
            .map(|(i, l)| (i + header.end_line + 1, l))
            .filter(|(_, l)| !l.trim().is_empty());
        for el in &header.elements {
            let fprop = face_list_prop(el);
            for k in 0..el.count {
                let (ln, line) = lines.next().ok_or_else(|| {
                    parse_err(
                        self.path,
                        header.end_line,
                        format!(
                            "file ends inside element `{}` ({k} of {} read)",
                            el.name, el.count
                        ),
                    )
                })?;
                self.ascii_record(el, fprop, ln, line)?;
            }
        }
        Ok(())
    }

    /// One ascii record of `el` on line `ln`; `fprop` is its face list slot.
    fn ascii_record(
        &mut self,
        el: &Element,
        fprop: Option<usize>,
        ln: usize,
        line: &str,
    ) -> Result<()> {
        let mut toks = AsciiTokens {
            path: self.path,
            ln,
            toks: line.split_whitespace().collect(),
            next: 0,
        };
        let mut vals = [0.0; 3];
        for (pi, p) in el.props.iter().enumerate() {
            match p {
                Prop::One { .. } => {
                    let v = toks.num()?;
                    if el.name == "vertex"
                        && let Some(a) = self.layout.axis(pi)
                    {
                        if !v.is_finite() {
                            return Err(parse_err(self.path, ln, "non-finite vertex coordinate"));
                        }
                        vals[a] = v;
                    }
                }
                Prop::List { .. } => {
                    let poly = toks.index_list()?;
                    if fprop == Some(pi) {
                        self.push_ascii_face(ln, &poly)?;
                    }
                }
            }
        }
        if el.name == "vertex" {
            self.vertices.push(DVec3::from_array(vals));
        }
        Ok(())
    }

    /// Checks the corners of an ascii face (line `ln`) and fan-triangulates it.
    fn push_ascii_face(&mut self, ln: usize, poly: &[u32]) -> Result<()> {
        if poly.len() < 3 {
            return Err(parse_err(
                self.path,
                ln,
                format!("face needs at least 3 corners, found {}", poly.len()),
            ));
        }
        let nv = self.layout.num_vertices;
        if let Some(&bad) = poly.iter().find(|&&i| i as usize >= nv) {
            return Err(parse_err(
                self.path,
                ln,
                format!("vertex index {bad} out of range ({nv} vertices)"),
            ));
        }
        fan(poly, &mut self.faces);
        Ok(())
    }

    /// Reads a binary body from `cur` (the byte after the header).
    fn read_binary(&mut self, header: &PlyHeader, mut cur: BinaryCursor<'_>) -> Result<()> {
        for el in &header.elements {
            // the declared count is checked against the bytes left before any record is read
            let min_record: usize = el
                .props
                .iter()
                .map(|p| match p {
                    Prop::One { ty, .. } => ty.size(),
                    Prop::List { count, .. } => count.size(),
                })
                .sum();
            let left = cur.data.len().saturating_sub(cur.off);
            if el.count > 0 && (min_record == 0 || el.count > left / min_record) {
                return Err(parse_err(
                    self.path,
                    header.end_line,
                    format!(
                        "element `{}` declares {} records of at least {min_record} bytes, {left} bytes follow",
                        el.name, el.count
                    ),
                ));
            }
            let fprop = face_list_prop(el);
            for _ in 0..el.count {
                self.binary_record(el, fprop, &mut cur)?;
            }
        }
        Ok(())
    }

    /// One binary record of `el` at the cursor; `fprop` is its face list slot.
    fn binary_record(
        &mut self,
        el: &Element,
        fprop: Option<usize>,
        cur: &mut BinaryCursor<'_>,
    ) -> Result<()> {
        let mut vals = [0.0; 3];
        for (pi, p) in el.props.iter().enumerate() {
            match p {
                Prop::One { ty, .. } => {
                    let v = cur.scalar(*ty, el)?;
                    if el.name == "vertex"
                        && let Some(a) = self.layout.axis(pi)
                    {
                        if !v.is_finite() {
                            return Err(crate::invalid(
                                self.path.display().to_string(),
                                format!(
                                    "non-finite vertex coordinate in vertex {}",
                                    self.vertices.len()
                                ),
                            ));
                        }
                        vals[a] = v;
                    }
                }
                Prop::List { count, item, .. } => {
                    let n = cur.list_len(*count, *item, el)?;
                    if fprop == Some(pi) {
                        self.push_binary_face(cur, *item, n)?;
                    }
                    cur.off += n * item.size();
                }
            }
        }
        if el.name == "vertex" {
            self.vertices.push(DVec3::from_array(vals));
        }
        Ok(())
    }

    /// Reads the `n` corners of a binary face at the cursor (without moving it), checks them and
    /// fan-triangulates the face.
    fn push_binary_face(&mut self, cur: &BinaryCursor<'_>, item: Scalar, n: usize) -> Result<()> {
        let nv = self.layout.num_vertices;
        let mut poly = Vec::with_capacity(n);
        for k in 0..n {
            let i = cur.item(item, k);
            if i < 0.0 || i as usize >= nv {
                return Err(crate::invalid(
                    self.path.display().to_string(),
                    format!(
                        "face {} has vertex index {i} out of range ({nv} vertices)",
                        self.faces.len(),
                    ),
                ));
            }
            poly.push(i as u32);
        }
        if poly.len() < 3 {
            return Err(crate::invalid(
                self.path.display().to_string(),
                format!("a face has {} corners (need 3)", poly.len()),
            ));
        }
        fan(&poly, &mut self.faces);
        Ok(())
    }
}

/// The whitespace-separated numbers of one ascii record (line `ln`).
struct AsciiTokens<'a> {
    path: &'a Path,
    ln: usize,
    toks: Vec<&'a str>,
    next: usize,
}

impl AsciiTokens<'_> {
    /// The next number on the line.
    fn num(&mut self) -> Result<f64> {
        let tok = *self
            .toks
            .get(self.next)
            .ok_or_else(|| parse_err(self.path, self.ln, "too few values on the line"))?;
        self.next += 1;
        tok.parse::<f64>()
            .map_err(|_| parse_err(self.path, self.ln, format!("bad number `{tok}`")))
    }

    /// A list property: its length, then that many non-negative integer indices.
    fn index_list(&mut self) -> Result<Vec<u32>> {
        let n = self.num()?;
        let left = self.toks.len() - self.next;
        if n < 0.0 || n.fract() != 0.0 || n > left as f64 {
            return Err(parse_err(
                self.path,
                self.ln,
                format!("bad list length {n} ({left} values follow on the line)"),
            ));
        }
        let mut poly = Vec::with_capacity(n as usize);
        for _ in 0..n as usize {
            let i = self.num()?;
            if i < 0.0 || i.fract() != 0.0 {
                return Err(parse_err(
                    self.path,
                    self.ln,
                    format!("bad vertex index {i}"),
                ));
            }
            poly.push(i as u32);
        }
        Ok(poly)
    }
}

/// A read position in the bytes of a binary PLY file.
struct BinaryCursor<'a> {
    path: &'a Path,
    /// The whole file (offsets in errors count from its start).
    data: &'a [u8],
    off: usize,
    little: bool,
    /// Line number of `end_header`, for errors.
    end_line: usize,
}

impl BinaryCursor<'_> {
    /// The error for data that ends inside element `el`.
    fn eof(&self, el: &Element) -> SceneError {
        let what = format!("element `{}`", el.name);
        SceneError::Parse {
            path: self.path.to_path_buf(),
            line: self.end_line,
            message: format!(
                "binary data ends early while reading {what} (header ends at line {})",
                self.end_line
            ),
        }
    }

    /// Reads one scalar of type `ty` (of element `el`) and moves past it.
    fn scalar(&mut self, ty: Scalar, el: &Element) -> Result<f64> {
        let s = ty.size();
        if self.off + s > self.data.len() {
            return Err(self.eof(el));
        }
        let v = ty.read(&self.data[self.off..], self.little);
        self.off += s;
        Ok(v)
    }

    /// Reads a list length (type `count`) and moves past it; checks that the `item` values follow.
    fn list_len(&mut self, count: Scalar, item: Scalar, el: &Element) -> Result<usize> {
        let n = self.scalar(count, el)?;
        if n < 0.0 {
            return Err(crate::invalid(
                self.path.display().to_string(),
                format!("negative list length {n} at byte {}", self.off),
            ));
        }
        let left = self.data.len().saturating_sub(self.off);
        if n.fract() != 0.0 || n > (left / item.size()) as f64 {
            return Err(self.eof(el));
        }
        Ok(n as usize)
    }

    /// List item `k` (type `item`) after the cursor.
    fn item(&self, item: Scalar, k: usize) -> f64 {
        item.read(&self.data[self.off + k * item.size()..], self.little)
    }
}
