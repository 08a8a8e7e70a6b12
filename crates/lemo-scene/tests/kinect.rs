//! The Kinect calibration files, OpenCV's distortion model, depth / mask PNGs and the person
//! point cloud, without the renderer.
#![allow(clippy::unwrap_used)]

use std::path::Path;

use lemo_io::{Array, read_npy, write_npy};
use lemo_scene::prox::images::{DepthImage, MAX_DEPTH_M, PersonMask, write_color_png};
use lemo_scene::prox::kinect::{
    CV_UNDISTORT_ITERATIONS, CvRotation, Distortion, KinectCalibration, OpenCvCamera,
    RigidRodrigues, Sensor, SensorCalibration, project_points, undistort_points,
};
use lemo_scene::prox::scan::person_scan;
use lemo_scene::prox::{CamToWorld, Intrinsics, ProxRecording};

/// Kinect-v2-like IR distortion (magnitudes of a real device's calibration).
const IR_K: Distortion = Distortion {
    k1: 0.0905,
    k2: -0.268,
    p1: 0.0012,
    p2: -0.0009,
    k3: 0.095,
};

fn ir_calibration() -> SensorCalibration {
    SensorCalibration::new(
        Sensor::Ir,
        (512, 424),
        [365.4, 365.2, 257.1, 205.3],
        IR_K,
        RigidRodrigues {
            rvec: [0.0; 3],
            t_m: [0.0; 3],
        },
    )
}

fn color_calibration() -> SensorCalibration {
    SensorCalibration::new(
        Sensor::Color,
        (1920, 1080),
        [1060.53, 1060.38, 951.30, 536.77],
        Distortion {
            k1: 0.02,
            k2: -0.03,
            p1: 0.0005,
            p2: 0.0002,
            k3: 0.01,
        },
        RigidRodrigues {
            rvec: [0.003, -0.004, 0.002],
            t_m: [-0.052, 0.001, 0.0005],
        },
    )
}

fn calibration() -> KinectCalibration {
    KinectCalibration {
        ir: ir_calibration(),
        color: color_calibration(),
    }
}

#[test]
fn project_then_undistort_round_trips() {
    let cam = OpenCvCamera::new([0.0; 3], [0.0; 3], &ir_calibration().camera_mtx, IR_K);
    let mut rng = lemo_testkit::Rng(11);
    let (mut worst_50, mut worst_5) = (0.0f64, 0.0f64);
    for _ in 0..2000 {
        // rays across the whole IR field of view (|x| < 0.7, |y| < 0.58 at z = 1)
        let xy = [1.4 * rng.uniform() - 0.7, 1.16 * rng.uniform() - 0.58];
        let z = 0.5 + 4.0 * rng.uniform();
        let uv = cam.project([xy[0] * z, xy[1] * z, z]);
        let back = cam.undistort_pixel(uv, 50);
        let err = (back[0] - xy[0]).hypot(back[1] - xy[1]);
        worst_50 = worst_50.max(err);
        let back5 = cam.undistort_pixel(uv, CV_UNDISTORT_ITERATIONS);
        worst_5 = worst_5.max((back5[0] - xy[0]).hypot(back5[1] - xy[1]) * 365.0);
    }
    // 50 iterations converge to machine precision; OpenCV's 5 leave a sub-pixel residual at the
    // corners of the Kinect IR image (the figure docs/scene.md quotes).
    assert!(worst_50 < 1e-12, "{worst_50}");
    assert!(
        worst_5 < 0.5 && worst_5 > 1e-6,
        "5 iterations: {worst_5} px"
    );
    println!("round trip: 50 iterations {worst_50:e}, 5 iterations {worst_5:.4} px");
    // no distortion: exact after any number of iterations, and the distortion-free pinhole
    let plain = OpenCvCamera::new(
        [0.0; 3],
        [0.0; 3],
        &ir_calibration().camera_mtx,
        Distortion::ZERO,
    );
    let uv = plain.project([0.3, -0.2, 2.0]);
    let pin = ir_calibration()
        .pinhole()
        .unwrap()
        .project([0.3, -0.2, 2.0])
        .unwrap();
    assert!((uv[0] - pin[0]).abs() < 1e-12 && (uv[1] - pin[1]).abs() < 1e-12);
    let xy = plain.undistort_pixel(uv, 1);
    assert!((xy[0] - 0.15).abs() < 1e-15 && (xy[1] + 0.1).abs() < 1e-15);
    // a rotation and translation: a point on the optical axis projects to the principal point
    let rvec = [0.1, -0.2, 0.05];
    let r = CvRotation::Rodrigues(rvec).matrix();
    let p_cam = [0.0, 0.0, 2.5];
    let t = [0.2, -0.1, 0.3];
    // p = Rᵀ(p_cam − t) maps to p_cam
    let d = [p_cam[0] - t[0], p_cam[1] - t[1], p_cam[2] - t[2]];
    let p: [f64; 3] = std::array::from_fn(|j| (0..3).map(|i| r[i][j] * d[i]).sum());
    let uv = project_points(&[p], rvec, t, &ir_calibration().camera_mtx, &IR_K)[0];
    assert!(
        (uv[0] - 257.1).abs() < 1e-9 && (uv[1] - 205.3).abs() < 1e-9,
        "{uv:?}"
    );
}

