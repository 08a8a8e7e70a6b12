//! Scene and contact losses (tch, differentiable w.r.t. the body vertices / joints).
//!
//! All inputs are in the **world** frame (z-up, metres): map camera-frame bodies with cam2world
//! first. Sequences are `[T, V, 3]` with T frames. Formulas follow
//! docs/method.md §5.2, §6.3(c)(d), §6.4 and §7 (the appendix's Eq. 14); see
//! each function. Every loss returns a 0-d tensor of the points' kind; "mean over an empty set" is 0.

use glam::DVec3;
use tch::{Kind, Tensor};

use crate::kdtree::KdTree;
use crate::mesh::TriMesh;
use crate::sdf::SdfTensor;
use crate::{Result, SceneError};

fn check_seq(what: &str, t: &Tensor, min_frames: i64) -> Result<(i64, i64)> {
    let s = t.size();
    if s.len() != 3 || s[2] != 3 || s[0] < min_frames {
        return Err(SceneError::Shape {
            what: what.into(),
            expected: format!("[T >= {min_frames}, N, 3]"),
            found: s,
        });
    }
    Ok((s[0], s[1]))
}

fn check_ids(what: &str, ids: &Tensor, n: i64) -> Result<()> {
    let s = ids.size();
    if s.len() != 1 || ids.kind() != Kind::Int64 {
        return Err(SceneError::Shape {
            what: format!("{what} (int64 index vector)"),
            expected: "[K]".into(),
            found: s,
        });
    }
    if s[0] > 0 {
        let lo = ids.min().int64_value(&[]);
        let hi = ids.max().int64_value(&[]);
        if lo < 0 || hi >= n {
            return Err(crate::invalid(
                what,
                format!("indices span {lo}..={hi}, outside 0..{n}"),
            ));
        }
    }
    Ok(())
}

fn check_weight(what: &str, field: &str, x: f64) -> Result<()> {
    if !(x.is_finite() && x >= 0.0) {
        return Err(crate::invalid(
            what,
            format!("`{field}` must be finite and >= 0, got {x}"),
        ));
    }
    Ok(())
}

/// `Σ x·mask / max(Σ mask, 1)`: the mean of the selected entries, 0 when none is selected.
fn masked_mean(x: &Tensor, mask: &Tensor) -> Tensor {
    let zeros = x.zeros_like();
    let count = mask.to_kind(x.kind()).sum(x.kind()).clamp_min(1.0);
    x.where_self(mask, &zeros).sum(x.kind()) / count
}

// ---------------------------------------------------------------------------------------------
// Penetration

/// Scene penetration (`E_sdf`, docs/method.md §6.3(c)): `λ · Σ_{t,v: s<0} |s_{t,v}|`, `s = SDF(V_{t,v})`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PenetrationConfig {
    /// λ_sdf; LEMO S2/S3: 0.003.
    pub weight: f64,
}

impl Default for PenetrationConfig {
    fn default() -> Self {
        PenetrationConfig { weight: 0.003 }
    }
}

impl PenetrationConfig {
    pub fn validate(&self) -> Result<()> {
        check_weight("penetration config", "weight", self.weight)
    }
}

/// `vertices` `[T, V, 3]` (or any [..., 3]) world positions.
pub fn penetration(sdf: &SdfTensor, vertices: &Tensor, cfg: &PenetrationConfig) -> Result<Tensor> {
    cfg.validate()?;
    Ok(sdf.penetration_sum(vertices)? * cfg.weight)
}

// ---------------------------------------------------------------------------------------------
// Friction

/// LEMO's contact friction term (docs/method.md §6.3(d)) on the friction vertices (feet soles + buttocks).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrictionConfig {
    /// λ_n (no sinking); S2: 10, S3: 1.
    pub normal_weight: f64,
    /// λ_t (no sliding); S2: 20, S3: 1.
    pub tangent_weight: f64,
    /// A vertex is in contact at frame t when SDF < this (m); LEMO: 0.01.
    pub contact_threshold_m: f64,
    /// Tangential speed above which sliding is penalised, metres per frame; LEMO: 1e-4.
    pub tangent_min_speed_m_per_frame: f64,
}

