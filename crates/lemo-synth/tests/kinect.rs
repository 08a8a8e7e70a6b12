//! What the synthetic Kinect records: the person point cloud of clean depth lies on the
//! ground-truth body, the occlusion masks follow from the ground truth by the library's rule, the
//! noise model's statistics, and re-running into an existing folder.
#![allow(clippy::unwrap_used)]

mod common;

use std::path::Path;

use common::{options, root};
use glam::DVec3;
use lemo_body::{BodyModel, LoadOptions, MarkerSet};
use lemo_render::{MeshRef, RenderOptions, render_depth};
use lemo_scene::TriMesh;
use lemo_scene::bvh::Bvh;
use lemo_scene::prox::images::DepthImage;
use lemo_scene::prox::joint_map::JointMapper;
use lemo_scene::prox::occlusion::{
    OCCLUSION_MARGIN_M, marker_mask, marker_visibility, render_scene_depth,
};
use lemo_scene::prox::{CamToWorld, ProxRecording};
use lemo_synth::depth_noise::axial_sigma_m;
use lemo_synth::{ColorImages, DepthNoise, Overwrite, SynthError, synthesize};
use tch::{Device, Kind};

/// Points per frame.
type Frames = Vec<Vec<[f64; 3]>>;

/// The ground truth of a recording posed again, independently of the synthesiser: world-frame
/// vertices and joints per frame.
fn ground_truth_bodies(rec: &ProxRecording, model: &BodyModel) -> (Frames, Frames) {
    let motion = lemo_motion::amass::read_amass(&rec.ground_truth().unwrap()).unwrap();
    let out = lemo_motion::posed::forward_motion(model, &motion).unwrap();
    let rows = |t: &tch::Tensor| -> Frames {
        let s = t.size();
        let flat = lemo_motion::posed::tensor_f64(t).unwrap();
        let n = s[1] as usize;
        flat.chunks_exact(n * 3)
            .map(|f| f.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect())
            .collect()
    };
    (rows(&out.vertices), rows(&out.joints))
}

fn model() -> BodyModel {
    let lo = LoadOptions {
        kind: Kind::Double,
        device: Device::Cpu,
        hand_pca: None,
        flat_hand_mean: true,
        ..Default::default()
    };
    BodyModel::load(root().join("fixtures/anny/anny_smplx55_tpose.npz"), &lo).unwrap()
}

fn mesh_in(c2w: &CamToWorld, vertices_world: &[[f64; 3]], faces: &[[u32; 3]]) -> TriMesh {
    let w2c = c2w.inverse();
    TriMesh {
        vertices: vertices_world
            .iter()
            .map(|&p| DVec3::from_array(w2c.apply(p)))
            .collect(),
        faces: faces.to_vec(),
    }
}

#[test]
fn clean_depth_gives_a_person_cloud_on_the_body_and_masks_follow_the_rule() {
    let dir = tempfile::tempdir().unwrap();
    let mut opts = options(dir.path(), "room");
    opts.max_frames = Some(4);
    opts.sdf_dim = 16;
    opts.depth_noise = DepthNoise::Off;
    opts.frame_dropout = 0.0;
    let synth = synthesize(&opts).unwrap();
    assert_eq!(synth.body_depth_missing_fraction, 0.0);
    let rec = ProxRecording::open(&synth.layout.recording_dir()).unwrap();
    let model = model();
    let (bodies, joints) = ground_truth_bodies(&rec, &model);
    check_cloud(&rec, &bodies, model.face_triples());
    check_masks(&rec, &bodies, &joints, &model);
}

