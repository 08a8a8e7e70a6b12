//! Step 5b: what the Kinect records in each frame: the depth image in the IR camera
//! (`Depth/<stem>.png`), the person mask in the colour camera (`BodyIndexColor/<stem>.png`) and,
//! optionally, a shaded colour picture (`Color/<stem>.png`); and the synthetic Kinect's
//! calibration.
//!
//! The common Kinect frame is the IR camera's (IR `view_mtx` = `[I | 0]`); the colour camera
//! sits [`COLOR_BASELINE_M`] along the IR camera's +x axis, turned by the small rotation
//! [`COLOR_FROM_IR_RVEC`], and has the PROX intrinsics of the fitting; no lens distortion.

use lemo_render::{DepthFrame, MeshRef, Pinhole, RenderOptions, ShadeStyle, render_depth, shade};
use lemo_scene::prox::camera::{CamToWorld, PROX_CX, PROX_CY, PROX_FX, PROX_FY};
use lemo_scene::prox::images::{DepthImage, PersonMask, write_color_png};
use lemo_scene::prox::kinect::{
    Distortion, KINECT_IR_HEIGHT, KINECT_IR_WIDTH, KinectCalibration, RigidRodrigues, Sensor,
    SensorCalibration, rodrigues,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::depth_noise::kinect_depth;
use crate::{ColorImages, Result, SynthOptions};

/// IR camera intrinsics of the synthetic Kinect, pixels: round values near a Kinect v2 depth
/// camera's (its 70.6° horizontal field of view over 512 pixels gives a focal length of 362).
pub const IR_FX_FY_CX_CY: [f64; 4] = [365.0, 365.0, 255.5, 211.5];
/// Distance of the colour camera from the IR camera along the IR x axis, metres (Kinect v2:
/// about 5 cm).
pub const COLOR_BASELINE_M: f64 = 0.052;
/// The rotation from IR to colour axes (Rodrigues, radians): a slight misalignment, as a real
/// calibration has.
pub const COLOR_FROM_IR_RVEC: [f64; 3] = [0.002, -0.003, 0.001];

/// Object ids in the rendered frames.
const SCENE_ID: u32 = 0;
const BODY_ID: u32 = 1;
/// A separate stream of the seed for the depth noise (the keypoints keep theirs).
const DEPTH_NOISE_STREAM: u64 = 0x6b69_6e65_6374;

/// `IR.json` and `Color.json` of the synthetic Kinect.
pub(crate) fn calibration() -> KinectCalibration {
    let ir = SensorCalibration::new(
        Sensor::Ir,
        (KINECT_IR_WIDTH, KINECT_IR_HEIGHT),
        IR_FX_FY_CX_CY,
        Distortion::ZERO,
        RigidRodrigues {
            rvec: [0.0; 3],
            t_m: [0.0; 3],
        },
    );
    // colour centre c (IR frame) = (baseline, 0, 0): p_color = R·(p_ir − c) = R·p_ir − R·c
    let r = rodrigues(COLOR_FROM_IR_RVEC);
    let t_m = std::array::from_fn(|i| -r[i][0] * COLOR_BASELINE_M);
    let color = SensorCalibration::new(
        Sensor::Color,
        Sensor::Color.default_size(),
        [PROX_FX, PROX_FY, PROX_CX, PROX_CY],
        Distortion::ZERO,
        RigidRodrigues {
            rvec: COLOR_FROM_IR_RVEC,
            t_m,
        },
    );
    KinectCalibration { ir, color }
}

/// The IR camera's pose from the colour camera's (`cam2world`) and the calibration:
/// `x_world = R_c2w·(view_color · common_from_ir(x_ir)) + t_c2w` (the IR `view_mtx` is the
/// identity here, so the common frame is the IR frame).
pub(crate) fn ir_to_world(
    cam2world: &CamToWorld,
    kinect: &KinectCalibration,
) -> Result<CamToWorld> {
    let map = |p: [f64; 3]| {
        let common = kinect.ir.common_from_sensor(p);
        cam2world.apply(kinect.color.sensor_from_common(common))
    };
    let t = map([0.0; 3]);
    let cols: [[f64; 3]; 3] = std::array::from_fn(|a| {
        let mut e = [0.0; 3];
        e[a] = 1.0;
        let q = map(e);
        [q[0] - t[0], q[1] - t[1], q[2] - t[2]]
    });
    let r = std::array::from_fn(|i| std::array::from_fn(|j| cols[j][i]));
    Ok(CamToWorld::new(r, t, "synthetic IR camera pose")?)
}

/// Renders and writes the Kinect images of every frame.
pub(crate) struct KinectWriter<'a> {
    opts: &'a SynthOptions,
    stage: &'a crate::stage::Stage,
    body_faces: &'a [[u32; 3]],
    ir_camera: Pinhole,
    scene_ir: Vec<[f64; 3]>,
    scene_color: Vec<[f64; 3]>,
    world2ir: CamToWorld,
    world2color: CamToWorld,
    rng: ChaCha8Rng,
    /// Depth pixels on the body before and after the noise model (for the summary).
    pub body_pixels: usize,
    pub body_pixels_missing: usize,
}

