//! LEMO's occlusion rule for markers and joints, on the scene's rendered depth
//! (docs/method.md §2.8):
//!
//! a point (camera frame) is **occluded** when it projects into the colour image (pixel
//! `(⌊u + ½⌋, ⌊v + ½⌋)`, in front of the camera), the depth of the scene rendered alone is
//! non-zero at that pixel, and `z_point − depth_scene > margin` (0.1 m,
//! [`OCCLUSION_MARGIN_M`]); every other point is visible (outside the image, behind the camera,
//! over empty background, or not farther than the margin behind the scene).
//!
//! The point's own z is compared. PROX's joint script compares the body's rendered surface depth
//! at the pixel instead; for a marker on the body surface facing the camera the two agree, for
//! one on the far side of the body (seen through the body) the rule here still calls it visible
//! unless the scene hides it, which is what a mask of *scene* occlusion should say.
//!
//! `lemo synth` computes its marker masks (`mask_markers.npy`) and its keypoint visibility with
//! these functions from the ground-truth bodies; the same functions compute masks from fitted
//! bodies.

use lemo_body::MarkerMask;
use lemo_render::{DepthFrame, MeshRef, Pinhole, RenderOptions, render_depth};

use crate::mesh::TriMesh;
use crate::prox::camera::CamToWorld;
use crate::{Result, invalid};

/// LEMO's and PROX's margin, metres.
pub const OCCLUSION_MARGIN_M: f64 = 0.1;

/// The scene mesh (world frame) rendered alone through `camera` placed at `cam2world`: the
/// depth image the rule compares with. `threads` = 0 uses every core.
pub fn render_scene_depth(
    scene_world: &TriMesh,
    cam2world: &CamToWorld,
    camera: &Pinhole,
    threads: usize,
) -> Result<DepthFrame> {
    let world2cam = cam2world.inverse();
    let vertices_cam: Vec<[f64; 3]> = scene_world
        .vertices
        .iter()
        .map(|v| world2cam.apply(v.to_array()))
        .collect();
    let opts = RenderOptions {
        threads,
        ..RenderOptions::default()
    };
    Ok(render_depth(
        camera,
        &[MeshRef::new(&vertices_cam, &scene_world.faces, 0)],
        &opts,
    )?)
}

/// Per point (camera frame, metres): `true` = visible, `false` = occluded by the scene (module
/// documentation). Fails when the frame does not match the camera or the margin is negative or
/// not finite.
pub fn marker_visibility(
    scene_depth: &DepthFrame,
    camera: &Pinhole,
    markers_cam: &[[f64; 3]],
    margin_m: f64,
) -> Result<Vec<bool>> {
    scene_depth.check_matches(camera)?;
    if !(margin_m.is_finite() && margin_m >= 0.0) {
        return Err(invalid(
            "occlusion margin_m",
            format!("must be finite and >= 0, got {margin_m}"),
        ));
    }
    Ok(markers_cam
        .iter()
        .map(|&p| match scene_depth.depth_under(camera, p) {
            Some(d) if d > 0.0 => p[2] - f64::from(d) <= margin_m,
            _ => true,
        })
        .collect())
}

/// The occlusion mask `[T, M]` (1 = visible) of per-frame marker positions in the camera frame,
/// by [`marker_visibility`]. Every frame must have the same number of markers.
pub fn marker_mask(
    scene_depth: &DepthFrame,
    camera: &Pinhole,
    markers_cam_per_frame: &[Vec<[f64; 3]>],
    margin_m: f64,
) -> Result<MarkerMask> {
    let markers = markers_cam_per_frame.first().map_or(0, Vec::len);
    let mut visible = Vec::with_capacity(markers_cam_per_frame.len() * markers);
    for (t, frame) in markers_cam_per_frame.iter().enumerate() {
        if frame.len() != markers {
            return Err(invalid(
                "marker mask",
                format!(
                    "frame {t} has {} markers, frame 0 has {markers}",
                    frame.len()
                ),
            ));
        }
        visible.extend(marker_visibility(scene_depth, camera, frame, margin_m)?);
    }
    Ok(MarkerMask {
        frames: markers_cam_per_frame.len(),
        markers,
        visible,
    })
}
