//! Bad input gives clear errors, never a panic.
#![allow(clippy::unwrap_used)]

use lemo_render::{
    CameraPose, DepthFrame, DepthRange, DepthView, Facing, MeshRef, Pinhole, RenderError,
    RenderOptions, RgbImage, ShadeStyle, TriMesh, depth_to_rgb, render_depth, shade,
    visible_vertices,
};

fn camera() -> Pinhole {
    Pinhole::new(100.0, 100.0, 31.5, 23.5, 64, 48).expect("valid camera")
}

fn quad() -> TriMesh {
    TriMesh {
        vertices: vec![
            [-1.0, -1.0, 2.0],
            [1.0, -1.0, 2.0],
            [1.0, 1.0, 2.0],
            [-1.0, 1.0, 2.0],
        ],
        faces: vec![[0, 1, 2], [0, 2, 3]],
    }
}

#[test]
fn face_index_out_of_range_names_mesh_and_face() {
    let good = quad();
    let mut bad = quad();
    bad.faces.push([0, 3, 4]);
    let meshes = [good.as_mesh_ref(0), bad.as_mesh_ref(9)];
    let err = render_depth(&camera(), &meshes, &RenderOptions::default()).expect_err("bad face");
    let want = RenderError::FaceIndexOutOfRange {
        mesh: 1,
        object: 9,
        face: 2,
        vertex: 4,
        vertex_count: 4,
    };
    assert_eq!(err, want);
    let message = err.to_string();
    assert!(
        message.contains("mesh 1") && message.contains("face 2"),
        "{message}"
    );
}

#[test]
fn bad_cameras_are_refused() {
    let size = |w, h| Pinhole {
        width: w,
        height: h,
        ..camera()
    };
    for c in [size(0, 48), size(64, 0), size(20_000, 10)] {
        let err = render_depth(&c, &[], &RenderOptions::default()).expect_err("bad size");
        assert!(matches!(err, RenderError::InvalidImageSize { .. }), "{err}");
    }
    for c in [
        Pinhole {
            fx: 0.0,
            ..camera()
        },
        Pinhole {
            fy: -3.0,
            ..camera()
        },
        Pinhole {
            fx: f64::NAN,
            ..camera()
        },
        Pinhole {
            cy: f64::INFINITY,
            ..camera()
        },
    ] {
        let err = c.validate().expect_err("bad intrinsics");
        assert!(matches!(err, RenderError::InvalidCamera { .. }), "{err}");
    }
    assert!(Pinhole::new(1.0, 1.0, 0.0, 0.0, usize::MAX, usize::MAX).is_err());
    assert!(DepthFrame::empty(usize::MAX, 2).is_err());
    assert!(RgbImage::filled(0, 2, [0; 3]).is_err());
}

#[test]
fn non_finite_vertices_and_reserved_ids_are_refused() {
    let mut bad = quad();
    bad.vertices[2] = [1.0, f64::NAN, 2.0];
    let err = render_depth(&camera(), &[bad.as_mesh_ref(4)], &RenderOptions::default())
        .expect_err("NaN vertex");
    assert!(matches!(
        err,
        RenderError::NonFiniteVertex {
            mesh: 0,
            object: 4,
            vertex: 2,
            ..
        }
    ));
    let err = render_depth(
        &camera(),
        &[quad().as_mesh_ref(u32::MAX)],
        &RenderOptions::default(),
    )
    .expect_err("reserved id");
    assert!(
        matches!(err, RenderError::ReservedObjectId { mesh: 0, .. }),
        "{err}"
    );
}

#[test]
fn bad_options_are_refused() {
    let q = quad();
    for near_m in [0.0, -0.1, f64::NAN, f64::INFINITY] {
        let opts = RenderOptions {
            near_m,
            ..RenderOptions::default()
        };
        let err = render_depth(&camera(), &[q.as_mesh_ref(0)], &opts).expect_err("bad near");
        assert!(
            matches!(err, RenderError::InvalidParameter { name: "near_m", .. }),
            "{err}"
        );
    }
    let frame =
        render_depth(&camera(), &[q.as_mesh_ref(0)], &RenderOptions::default()).expect("render");
    for tol in [-1e-3, f64::NAN] {
        assert!(visible_vertices(&frame, &camera(), &q.vertices, tol).is_err());
    }
    let other = Pinhole {
        width: 32,
        ..camera()
    };
    let err = visible_vertices(&frame, &other, &q.vertices, 0.01).expect_err("size mismatch");
    assert!(matches!(err, RenderError::SizeMismatch { .. }), "{err}");
    let range = DepthRange::Fixed {
        near_m: 2.0,
        far_m: 1.0,
    };
    assert!(
        depth_to_rgb(
            &frame,
            &DepthView {
                range,
                ..DepthView::default()
            }
        )
        .is_err()
    );
}

