//! Acclaim ASF (skeleton) / AMC (motion) reader.
//!
//! Conventions (those of the Acclaim format as used by the CMU database):
//! * `:units length L` — lengths are stored as inches × L, so metres per unit = 0.0254 / L
//!   (CMU: `length 0.45` → 0.056444 m). `angle deg|rad` sets the angle unit of `axis`,
//!   `orientation` and AMC values. `mass` is ignored.
//! * Bones: `direction` (unit vector, rest world axes), `length`, `axis ax ay az ORDER` (the bone's
//!   local frame `C`, Euler angles composed in ORDER with the first letter applied first, about
//!   fixed axes: `XYZ` → `C = Rz·Ry·Rx`), `dof` (a subset of `rx ry rz` in any order).
//! * A frame's rotation of a bone: `M` = the dof angles composed in the bone's axis ORDER (same rule,
//!   missing dofs are 0); local rotation `L = C·M·C⁻¹`. The root: `order` lists the AMC value
//!   order (`TX TY TZ RX RY RZ` in any order), `axis` the rotation order, `orientation` its `C`,
//!   `position` its rest position; root translation = position + (TX, TY, TZ).
//! * As a [`Skeleton`], each bone becomes a joint at the bone's start (the parent bone's tip); the
//!   joint's rest offset is its parent bone's `direction × length`, and leaf bones get their tip as
//!   an end site. The root joint is `root`.

use std::collections::HashMap;
use std::path::Path;

use glam::{DMat3, DVec3};

use crate::skeleton::{Joint, Skeleton, SkeletonMotion};
use crate::{MotionError, Result};
use lemo_body::rotation::cpu::{Axis, EulerConvention, euler};

/// The most bones a skeleton may have (mocap skeletons have tens; the limit bounds the work a
/// hostile file can cause).
pub const MAX_BONES: usize = 1000;

/// A root or bone degree of freedom.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Dof {
    T(Axis),
    R(Axis),
}

/// One ASF bone.
#[derive(Clone, Debug)]
pub struct Bone {
    pub name: String,
    pub direction: DVec3,
    pub length: f64,
    /// Frame `C` of the bone (from `axis`).
    pub c: DMat3,
    /// Rotation composition order (from `axis … ORDER`).
    pub order: Vec<Axis>,
    pub dofs: Vec<Dof>,
    pub parent: Option<String>,
}

/// A parsed ASF skeleton.
#[derive(Clone, Debug)]
pub struct Asf {
    pub metres_per_unit: f64,
    pub angles_in_degrees: bool,
    pub root_order: Vec<Dof>,
    pub root_axis: Vec<Axis>,
    pub root_position: DVec3,
    pub root_c: DMat3,
    /// Bones in an order where parents precede children.
    pub bones: Vec<Bone>,
}

fn perr(path: &Path, line: usize, message: impl Into<String>) -> MotionError {
    MotionError::Parse {
        path: path.to_path_buf(),
        line,
        message: message.into(),
    }
}

fn parse_order(s: &str) -> Option<Vec<Axis>> {
    let v: Option<Vec<Axis>> = s.chars().map(Axis::from_letter).collect();
    v.filter(|v| !v.is_empty() && v.len() <= 3)
}

fn parse_dof(s: &str) -> Option<Dof> {
    let l = s.to_ascii_lowercase();
    let mut c = l.chars();
    let kind = c.next()?;
    let axis = Axis::from_letter(c.next()?)?;
    if c.next().is_some() {
        return None;
    }
    match kind {
        't' => Some(Dof::T(axis)),
        'r' => Some(Dof::R(axis)),
        _ => None,
    }
}

/// Reads an ASF file.
pub fn read_asf(path: &Path) -> Result<Asf> {
    let text = std::fs::read_to_string(path).map_err(|source| MotionError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    parse_asf(&text, path)
}

/// One ASF line: its 1-based number and its tokens (comment removed).
type AsfLine<'a> = (usize, Vec<&'a str>);

/// One `:hierarchy` line: its number, the parent and the children.
type HierarchyLine = (usize, String, Vec<String>);

