//! A CPU z-buffer rasteriser of triangle meshes through a pinhole camera, for synthesising
//! Kinect-like depth images, person masks, marker occlusion masks and shaded pictures.
//!
//! # Conventions
//!
//! - **Frames and units.** Vertices are camera-frame points in metres on OpenCV axes: x right,
//!   y down, z forward. [`CameraPose`] maps world points in (`x_world = R·x_cam + t`, as PROX's
//!   `cam2world` stores it; rendering applies the inverse).
//! - **Projection.** `u = fx·X/Z + cx`, `v = fy·Y/Z + cy` ([`Pinhole`]). Pixel `(i, j)` (column
//!   `i`, row `j`, row 0 at the top) has its centre at `(u, v) = (i, j)`; a point falls in pixel
//!   `(⌊u + ½⌋, ⌊v + ½⌋)`. A pixel shows the nearest surface whose triangle covers its centre.
//! - **Depth** is camera z (not the ray length), in metres, as a Kinect depth image stores it,
//!   interpolated as `1/z` in screen space (perspective-correct, exact for planar triangles).
//!   0.0 means no surface; object, mesh and triangle ids are then [`NONE`] (`u32::MAX`).
//! - **Clipping.** Triangles crossing the near plane ([`RenderOptions::near_m`], default 1 cm)
//!   are clipped in the camera frame, so a room around the camera renders correctly; geometry
//!   entirely nearer is dropped. Back faces are kept unless [`Cull`] says otherwise.
//! - **Determinism.** Rows are split into bands rendered on scoped threads; equal depths go to
//!   the lower `(object, mesh, triangle)`, so frames are bit-identical for any thread count.
//!   Shared triangle edges are watertight (no pixel centre falls between two triangles).
//! - **Occlusion.** Render a mesh alone by passing one [`MeshRef`]; for a rule such as
//!   "marker occluded when `depth_body − depth_scene > 0.1 m`", render the scene alone and compare
//!   with [`DepthFrame::depth_under`], or use [`visible_vertices`].
//!
//! # Example
//!
//! ```
//! use lemo_render::{Facing, Pinhole, RenderOptions, TriMesh, render_depth};
//!
//! // A 1 m cube whose front face is the plane z = 2 m, straight ahead of the camera.
//! let cube = TriMesh::cuboid([-0.5, -0.5, 2.0], [0.5, 0.5, 3.0], 1, Facing::Outward)?;
//! let camera = Pinhole::new(500.0, 500.0, 319.5, 239.5, 640, 480)?;
//! let frame = render_depth(&camera, &[cube.as_mesh_ref(7)], &RenderOptions::default())?;
//!
//! let depth = frame.depth_at(320, 240).expect("the cube covers the image centre");
//! assert!((depth - 2.0).abs() < 1e-5);
//! assert_eq!(frame.object_at(320, 240), Some(7));
//! assert_eq!(frame.depth_at(0, 0), None); // no surface in the corner
//! # Ok::<(), lemo_render::RenderError>(())
//! ```

#![warn(missing_docs)]

mod camera;
mod error;
mod frame;
mod mesh;
mod pose;
mod render;
mod setup;
mod shade;

pub use camera::{MAX_IMAGE_SIDE, Pinhole, check_image_size};
pub use error::{RenderError, Result};
pub use frame::{DepthFrame, Hit, visible_vertices};
pub use mesh::{Facing, MAX_CUBOID_SUBDIVISIONS, MAX_ICOSPHERE_LEVEL, MeshRef, NONE, TriMesh};
pub use pose::CameraPose;
pub use render::{Cull, DEFAULT_NEAR_M, RenderOptions, render_depth};
pub use shade::{
    ColourMap, DepthRange, DepthView, Normals, RgbImage, ShadeStyle, depth_to_rgb, shade,
};