/// Every point of the clean person cloud lies on the ground-truth body, or is a scene point that
/// the body hides from the colour camera (the parallax between the two cameras).
fn check_cloud(rec: &ProxRecording, bodies: &Frames, faces: &[[u32; 3]]) {
    let (scene_world, _) = rec.scene_mesh().unwrap();
    let scene_cam = mesh_in(
        &rec.cam2world,
        &scene_world
            .vertices
            .iter()
            .map(|v| v.to_array())
            .collect::<Vec<_>>(),
        &scene_world.faces,
    );
    let scene_bvh = Bvh::build(&scene_cam);
    let camera = rec.intrinsics.pinhole().unwrap();
    let (mut on_body, mut behind_body, mut sum_m, mut max_m) = (0usize, 0usize, 0.0, 0.0f64);
    for (k, body_world) in bodies.iter().enumerate() {
        let scan = rec.scan(k).unwrap().unwrap();
        let body = mesh_in(&rec.cam2world, body_world, faces);
        let bvh = Bvh::build(&body);
        let body_only = render_depth(
            &camera,
            &[MeshRef::new(
                &body
                    .vertices
                    .iter()
                    .map(|v| v.to_array())
                    .collect::<Vec<_>>(),
                faces,
                1,
            )],
            &RenderOptions::default(),
        )
        .unwrap();
        for p in &scan.points_cam {
            let q = DVec3::from_array(*p);
            let d = bvh.closest(q, None).unwrap().0.dist_sq.sqrt();
            if d <= 0.005 {
                on_body += 1;
                sum_m += d;
                max_m = max_m.max(d);
                continue;
            }
            // Otherwise a scene point that the IR camera sees beside the body and the colour
            // camera, 52 mm away, sees behind it: on the scene, behind the body at its pixel.
            let ds = scene_bvh.closest(q, None).unwrap().0.dist_sq.sqrt();
            let front = body_only.depth_under(&camera, *p).unwrap();
            assert!(
                ds <= 0.005 && f64::from(front) < p[2] - 0.01,
                "frame {k}: point {p:?} is {d} m from the body, {ds} m from the scene, body depth {front}"
            );
            behind_body += 1;
        }
    }
    let total = on_body + behind_body;
    let mean_mm = 1e3 * sum_m / on_body as f64;
    println!(
        "person cloud: {total} points in 4 frames; {on_body} on the body (max {:.3} mm, mean {mean_mm:.3} mm), {behind_body} background points behind the body ({:.2} %)",
        1e3 * max_m,
        100.0 * behind_body as f64 / total as f64
    );
    assert!(total > 4 * 2000, "{total} points");
    assert!(max_m < 0.001, "the clean cloud lies on the body: {max_m} m");
    assert!(
        (behind_body as f64) < 0.1 * total as f64,
        "{behind_body} of {total}"
    );
}

/// The library's occlusion rule applied to the ground truth gives synth's masks and keypoints.
fn check_masks(rec: &ProxRecording, bodies: &Frames, joints: &Frames, model: &BodyModel) {
    let (scene_world, _) = rec.scene_mesh().unwrap();
    let camera = rec.intrinsics.pinhole().unwrap();
    let set =
        MarkerSet::load(root().join("fixtures/anny/SSM2.json"), model.num_vertices()).unwrap();
    let scene_depth = render_scene_depth(&scene_world, &rec.cam2world, &camera, 0).unwrap();
    let w2c = rec.cam2world.inverse();
    let markers: Vec<Vec<[f64; 3]>> = bodies
        .iter()
        .map(|b| {
            set.vertex_ids
                .iter()
                .map(|&v| w2c.apply(b[v as usize]))
                .collect()
        })
        .collect();
    let mask = marker_mask(&scene_depth, &camera, &markers, OCCLUSION_MARGIN_M).unwrap();
    assert_eq!(Some(&mask), rec.marker_mask.as_ref());
    // and the keypoints' visibility is the same rule on the mapped joints
    let gt = lemo_io::Npz::open(rec.ground_truth().unwrap()).unwrap();
    let (_, kp_gt) = gt
        .f64(
            "keypoints_gt",
            &[
                lemo_io::Dim::Any,
                lemo_io::Dim::Is(118),
                lemo_io::Dim::Is(3),
            ],
        )
        .unwrap();
    let mapper = JointMapper::default();
    let mut hidden = 0;
    for (k, j) in joints.iter().enumerate() {
        let mapped = mapper.map_frame(j);
        let cam: Vec<[f64; 3]> = mapped
            .iter()
            .map(|s| s.map_or([0.0; 3], |p| w2c.apply(p)))
            .collect();
        let vis = marker_visibility(&scene_depth, &camera, &cam, OCCLUSION_MARGIN_M).unwrap();
        for (s, p) in cam.iter().enumerate() {
            let seen = mapped[s].is_some()
                && rec
                    .intrinsics
                    .project(*p)
                    .is_some_and(|uv| rec.intrinsics.in_image(uv))
                && vis[s];
            hidden += usize::from(mapped[s].is_some() && !vis[s]);
            assert_eq!(
                kp_gt[(k * 118 + s) * 3 + 2] == 1.0,
                seen,
                "frame {k} keypoint {s}"
            );
        }
    }
    println!("{hidden} mapped keypoints hidden by the scene in 4 frames");
}