impl FrictionConfig {
    pub fn lemo_s2() -> Self {
        FrictionConfig {
            normal_weight: 10.0,
            tangent_weight: 20.0,
            contact_threshold_m: 0.01,
            tangent_min_speed_m_per_frame: 1e-4,
        }
    }
    pub fn lemo_s3() -> Self {
        FrictionConfig {
            normal_weight: 1.0,
            tangent_weight: 1.0,
            ..Self::lemo_s2()
        }
    }
    pub fn validate(&self) -> Result<()> {
        let w = "friction config";
        check_weight(w, "normal_weight", self.normal_weight)?;
        check_weight(w, "tangent_weight", self.tangent_weight)?;
        check_weight(
            w,
            "tangent_min_speed_m_per_frame",
            self.tangent_min_speed_m_per_frame,
        )?;
        if !self.contact_threshold_m.is_finite() {
            return Err(crate::invalid(w, "`contact_threshold_m` must be finite"));
        }
        Ok(())
    }
}

/// The two friction terms, already weighted.
#[derive(Debug)]
pub struct FrictionTerms {
    /// `λ_n · mean_{(t,i)∈C, a<0} |a|`
    pub normal: Tensor,
    /// `λ_t · mean_{(t,i)∈C, ‖v_tan‖>min} ‖v_tan‖`
    pub tangent: Tensor,
}

/// `vertices` `[T, V, 3]` world, `ids` `[K]` int64 (the friction vertex set). Velocity
/// `v_t = V_{t+1} − V_t` (m/frame, t < T−1); contact set C = {(t,i): SDF(V_{t,i}) < threshold} at the
/// earlier frame; normal n = +z; `a = v·n`, `v_tan = v − a·n`.
pub fn friction(
    sdf: &SdfTensor,
    vertices: &Tensor,
    ids: &Tensor,
    cfg: &FrictionConfig,
) -> Result<FrictionTerms> {
    cfg.validate()?;
    let (t, v) = check_seq("friction vertices", vertices, 2)?;
    check_ids("friction vertex ids", ids, v)?;
    let sel = vertices.index_select(1, ids);
    let prev = sel.narrow(0, 0, t - 1);
    let vel = sel.narrow(0, 1, t - 1) - &prev;
    let s = sdf.sample(&prev.detach())?;
    let contact = s.lt(cfg.contact_threshold_m);
    let a = vel.select(2, 2);
    let tan = vel
        .narrow(2, 0, 2)
        .norm_scalaropt_dim(2.0, [2i64].as_slice(), false);
    let m_t = contact.logical_and(&tan.gt(cfg.tangent_min_speed_m_per_frame));
    let m_n = contact.logical_and(&a.lt(0.0));
    Ok(FrictionTerms {
        normal: masked_mean(&a.abs(), &m_n) * cfg.normal_weight,
        tangent: masked_mean(&tan, &m_t) * cfg.tangent_weight,
    })
}

// ---------------------------------------------------------------------------------------------
// Contact-aware foot term (E_foot / E_infill,contact)

/// The contact-aware foot term (docs/method.md §6.4).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FootContactConfig {
    /// λ_c; PROX S3: 0.1, AMASS temporal fitting: 0.03.
    pub weight: f64,
    /// Speeds above this (m/s) are averaged; LEMO: 0.1.
    pub speed_threshold_mps: f64,
    /// Frame rate used to turn frame differences into m/s; PROX: 30.
    pub fps: f64,
}

impl Default for FootContactConfig {
    fn default() -> Self {
        FootContactConfig {
            weight: 0.1,
            speed_threshold_mps: 0.1,
            fps: 30.0,
        }
    }
}

impl FootContactConfig {
    pub fn validate(&self) -> Result<()> {
        let w = "foot contact config";
        check_weight(w, "weight", self.weight)?;
        check_weight(w, "speed_threshold_mps", self.speed_threshold_mps)?;
        if !(self.fps.is_finite() && self.fps > 0.0) {
            return Err(crate::invalid(
                w,
                format!("`fps` must be > 0, got {}", self.fps),
            ));
        }
        Ok(())
    }
}