/// Splits ASF text into numbered token lines without comments, dropping blank lines.
fn asf_lines(text: &str) -> Vec<AsfLine<'_>> {
    text.lines()
        .enumerate()
        .map(|(i, l)| {
            (
                i + 1,
                l.split('#')
                    .next()
                    .unwrap_or("")
                    .split_whitespace()
                    .collect::<Vec<_>>(),
            )
        })
        .filter(|(_, t)| !t.is_empty())
        .collect()
}

/// Parses a finite number of ASF line `line`.
fn asf_num(path: &Path, s: &str, line: usize) -> Result<f64> {
    let v: f64 = s
        .parse()
        .map_err(|_| perr(path, line, format!("expected a number, found `{s}`")))?;
    if !v.is_finite() {
        return Err(perr(path, line, "non-finite number"));
    }
    Ok(v)
}

/// Parses the first 3 tokens of `t` (ASF line `line`) as a vector.
fn asf_vec3(path: &Path, t: &[&str], line: usize) -> Result<DVec3> {
    if t.len() < 3 {
        return Err(perr(path, line, "expected 3 numbers"));
    }
    Ok(DVec3::new(
        asf_num(path, t[0], line)?,
        asf_num(path, t[1], line)?,
        asf_num(path, t[2], line)?,
    ))
}

/// What the ASF sections declare, before bone frames and parents are resolved.
struct AsfSections {
    length_factor: f64,
    deg: bool,
    root_order: Vec<Dof>,
    root_axis: Vec<Axis>,
    root_position: DVec3,
    root_orient: DVec3,
    bones: Vec<Bone>,
    /// The `axis` angles of each bone (file units).
    bone_axis: Vec<DVec3>,
    hierarchy: Vec<HierarchyLine>,
}

/// The fields of one `:bonedata` entry as read.
#[derive(Default)]
struct BoneFields {
    name: Option<String>,
    direction: Option<DVec3>,
    length: Option<f64>,
    axis: Option<(DVec3, Vec<Axis>)>,
    dofs: Vec<Dof>,
}

/// Parses ASF text; `path` is used in messages.
pub fn parse_asf(text: &str, path: &Path) -> Result<Asf> {
    let lines = asf_lines(text);
    let last_line = lines.last().map_or(1, |l| l.0);
    let mut s = read_asf_sections(&lines, path, last_line)?;
    if s.root_order.is_empty() {
        return Err(perr(path, last_line, "no :root order"));
    }
    if s.bones.is_empty() {
        return Err(perr(path, last_line, "no :bonedata"));
    }
    set_bone_frames(&mut s.bones, &s.bone_axis, s.deg);
    let root_c = root_frame(&s.root_axis, s.root_orient, s.deg);
    link_parents(&mut s.bones, &s.hierarchy, path, last_line)?;
    let ordered = order_parents_first(&s.bones, path, last_line)?;
    Ok(Asf {
        metres_per_unit: 0.0254 / s.length_factor,
        angles_in_degrees: s.deg,
        root_order: s.root_order,
        root_axis: s.root_axis,
        root_position: s.root_position,
        root_c,
        bones: ordered,
    })
}

