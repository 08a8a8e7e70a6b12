//! BVH (Biovision hierarchy) reader.
//!
//! Supports any channel order per joint (`Xposition Yposition Zposition` and `Xrotation
//! Yrotation Zrotation` in any order and subset), Euler angles in degrees composed in the listed
//! order (`R = R(c₁)·R(c₂)·R(c₃)`, the BVH convention), position channels on any joint (added to
//! the joint's OFFSET), `End Site` blocks, and a length unit given by the caller
//! ([`BvhOptions::metres_per_unit`]; BVH files do not store one). The MOTION section is
//! validated: the frame count, a positive frame time, one line per frame with exactly one number
//! per channel, finite values. Every error names the file and the line.

use std::path::Path;

use glam::{DMat3, DVec3};

use crate::skeleton::{Joint, Skeleton, SkeletonMotion};
use crate::{MotionError, Result};
use lemo_body::rotation::cpu::{Axis, EulerConvention, euler};

/// CMU's mocap unit (the ASF `length 0.45` convention: 1/0.45 inch) in metres.
pub const CMU_METRES_PER_UNIT: f64 = 0.0254 / 0.45;

/// The most joints a hierarchy may have (mocap skeletons have tens; the limit bounds the work
/// a hostile file can cause).
pub const MAX_JOINTS: usize = 1000;

/// Reader options.
#[derive(Clone, Copy, Debug)]
pub struct BvhOptions {
    /// Metres per BVH length unit.
    pub metres_per_unit: f64,
}

impl Default for BvhOptions {
    fn default() -> Self {
        BvhOptions {
            metres_per_unit: CMU_METRES_PER_UNIT,
        }
    }
}

/// One channel of a BVH joint.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Channel {
    Position(Axis),
    Rotation(Axis),
}

/// A parsed BVH file: the motion plus the channel layout.
#[derive(Clone, Debug)]
pub struct Bvh {
    pub motion: SkeletonMotion,
    /// Channels of each joint, in file order.
    pub channels: Vec<Vec<Channel>>,
}

struct Tok<'a> {
    s: &'a str,
    line: usize,
}

/// Reads a BVH file.
pub fn read_bvh(path: &Path, opts: &BvhOptions) -> Result<Bvh> {
    let text = std::fs::read_to_string(path).map_err(|source| MotionError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    parse_bvh(&text, path, opts)
}

/// Parses BVH text; `path` is used in messages.
pub fn parse_bvh(text: &str, path: &Path, opts: &BvhOptions) -> Result<Bvh> {
    let lines: Vec<&str> = text.lines().collect();
    let motion_line = lines
        .iter()
        .position(|l| l.trim() == "MOTION")
        .ok_or_else(|| {
            err(
                path,
                lines.len().max(1),
                "no MOTION section (file truncated?)".to_string(),
            )
        })?;
    let (joints, channels) = HierarchyReader::new(path, &lines[..motion_line]).read()?;
    let mut li = motion_line + 1;
    let (n_frames, dt) = read_motion_header(&lines, &mut li, path)?;
    let (rots, trans) = read_frames(&lines, &mut li, n_frames, &joints, &channels, path)?;
    if let Some((extra, _)) = lines[li..]
        .iter()
        .enumerate()
        .find(|(_, l)| !l.trim().is_empty())
    {
        return Err(err(
            path,
            li + extra + 1,
            format!("data after the {n_frames} declared frames"),
        ));
    }
    let skeleton = Skeleton {
        joints,
        metres_per_unit: opts.metres_per_unit,
    };
    let motion = SkeletonMotion::new(skeleton, 1.0 / dt, rots, trans, &path.display().to_string())?;
    Ok(Bvh { motion, channels })
}

/// A parse error at line `line` of `path`.
fn err(path: &Path, line: usize, message: String) -> MotionError {
    MotionError::Parse {
        path: path.to_path_buf(),
        line,
        message,
    }
}

/// Parses a finite number for `what` at line `line`.
fn num(path: &Path, s: &str, line: usize, what: &str) -> Result<f64> {
    let v: f64 = s.parse().map_err(|_| {
        err(
            path,
            line,
            format!("expected a number for {what}, found `{s}`"),
        )
    })?;
    if !v.is_finite() {
        return Err(err(path, line, format!("{what} is not finite")));
    }
    Ok(v)
}

/// The HIERARCHY section being read, token by token.
struct HierarchyReader<'a> {
    path: &'a Path,
    toks: Vec<Tok<'a>>,
    pos: usize,
    /// The line reported when the section ends early (the MOTION line, at least 1).
    last_line: usize,
    joints: Vec<Joint>,
    channels: Vec<Vec<Channel>>,
    /// Stack of open blocks: Some(joint index) for joints, None for End Site.
    stack: Vec<Option<usize>>,
}

