//! Generates the shipped motion fixtures and Anny assets:
//!
//! ```text
//! cargo xtask assets
//! # = cargo run --release -p lemo-assets --bin make_fixtures -- \
//! #     --data fixtures --model fixtures/anny/anny_smplx55_tpose.npz --fixtures fixtures --docs docs
//! ```
//!
//! writes `fixtures/motion/cmu_*.npz` (30 fps AMASS SMPL-X G clips retargeted onto the model),
//! `fixtures/anny/{SSM2.json, SSM2_withhand.json, body_segments/*.json, foot_verts_id/*.npy}` and
//! the picture `docs/images/anny_markers.png`.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use glam::DVec3;
use lemo_assets::anny::{
    MeshBody, Segment, contact_assets, marker_defs, marker_json, place_markers,
};
use lemo_io::{Array, write_atomic_bytes, write_npy};
use lemo_motion::retarget::{ImportOptions, import_cmu};

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let (mut data, mut model, mut fixtures, mut docs) = (None, None, None, None);
    while let Some(a) = args.next() {
        let v = args.next().with_context(|| format!("{a} needs a value"))?;
        match a.as_str() {
            "--data" => data = Some(PathBuf::from(v)),
            "--model" => model = Some(PathBuf::from(v)),
            "--fixtures" => fixtures = Some(PathBuf::from(v)),
            "--docs" => docs = Some(PathBuf::from(v)),
            _ => bail!("unknown argument {a} (use --data, --model, --fixtures, --docs)"),
        }
    }
    let (Some(data), Some(model), Some(fixtures), Some(docs)) = (data, model, fixtures, docs)
    else {
        bail!("usage: make_fixtures --data DIR --model MODEL.npz --fixtures DIR --docs DIR");
    };
    write_motion(&data, &model, &fixtures)?;
    write_anny(&model, &fixtures, &docs)?;
    Ok(())
}

/// The shipped clips: (output stem, source, AMC).
pub const CLIPS: [(&str, &str, Option<&str>); 4] = [
    ("cmu_131_01_walk", "cmu/131_01.bvh", None),
    ("cmu_131_02_walk", "cmu/131_02.bvh", None),
    ("cmu_131_03_walk", "cmu/131_03.bvh", None),
    (
        "cmu_01_playground",
        "cmu/01_playground/test.asf",
        Some("cmu/01_playground/test.amc"),
    ),
];

fn write_motion(data: &Path, model: &Path, fixtures: &Path) -> anyhow::Result<()> {
    let dir = fixtures.join("motion");
    let mut total = 0.0;
    for (stem, src, amc) in CLIPS {
        let amc = amc.map(|a| data.join(a));
        let r = import_cmu(
            &data.join(src),
            amc.as_deref(),
            model,
            &ImportOptions::default(),
        )?;
        let out = dir.join(format!("{stem}.npz"));
        lemo_motion::amass::write_smplx_g(&out, &r.motion)?;
        let secs = r.motion.num_frames() as f64 / r.motion.fps;
        total += secs;
        let err = r.bone_error_rad.iter().sum::<f64>() / r.bone_error_rad.len() as f64;
        println!(
            "{}: {} frames, {secs:.1} s, mean bone error {:.4}°",
            out.display(),
            r.motion.num_frames(),
            err.to_degrees()
        );
    }
    println!("motion fixtures: {total:.1} s in all");
    Ok(())
}

fn write_anny(model: &Path, fixtures: &Path, docs: &Path) -> anyhow::Result<()> {
    let body = MeshBody::from_smplx_npz(model)?;
    let markers = place_markers(&body, &marker_defs())?;
    let dir = fixtures.join("anny");
    write_atomic_bytes(
        &dir.join("SSM2.json"),
        marker_json(&markers[..67]).as_bytes(),
    )?;
    write_atomic_bytes(
        &dir.join("SSM2_withhand.json"),
        marker_json(&markers).as_bytes(),
    )?;
    let c = contact_assets(&body);
    for (name, seg) in &c.segments {
        write_atomic_bytes(
            &dir.join(format!("body_segments/{name}.json")),
            seg.to_json().as_bytes(),
        )?;
        println!(
            "segment {name}: {} vertices, {} faces",
            seg.verts_ind.len(),
            seg.faces_ind.len()
        );
    }
    let head: Vec<String> = c.head.iter().map(ToString::to_string).collect();
    write_atomic_bytes(
        &dir.join("body_segments/body_mask.json"),
        format!("[{}]", head.join(", ")).as_bytes(),
    )?;
    println!("head (body_mask): {} vertices", c.head.len());
    // foot sets: as segments and as LEMO-style boolean masks over the sorted leg segment
    let legs = [("left", &c.segments[0].1), ("right", &c.segments[1].1)];
    for (side, heel, toe) in [
        ("left", &c.left_heel, &c.left_toe),
        ("right", &c.right_heel, &c.right_toe),
    ] {
        let leg = legs
            .iter()
            .find(|l| l.0 == side)
            .map(|l| l.1)
            .context("leg")?;
        for (kind, set) in [("heel", heel), ("toe", toe)] {
            write_atomic_bytes(
                &dir.join(format!("foot_verts/{side}_{kind}.json")),
                Segment::new(&body, set.clone()).to_json().as_bytes(),
            )?;
            let mask: Vec<bool> = leg.verts_ind.iter().map(|v| set.contains(v)).collect();
            write_npy(
                dir.join(format!("foot_verts_id/{side}_{kind}_verts_id.npy")),
                &Array::bool(&[mask.len()], mask),
            )?;
            println!("{side} {kind}: {} vertices", set.len());
        }
    }
    let png = render(&body, &markers, &c);
    write_atomic_bytes(&docs.join("images/anny_markers.png"), &png)?;
    Ok(())
}