#[test]
fn python_opencv_model_matches_numpy_reference() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let mut rng = lemo_testkit::Rng(5);
    let mut pts = Vec::new();
    for _ in 0..300 {
        pts.push([
            3.0 * rng.uniform() - 1.5,
            2.4 * rng.uniform() - 1.2,
            0.4 + 4.0 * rng.uniform(),
        ]);
    }
    pts.push([0.1, 0.2, 0.0]); // z = 0 after the transform below is not exactly 0; keep one anyway
    let pixels: Vec<[f64; 2]> = (0..300)
        .map(|_| [511.0 * rng.uniform(), 423.0 * rng.uniform()])
        .collect();
    let (rvec, tvec) = ([0.01, -0.02, 0.005], [-0.052, 0.001, 0.002]);
    let k = ir_calibration().camera_mtx;
    write_npy(
        d.join("points.npy"),
        &Array::f64(&[pts.len(), 3], pts.iter().flatten().copied().collect()),
    )
    .unwrap();
    write_npy(
        d.join("pixels.npy"),
        &Array::f64(
            &[pixels.len(), 2],
            pixels.iter().flatten().copied().collect(),
        ),
    )
    .unwrap();
    let cam = serde_json::json!({"rvec": rvec, "tvec": tvec, "K": k, "k": IR_K.coefficients()});
    std::fs::write(d.join("cam.json"), cam.to_string()).unwrap();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/reference/opencv_model_ref.py");
    lemo_testkit::run_script(&script, &[d.as_os_str()]).unwrap();
    let uv_ref = read_npy(d.join("projected.npy")).unwrap().to_f64().unwrap();
    let xy_ref = read_npy(d.join("undistorted.npy"))
        .unwrap()
        .to_f64()
        .unwrap();
    let uv = project_points(&pts, rvec, tvec, &k, &IR_K);
    let (mut worst_uv, mut worst_xy) = (0.0f64, 0.0f64);
    for (i, p) in uv.iter().enumerate() {
        for a in 0..2 {
            let want = uv_ref[2 * i + a];
            let rel = (p[a] - want).abs() / want.abs().max(1.0);
            worst_uv = worst_uv.max(rel);
            assert!(rel <= 1e-9, "point {i}: {p:?} vs {want}");
        }
    }
    let xy = undistort_points(&pixels, &k, &IR_K);
    for (i, p) in xy.iter().enumerate() {
        for a in 0..2 {
            let d = (p[a] - xy_ref[2 * i + a]).abs();
            worst_xy = worst_xy.max(d);
            assert!(d < 1e-12, "pixel {i}");
        }
    }
    println!(
        "projectPoints: worst relative difference {worst_uv:e}; undistortPoints: {worst_xy:e}"
    );
}