/// `λ · Σ_k mean{ s : s = fps·‖V_{t+1,i} − V_{t,i}‖, i ∈ part k, label[t,k] = 1, s > threshold }`.
/// `parts` = the vertex sets (LEMO order: left heel, right heel, left toe, right toe),
/// `labels` [T−1, parts.len()] with 1 = contact (any numeric kind; > 0.5 counts).
pub fn foot_contact(
    vertices: &Tensor,
    parts: &[Tensor],
    labels: &Tensor,
    cfg: &FootContactConfig,
) -> Result<Tensor> {
    cfg.validate()?;
    let (t, v) = check_seq("foot vertices", vertices, 2)?;
    let ls = labels.size();
    if ls != [t - 1, parts.len() as i64] {
        return Err(SceneError::Shape {
            what: "foot contact labels".into(),
            expected: format!("[{}, {}]", t - 1, parts.len()),
            found: ls,
        });
    }
    let mut total = Tensor::zeros([0i64; 0], (vertices.kind(), vertices.device()));
    for (k, ids) in parts.iter().enumerate() {
        check_ids(&format!("foot part {k} vertex ids"), ids, v)?;
        let sel = vertices.index_select(1, ids);
        let vel = (sel.narrow(0, 1, t - 1) - sel.narrow(0, 0, t - 1)) * cfg.fps;
        let speed = vel.norm_scalaropt_dim(2.0, [2i64].as_slice(), false);
        let on = labels
            .select(1, k as i64)
            .to_kind(Kind::Double)
            .gt(0.5)
            .unsqueeze(1);
        let mask = speed.gt(cfg.speed_threshold_mps).logical_and(&on);
        total += masked_mean(&speed, &mask);
    }
    Ok(total * cfg.weight)
}

// ---------------------------------------------------------------------------------------------
// Heuristic foot baseline (appendix Eq. 14)

/// The heuristic anti-skating baseline of the appendix, Eq. 14.
#[derive(Clone, Debug, PartialEq)]
pub struct HeuristicFootConfig {
    pub weight: f64,
    /// z_thres: joints at most this high above the floor count; appendix: 0.10 m.
    pub height_threshold_m: f64,
    /// a: speed threshold; appendix: 0.10 m/s.
    pub speed_threshold_mps: f64,
    pub fps: f64,
    /// Height of the ground plane (world z).
    pub floor_z_m: f64,
    /// Foot joints (SMPL-X: 7 L ankle, 8 R ankle, 10 L foot, 11 R foot).
    pub joint_ids: Vec<i64>,
}

impl Default for HeuristicFootConfig {
    fn default() -> Self {
        HeuristicFootConfig {
            weight: 1.0,
            height_threshold_m: 0.1,
            speed_threshold_mps: 0.1,
            fps: 30.0,
            floor_z_m: 0.0,
            joint_ids: vec![7, 8, 10, 11],
        }
    }
}

impl HeuristicFootConfig {
    pub fn validate(&self) -> Result<()> {
        let w = "heuristic foot config";
        check_weight(w, "weight", self.weight)?;
        check_weight(w, "speed_threshold_mps", self.speed_threshold_mps)?;
        if !(self.fps.is_finite() && self.fps > 0.0) {
            return Err(crate::invalid(
                w,
                format!("`fps` must be > 0, got {}", self.fps),
            ));
        }
        if !self.height_threshold_m.is_finite() || !self.floor_z_m.is_finite() {
            return Err(crate::invalid(
                w,
                "`height_threshold_m` and `floor_z_m` must be finite",
            ));
        }
        if self.joint_ids.is_empty() {
            return Err(crate::invalid(w, "`joint_ids` is empty"));
        }
        Ok(())
    }
}