// ------------------------------------------------------------------------------------------------
// a tiny orthographic rasteriser and PNG writer

struct Canvas {
    w: usize,
    h: usize,
    rgb: Vec<[u8; 3]>,
}

struct View {
    /// screen x, screen y (up), depth (towards the viewer) as functions of a point
    proj: fn(DVec3) -> DVec3,
    centre: (f64, f64),
    scale: f64,
    x0: usize,
}

fn render(
    body: &MeshBody,
    markers: &[(String, usize)],
    c: &lemo_assets::anny::ContactAssets,
) -> Vec<u8> {
    let (pw, ph) = (620usize, 760usize);
    let mut cv = Canvas {
        w: pw * 4,
        h: ph,
        rgb: vec![[255, 255, 255]; pw * 4 * ph],
    };
    let front = View {
        proj: |p| DVec3::new(p.x, p.y, p.z),
        centre: (0.0, -0.07),
        scale: 400.0,
        x0: 0,
    };
    let back = View {
        proj: |p| DVec3::new(-p.x, p.y, -p.z),
        centre: (0.0, -0.07),
        scale: 400.0,
        x0: pw,
    };
    let seg = View {
        proj: |p| DVec3::new(-p.x, p.y, -p.z),
        centre: (0.0, -0.07),
        scale: 400.0,
        x0: 2 * pw,
    };
    let bottom = View {
        proj: |p| DVec3::new(p.x, p.z, -p.y),
        centre: (0.0, 0.04),
        scale: 1500.0,
        x0: 3 * pw,
    };
    let n = body.vertices.len();
    let mut colour = vec![[200u8, 200, 200]; n];
    for (name, v) in &c.segments {
        let col = match *name {
            "gluteus" => [230, 160, 40],
            "thighs" => [60, 170, 90],
            "back" => [90, 120, 220],
            _ => [200, 200, 200],
        };
        for &k in &v.verts_ind {
            colour[k] = col;
        }
    }
    let mut foot = vec![[200u8, 200, 200]; n];
    for &k in c.segments[0]
        .1
        .verts_ind
        .iter()
        .chain(&c.segments[1].1.verts_ind)
    {
        foot[k] = [150, 150, 150];
    }
    for &k in c.left_heel.iter().chain(&c.right_heel) {
        foot[k] = [220, 60, 60];
    }
    for &k in c.left_toe.iter().chain(&c.right_toe) {
        foot[k] = [60, 90, 220];
    }
    let grey = vec![[200u8, 200, 200]; n];
    for (view, cols, with_markers) in [
        (&front, &grey, true),
        (&back, &grey, true),
        (&seg, &colour, false),
        (&bottom, &foot, false),
    ] {
        let zb = raster(&mut cv, body, view, cols, pw, ph);
        if with_markers {
            for (name, k) in markers {
                let q = (view.proj)(body.vertices[*k]);
                let (sx, sy) = to_px(view, q, pw, ph);
                let visible = sx >= 0.0
                    && sy >= 0.0
                    && (sx as usize) < pw
                    && (sy as usize) < ph
                    && q.z >= zb[sy as usize * pw + sx as usize] - 0.015;
                let col = if name.len() > 1 && name.starts_with('L') {
                    [220, 30, 30]
                } else if name.starts_with('R') {
                    [30, 60, 230]
                } else {
                    [20, 160, 40]
                };
                let col = if ["CHN1", "CHN2", "MTH3", "MTH7"].contains(&name.as_str())
                    || name.ends_with("IDX3")
                    || name.ends_with("MID3")
                    || name.ends_with("PNK3")
                    || name.ends_with("RNG3")
                    || name.ends_with("THM4")
                {
                    [240, 150, 0]
                } else {
                    col
                };
                disc(&mut cv, view.x0 as f64 + sx, sy, 4.5, col, visible);
            }
        }
    }
    png(&cv)
}