#[test]
fn shading_checks_its_inputs() {
    let q = quad();
    let meshes = [q.as_mesh_ref(0)];
    let cam = camera();
    let frame = render_depth(&cam, &meshes, &RenderOptions::default()).expect("render");
    let style = ShadeStyle::default();
    let small = RgbImage::filled(8, 8, [0; 3]).expect("image");
    let err = shade(&frame, &meshes, &cam, &style, Some(&small)).expect_err("background size");
    assert!(matches!(err, RenderError::SizeMismatch { .. }), "{err}");
    let err = shade(&frame, &[], &cam, &style, None).expect_err("missing mesh");
    assert!(
        matches!(err, RenderError::FrameMeshMismatch { .. }),
        "{err}"
    );
    let mut truncated = frame.clone();
    truncated.depth_m.pop();
    let err = shade(&truncated, &meshes, &cam, &style, None).expect_err("short buffer");
    assert!(matches!(err, RenderError::BufferLength { .. }), "{err}");
    let bad_style = ShadeStyle {
        opacity: f32::NAN,
        ..ShadeStyle::default()
    };
    assert!(shade(&frame, &meshes, &cam, &bad_style, None).is_err());
    let mut broken = small.clone();
    broken.data.pop();
    assert!(broken.validate().is_err());
    assert_eq!(broken.pixel(100, 0), None);
}

#[test]
fn helpers_refuse_bad_shapes() {
    assert!(TriMesh::icosphere([0.0; 3], 1.0, 9).is_err());
    assert!(TriMesh::icosphere([0.0; 3], -1.0, 2).is_err());
    assert!(TriMesh::icosphere([f64::NAN, 0.0, 0.0], 1.0, 2).is_err());
    assert!(TriMesh::cuboid([0.0; 3], [1.0; 3], 0, Facing::Outward).is_err());
    assert!(TriMesh::cuboid([0.0; 3], [1.0, 0.0, 1.0], 1, Facing::Outward).is_err());
    let shear = [[1.0, 0.5, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    assert!(matches!(
        CameraPose::new(shear, [0.0; 3]),
        Err(RenderError::NotARotation { .. })
    ));
    let mirror = [[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    assert!(CameraPose::new(mirror, [0.0; 3]).is_err());
    let nan = [[f64::NAN, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    assert!(CameraPose::new(nan, [0.0; 3]).is_err());
    assert!(CameraPose::look_at([0.0; 3], [0.0; 3], [0.0, 0.0, 1.0]).is_err());
    assert!(CameraPose::look_at([0.0; 3], [0.0, 0.0, 2.0], [0.0, 0.0, 1.0]).is_err());
}

/// Odd but finite geometry renders without panicking.
#[test]
fn degenerate_and_extreme_geometry_does_not_panic() {
    let vertices = vec![
        [0.0, 0.0, 1.0],
        [0.0, 0.0, 1.0],
        [1e300, -1e300, 1e300],
        [1e-300, 1e-300, 1e-300],
        [-1e308, 1e308, 0.02],
        [5.0, 5.0, -1e308],
        [0.1, 0.1, 0.01],
    ];
    let faces: Vec<[u32; 3]> = vec![
        [0, 1, 1],
        [0, 1, 2],
        [2, 3, 4],
        [4, 5, 6],
        [0, 4, 5],
        [3, 3, 6],
    ];
    let meshes = [MeshRef::new(&vertices, &faces, 0)];
    for threads in [1, 3] {
        let opts = RenderOptions {
            threads,
            ..RenderOptions::default()
        };
        let frame = render_depth(&camera(), &meshes, &opts).expect("finite input renders");
        assert!(frame.depth_m.iter().all(|d| d.is_finite() && *d >= 0.0));
        let image = shade(&frame, &meshes, &camera(), &ShadeStyle::default(), None);
        assert!(image.is_ok());
    }
    let empty = render_depth(&camera(), &[], &RenderOptions::default()).expect("no meshes");
    assert_eq!(empty.covered_count(), 0);
}