/// `λ · Σ_{k,t: z_k^t ≤ z_thres} d(v_k^t, a)` with `d(v, a) = v − a` if `v ≥ a` else 0,
/// `v_k^t = fps·‖J_{t+1,k} − J_{t,k}‖` and `z_k^t = J_{t,k,z} − floor_z` (t < T−1).
/// `joints` `[T, J, 3]` world.
pub fn heuristic_foot(joints: &Tensor, cfg: &HeuristicFootConfig) -> Result<Tensor> {
    cfg.validate()?;
    let (t, j) = check_seq("foot joints", joints, 2)?;
    let ids = Tensor::from_slice(&cfg.joint_ids).to_device(joints.device());
    check_ids("heuristic foot joint ids", &ids, j)?;
    let sel = joints.index_select(1, &ids);
    let prev = sel.narrow(0, 0, t - 1);
    let speed = ((sel.narrow(0, 1, t - 1) - &prev) * cfg.fps).norm_scalaropt_dim(
        2.0,
        [2i64].as_slice(),
        false,
    );
    let low = (prev.select(2, 2) - cfg.floor_z_m).le(cfg.height_threshold_m);
    let mask = low.logical_and(&speed.ge(cfg.speed_threshold_mps));
    let excess = speed - cfg.speed_threshold_mps;
    Ok(excess
        .where_self(&mask, &excess.zeros_like())
        .sum(excess.kind())
        * cfg.weight)
}

// ---------------------------------------------------------------------------------------------
// PROX contact term

/// The PROX contact term (docs/method.md §5.2): robust distance of the contact vertices to the scene.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactConfig {
    /// λ_contact (PROX-D last stage: 1e4; LEMO: off, 1.0 if enabled).
    pub weight: f64,
    /// ρ_c of the unscaled Geman–McClure `r²/(r²+ρ²)`; PROX: 0.05 m.
    pub rho_m: f64,
    /// Normal-angle test: body and scene normals within this angle of parallel (either
    /// direction), degrees; PROX: 45.
    pub angle_deg: f64,
    /// Only vertices closer than this to the scene count (PROX: no limit = infinity).
    pub max_distance_m: f64,
}

impl Default for ContactConfig {
    fn default() -> Self {
        ContactConfig {
            weight: 1.0,
            rho_m: 0.05,
            angle_deg: 45.0,
            max_distance_m: f64::INFINITY,
        }
    }
}

impl ContactConfig {
    pub fn validate(&self) -> Result<()> {
        let w = "contact config";
        check_weight(w, "weight", self.weight)?;
        if !(self.rho_m.is_finite() && self.rho_m > 0.0) {
            return Err(crate::invalid(
                w,
                format!("`rho_m` must be > 0, got {}", self.rho_m),
            ));
        }
        if !(0.0..=90.0).contains(&self.angle_deg) {
            return Err(crate::invalid(
                w,
                format!("`angle_deg` must be in [0, 90], got {}", self.angle_deg),
            ));
        }
        if self.max_distance_m.is_nan() || self.max_distance_m <= 0.0 {
            return Err(crate::invalid(
                w,
                format!("`max_distance_m` must be > 0, got {}", self.max_distance_m),
            ));
        }
        Ok(())
    }
}

/// Scene vertices with normals and a nearest-neighbour index, for [`contact`].
#[derive(Debug)]
pub struct ContactScene {
    pub points: Vec<DVec3>,
    pub normals: Vec<DVec3>,
    tree: KdTree,
}

impl ContactScene {
    /// From a mesh: its vertices and area-weighted vertex normals.
    pub fn from_mesh(mesh: &TriMesh) -> Result<ContactScene> {
        Self::new(mesh.vertices.clone(), mesh.vertex_normals())
    }

    pub fn new(points: Vec<DVec3>, normals: Vec<DVec3>) -> Result<ContactScene> {
        if points.is_empty() || points.len() != normals.len() {
            return Err(crate::invalid(
                "contact scene",
                format!(
                    "{} points and {} normals (need equal, > 0)",
                    points.len(),
                    normals.len()
                ),
            ));
        }
        let tree = KdTree::build(&points);
        Ok(ContactScene {
            points,
            normals,
            tree,
        })
    }
}