#[test]
fn calibration_files_round_trip_and_name_missing_keys() {
    let dir = tempfile::tempdir().unwrap();
    let cal = calibration();
    cal.save(dir.path()).unwrap();
    assert_eq!(KinectCalibration::load(dir.path()).unwrap(), cal);
    // the fitting camera still reads Color.json
    let intr = Intrinsics::load(&dir.path().join("Color.json")).unwrap();
    assert_eq!((intr.fx, intr.cy, intr.width), (1060.53, 536.77, 1920));
    // R/T and view_mtx agree for a calibration built by `new`
    let c = &cal.color;
    let p = [0.4, -0.3, 2.2];
    let via_view = c.sensor_from_common(p);
    let r = c.project_rotation.matrix();
    for i in 0..3 {
        let via_rt: f64 = (0..3).map(|j| r[i][j] * p[j]).sum::<f64>() + c.project_translation_m[i];
        assert!((via_view[i] - via_rt).abs() < 1e-15);
    }
    let back = c.common_from_sensor(via_view);
    assert!((0..3).all(|i| (back[i] - p[i]).abs() < 1e-12));

    // PROX's files: no width/height, `R` as a Rodrigues vector, nested one-element rows
    let prox = serde_json::json!({
        "camera_mtx": [[365.0, 0.0, 256.0], [0.0, 365.0, 212.0], [0.0, 0.0, 1.0]],
        "k": [[0.09, -0.27, 0.0, 0.0, 0.09]],
        "view_mtx": [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]],
        "R": [[0.0], [0.0], [0.0]], "T": [0.0, 0.0, 0.0], "f": [365.0, 365.0], "c": [256.0, 212.0],
    });
    let ir = dir.path().join("IR.json");
    std::fs::write(&ir, prox.to_string()).unwrap();
    let got = SensorCalibration::load(&ir, Sensor::Ir).unwrap();
    assert_eq!((got.width, got.height, got.k.k1), (512, 424, 0.09));
    for key in ["camera_mtx", "k", "view_mtx", "R", "T", "f", "c"] {
        let mut v = prox.clone();
        v.as_object_mut().unwrap().remove(key);
        std::fs::write(&ir, v.to_string()).unwrap();
        let e = KinectCalibration::load(dir.path()).unwrap_err().to_string();
        assert!(
            e.contains("IR.json") && e.contains(&format!("`{key}`")) && e.contains("missing"),
            "{e}"
        );
    }
    let mut v = prox.clone();
    v["view_mtx"] = serde_json::json!([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]);
    std::fs::write(&ir, v.to_string()).unwrap();
    let e = KinectCalibration::load(dir.path()).unwrap_err().to_string();
    assert!(e.contains("IR.json") && e.contains("3x4"), "{e}");
    let mut v = prox;
    v["k"] = serde_json::json!([0.1, 0.2, 0.3]);
    std::fs::write(&ir, v.to_string()).unwrap();
    let e = KinectCalibration::load(dir.path()).unwrap_err().to_string();
    assert!(e.contains("IR.json") && e.contains("`k`"), "{e}");
    std::fs::remove_file(&ir).unwrap();
    let e = KinectCalibration::load(dir.path()).unwrap_err().to_string();
    assert!(e.contains("IR.json") && e.contains("missing"), "{e}");
}

/// A raw PNG with the given format, for the bad-input cases.
fn write_raw_png(path: &Path, w: u32, h: u32, color: png::ColorType, depth: png::BitDepth) {
    let channels = match color {
        png::ColorType::Rgb => 3,
        png::ColorType::Rgba => 4,
        png::ColorType::GrayscaleAlpha => 2,
        _ => 1,
    };
    let bytes = if depth == png::BitDepth::Sixteen {
        2
    } else {
        1
    };
    let data = vec![0u8; (w * h) as usize * channels * bytes];
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, w, h);
        enc.set_color(color);
        enc.set_depth(depth);
        let mut wr = enc.write_header().unwrap();
        wr.write_image_data(&data).unwrap();
    }
    std::fs::write(path, out).unwrap();
}

