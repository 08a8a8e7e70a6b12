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

/// Parses ASF text; `path` is used in messages.
pub fn parse_asf(text: &str, path: &Path) -> Result<Asf> {
    let lines: Vec<(usize, Vec<&str>)> = text
        .lines()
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
        .collect();
    let num = |s: &str, line: usize| -> Result<f64> {
        let v: f64 = s
            .parse()
            .map_err(|_| perr(path, line, format!("expected a number, found `{s}`")))?;
        if !v.is_finite() {
            return Err(perr(path, line, "non-finite number"));
        }
        Ok(v)
    };
    let vec3 = |t: &[&str], line: usize| -> Result<DVec3> {
        if t.len() < 3 {
            return Err(perr(path, line, "expected 3 numbers"));
        }
        Ok(DVec3::new(
            num(t[0], line)?,
            num(t[1], line)?,
            num(t[2], line)?,
        ))
    };
    let mut length_factor = 1.0;
    let mut deg = true;
    let mut root_order = Vec::new();
    let mut root_axis = vec![Axis::X, Axis::Y, Axis::Z];
    let mut root_position = DVec3::ZERO;
    let mut root_orient = DVec3::ZERO;
    let mut root_orient_line = 0;
    let mut bones: Vec<Bone> = Vec::new();
    let mut bone_axis: Vec<(DVec3, usize)> = Vec::new();
    let mut hierarchy: Vec<(usize, String, Vec<String>)> = Vec::new();
    let mut section = "";
    let mut i = 0;
    let last_line = lines.last().map_or(1, |l| l.0);
    while i < lines.len() {
        let (ln, ref t) = lines[i];
        i += 1;
        if t[0].starts_with(':') {
            section = t[0];
            if section == ":version" || section == ":name" {
                continue;
            }
            continue;
        }
        match section {
            ":units" => match t[0] {
                "length" => {
                    length_factor = num(t.get(1).copied().unwrap_or(""), ln)?;
                    if length_factor <= 0.0 {
                        return Err(perr(path, ln, "length unit must be positive"));
                    }
                }
                "angle" => {
                    deg = match t.get(1).copied() {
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
            },
            ":root" => match t[0] {
                "order" => {
                    root_order = t[1..]
                        .iter()
                        .map(|s| {
                            parse_dof(s).ok_or_else(|| {
                                perr(path, ln, format!("unknown root channel `{s}`"))
                            })
                        })
                        .collect::<Result<_>>()?;
                }
                "axis" => {
                    root_axis = t
                        .get(1)
                        .and_then(|s| parse_order(s))
                        .ok_or_else(|| perr(path, ln, "bad root axis order"))?;
                }
                "position" => root_position = vec3(&t[1..], ln)?,
                "orientation" => {
                    root_orient = vec3(&t[1..], ln)?;
                    root_orient_line = ln;
                }
                other => return Err(perr(path, ln, format!("unknown :root field `{other}`"))),
            },
            ":bonedata" => {
                if t[0] != "begin" {
                    return Err(perr(
                        path,
                        ln,
                        format!("expected `begin` in :bonedata, found `{}`", t[0]),
                    ));
                }
                let start = ln;
                let mut name = None;
                let mut direction = None;
                let mut length = None;
                let mut axis = None;
                let mut dofs = Vec::new();
                loop {
                    let Some((bl, bt)) = lines.get(i) else {
                        return Err(perr(
                            path,
                            last_line,
                            format!("bone starting at line {start} has no `end` (truncated?)"),
                        ));
                    };
                    let (bl, bt) = (*bl, bt.clone());
                    i += 1;
                    match bt[0] {
                        "end" => break,
                        "id" => {}
                        "name" => {
                            name = Some(
                                bt.get(1)
                                    .ok_or_else(|| perr(path, bl, "missing bone name"))?
                                    .to_string(),
                            )
                        }
                        "direction" => direction = Some(vec3(&bt[1..], bl)?),
                        "length" => length = Some(num(bt.get(1).copied().unwrap_or(""), bl)?),
                        "axis" => {
                            let v = vec3(&bt[1..], bl)?;
                            let order =
                                bt.get(4).and_then(|s| parse_order(s)).ok_or_else(|| {
                                    perr(path, bl, "axis needs 3 angles and an order such as XYZ")
                                })?;
                            axis = Some((v, order, bl));
                        }
                        "dof" => {
                            dofs = bt[1..]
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
                }
                let name = name.ok_or_else(|| perr(path, start, "bone without a name"))?;
                let direction = direction
                    .ok_or_else(|| perr(path, start, format!("bone `{name}` has no direction")))?;
                let length = length
                    .ok_or_else(|| perr(path, start, format!("bone `{name}` has no length")))?;
                let (av, order, al) =
                    axis.ok_or_else(|| perr(path, start, format!("bone `{name}` has no axis")))?;
                let dl = direction.length();
                if dl < 1e-9 {
                    return Err(perr(
                        path,
                        start,
                        format!("bone `{name}` has a zero direction"),
                    ));
                }
                if bones.iter().any(|b| b.name == name) || name == "root" {
                    return Err(perr(path, start, format!("duplicate bone `{name}`")));
                }
                bones.push(Bone {
                    name,
                    direction: direction / dl,
                    length,
                    c: DMat3::IDENTITY,
                    order,
                    dofs,
                    parent: None,
                });
                bone_axis.push((av, al));
            }
            ":hierarchy" => match t[0] {
                "begin" | "end" => {}
                p => hierarchy.push((
                    ln,
                    p.to_string(),
                    t[1..].iter().map(|s| s.to_string()).collect(),
                )),
            },
            _ => {}
        }
    }
    let _ = root_orient_line;
    if root_order.is_empty() {
        return Err(perr(path, last_line, "no :root order"));
    }
    if bones.is_empty() {
        return Err(perr(path, last_line, "no :bonedata"));
    }
    let ang = |v: DVec3| {
        if deg {
            v * std::f64::consts::PI / 180.0
        } else {
            v
        }
    };
    for (b, (av, _)) in bones.iter_mut().zip(&bone_axis) {
        let a = ang(*av);
        let angles: Vec<f64> = b.order.iter().map(|ax| axis_comp(a, *ax)).collect();
        b.c = euler(&b.order, &angles, EulerConvention::ExtrinsicListed);
    }
    let ro = ang(root_orient);
    let root_c = euler(
        &root_axis,
        &root_axis
            .iter()
            .map(|ax| axis_comp(ro, *ax))
            .collect::<Vec<_>>(),
        EulerConvention::ExtrinsicListed,
    );
    // parents
    let index: HashMap<String, usize> = bones
        .iter()
        .enumerate()
        .map(|(k, b)| (b.name.clone(), k))
        .collect();
    for (ln, p, children) in &hierarchy {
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
    // order parents first
    let mut ordered: Vec<Bone> = Vec::with_capacity(bones.len());
    let mut placed: Vec<String> = vec!["root".to_string()];
    while ordered.len() < bones.len() {
        let before = ordered.len();
        for b in &bones {
            if !placed.contains(&b.name) && b.parent.as_ref().is_some_and(|p| placed.contains(p)) {
                placed.push(b.name.clone());
                ordered.push(b.clone());
            }
        }
        if ordered.len() == before {
            return Err(perr(path, last_line, "cycle in :hierarchy"));
        }
    }
    Ok(Asf {
        metres_per_unit: 0.0254 / length_factor,
        angles_in_degrees: deg,
        root_order,
        root_axis,
        root_position,
        root_c,
        bones: ordered,
    })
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

/// Parses AMC text; `path` is used in messages.
pub fn parse_amc(text: &str, path: &Path, asf: &Asf, opts: &AmcOptions) -> Result<SkeletonMotion> {
    crate::amass::check_fps(&path.display().to_string(), opts.fps)?;
    let skel = asf.skeleton();
    let nj = skel.len();
    let bone_index: HashMap<&str, usize> = asf
        .bones
        .iter()
        .enumerate()
        .map(|(k, b)| (b.name.as_str(), k))
        .collect();
    let ang = |v: f64| {
        if asf.angles_in_degrees {
            v.to_radians()
        } else {
            v
        }
    };
    let mut rots: Vec<DMat3> = Vec::new();
    let mut trans: Vec<DVec3> = Vec::new();
    // per frame state
    let mut cur: Option<FrameValues> = None;
    let mut n_frames = 0usize;
    let finish = |f: FrameValues, rots: &mut Vec<DMat3>, trans: &mut Vec<DVec3>| -> Result<()> {
        let (no, line, vals, root) = f;
        let root =
            root.ok_or_else(|| perr(path, line, format!("frame {no} has no `root` line")))?;
        let mut t = asf.root_position;
        let mut axes_vals = [0.0; 3];
        for (d, v) in asf.root_order.iter().zip(&root) {
            match d {
                Dof::T(a) => t += a.unit() * *v,
                Dof::R(a) => axes_vals[*a as usize] = ang(*v),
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
        rots.push(asf.root_c * m * asf.root_c.transpose());
        trans.push(t);
        for (k, b) in asf.bones.iter().enumerate() {
            let mut av = [0.0; 3];
            match &vals[k] {
                Some(v) => {
                    for (d, x) in b.dofs.iter().zip(v) {
                        if let Dof::R(a) = d {
                            av[*a as usize] = ang(*x);
                        }
                    }
                }
                None if b.dofs.is_empty() => {}
                None => {
                    return Err(perr(
                        path,
                        line,
                        format!("frame {no} has no line for bone `{}`", b.name),
                    ));
                }
            }
            let m = euler(
                &b.order,
                &b.order.iter().map(|a| av[*a as usize]).collect::<Vec<_>>(),
                EulerConvention::ExtrinsicListed,
            );
            rots.push(b.c * m * b.c.transpose());
            trans.push(skel.joints[k + 1].offset);
        }
        Ok(())
    };
    for (i, raw) in text.lines().enumerate() {
        let ln = i + 1;
        let l = raw.trim();
        if l.is_empty() || l.starts_with('#') || l.starts_with(':') {
            continue;
        }
        let t: Vec<&str> = l.split_whitespace().collect();
        if t.len() == 1 && t[0].parse::<usize>().is_ok() {
            let no: usize = t[0].parse().unwrap_or(0);
            if let Some(f) = cur.take() {
                finish(f, &mut rots, &mut trans)?;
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
        let vals: Vec<f64> = t[1..]
            .iter()
            .map(|s| {
                s.parse::<f64>()
                    .ok()
                    .filter(|v| v.is_finite())
                    .ok_or_else(|| perr(path, ln, format!("`{s}` is not a finite number")))
            })
            .collect::<Result<_>>()?;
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
            frame.3 = Some(vals);
        } else {
            let k = *bone_index.get(t[0]).ok_or_else(|| {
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
            frame.2[k] = Some(vals);
        }
    }
    match cur.take() {
        Some(f) => finish(f, &mut rots, &mut trans)?,
        None => return Err(perr(path, text.lines().count().max(1), "no frames")),
    }
    debug_assert_eq!(rots.len(), n_frames * nj);
    SkeletonMotion::new(skel, opts.fps, rots, trans, &path.display().to_string())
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
}