impl<'a> HierarchyReader<'a> {
    /// A reader of the lines before MOTION.
    fn new(path: &'a Path, lines: &[&'a str]) -> HierarchyReader<'a> {
        let toks: Vec<Tok> = lines
            .iter()
            .enumerate()
            .flat_map(|(i, l)| l.split_whitespace().map(move |s| Tok { s, line: i + 1 }))
            .collect();
        HierarchyReader {
            path,
            toks,
            pos: 0,
            last_line: lines.len().max(1),
            joints: Vec::new(),
            channels: Vec::new(),
            stack: Vec::new(),
        }
    }

    /// The next token and its line; `what` names what was expected if there is none.
    fn next(&mut self, what: &str) -> Result<(&'a str, usize)> {
        let t = self.toks.get(self.pos).ok_or_else(|| {
            err(
                self.path,
                self.last_line,
                format!("hierarchy ends early: expected {what}"),
            )
        })?;
        self.pos += 1;
        Ok((t.s, t.line))
    }

    /// Reads the whole section: the joints and their channels.
    fn read(mut self) -> Result<(Vec<Joint>, Vec<Vec<Channel>>)> {
        let (h, hl) = self.next("HIERARCHY")?;
        if h != "HIERARCHY" {
            return Err(err(
                self.path,
                hl,
                format!("expected HIERARCHY, found `{h}`"),
            ));
        }
        while let Some(t) = self.toks.get(self.pos) {
            let (word, line) = (t.s, t.line);
            self.pos += 1;
            match word {
                "ROOT" | "JOINT" => self.read_joint(word, line)?,
                "End" => self.read_end_site(line)?,
                "}" => {
                    if self.stack.pop().is_none() {
                        return Err(err(self.path, line, "unbalanced `}`".to_string()));
                    }
                }
                other => {
                    return Err(err(
                        self.path,
                        line,
                        format!("unexpected `{other}` in HIERARCHY"),
                    ));
                }
            }
        }
        if !self.stack.is_empty() {
            return Err(err(
                self.path,
                self.last_line,
                format!("{} unclosed block(s) before MOTION", self.stack.len()),
            ));
        }
        if self.joints.is_empty() {
            return Err(err(self.path, self.last_line, "no ROOT joint".to_string()));
        }
        Ok((self.joints, self.channels))
    }

    /// Reads a `ROOT` or `JOINT` (`word`, at line `line`): its name, `{`, OFFSET and CHANNELS.
    fn read_joint(&mut self, word: &str, line: usize) -> Result<()> {
        let path = self.path;
        if word == "ROOT" && !self.stack.is_empty() {
            return Err(err(path, line, "ROOT inside another joint".to_string()));
        }
        if word == "JOINT" && self.stack.is_empty() {
            return Err(err(path, line, "JOINT outside ROOT".to_string()));
        }
        if word == "ROOT" && !self.joints.is_empty() {
            return Err(err(
                path,
                line,
                "a second ROOT is not supported".to_string(),
            ));
        }
        let (name, _) = self.next("a joint name")?;
        if self.joints.len() >= MAX_JOINTS {
            return Err(err(
                path,
                line,
                format!("more than {MAX_JOINTS} joints (not a body skeleton)"),
            ));
        }
        if self.joints.iter().any(|j| j.name == name) {
            return Err(err(path, line, format!("duplicate joint name `{name}`")));
        }
        let parent = match self.stack.last() {
            Some(Some(p)) => Some(*p),
            Some(None) => return Err(err(path, line, "JOINT inside End Site".to_string())),
            None => None,
        };
        let (b, bl) = self.next("{")?;
        if b != "{" {
            return Err(err(
                path,
                bl,
                format!("expected `{{` after joint `{name}`, found `{b}`"),
            ));
        }
        self.joints.push(Joint {
            name: name.to_string(),
            parent,
            offset: DVec3::ZERO,
            end_site: None,
        });
        self.channels.push(Vec::new());
        self.stack.push(Some(self.joints.len() - 1));
        if !self.read_joint_fields()? {
            return Err(err(path, line, format!("joint `{name}` has no OFFSET")));
        }
        Ok(())
    }

    /// Reads the OFFSET and CHANNELS of the last joint; returns whether there was an OFFSET.
    fn read_joint_fields(&mut self) -> Result<bool> {
        let mut seen_offset = false;
        let last = self.joints.len() - 1;
        while let Some(t2) = self.toks.get(self.pos) {
            match t2.s {
                "OFFSET" => {
                    self.pos += 1;
                    self.joints[last].offset = self.read_offset("OFFSET")?;
                    seen_offset = true;
                }
                "CHANNELS" => {
                    self.pos += 1;
                    self.channels[last] = self.read_channels()?;
                }
                _ => break,
            }
        }
        Ok(seen_offset)
    }

    /// Reads the 3 values of an OFFSET (`what` names them in messages).
    fn read_offset(&mut self, what: &str) -> Result<DVec3> {
        let mut o = [0.0; 3];
        for v in &mut o {
            let (s, l) = self.next("an OFFSET value")?;
            *v = num(self.path, s, l, what)?;
        }
        Ok(DVec3::from_array(o))
    }

    /// Reads the channel count and names after `CHANNELS`.
    fn read_channels(&mut self) -> Result<Vec<Channel>> {
        let path = self.path;
        let (s, l) = self.next("a channel count")?;
        let n: usize = s
            .parse()
            .map_err(|_| err(path, l, format!("expected a channel count, found `{s}`")))?;
        if n > 6 {
            return Err(err(path, l, format!("{n} channels (at most 6 supported)")));
        }
        let mut ch = Vec::with_capacity(n);
        for _ in 0..n {
            let (s, l) = self.next("a channel name")?;
            ch.push(
                parse_channel(s).ok_or_else(|| err(path, l, format!("unknown channel `{s}`")))?,
            );
        }
        Ok(ch)
    }

    /// Reads an `End Site` block (from `End`, at line `line`) up to its OFFSET values.
    fn read_end_site(&mut self, line: usize) -> Result<()> {
        let path = self.path;
        let (s, l) = self.next("Site")?;
        if s != "Site" {
            return Err(err(
                path,
                l,
                format!("expected `Site` after `End`, found `{s}`"),
            ));
        }
        let Some(Some(owner)) = self.stack.last().copied() else {
            return Err(err(path, line, "End Site outside a joint".to_string()));
        };
        let (b, bl) = self.next("{")?;
        if b != "{" {
            return Err(err(
                path,
                bl,
                format!("expected `{{` after End Site, found `{b}`"),
            ));
        }
        let (o, ol) = self.next("OFFSET")?;
        if o != "OFFSET" {
            return Err(err(
                path,
                ol,
                format!("expected OFFSET in End Site, found `{o}`"),
            ));
        }
        self.joints[owner].end_site = Some(self.read_offset("End Site OFFSET")?);
        self.stack.push(None);
        Ok(())
    }
}