/// Reads every section of the ASF lines (`last_line` is the number of the last one).
fn read_asf_sections(lines: &[AsfLine<'_>], path: &Path, last_line: usize) -> Result<AsfSections> {
    let mut s = AsfSections {
        length_factor: 1.0,
        deg: true,
        root_order: Vec::new(),
        root_axis: vec![Axis::X, Axis::Y, Axis::Z],
        root_position: DVec3::ZERO,
        root_orient: DVec3::ZERO,
        bones: Vec::new(),
        bone_axis: Vec::new(),
        hierarchy: Vec::new(),
    };
    let mut section = "";
    let mut i = 0;
    while i < lines.len() {
        let (ln, ref t) = lines[i];
        i += 1;
        if t[0].starts_with(':') {
            section = t[0];
            continue;
        }
        match section {
            ":units" => s.read_units_line(path, ln, t)?,
            ":root" => s.read_root_line(path, ln, t)?,
            ":bonedata" => s.read_bone_entry(lines, &mut i, path, ln, t, last_line)?,
            ":hierarchy" => s.read_hierarchy_line(ln, t),
            _ => {}
        }
    }
    Ok(s)
}

impl AsfSections {
    /// Reads one `:units` line (`length`, `angle`; others are ignored).
    fn read_units_line(&mut self, path: &Path, ln: usize, t: &[&str]) -> Result<()> {
        match t[0] {
            "length" => {
                self.length_factor = asf_num(path, t.get(1).copied().unwrap_or(""), ln)?;
                if self.length_factor <= 0.0 {
                    return Err(perr(path, ln, "length unit must be positive"));
                }
            }
            "angle" => {
                self.deg = match t.get(1).copied() {
                    Some("deg") => true,
                    Some("rad") => false,
                    other => {
                        return Err(perr(
                            path,
                            ln,
                            format!("unknown angle unit {other:?} (deg or rad)"),
                        ));
                    }
                }
            }
            _ => {}
        }
        Ok(())
    }

    /// Reads one `:root` line (`order`, `axis`, `position`, `orientation`).
    fn read_root_line(&mut self, path: &Path, ln: usize, t: &[&str]) -> Result<()> {
        match t[0] {
            "order" => {
                self.root_order = t[1..]
                    .iter()
                    .map(|s| {
                        parse_dof(s)
                            .ok_or_else(|| perr(path, ln, format!("unknown root channel `{s}`")))
                    })
                    .collect::<Result<_>>()?;
            }
            "axis" => {
                self.root_axis = t
                    .get(1)
                    .and_then(|s| parse_order(s))
                    .ok_or_else(|| perr(path, ln, "bad root axis order"))?;
            }
            "position" => self.root_position = asf_vec3(path, &t[1..], ln)?,
            "orientation" => self.root_orient = asf_vec3(path, &t[1..], ln)?,
            other => return Err(perr(path, ln, format!("unknown :root field `{other}`"))),
        }
        Ok(())
    }

    /// Reads one `begin … end` entry of `:bonedata` starting at line `ln` (tokens `t`); `i` is
    /// the index of the next line and moves past the entry's `end`.
    fn read_bone_entry(
        &mut self,
        lines: &[AsfLine<'_>],
        i: &mut usize,
        path: &Path,
        ln: usize,
        t: &[&str],
        last_line: usize,
    ) -> Result<()> {
        if t[0] != "begin" {
            return Err(perr(
                path,
                ln,
                format!("expected `begin` in :bonedata, found `{}`", t[0]),
            ));
        }
        if self.bones.len() >= MAX_BONES {
            return Err(perr(
                path,
                ln,
                format!("more than {MAX_BONES} bones (not a body skeleton)"),
            ));
        }
        let fields = read_bone_fields(lines, i, path, ln, last_line)?;
        let (bone, axis) = fields.into_bone(path, ln)?;
        if self.bones.iter().any(|b| b.name == bone.name) || bone.name == "root" {
            return Err(perr(path, ln, format!("duplicate bone `{}`", bone.name)));
        }
        self.bones.push(bone);
        self.bone_axis.push(axis);
        Ok(())
    }

    /// Reads one `:hierarchy` line (`begin` and `end` are skipped).
    fn read_hierarchy_line(&mut self, ln: usize, t: &[&str]) {
        match t[0] {
            "begin" | "end" => {}
            p => self.hierarchy.push((
                ln,
                p.to_string(),
                t[1..].iter().map(|s| s.to_string()).collect(),
            )),
        }
    }
}

/// Reads the field lines of the bone entry begun at line `start`, up to its `end`.
fn read_bone_fields(
    lines: &[AsfLine<'_>],
    i: &mut usize,
    path: &Path,
    start: usize,
    last_line: usize,
) -> Result<BoneFields> {
    let mut fields = BoneFields::default();
    loop {
        let Some((bl, bt)) = lines.get(*i) else {
            return Err(perr(
                path,
                last_line,
                format!("bone starting at line {start} has no `end` (truncated?)"),
            ));
        };
        *i += 1;
        if bt[0] == "end" {
            return Ok(fields);
        }
        fields.read_line(path, *bl, bt)?;
    }
}

impl BoneFields {
    /// Reads one field line (`bl`, tokens `bt`) of a bone entry.
    fn read_line(&mut self, path: &Path, bl: usize, bt: &[&str]) -> Result<()> {
        match bt[0] {
            "id" => {}
            "name" => {
                self.name = Some(
                    bt.get(1)
                        .ok_or_else(|| perr(path, bl, "missing bone name"))?
                        .to_string(),
                );
            }
            "direction" => self.direction = Some(asf_vec3(path, &bt[1..], bl)?),
            "length" => {
                self.length = Some(asf_num(path, bt.get(1).copied().unwrap_or(""), bl)?);
            }
            "axis" => {
                let v = asf_vec3(path, &bt[1..], bl)?;
                let order = bt.get(4).and_then(|s| parse_order(s)).ok_or_else(|| {
                    perr(path, bl, "axis needs 3 angles and an order such as XYZ")
                })?;
                self.axis = Some((v, order));
            }
            "dof" => {
                self.dofs = bt[1..]
                    .iter()
                    .map(|s| match parse_dof(s) {
                        Some(d @ Dof::R(_)) => Ok(d),
                        _ => Err(perr(
                            path,
                            bl,
                            format!("unsupported dof `{s}` (rx, ry, rz)"),
                        )),
                    })
                    .collect::<Result<_>>()?;
            }
            "limits" => {}
            s if s.starts_with('(') => {}
            other => {
                return Err(perr(path, bl, format!("unknown bone field `{other}`")));
            }
        }
        Ok(())
    }

    /// The bone (frame `C` still identity, no parent) and its `axis` angles; `start` is the
    /// entry's line.
    fn into_bone(self, path: &Path, start: usize) -> Result<(Bone, DVec3)> {
        let name = self
            .name
            .ok_or_else(|| perr(path, start, "bone without a name"))?;
        let direction = self
            .direction
            .ok_or_else(|| perr(path, start, format!("bone `{name}` has no direction")))?;
        let length = self
            .length
            .ok_or_else(|| perr(path, start, format!("bone `{name}` has no length")))?;
        let (av, order) = self
            .axis
            .ok_or_else(|| perr(path, start, format!("bone `{name}` has no axis")))?;
        let dl = direction.length();
        if dl < 1e-9 {
            return Err(perr(
                path,
                start,
                format!("bone `{name}` has a zero direction"),
            ));
        }
        let bone = Bone {
            name,
            direction: direction / dl,
            length,
            c: DMat3::IDENTITY,
            order,
            dofs: self.dofs,
            parent: None,
        };
        Ok((bone, av))
    }
}

/// Converts ASF angles to radians (`deg`: they are in degrees).
fn asf_angles(v: DVec3, deg: bool) -> DVec3 {
    if deg {
        v * std::f64::consts::PI / 180.0
    } else {
        v
    }
}

/// Sets each bone's frame `C` from its `axis` angles.
fn set_bone_frames(bones: &mut [Bone], bone_axis: &[DVec3], deg: bool) {
    for (b, av) in bones.iter_mut().zip(bone_axis) {
        let a = asf_angles(*av, deg);
        let angles: Vec<f64> = b.order.iter().map(|ax| axis_comp(a, *ax)).collect();
        b.c = euler(&b.order, &angles, EulerConvention::ExtrinsicListed);
    }
}

/// The root frame `C` from its `axis` order and `orientation` angles.
fn root_frame(root_axis: &[Axis], root_orient: DVec3, deg: bool) -> DMat3 {
    let ro = asf_angles(root_orient, deg);
    euler(
        root_axis,
        &root_axis
            .iter()
            .map(|ax| axis_comp(ro, *ax))
            .collect::<Vec<_>>(),
        EulerConvention::ExtrinsicListed,
    )
}

/// Sets each bone's parent from the `:hierarchy` lines; every bone needs exactly one.
fn link_parents(
    bones: &mut [Bone],
    hierarchy: &[HierarchyLine],
    path: &Path,
    last_line: usize,
) -> Result<()> {
    let index: HashMap<String, usize> = bones
        .iter()
        .enumerate()
        .map(|(k, b)| (b.name.clone(), k))
        .collect();
    for (ln, p, children) in hierarchy {
        if p != "root" && !index.contains_key(p) {
            return Err(perr(path, *ln, format!("unknown bone `{p}` in :hierarchy")));
        }
        for c in children {
            let k = *index
                .get(c)
                .ok_or_else(|| perr(path, *ln, format!("unknown bone `{c}` in :hierarchy")))?;
            if bones[k].parent.is_some() {
                return Err(perr(path, *ln, format!("bone `{c}` has two parents")));
            }
            bones[k].parent = Some(p.clone());
        }
    }
    if let Some(b) = bones.iter().find(|b| b.parent.is_none()) {
        return Err(perr(
            path,
            last_line,
            format!("bone `{}` is not in :hierarchy", b.name),
        ));
    }
    Ok(())
}

/// The bones reordered so that parents precede children (file order otherwise).
fn order_parents_first(bones: &[Bone], path: &Path, last_line: usize) -> Result<Vec<Bone>> {
    let mut ordered: Vec<Bone> = Vec::with_capacity(bones.len());
    let mut placed: std::collections::HashSet<&str> = std::collections::HashSet::from(["root"]);
    while ordered.len() < bones.len() {
        let before = ordered.len();
        for b in bones {
            if !placed.contains(b.name.as_str())
                && b.parent.as_deref().is_some_and(|p| placed.contains(p))
            {
                placed.insert(b.name.as_str());
                ordered.push(b.clone());
            }
        }
        if ordered.len() == before {
            return Err(perr(path, last_line, "cycle in :hierarchy"));
        }
    }
    Ok(ordered)
}

fn axis_comp(v: DVec3, a: Axis) -> f64 {
    match a {
        Axis::X => v.x,
        Axis::Y => v.y,
        Axis::Z => v.z,
    }
}

impl Asf {
    /// The skeleton (joint 0 = `root`, then one joint per bone at the bone's start).
    pub fn skeleton(&self) -> Skeleton {
        let mut joints = vec![Joint {
            name: "root".to_string(),
            parent: None,
            offset: self.root_position,
            end_site: None,
        }];
        let has_children = |n: &str| self.bones.iter().any(|b| b.parent.as_deref() == Some(n));
        for b in &self.bones {
            let p = b.parent.as_deref().unwrap_or("root");
            let pi = joints.iter().position(|j| j.name == p).unwrap_or(0);
            let offset = if pi == 0 {
                DVec3::ZERO
            } else {
                self.bones[pi - 1].direction * self.bones[pi - 1].length
            };
            let end_site = (!has_children(&b.name)).then_some(b.direction * b.length);
            joints.push(Joint {
                name: b.name.clone(),
                parent: Some(pi),
                offset,
                end_site,
            });
        }
        Skeleton {
            joints,
            metres_per_unit: self.metres_per_unit,
        }
    }
}

/// AMC reading options.
#[derive(Clone, Copy, Debug)]
pub struct AmcOptions {
    /// AMC files carry no frame rate; CMU's is 120 fps.
    pub fps: f64,
}

impl Default for AmcOptions {
    fn default() -> Self {
        AmcOptions { fps: 120.0 }
    }
}

/// Reads an AMC motion for `asf`.
pub fn read_amc(path: &Path, asf: &Asf, opts: &AmcOptions) -> Result<SkeletonMotion> {
    let text = std::fs::read_to_string(path).map_err(|source| MotionError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    parse_amc(&text, path, asf, opts)
}

/// One AMC frame being read: (frame number, its line, values per bone, root values).
type FrameValues = (usize, usize, Vec<Option<Vec<f64>>>, Option<Vec<f64>>);

/// An AMC read in progress: the ASF, its skeleton and the poses of the frames finished so far.
struct AmcReader<'a> {
    path: &'a Path,
    asf: &'a Asf,
    skel: Skeleton,
    bone_index: HashMap<&'a str, usize>,
    rots: Vec<DMat3>,
    trans: Vec<DVec3>,
}

/// Parses AMC text; `path` is used in messages.
pub fn parse_amc(text: &str, path: &Path, asf: &Asf, opts: &AmcOptions) -> Result<SkeletonMotion> {
    crate::amass::check_fps(&path.display().to_string(), opts.fps)?;
    let mut reader = AmcReader::new(path, asf);
    let nj = reader.skel.len();
    let mut cur: Option<FrameValues> = None;
    let mut n_frames = 0usize;
    for (i, raw) in text.lines().enumerate() {
        let ln = i + 1;
        let l = raw.trim();
        if l.is_empty() || l.starts_with('#') {
            continue;
        }
        if l.starts_with(':') {
            check_amc_unit(l, asf, path, ln)?;
            continue;
        }
        let t: Vec<&str> = l.split_whitespace().collect();
        if t.len() == 1
            && let Ok(no) = t[0].parse::<usize>()
        {
            if let Some(f) = cur.take() {
                reader.finish_frame(f)?;
            }
            if no != n_frames + 1 {
                return Err(perr(
                    path,
                    ln,
                    format!("frame number {no}, expected {}", n_frames + 1),
                ));
            }
            n_frames += 1;
            cur = Some((no, ln, vec![None; asf.bones.len()], None));
            continue;
        }
        let Some(frame) = cur.as_mut() else {
            return Err(perr(
                path,
                ln,
                format!("`{}` before the first frame number", t[0]),
            ));
        };
        reader.read_value_line(frame, ln, &t)?;
    }
    match cur.take() {
        Some(f) => reader.finish_frame(f)?,
        None => return Err(perr(path, text.lines().count().max(1), "no frames")),
    }
    debug_assert_eq!(reader.rots.len(), n_frames * nj);
    SkeletonMotion::new(
        reader.skel,
        opts.fps,
        reader.rots,
        reader.trans,
        &path.display().to_string(),
    )
}

/// An AMC header line `l` (line `ln`): `:DEGREES` / `:RADIANS` must agree with the ASF's
/// `angle` unit (other keywords, e.g. `:FULLY-SPECIFIED`, are accepted).
fn check_amc_unit(l: &str, asf: &Asf, path: &Path, ln: usize) -> Result<()> {
    let says_degrees = match l.to_ascii_uppercase().as_str() {
        ":DEGREES" => true,
        ":RADIANS" => false,
        _ => return Ok(()),
    };
    if says_degrees != asf.angles_in_degrees {
        let asf_unit = if asf.angles_in_degrees { "deg" } else { "rad" };
        return Err(perr(
            path,
            ln,
            format!(
                "`{l}` disagrees with the skeleton's `:units angle {asf_unit}`: the angles would be read in the wrong unit"
            ),
        ));
    }
    Ok(())
}

/// Parses the values of AMC line `ln` (the tokens after the bone name), all finite.
fn amc_values(path: &Path, ln: usize, t: &[&str]) -> Result<Vec<f64>> {
    t[1..]
        .iter()
        .map(|s| {
            s.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| perr(path, ln, format!("`{s}` is not a finite number")))
        })
        .collect()
}

impl<'a> AmcReader<'a> {
    /// A reader for motions of `asf`, with no frame read yet.
    fn new(path: &'a Path, asf: &'a Asf) -> AmcReader<'a> {
        let bone_index: HashMap<&str, usize> = asf
            .bones
            .iter()
            .enumerate()
            .map(|(k, b)| (b.name.as_str(), k))
            .collect();
        AmcReader {
            path,
            asf,
            skel: asf.skeleton(),
            bone_index,
            rots: Vec::new(),
            trans: Vec::new(),
        }
    }

    /// An AMC angle in radians.
    fn ang(&self, v: f64) -> f64 {
        if self.asf.angles_in_degrees {
            v.to_radians()
        } else {
            v
        }
    }

    /// Stores the values of a `root` or bone line `ln` (tokens `t`) in `frame`.
    fn read_value_line(&self, frame: &mut FrameValues, ln: usize, t: &[&str]) -> Result<()> {
        let (path, asf) = (self.path, self.asf);
        let vals = amc_values(path, ln, t)?;
        if t[0] == "root" {
            if vals.len() != asf.root_order.len() {
                return Err(perr(
                    path,
                    ln,
                    format!(
                        "root has {} values, expected {} (truncated line?)",
                        vals.len(),
                        asf.root_order.len()
                    ),
                ));
            }
            if frame.3.is_some() {
                return Err(perr(
                    path,
                    ln,
                    format!("a second `root` line in frame {}", frame.0),
                ));
            }
            frame.3 = Some(vals);
        } else {
            let k = *self.bone_index.get(t[0]).ok_or_else(|| {
                perr(
                    path,
                    ln,
                    format!("unknown bone `{}` (not in the ASF)", t[0]),
                )
            })?;
            if vals.len() != asf.bones[k].dofs.len() {
                return Err(perr(
                    path,
                    ln,
                    format!(
                        "bone `{}` has {} values, expected {} (truncated line?)",
                        t[0],
                        vals.len(),
                        asf.bones[k].dofs.len()
                    ),
                ));
            }
            if frame.2[k].is_some() {
                return Err(perr(
                    path,
                    ln,
                    format!("a second line for bone `{}` in frame {}", t[0], frame.0),
                ));
            }
            frame.2[k] = Some(vals);
        }
        Ok(())
    }

    /// Composes the pose of a fully read frame and appends it to `rots` / `trans`.
    fn finish_frame(&mut self, f: FrameValues) -> Result<()> {
        let (no, line, vals, root) = f;
        let root =
            root.ok_or_else(|| perr(self.path, line, format!("frame {no} has no `root` line")))?;
        self.push_root(&root);
        let asf = self.asf;
        for (k, b) in asf.bones.iter().enumerate() {
            let m = self.bone_rotation(b, vals[k].as_deref(), no, line)?;
            self.rots.push(b.c * m * b.c.transpose());
            self.trans.push(self.skel.joints[k + 1].offset);
        }
        Ok(())
    }

    /// Appends the root rotation and translation given by its AMC values.
    fn push_root(&mut self, root: &[f64]) {
        let asf = self.asf;
        let mut t = asf.root_position;
        let mut axes_vals = [0.0; 3];
        for (d, v) in asf.root_order.iter().zip(root) {
            match d {
                Dof::T(a) => t += a.unit() * *v,
                Dof::R(a) => axes_vals[*a as usize] = self.ang(*v),
            }
        }
        let m = euler(
            &asf.root_axis,
            &asf.root_axis
                .iter()
                .map(|a| axes_vals[*a as usize])
                .collect::<Vec<_>>(),
            EulerConvention::ExtrinsicListed,
        );
        self.rots.push(asf.root_c * m * asf.root_c.transpose());
        self.trans.push(t);
    }

    /// The rotation `M` of bone `b` from its values (none: zero angles, if it has no dof) in
    /// frame `no` read at line `line`.
    fn bone_rotation(
        &self,
        b: &Bone,
        vals: Option<&[f64]>,
        no: usize,
        line: usize,
    ) -> Result<DMat3> {
        let mut av = [0.0; 3];
        match vals {
            Some(v) => {
                for (d, x) in b.dofs.iter().zip(v) {
                    if let Dof::R(a) = d {
                        av[*a as usize] = self.ang(*x);
                    }
                }
            }
            None if b.dofs.is_empty() => {}
            None => {
                return Err(perr(
                    self.path,
                    line,
                    format!("frame {no} has no line for bone `{}`", b.name),
                ));
            }
        }
        Ok(euler(
            &b.order,
            &b.order.iter().map(|a| av[*a as usize]).collect::<Vec<_>>(),
            EulerConvention::ExtrinsicListed,
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const ASF: &str = ":version 1.10
:name t
:units
  mass 1.0
  length 0.45
  angle deg
:root
   order TX TY TZ RX RY RZ
   axis XYZ
   position 0 0 0
   orientation 0 0 0
:bonedata
  begin
     id 1
     name up
     direction 0 1 0
     length 2
     axis 0 0 90  XYZ
    dof rx ry
  end
  begin
     id 2
     name tip
     direction 1 0 0
     length 1
     axis 0 0 0  XYZ
  end
:hierarchy
  begin
    root up
    up tip
  end
";

    #[test]
    fn asf_amc_fk_follows_the_c_m_cinv_rule() {
        let p = Path::new("t.asf");
        let asf = parse_asf(ASF, p).expect("asf");
        assert!((asf.metres_per_unit - 0.0254 / 0.45).abs() < 1e-15);
        let sk = asf.skeleton();
        assert_eq!(
            sk.joints
                .iter()
                .map(|j| j.name.as_str())
                .collect::<Vec<_>>(),
            ["root", "up", "tip"]
        );
        // frame: rx = 90 on `up` whose C is Rz(90): its local x axis is world y, so a rotation
        // about local x is a rotation about world y: the bone (world y) does not move; ry (local
        // y = world -x) of 90° takes world y to world -z ... test rx only.
        let amc = ":FULLY-SPECIFIED\n:DEGREES\n1\nroot 1 0 0 0 0 0\nup 90 0\n2\nroot 0 0 0 0 0 0\nup 0 90\n";
        let m = parse_amc(amc, Path::new("t.amc"), &asf, &AmcOptions::default()).expect("amc");
        assert_eq!(m.num_frames(), 2);
        let s = asf.metres_per_unit;
        let p0 = m.pose(0);
        assert!((p0.positions_m[2] - DVec3::new(1.0, 2.0, 0.0) * s).length() < 1e-12);
        let tip0 = m.end_site_m(&p0, 2).expect("tip");
        // `up` rotated 90° about world y: the tip bone (world +x) → world -z
        assert!(
            (tip0 - DVec3::new(1.0, 2.0, -1.0) * s).length() < 1e-12,
            "{tip0:?}"
        );
        let p1 = m.pose(1);
        // ry = 90 about local y = C·y = world -x: world y → rotation about -x by 90°: y → -z
        assert!(
            (p1.positions_m[2] - DVec3::new(0.0, 0.0, -2.0) * s).length() < 1e-12,
            "{:?}",
            p1.positions_m[2]
        );
    }

    #[test]
    fn bad_amc_names_the_line() {
        let asf = parse_asf(ASF, Path::new("t.asf")).expect("asf");
        let o = AmcOptions::default();
        let p = Path::new("t.amc");
        let e = parse_amc("1\nroot 0 0 0 0 0 0\nup 90\n", p, &asf, &o)
            .expect_err("short")
            .to_string();
        assert!(e.starts_with("t.amc:3:"), "{e}");
        let e = parse_amc("1\nroot 0 0 0 0 0 0\nneck 90 0\n", p, &asf, &o)
            .expect_err("unknown")
            .to_string();
        assert!(e.starts_with("t.amc:3:") && e.contains("neck"), "{e}");
        let e = parse_amc("1\nroot 0 0 0 0 0 0\n", p, &asf, &o)
            .expect_err("missing bone")
            .to_string();
        assert!(e.contains("`up`"), "{e}");
        let e = parse_amc("1\nroot 0 0 0 0 0 0\nup 1 2\n3\n", p, &asf, &o)
            .expect_err("frame no")
            .to_string();
        assert!(e.starts_with("t.amc:4:"), "{e}");
        let e = parse_asf(&ASF.replace("root up", "root neck"), Path::new("t.asf"))
            .expect_err("hier")
            .to_string();
        assert!(e.contains("neck") && e.starts_with("t.asf:30:"), "{e}");
        let e = parse_asf(
            &ASF[..ASF.find("  end\n  begin").unwrap_or(0)],
            Path::new("t.asf"),
        )
        .expect_err("cut")
        .to_string();
        assert!(e.contains("no `end`"), "{e}");
    }

    #[test]
    fn amc_duplicates_and_unit_disagreements_are_refused() {
        let asf = parse_asf(ASF, Path::new("t.asf")).expect("asf");
        let o = AmcOptions::default();
        let p = Path::new("t.amc");
        let e = parse_amc("1\nroot 0 0 0 0 0 0\nup 1 2\nup 3 4\n", p, &asf, &o)
            .expect_err("duplicate bone")
            .to_string();
        assert!(
            e.starts_with("t.amc:4:") && e.contains("second line for bone `up`"),
            "{e}"
        );
        let e = parse_amc(
            "1\nroot 0 0 0 0 0 0\nroot 1 0 0 0 0 0\nup 1 2\n",
            p,
            &asf,
            &o,
        )
        .expect_err("duplicate root")
        .to_string();
        assert!(e.starts_with("t.amc:3:"), "{e}");
        let e = parse_amc(
            ":FULLY-SPECIFIED\n:RADIANS\n1\nroot 0 0 0 0 0 0\nup 1 2\n",
            p,
            &asf,
            &o,
        )
        .expect_err("units")
        .to_string();
        assert!(e.starts_with("t.amc:2:") && e.contains("angle deg"), "{e}");
        let rad = parse_asf(&ASF.replace("angle deg", "angle rad"), Path::new("t.asf")).unwrap();
        let e = parse_amc(":DEGREES\n1\nroot 0 0 0 0 0 0\nup 1 2\n", p, &rad, &o)
            .expect_err("units")
            .to_string();
        assert!(e.starts_with("t.amc:1:") && e.contains("angle rad"), "{e}");
        assert!(parse_amc(":RADIANS\n1\nroot 0 0 0 0 0 0\nup 1 2\n", p, &rad, &o).is_ok());
    }
}