#[test]
fn depth_and_mask_pngs_round_trip_mirrored_and_reject_bad_files() {
    let dir = tempfile::tempdir().unwrap();
    let (w, h) = (512, 424);
    let depth_m: Vec<f32> = (0..w * h)
        .map(|i| {
            if i % 7 == 3 {
                0.0
            } else {
                0.5 + (i % 512) as f32 * 0.01
            }
        })
        .collect();
    let img = DepthImage::from_depth_m(w, h, &depth_m).unwrap();
    // quantisation to 1/8 mm
    let worst = (0..w * h)
        .map(|i| (img.depth_m(i) - f64::from(depth_m[i])).abs())
        .fold(0.0, f64::max);
    assert!(worst <= 0.0625e-3 + 1e-7, "{worst}");
    let p = dir.path().join("d.png");
    img.write(&p).unwrap();
    assert_eq!(DepthImage::read(&p, w, h).unwrap(), img);
    // stored mirrored: the file's first pixel is the image's last column of row 0
    let mut dec = png::Decoder::new(std::fs::File::open(&p).unwrap())
        .read_info()
        .unwrap();
    let mut buf = vec![0; dec.output_buffer_size()];
    dec.next_frame(&mut buf).unwrap();
    assert_eq!(u16::from_be_bytes([buf[0], buf[1]]), img.eighth_mm[w - 1]);
    assert_ne!(img.eighth_mm[w - 1], img.eighth_mm[0]);
    // out of range depths are "no measurement"
    let far = DepthImage::from_depth_m(2, 1, &[MAX_DEPTH_M as f32 + 0.01, -1.0]).unwrap();
    assert_eq!(far.eighth_mm, vec![0, 0]);

    let e = DepthImage::read(&p, 640, 480).unwrap_err().to_string();
    assert!(
        e.contains("d.png") && e.contains("512x424") && e.contains("640x480"),
        "{e}"
    );
    let bad = dir.path().join("depth8.png");
    write_raw_png(
        &bad,
        512,
        424,
        png::ColorType::Grayscale,
        png::BitDepth::Eight,
    );
    let e = DepthImage::read(&bad, w, h).unwrap_err().to_string();
    assert!(
        e.contains("depth8.png") && e.contains("16-bit greyscale"),
        "{e}"
    );
    let bad = dir.path().join("depth_rgb.png");
    write_raw_png(&bad, 512, 424, png::ColorType::Rgb, png::BitDepth::Sixteen);
    let e = DepthImage::read(&bad, w, h).unwrap_err().to_string();
    assert!(e.contains("depth_rgb.png") && e.contains("Rgb"), "{e}");
    std::fs::write(dir.path().join("junk.png"), b"not a png").unwrap();
    let e = DepthImage::read(&dir.path().join("junk.png"), w, h)
        .unwrap_err()
        .to_string();
    assert!(e.contains("junk.png") && e.contains("PNG"), "{e}");

    // masks: round trip, mirrored, colour masks read as grey, size must match the colour camera
    let (mw, mh) = (1920, 1080);
    let person: Vec<bool> = (0..mw * mh).map(|i| i % mw < 100).collect();
    let mask = PersonMask::from_person_pixels(mw, mh, &person).unwrap();
    let mp = dir.path().join("m.png");
    mask.write(&mp).unwrap();
    let back = PersonMask::read(&mp, mw, mh).unwrap();
    assert_eq!(back, mask);
    assert!(back.is_person(0, 0) && !back.is_person(1919, 0) && !back.is_person(5000, 0));
    assert_eq!(back.person_count(), 100 * mh);
    let rgb = dir.path().join("mask_rgb.png");
    write_raw_png(&rgb, 1920, 1080, png::ColorType::Rgba, png::BitDepth::Eight);
    assert_eq!(
        PersonMask::read(&rgb, mw, mh).unwrap().person_count(),
        mw * mh
    );
    let e = PersonMask::read(&mp, 512, 424).unwrap_err().to_string();
    assert!(
        e.contains("m.png") && e.contains("1920x1080") && e.contains("colour camera"),
        "{e}"
    );
    let bad = dir.path().join("mask16.png");
    write_raw_png(
        &bad,
        1920,
        1080,
        png::ColorType::Grayscale,
        png::BitDepth::Sixteen,
    );
    let e = PersonMask::read(&bad, mw, mh).unwrap_err().to_string();
    assert!(e.contains("mask16.png") && e.contains("8-bit"), "{e}");
    // colour pictures: written mirrored too
    let cp = dir.path().join("c.png");
    let mut rgb_data = vec![0u8; 4 * 2 * 3];
    rgb_data[0] = 200; // pixel (0, 0) red
    write_color_png(&cp, 4, 2, &rgb_data).unwrap();
    let mut dec = png::Decoder::new(std::fs::File::open(&cp).unwrap())
        .read_info()
        .unwrap();
    let mut buf = vec![0; dec.output_buffer_size()];
    dec.next_frame(&mut buf).unwrap();
    assert_eq!((buf[0], buf[9]), (0, 200));
}

