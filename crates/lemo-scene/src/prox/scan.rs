//! The person point cloud of one frame, built as PROX builds it (`create_scan` with
//! `mask_on_color`, docs/method.md §2.5):
//!
//! 1. every depth pixel `(u, v)` (`u` = column, `v` = row, of the un-mirrored image) with depth
//!    `z = value / 8 · 1e-3` m — zero-depth pixels included — is undistorted with the IR
//!    `camera_mtx` and `k` (`cv2.undistortPoints`, 5 iterations) to `(x, y)`, and becomes the IR
//!    point `(x·z, y·z, z)`;
//! 2. which goes into the common Kinect frame with the inverse of the IR `view_mtx`:
//!    `(p − t)·R`;
//! 3. is projected into the colour image with the colour `R`, `T`, `camera_mtx` and `k`
//!    (`cv2.projectPoints`; a point at z = 0 is divided by 1, as OpenCV does) and rounded to a
//!    pixel (half to even, as `np.round`);
//! 4. is kept when that pixel lies in the colour image and the mask there is 0 (person);
//! 5. goes into colour-camera coordinates with the colour `view_mtx` (`R·p + t`), and is dropped
//!    unless its z exceeds [`MIN_SCAN_DEPTH_M`] (which drops the zero-depth pixels).
//!
//! Nothing is tested for visibility in the colour camera: background points that the IR camera
//! sees beside the person but the colour camera sees behind the person (the two cameras are a
//! few centimetres apart) land on the mask and are kept, in PROX and here.

use crate::prox::images::{DepthImage, PersonMask};
use crate::prox::kinect::{CV_UNDISTORT_ITERATIONS, KinectCalibration};
use crate::{Result, invalid};

/// Points at or nearer than this (colour-camera z, metres) are dropped (PROX's `TH`).
pub const MIN_SCAN_DEPTH_M: f64 = 0.01;

/// The person's depth points of one frame, in the colour-camera frame (OpenCV axes), metres,
/// in depth-image row-major order.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PersonScan {
    pub points_cam: Vec<[f64; 3]>,
}

impl PersonScan {
    pub fn len(&self) -> usize {
        self.points_cam.len()
    }

    pub fn is_empty(&self) -> bool {
        self.points_cam.is_empty()
    }

    /// The mean point (PROX's scan initialisation of the translation); `None` when empty.
    pub fn mean_cam(&self) -> Option<[f64; 3]> {
        if self.points_cam.is_empty() {
            return None;
        }
        let mut s = [0.0; 3];
        for p in &self.points_cam {
            for a in 0..3 {
                s[a] += p[a];
            }
        }
        let n = self.points_cam.len() as f64;
        Some(s.map(|x| x / n))
    }
}

/// The person point cloud of a depth image and a colour-camera mask (module documentation).
/// Fails when the depth image does not have the IR camera's size or the mask the colour
/// camera's. For many frames, build a [`PersonScanner`] once.
pub fn person_scan(
    depth: &DepthImage,
    mask: &PersonMask,
    calib: &KinectCalibration,
) -> Result<PersonScan> {
    PersonScanner::new(calib).scan(depth, mask)
}

/// The calibration and the undistorted ray of every IR pixel (step 1, which does not depend on
/// the frame), computed once for all frames of a recording.
#[derive(Clone, PartialEq)]
pub struct PersonScanner {
    pub calibration: KinectCalibration,
    /// `cv2.undistortPoints` of pixel `(u, v)` at index `v · width + u`.
    rays: Vec<[f64; 2]>,
}

impl std::fmt::Debug for PersonScanner {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PersonScanner")
            .field("calibration", &self.calibration)
            .field("rays", &format_args!("[{} IR pixels]", self.rays.len()))
            .finish()
    }
}

impl PersonScanner {
    pub fn new(calibration: &KinectCalibration) -> PersonScanner {
        let ir = &calibration.ir;
        let cam = ir.projection();
        let mut rays = Vec::with_capacity(ir.width * ir.height);
        for v in 0..ir.height {
            for u in 0..ir.width {
                rays.push(cam.undistort_pixel([u as f64, v as f64], CV_UNDISTORT_ITERATIONS));
            }
        }
        PersonScanner {
            calibration: calibration.clone(),
            rays,
        }
    }

    /// The person point cloud of one frame (module documentation).
    pub fn scan(&self, depth: &DepthImage, mask: &PersonMask) -> Result<PersonScan> {
        let (ir, color) = (&self.calibration.ir, &self.calibration.color);
        check_sizes(depth, mask, &self.calibration)?;
        let color_cam = color.projection();
        let (w_c, h_c) = (color.width as f64, color.height as f64);
        let mut points_cam = Vec::new();
        for (index, &[x, y]) in self.rays.iter().enumerate().take(ir.width * ir.height) {
            let z = depth.depth_m(index);
            let p_common = ir.common_from_sensor([x * z, y * z, z]);
            let [pu, pv] = color_cam.project(p_common);
            let (iu, iv) = (round_half_even(pu), round_half_even(pv));
            if !(iu >= 0.0 && iu < w_c && iv >= 0.0 && iv < h_c) {
                continue;
            }
            if !mask.is_person(iu as usize, iv as usize) {
                continue;
            }
            let p_cam = color.sensor_from_common(p_common);
            if p_cam[2] > MIN_SCAN_DEPTH_M {
                points_cam.push(p_cam);
            }
        }
        Ok(PersonScan { points_cam })
    }
}

/// `x.round_ties_even()` (numpy's `np.round`) without a library call: adding and subtracting
/// 1.5·2⁵² rounds to an integer in the current (round-to-nearest-even) mode, exactly for
/// |x| < 2⁵¹; larger values are integers already.
fn round_half_even(x: f64) -> f64 {
    const MAGIC: f64 = 6_755_399_441_055_744.0; // 1.5 · 2^52
    if x.abs() < 2_251_799_813_685_248.0 {
        (x + MAGIC) - MAGIC
    } else {
        x
    }
}

fn check_sizes(depth: &DepthImage, mask: &PersonMask, calib: &KinectCalibration) -> Result<()> {
    let (ir, color) = (&calib.ir, &calib.color);
    if (depth.width, depth.height) != (ir.width, ir.height)
        || depth.eighth_mm.len() != depth.width * depth.height
    {
        return Err(invalid(
            "person scan",
            format!(
                "depth image is {}x{} ({} values), the IR calibration says {}x{}",
                depth.width,
                depth.height,
                depth.eighth_mm.len(),
                ir.width,
                ir.height
            ),
        ));
    }
    if (mask.width, mask.height) != (color.width, color.height)
        || mask.values.len() != mask.width * mask.height
    {
        return Err(invalid(
            "person scan",
            format!(
                "person mask is {}x{} ({} values), the colour calibration says {}x{}",
                mask.width,
                mask.height,
                mask.values.len(),
                color.width,
                color.height
            ),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    #[test]
    fn round_half_even_is_rounding_ties_to_even() {
        let mut x = -3000.0;
        while x < 3000.0 {
            for v in [x, x + 0.5, x - 0.5, x + 0.499_999_999, x + 1e-9] {
                assert_eq!(super::round_half_even(v), v.round_ties_even(), "{v}");
            }
            x += 0.75;
        }
        for v in [1e300, -1e300, 4.5e15, -0.4, -0.5, 2.5] {
            assert_eq!(super::round_half_even(v), v.round_ties_even(), "{v}");
        }
        assert!(super::round_half_even(f64::NAN).is_nan());
    }
}