impl<'a> KinectWriter<'a> {
    pub fn new(
        opts: &'a SynthOptions,
        stage: &'a crate::stage::Stage,
        body_faces: &'a [[u32; 3]],
    ) -> Result<KinectWriter<'a>> {
        let world2ir = stage.ir2world.inverse();
        let world2color = stage.cam2world.inverse();
        let to = |m: &CamToWorld| -> Vec<[f64; 3]> {
            stage
                .mesh
                .vertices
                .iter()
                .map(|v| m.apply(v.to_array()))
                .collect()
        };
        Ok(KinectWriter {
            opts,
            stage,
            body_faces,
            ir_camera: stage.kinect.ir.pinhole()?,
            scene_ir: to(&world2ir),
            scene_color: to(&world2color),
            world2ir,
            world2color,
            rng: ChaCha8Rng::seed_from_u64(opts.seed ^ DEPTH_NOISE_STREAM),
            body_pixels: 0,
            body_pixels_missing: 0,
        })
    }

    fn render(&self, camera: &Pinhole, meshes: &[MeshRef]) -> Result<DepthFrame> {
        let opts = RenderOptions {
            threads: self.opts.threads,
            ..RenderOptions::default()
        };
        Ok(render_depth(camera, meshes, &opts)?)
    }

    /// Writes `Depth/<stem>.png`, `BodyIndexColor/<stem>.png` and, when asked,
    /// `Color/<stem>.png` for a body (world-frame vertices).
    pub fn write_frame(&mut self, stem: &str, body_world: &[[f64; 3]]) -> Result<()> {
        let layout = &self.stage.layout;
        let faces = &self.stage.mesh.faces;
        let body_ir: Vec<[f64; 3]> = body_world.iter().map(|&p| self.world2ir.apply(p)).collect();
        let meshes = [
            MeshRef::new(&self.scene_ir, faces, SCENE_ID),
            MeshRef::new(&body_ir, self.body_faces, BODY_ID),
        ];
        let ir_frame = self.render(&self.ir_camera, &meshes)?;
        let depth_m = kinect_depth(
            &ir_frame,
            &meshes,
            &self.ir_camera,
            self.opts.depth_noise,
            &mut self.rng,
        );
        for (p, &o) in ir_frame.object.iter().enumerate() {
            if o == BODY_ID {
                self.body_pixels += 1;
                self.body_pixels_missing += usize::from(depth_m[p] <= 0.0);
            }
        }
        let (w, h) = (ir_frame.width, ir_frame.height);
        DepthImage::from_depth_m(w, h, &depth_m)?.write(&layout.depth_file(stem))?;

        let body_color: Vec<[f64; 3]> = body_world
            .iter()
            .map(|&p| self.world2color.apply(p))
            .collect();
        let meshes = [
            MeshRef::new(&self.scene_color, faces, SCENE_ID),
            MeshRef::new(&body_color, self.body_faces, BODY_ID),
        ];
        let camera = &self.stage.color_camera;
        let color_frame = self.render(camera, &meshes)?;
        let person = color_frame.object_mask(BODY_ID);
        PersonMask::from_person_pixels(camera.width, camera.height, &person)?
            .write(&layout.person_mask_file(stem))?;
        if self.opts.color_images == ColorImages::Shaded {
            let img = shade(&color_frame, &meshes, camera, &ShadeStyle::default(), None)?;
            write_color_png(&layout.color_png(stem), img.width, img.height, &img.data)?;
        }
        Ok(())
    }
}
