//! Shaded pictures and depth views.
#![allow(clippy::unwrap_used)]

use lemo_render::{
    ColourMap, DepthRange, DepthView, Normals, Pinhole, RenderOptions, RgbImage, ShadeStyle,
    TriMesh, depth_to_rgb, render_depth, shade,
};

fn camera() -> Pinhole {
    Pinhole::new(300.0, 300.0, 79.5, 59.5, 160, 120).expect("valid camera")
}

#[test]
fn shaded_sphere_covers_exactly_the_rendered_pixels() {
    let sphere = TriMesh::icosphere([0.05, 0.0, 2.0], 0.4, 4).expect("sphere");
    let meshes = [sphere.as_mesh_ref(1)];
    let camera = camera();
    let frame = render_depth(&camera, &meshes, &RenderOptions::default()).expect("render");
    let covered = frame.covered_count();
    assert!(covered > 1000 && covered < camera.pixel_count());
    let background = [10, 20, 30];
    for normals in [Normals::Face, Normals::Smooth] {
        let style = ShadeStyle {
            background,
            normals,
            ..ShadeStyle::default()
        };
        let image = shade(&frame, &meshes, &camera, &style, None).expect("shade");
        assert_eq!(image.data.len(), camera.pixel_count() * 3);
        for (p, px) in image.data.chunks_exact(3).enumerate() {
            assert_eq!(
                px != background,
                frame.depth_m[p] > 0.0,
                "pixel {p}: {px:?}"
            );
        }
        // Headlight: the centre of the sphere faces the camera and is the brightest.
        let centre = image.pixel(80, 60).expect("pixel");
        let rim = image.pixel(80 + 57, 60).expect("pixel");
        assert!(frame.depth_at(137, 60).is_some());
        assert!(centre[2] > rim[2], "centre {centre:?} rim {rim:?}");
    }
}

#[test]
fn shading_blends_over_a_background_image() {
    let sphere = TriMesh::icosphere([0.0, 0.0, 2.0], 0.4, 3).expect("sphere");
    let meshes = [sphere.as_mesh_ref(0)];
    let camera = camera();
    let frame = render_depth(&camera, &meshes, &RenderOptions::default()).expect("render");
    let mut photo = RgbImage::filled(160, 120, [0, 0, 0]).expect("image");
    for (k, b) in photo.data.iter_mut().enumerate() {
        *b = (k % 251) as u8;
    }
    let style = ShadeStyle {
        opacity: 0.5,
        palette: vec![[255, 255, 255]],
        ..ShadeStyle::default()
    };
    let image = shade(&frame, &meshes, &camera, &style, Some(&photo)).expect("shade");
    for (p, (out, bg)) in image
        .data
        .chunks_exact(3)
        .zip(photo.data.chunks_exact(3))
        .enumerate()
    {
        if frame.depth_m[p] > 0.0 {
            // Half the photo plus half a lit white of at least the ambient 0.2.
            assert!(
                out.iter()
                    .zip(bg)
                    .all(|(&o, &b)| f32::from(o) >= 0.5 * f32::from(b) + 25.0)
            );
        } else {
            assert_eq!(out, bg);
        }
    }
}

#[test]
fn depth_view_is_bright_near_dark_far_black_empty() {
    let near = TriMesh::icosphere([-0.3, 0.0, 1.5], 0.2, 3).expect("sphere");
    let far = TriMesh::icosphere([0.3, 0.0, 3.0], 0.4, 3).expect("sphere");
    let meshes = [near.as_mesh_ref(0), far.as_mesh_ref(1)];
    let camera = camera();
    let frame = render_depth(&camera, &meshes, &RenderOptions::default()).expect("render");
    let (i_near, _) = camera.pixel_of([-0.3, 0.0, 1.3]).expect("in view");
    let (i_far, _) = camera.pixel_of([0.3, 0.0, 2.6]).expect("in view");
    for map in [ColourMap::Grey, ColourMap::Turbo] {
        for range in [
            DepthRange::Auto,
            DepthRange::Fixed {
                near_m: 1.0,
                far_m: 4.0,
            },
        ] {
            let image = depth_to_rgb(&frame, &DepthView { map, range }).expect("view");
            for (p, px) in image.data.chunks_exact(3).enumerate() {
                assert_eq!(px == [0, 0, 0], frame.depth_m[p] == 0.0, "pixel {p}");
            }
            let (a, b) = (image.pixel(i_near, 60), image.pixel(i_far, 60));
            let (a, b) = (a.expect("pixel"), b.expect("pixel"));
            if map == ColourMap::Grey {
                assert!(a[0] > b[0], "near {a:?} far {b:?}");
            } else {
                assert!(a[0] > b[0] && a[2] < b[2], "near red {a:?}, far blue {b:?}");
            }
        }
    }
    let ppm = depth_to_rgb(&frame, &DepthView::default())
        .expect("view")
        .to_ppm();
    assert!(ppm.starts_with(b"P6\n160 120\n255\n"));
    assert_eq!(ppm.len(), 15 + 160 * 120 * 3);
}