/// Reads the MOTION header line starting with `key` at or after line index `li` (blank lines
/// skipped); returns the rest of it and its 1-based line, and moves `li` past it.
fn motion_header(
    lines: &[&str],
    li: &mut usize,
    key: &str,
    path: &Path,
) -> Result<(String, usize)> {
    while *li < lines.len() && lines[*li].trim().is_empty() {
        *li += 1;
    }
    let l = lines
        .get(*li)
        .ok_or_else(|| err(path, lines.len(), format!("file ends before `{key}`")))?;
    let t = l.trim();
    let rest = t
        .strip_prefix(key)
        .ok_or_else(|| err(path, *li + 1, format!("expected `{key}`, found `{t}`")))?;
    *li += 1;
    Ok((rest.trim().to_string(), *li))
}

/// Reads `Frames:` and `Frame Time:`; returns the frame count and the frame time (seconds).
fn read_motion_header(lines: &[&str], li: &mut usize, path: &Path) -> Result<(usize, f64)> {
    let (frames_s, fl) = motion_header(lines, li, "Frames:", path)?;
    let n_frames: usize = frames_s
        .parse()
        .map_err(|_| err(path, fl, format!("bad frame count `{frames_s}`")))?;
    let (dt_s, dl) = motion_header(lines, li, "Frame Time:", path)?;
    let dt: f64 = dt_s
        .parse()
        .map_err(|_| err(path, dl, format!("bad frame time `{dt_s}`")))?;
    if !(dt.is_finite() && dt > 0.0) {
        return Err(err(
            path,
            dl,
            format!("frame time {dt} must be a positive number of seconds"),
        ));
    }
    let fps = 1.0 / dt;
    if !(crate::amass::MIN_FPS..=crate::amass::MAX_FPS).contains(&fps) {
        return Err(err(
            path,
            dl,
            format!(
                "frame time {dt_s} s is a rate of {fps:e} fps; expected {} to {} fps",
                crate::amass::MIN_FPS,
                crate::amass::MAX_FPS
            ),
        ));
    }
    if n_frames == 0 {
        return Err(err(path, fl, "zero frames".to_string()));
    }
    Ok((n_frames, dt))
}