#[test]
fn noise_model_partial_depth_and_colour_pictures() {
    let dir = tempfile::tempdir().unwrap();
    let mut clean = options(&dir.path().join("clean"), "floor");
    clean.max_frames = Some(3);
    clean.sdf_dim = 16;
    clean.depth_noise = DepthNoise::Off;
    let mut noisy = clean.clone();
    noisy.out = dir.path().join("noisy");
    noisy.depth_noise = DepthNoise::Kinect;
    noisy.color_images = ColorImages::Shaded;
    let a = synthesize(&clean).unwrap();
    let b = synthesize(&noisy).unwrap();
    assert!(
        b.body_depth_missing_fraction > 0.01 && b.body_depth_missing_fraction < 0.4,
        "{}",
        b.body_depth_missing_fraction
    );
    // residuals against the clean depth: about the model's σ (at normal incidence; the angle
    // term only adds), where both have a measurement
    let (mut n, mut sum_ratio2, mut dropped, mut valid) = (0usize, 0.0, 0usize, 0usize);
    for stem in &a.frames {
        let read = |base: &Path| {
            DepthImage::read(
                &base.join(format!("recordings/{}/Depth/{stem}.png", a.layout.name)),
                512,
                424,
            )
            .unwrap()
        };
        let (c, d) = (read(&clean.out), read(&noisy.out));
        for p in 0..c.eighth_mm.len() {
            let (zc, zn) = (c.depth_m(p), d.depth_m(p));
            if zc > 0.0 {
                valid += 1;
                dropped += usize::from(zn == 0.0);
            }
            if zc > 0.5 && zn > 0.0 {
                let r = (zn - zc) / axial_sigma_m(zc, 0.0);
                n += 1;
                sum_ratio2 += r * r;
            }
        }
    }
    let rms = (sum_ratio2 / n as f64).sqrt();
    println!(
        "noise: residual / σ(z, 0) rms {rms:.3} over {n} pixels; {:.2} % of the clean pixels missing",
        100.0 * dropped as f64 / valid as f64
    );
    assert!(rms > 0.9 && rms < 3.0, "{rms}");
    assert!(dropped > 0 && dropped < valid / 2, "{dropped} of {valid}");
    // colour pictures exist and give the frame list
    let rec = ProxRecording::open(&b.layout.recording_dir()).unwrap();
    assert_eq!(rec.frames, b.frames);
    assert!(b.layout.color_png(&b.frames[0]).is_file());

    // a frame without depth: no scan, one warning
    std::fs::remove_file(b.layout.depth_file(&b.frames[1])).unwrap();
    let rec = ProxRecording::open(&b.layout.recording_dir()).unwrap();
    assert!(rec.scan(1).unwrap().is_none() && rec.scan(0).unwrap().is_some());
    assert!(
        rec.warnings
            .iter()
            .any(|w| w.starts_with("1 of 3 frames have no depth image")),
        "{:?}",
        rec.warnings
    );
}

#[test]
fn rerunning_into_an_existing_folder_is_refused_or_replaces_every_file() {
    let dir = tempfile::tempdir().unwrap();
    let mut opts = options(dir.path(), "floor");
    opts.max_frames = Some(6);
    opts.sdf_dim = 16;
    opts.initial_fits = lemo_synth::InitialFits::Noisy;
    let first = synthesize(&opts).unwrap();
    let count = |d: &Path| std::fs::read_dir(d).map_or(0, |r| r.count());
    assert_eq!(count(&first.layout.depth_dir()), 6);
    opts.max_frames = Some(2);
    opts.initial_fits = lemo_synth::InitialFits::Off;
    let e = synthesize(&opts).unwrap_err();
    assert!(matches!(e, SynthError::OutputExists { .. }), "{e}");
    assert!(e.to_string().contains("--overwrite") && e.to_string().contains(&first.layout.name));
    opts.overwrite = Overwrite::Replace;
    let second = synthesize(&opts).unwrap();
    let l = &second.layout;
    assert_eq!(count(&l.depth_dir()), 2);
    assert_eq!(count(&l.person_mask_dir()), 2);
    assert!(count(&l.keypoints_dir()) <= 2);
    assert!(!l.base.join("PROXD").join(&l.name).exists());
    let rec = ProxRecording::open(&l.recording_dir()).unwrap();
    assert_eq!(rec.frames.len(), 2);
    assert!(rec.fits.iter().all(Option::is_none));
    assert_eq!(rec.marker_mask.unwrap().frames, 2);
}