/// Area-weighted vertex normals of a batch of meshes, `vertices` `[T, V, 3]`, `faces` `[F, 3]` int64:
/// the sum of the (unnormalised) face normals `(b−a)×(c−a)` of the incident faces, normalised.
pub fn vertex_normals(vertices: &Tensor, faces: &Tensor) -> Result<Tensor> {
    let (_, v) = check_seq("mesh vertices", vertices, 1)?;
    let fs = faces.size();
    if fs.len() != 2 || fs[1] != 3 || faces.kind() != Kind::Int64 {
        return Err(SceneError::Shape {
            what: "faces (int64)".into(),
            expected: "[F, 3]".into(),
            found: fs,
        });
    }
    check_ids("faces", &faces.reshape([-1]), v)?;
    let corner = |k: i64| vertices.index_select(1, &faces.select(1, k));
    let (a, b, c) = (corner(0), corner(1), corner(2));
    let fnrm = (b - &a).linalg_cross(&(c - &a), 2);
    let mut n = vertices.zeros_like();
    for k in 0..3 {
        n = n.index_add(1, &faces.select(1, k), &fnrm);
    }
    let len = n
        .norm_scalaropt_dim(2.0, [2i64].as_slice(), true)
        .clamp_min(1e-12);
    Ok(n / len)
}

/// `λ · mean_{(t,i) valid} r²/(r²+ρ²)`, r = distance from contact vertex i of frame t to its
/// nearest scene vertex; valid = `‖n_body × n_scene‖ ≤ sin(angle)` (normals within `angle` of
/// parallel or antiparallel, PROX's `asin` test) and `r < max_distance`. The nearest neighbour and
/// the validity mask are computed without gradient; r is differentiable w.r.t. the vertices.
/// `vertices` `[T, V, 3]` world, `faces` `[F, 3]` int64 (body mesh, for the normals), `ids` `[K]`.
pub fn contact(
    vertices: &Tensor,
    faces: &Tensor,
    ids: &Tensor,
    scene: &ContactScene,
    cfg: &ContactConfig,
) -> Result<Tensor> {
    cfg.validate()?;
    let (t, v) = check_seq("contact vertices", vertices, 1)?;
    check_ids("contact vertex ids", ids, v)?;
    let k = ids.size()[0];
    let kind = vertices.kind();
    let dev = vertices.device();
    let sel = vertices.index_select(1, ids); // [T,K,3]
    let body_n =
        tch::no_grad(|| vertex_normals(&vertices.detach(), faces).map(|n| n.index_select(1, ids)))?;
    let flat: Vec<f64> = Vec::try_from(&sel.detach().to_kind(Kind::Double).reshape([-1]))?;
    let mut sp = Vec::with_capacity((t * k * 3) as usize);
    let mut sn = Vec::with_capacity((t * k * 3) as usize);
    for q in flat.chunks_exact(3) {
        let (i, _) = scene
            .tree
            .nearest(DVec3::new(q[0], q[1], q[2]))
            .ok_or_else(|| crate::invalid("contact scene", "empty"))?;
        sp.extend_from_slice(&scene.points[i].to_array());
        sn.extend_from_slice(&scene.normals[i].to_array());
    }
    let sp = Tensor::from_slice(&sp)
        .reshape([t, k, 3])
        .to_kind(kind)
        .to_device(dev);
    let sn = Tensor::from_slice(&sn)
        .reshape([t, k, 3])
        .to_kind(kind)
        .to_device(dev);
    let r2 = (&sel - &sp)
        .square()
        .sum_dim_intlist([2i64].as_slice(), false, kind);
    let cross = body_n
        .linalg_cross(&sn, 2)
        .norm_scalaropt_dim(2.0, [2i64].as_slice(), false);
    let angle_ok = cross.le(cfg.angle_deg.to_radians().sin() + 1e-12);
    let valid = angle_ok.logical_and(&r2.detach().lt(cfg.max_distance_m * cfg.max_distance_m));
    let rho2 = cfg.rho_m * cfg.rho_m;
    let robust = &r2 / (&r2 + rho2);
    Ok(masked_mean(&robust, &valid) * cfg.weight)
}