/// Reads the `n_frames` frame lines from line index `li` (blank lines skipped) and composes
/// each joint's local rotation and translation, frame-major.
fn read_frames(
    lines: &[&str],
    li: &mut usize,
    n_frames: usize,
    joints: &[Joint],
    channels: &[Vec<Channel>],
    path: &Path,
) -> Result<(Vec<DMat3>, Vec<DVec3>)> {
    let n_ch: usize = channels.iter().map(Vec::len).sum();
    let nj = joints.len();
    // the declared count is not trusted for the allocation: at most one frame per line follows
    let lines_left = lines.len().saturating_sub(*li);
    let capacity = n_frames.min(lines_left).saturating_mul(nj);
    let mut rots = Vec::with_capacity(capacity);
    let mut trans = Vec::with_capacity(capacity);
    let mut vals = Vec::with_capacity(n_ch);
    let mut frame = 0usize;
    while frame < n_frames {
        let Some(l) = lines.get(*li) else {
            return Err(err(
                path,
                lines.len(),
                format!(
                    "truncated MOTION section: {n_frames} frames declared, the file ends after {frame}"
                ),
            ));
        };
        *li += 1;
        if l.trim().is_empty() {
            continue;
        }
        read_frame_values(l, *li, frame, n_ch, &mut vals, path)?;
        pose_frame(&vals, joints, channels, &mut rots, &mut trans);
        frame += 1;
    }
    Ok((rots, trans))
}

/// Parses frame `frame`'s line `l` (1-based line `line`) into `vals`: `n_ch` finite numbers.
fn read_frame_values(
    l: &str,
    line: usize,
    frame: usize,
    n_ch: usize,
    vals: &mut Vec<f64>,
    path: &Path,
) -> Result<()> {
    vals.clear();
    for s in l.split_whitespace() {
        let v: f64 = s
            .parse()
            .map_err(|_| err(path, line, format!("frame {frame}: `{s}` is not a number")))?;
        if !v.is_finite() {
            return Err(err(
                path,
                line,
                format!("frame {frame}: non-finite value `{s}`"),
            ));
        }
        vals.push(v);
    }
    if vals.len() != n_ch {
        return Err(err(
            path,
            line,
            format!(
                "frame {frame} has {} values, the hierarchy has {n_ch} channels (truncated line?)",
                vals.len()
            ),
        ));
    }
    Ok(())
}

/// Appends each joint's rotation (Euler angles in degrees, listed order) and translation (OFFSET
/// plus position channels) for one frame's channel values.
fn pose_frame(
    vals: &[f64],
    joints: &[Joint],
    channels: &[Vec<Channel>],
    rots: &mut Vec<DMat3>,
    trans: &mut Vec<DVec3>,
) {
    let mut k = 0;
    for (j, ch) in channels.iter().enumerate() {
        let mut axes = Vec::with_capacity(3);
        let mut angles = Vec::with_capacity(3);
        let mut t = joints[j].offset;
        for c in ch {
            match c {
                Channel::Position(a) => t += a.unit() * vals[k],
                Channel::Rotation(a) => {
                    axes.push(*a);
                    angles.push(vals[k].to_radians());
                }
            }
            k += 1;
        }
        rots.push(if axes.is_empty() {
            DMat3::IDENTITY
        } else {
            euler(&axes, &angles, EulerConvention::IntrinsicListed)
        });
        trans.push(t);
    }
}