/// A fronto-parallel wall 2 m in front of the IR camera fills the depth image; the mask marks a
/// rectangle of the colour image as person.
fn wall_and_rectangle(cal: &KinectCalibration) -> (DepthImage, PersonMask, [usize; 4]) {
    let (w, h) = (cal.ir.width, cal.ir.height);
    let mut depth_m = vec![2.0f32; w * h];
    depth_m[200 * w + 250] = 0.0; // a missing pixel in the middle
    let depth = DepthImage::from_depth_m(w, h, &depth_m).unwrap();
    let rect = [800, 1100, 400, 700]; // u0, u1, v0, v1 (exclusive ends)
    let (cw, ch) = (cal.color.width, cal.color.height);
    let person: Vec<bool> = (0..cw * ch)
        .map(|i| {
            let (u, v) = (i % cw, i / cw);
            (rect[0]..rect[1]).contains(&u) && (rect[2]..rect[3]).contains(&v)
        })
        .collect();
    (
        depth,
        PersonMask::from_person_pixels(cw, ch, &person).unwrap(),
        rect,
    )
}

#[test]
fn person_scan_follows_the_prox_chain() {
    let cal = calibration();
    let (depth, mask, rect) = wall_and_rectangle(&cal);
    let scan = person_scan(&depth, &mask, &cal).unwrap();
    // every point lies on the wall (IR z = 2 m) and projects into the rectangle
    let color_cam = cal.color.projection();
    for p in &scan.points_cam {
        let common = cal.color.common_from_sensor(*p);
        let p_ir = cal.ir.sensor_from_common(common);
        assert!((p_ir[2] - 2.0).abs() < 1e-9, "{p_ir:?}");
        let uv = color_cam.project(common);
        let (u, v) = (uv[0].round(), uv[1].round());
        assert!(
            u >= rect[0] as f64 && u < rect[1] as f64 && v >= rect[2] as f64 && v < rect[3] as f64,
            "{uv:?}"
        );
    }
    // the rectangle (300 × 300 colour pixels) seen on the wall at 2 m holds
    // (300 · 365 / 1060)² ≈ 10 700 IR pixels
    let expected = (300.0f64 * 365.3 / 1060.45).powi(2);
    assert!(
        (scan.len() as f64 - expected).abs() < 0.03 * expected,
        "{} points, expected about {expected}",
        scan.len()
    );
    let mean = scan.mean_cam().unwrap();
    assert!(mean[2] > 1.9 && mean[2] < 2.1, "{mean:?}");
    println!("person scan: {} points", scan.len());

    // an empty mask gives no points; sizes must match the calibration
    let none = PersonMask::from_person_pixels(1920, 1080, &vec![false; 1920 * 1080]).unwrap();
    assert!(person_scan(&depth, &none, &cal).unwrap().is_empty());
    let small = PersonMask::from_person_pixels(4, 4, &[true; 16]).unwrap();
    let e = person_scan(&depth, &small, &cal).unwrap_err().to_string();
    assert!(e.contains("mask") && e.contains("1920x1080"), "{e}");
}