fn to_px(v: &View, q: DVec3, pw: usize, ph: usize) -> (f64, f64) {
    (
        pw as f64 / 2.0 + (q.x - v.centre.0) * v.scale,
        ph as f64 / 2.0 - (q.y - v.centre.1) * v.scale,
    )
}

fn raster(
    cv: &mut Canvas,
    body: &MeshBody,
    v: &View,
    cols: &[[u8; 3]],
    pw: usize,
    ph: usize,
) -> Vec<f64> {
    let mut zb = vec![f64::NEG_INFINITY; pw * ph];
    let light = DVec3::new(0.3, 0.5, 1.0).normalize();
    for f in &body.faces {
        let p: Vec<DVec3> = f.iter().map(|&k| (v.proj)(body.vertices[k])).collect();
        let s: Vec<(f64, f64)> = p.iter().map(|&q| to_px(v, q, pw, ph)).collect();
        let n = (p[1] - p[0]).cross(p[2] - p[0]);
        if n.z <= 0.0 {
            continue; // back-facing in this view (the projections keep handedness)
        }
        let shade = 0.35 + 0.65 * n.normalize().dot(light).abs();
        let (minx, maxx) = (
            s.iter().map(|a| a.0).fold(f64::INFINITY, f64::min).max(0.0),
            s.iter()
                .map(|a| a.0)
                .fold(f64::NEG_INFINITY, f64::max)
                .min(pw as f64 - 1.0),
        );
        let (miny, maxy) = (
            s.iter().map(|a| a.1).fold(f64::INFINITY, f64::min).max(0.0),
            s.iter()
                .map(|a| a.1)
                .fold(f64::NEG_INFINITY, f64::max)
                .min(ph as f64 - 1.0),
        );
        let area = (s[1].0 - s[0].0) * (s[2].1 - s[0].1) - (s[2].0 - s[0].0) * (s[1].1 - s[0].1);
        if area.abs() < 1e-12 {
            continue;
        }
        for y in miny.floor() as usize..=maxy.ceil().max(0.0) as usize {
            for x in minx.floor() as usize..=maxx.ceil().max(0.0) as usize {
                if x >= pw || y >= ph {
                    continue;
                }
                let (px, py) = (x as f64 + 0.5, y as f64 + 0.5);
                let w0 = ((s[1].0 - px) * (s[2].1 - py) - (s[2].0 - px) * (s[1].1 - py)) / area;
                let w1 = ((s[2].0 - px) * (s[0].1 - py) - (s[0].0 - px) * (s[2].1 - py)) / area;
                let w2 = 1.0 - w0 - w1;
                if w0 < 0.0 || w1 < 0.0 || w2 < 0.0 {
                    continue;
                }
                let z = w0 * p[0].z + w1 * p[1].z + w2 * p[2].z;
                let i = y * pw + x;
                if z > zb[i] {
                    zb[i] = z;
                    let c: Vec<f64> = (0..3)
                        .map(|ch| {
                            w0 * f64::from(cols[f[0]][ch])
                                + w1 * f64::from(cols[f[1]][ch])
                                + w2 * f64::from(cols[f[2]][ch])
                        })
                        .collect();
                    cv.rgb[y * cv.w + v.x0 + x] = [
                        (c[0] * shade) as u8,
                        (c[1] * shade) as u8,
                        (c[2] * shade) as u8,
                    ];
                }
            }
        }
    }
    zb
}

fn disc(cv: &mut Canvas, cx: f64, cy: f64, r: f64, col: [u8; 3], filled: bool) {
    let (x0, x1) = (
        (cx - r - 1.0).max(0.0) as usize,
        ((cx + r + 1.0) as usize).min(cv.w - 1),
    );
    let (y0, y1) = (
        (cy - r - 1.0).max(0.0) as usize,
        ((cy + r + 1.0) as usize).min(cv.h - 1),
    );
    for y in y0..=y1 {
        for x in x0..=x1 {
            let d = ((x as f64 + 0.5 - cx).powi(2) + (y as f64 + 0.5 - cy).powi(2)).sqrt();
            let on = if filled { d <= r } else { (d - r).abs() < 0.8 };
            if on {
                cv.rgb[y * cv.w + x] = if filled && d > r - 1.2 {
                    [0, 0, 0]
                } else {
                    col
                };
            }
        }
    }
}

/// An 8-bit RGB PNG (the `png` crate, best compression).
fn png(cv: &Canvas) -> Vec<u8> {
    let rgb: Vec<u8> = cv.rgb.iter().flatten().copied().collect();
    let mut out = Vec::new();
    let mut enc = png::Encoder::new(&mut out, cv.w as u32, cv.h as u32);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    enc.set_compression(png::Compression::Best);
    // writing into memory cannot fail for a well-formed header and a buffer of the right size
    if let Ok(mut w) = enc.write_header() {
        let _ = w.write_image_data(&rgb);
    }
    out
}