fn parse_channel(s: &str) -> Option<Channel> {
    let lower = s.to_ascii_lowercase();
    let axis = Axis::from_letter(lower.chars().next()?)?;
    match &lower[1..] {
        "position" => Some(Channel::Position(axis)),
        "rotation" => Some(Channel::Rotation(axis)),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SMALL: &str = "HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Yrotation Xrotation Zrotation
  JOINT Up
  {
    OFFSET 0 10 0
    CHANNELS 3 Xrotation Zrotation Yrotation
    End Site
    {
      OFFSET 0 5 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.0333333
1 2 3 0 0 0 0 0 0
0 0 0 90 0 0 0 0 90
";

    #[test]
    fn parses_channels_in_any_order() {
        let b = parse_bvh(
            SMALL,
            Path::new("small.bvh"),
            &BvhOptions {
                metres_per_unit: 0.01,
            },
        )
        .expect("parses");
        let m = &b.motion;
        assert_eq!(m.num_frames(), 2);
        assert!((m.fps - 30.0).abs() < 1e-3);
        let p0 = m.pose(0);
        assert!((p0.positions_m[0] - DVec3::new(0.01, 0.02, 0.03)).length() < 1e-12);
        assert!((p0.positions_m[1] - DVec3::new(0.01, 0.12, 0.03)).length() < 1e-12);
        // frame 1: root Yrot 90 then Up: X0 Z0 Y90: the up bone stays up, its end site stays above
        let p1 = m.pose(1);
        assert!((p1.positions_m[1] - DVec3::new(0.0, 0.1, 0.0)).length() < 1e-12);
        let rz = m.pose(1).rotations[0];
        assert!(
            (rz * DVec3::Z - DVec3::X).length() < 1e-12,
            "root Yrotation 90°: z → x"
        );
        assert_eq!(
            b.channels[1],
            vec![
                Channel::Rotation(Axis::X),
                Channel::Rotation(Axis::Z),
                Channel::Rotation(Axis::Y)
            ]
        );
    }

    #[test]
    fn truncated_and_bad_files_name_the_line() {
        let p = Path::new("t.bvh");
        let o = BvhOptions::default();
        let cut = &SMALL[..SMALL.len() - 10];
        let e = parse_bvh(cut, p, &o).expect_err("truncated").to_string();
        assert!(e.starts_with("t.bvh:20:"), "{e}");
        let missing = SMALL.replace("0 0 0 90 0 0 0 0 90\n", "");
        let e = parse_bvh(&missing, p, &o)
            .expect_err("missing frame")
            .to_string();
        assert!(
            e.contains("truncated MOTION") && e.starts_with("t.bvh:19:"),
            "{e}"
        );
        let e = parse_bvh(
            &SMALL.replace("Frame Time: 0.0333333", "Frame Time: 0"),
            p,
            &o,
        )
        .expect_err("dt 0")
        .to_string();
        assert!(e.starts_with("t.bvh:18:"), "{e}");
        let e = parse_bvh(
            &SMALL.replace("Zrotation\n  JOINT", "Wrotation\n  JOINT"),
            p,
            &o,
        )
        .expect_err("channel")
        .to_string();
        assert!(e.starts_with("t.bvh:5:") && e.contains("Wrotation"), "{e}");
        let e = parse_bvh(&SMALL.replace("1 2 3", "1 x 3"), p, &o)
            .expect_err("nan")
            .to_string();
        assert!(e.starts_with("t.bvh:19:"), "{e}");
        let e = parse_bvh(&SMALL.replace("MOTION", ""), p, &o)
            .expect_err("no motion")
            .to_string();
        assert!(e.contains("no MOTION"), "{e}");
        let e = parse_bvh(&SMALL.replacen("}\n}", "}", 1), p, &o)
            .expect_err("unbalanced")
            .to_string();
        assert!(e.contains("unclosed"), "{e}");
        let e = parse_bvh(&format!("{SMALL}1 2 3 0 0 0 0 0 0\n"), p, &o)
            .expect_err("extra")
            .to_string();
        assert!(e.starts_with("t.bvh:21:"), "{e}");
    }

    #[test]
    fn declared_sizes_are_not_trusted() {
        let p = Path::new("t.bvh");
        let o = BvhOptions::default();
        // a trillion frames declared: no allocation of that size, a truncation error
        let e = parse_bvh(&SMALL.replace("Frames: 2", "Frames: 1000000000000"), p, &o)
            .expect_err("frames")
            .to_string();
        assert!(e.contains("1000000000000 frames declared"), "{e}");
        // an absurd frame time is blamed on its line, not on a later file
        let e = parse_bvh(
            &SMALL.replace("Frame Time: 0.0333333", "Frame Time: 1e300"),
            p,
            &o,
        )
        .expect_err("dt")
        .to_string();
        assert!(
            e.starts_with("t.bvh:18:") && e.contains("frame time 1e300 s"),
            "{e}"
        );
        // too many joints
        let mut big = String::from("HIERARCHY\nROOT r\n{\nOFFSET 0 0 0\nCHANNELS 0\n");
        for k in 0..MAX_JOINTS {
            big.push_str(&format!("JOINT j{k}\n{{\nOFFSET 0 1 0\nCHANNELS 0\n}}\n"));
        }
        big.push_str("}\nMOTION\nFrames: 1\nFrame Time: 0.1\n\n");
        let e = parse_bvh(&big, p, &o).expect_err("joints").to_string();
        assert!(e.contains("more than 1000 joints"), "{e}");
    }
}