/// A recording with calibration, cam2world and `frames` colour stems.
fn recording(base: &Path, rec: &str, frames: &[&str]) {
    calibration().save(&base.join("calibration")).unwrap();
    CamToWorld::identity()
        .save(&base.join(format!("cam2world/{}.json", rec.split('_').next().unwrap())))
        .unwrap();
    let color = base.join("recordings").join(rec).join("Color");
    std::fs::create_dir_all(&color).unwrap();
    for f in frames {
        std::fs::write(color.join(format!("{f}.jpg")), b"not a jpeg").unwrap();
    }
}

#[test]
fn recording_scans_with_partial_depth_and_bad_files() {
    let dir = tempfile::tempdir().unwrap();
    let base = dir.path();
    let rec = "Lab_00001_01";
    let frames = ["f1", "f2", "f3"];
    recording(base, rec, &frames);
    let rec_dir = base.join("recordings").join(rec);
    // no Depth/ folder: no scans, no warning
    let r = ProxRecording::open(&rec_dir).unwrap();
    assert!(!r.has_depth() && r.scan(0).unwrap().is_none());
    assert!(
        !r.warnings.iter().any(|w| w.contains("depth")),
        "{:?}",
        r.warnings
    );

    // depth and mask for frames 1 and 3 only
    let cal = calibration();
    let (depth, mask, _) = wall_and_rectangle(&cal);
    for f in ["f1", "f3"] {
        depth
            .write(&rec_dir.join(format!("Depth/{f}.png")))
            .unwrap();
        mask.write(&rec_dir.join(format!("BodyIndexColor/{f}.png")))
            .unwrap();
    }
    let r = ProxRecording::open(&rec_dir).unwrap();
    assert!(r.has_depth());
    assert_eq!(r.depth.as_ref().unwrap().available, vec![true, false, true]);
    assert!(
        r.warnings
            .iter()
            .any(|w| w.starts_with("1 of 3 frames have no depth image")),
        "{:?}",
        r.warnings
    );
    let direct = person_scan(&depth, &mask, &cal).unwrap();
    assert_eq!(r.scan(0).unwrap().unwrap(), direct);
    assert!(r.scan(1).unwrap().is_none());
    assert!(r.scan(3).unwrap_err().to_string().contains("out of range"));

    // a mask of the wrong size, a depth image of the wrong bit depth: errors naming the file
    let small = PersonMask::from_person_pixels(960, 540, &vec![true; 960 * 540]).unwrap();
    small.write(&rec_dir.join("BodyIndexColor/f3.png")).unwrap();
    let e = r.scan(2).unwrap_err().to_string();
    assert!(
        e.contains("BodyIndexColor/f3.png") && e.contains("960x540"),
        "{e}"
    );
    write_raw_png(
        &rec_dir.join("Depth/f1.png"),
        512,
        424,
        png::ColorType::Grayscale,
        png::BitDepth::Eight,
    );
    let e = r.scan(0).unwrap_err().to_string();
    assert!(e.contains("Depth/f1.png") && e.contains("16-bit"), "{e}");

    // a Depth/ folder needs IR.json with every key
    let ir = base.join("calibration/IR.json");
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&ir).unwrap()).unwrap();
    v.as_object_mut().unwrap().remove("view_mtx");
    std::fs::write(&ir, v.to_string()).unwrap();
    let e = ProxRecording::open(&rec_dir).unwrap_err().to_string();
    assert!(e.contains("IR.json") && e.contains("view_mtx"), "{e}");
    std::fs::remove_file(&ir).unwrap();
    let e = ProxRecording::open(&rec_dir).unwrap_err().to_string();
    assert!(e.contains("IR.json"), "{e}");
}
