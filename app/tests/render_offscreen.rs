//! The off-screen renderer draws the scene: the nut's colour appears where the nut projects.
#![allow(clippy::unwrap_used, reason = "tests")]

mod common;

use fpl_app::render::math::transform;
use fpl_app::render::{OrbitCamera, SceneRenderer, episode_frame, headless_device, render_to_image};

#[test]
fn the_nut_is_drawn_where_it_projects() {
    let dir = tempfile::tempdir().unwrap();
    let project = common::small_project(dir.path(), 1);
    let scene = project.scene().unwrap();
    let id = project.episodes()[0].id.clone();
    let episode = project.load_episode(&id).unwrap();
    let (device, queue) = headless_device().unwrap();
    let renderer = SceneRenderer::new(&device);
    let camera = OrbitCamera::default();
    let (w, h) = (320u32, 240u32);
    let image =
        render_to_image(&device, &queue, &renderer, &episode_frame(&scene, &episode, 0), &camera, [w, h]).unwrap();
    image.save("../screenshots/render_offscreen_nut.png").unwrap();

    // Where the nut body (index 1) projects at frame 0.
    let nut = episode.pose(0, 1);
    let clip = transform(&camera.view_proj(w as f32 / h as f32), [nut[0], nut[1], nut[2]]);
    let (px, py) =
        (((clip[0] / clip[3] * 0.5 + 0.5) * w as f32) as i64, ((0.5 - clip[1] / clip[3] * 0.5) * h as f32) as i64);
    assert!((0..i64::from(w)).contains(&px) && (0..i64::from(h)).contains(&py), "nut off screen at {px},{py}");
    // The nut is orange (0.86, 0.62, 0.18): red over green over blue, clearly.
    let is_nut = |p: &image::Rgba<u8>| {
        let [r, g, b, _] = p.0.map(i32::from);
        r > g + 15 && g > b + 40 && r > 120
    };
    let near = (-12i64..=12)
        .flat_map(|dy| (-12i64..=12).map(move |dx| (px + dx, py + dy)))
        .filter(|&(x, y)| x >= 0 && y >= 0 && x < i64::from(w) && y < i64::from(h))
        .filter(|&(x, y)| is_nut(image.get_pixel(x as u32, y as u32)))
        .count();
    assert!(near > 10, "only {near} nut-coloured pixels near ({px}, {py})");
    // Far from the nut (the image corners show the sky), there is no nut colour.
    for (x, y) in [(0, 0), (w - 1, 0)] {
        assert!(!is_nut(image.get_pixel(x, y)), "corner ({x}, {y}) is nut-coloured");
    }
    // The table (brown, 0.55 0.47 0.38) covers the centre-bottom of the image.
    let centre_bottom = image.get_pixel(w / 2, h * 3 / 4).0;
    assert!(centre_bottom != image.get_pixel(0, 0).0, "nothing drawn below the centre");
}

#[test]
fn every_primitive_is_drawn_in_its_colour_where_it_projects() {
    use fpl_core::data::{GeomDesc, GeomShape, SceneDesc, TaskKind};
    let geom = |name: &str, shape, size, pos, rgba| GeomDesc {
        name: name.into(),
        body: 0,
        shape,
        size,
        pos,
        quat: [1.0, 0.0, 0.0, 0.0],
        rgba,
    };
    let scene = SceneDesc {
        task: TaskKind::BimodalSquare,
        bodies: vec!["world".into()],
        geoms: vec![
            geom("floor", GeomShape::Plane, [0.0, 0.0, 0.1], [0.0, 0.0, 0.0], [0.3, 0.3, 0.3, 1.0]),
            geom("box", GeomShape::Box, [0.03, 0.03, 0.03], [0.1, 0.2, 0.86], [0.9, 0.1, 0.1, 1.0]),
            geom("sphere", GeomShape::Sphere, [0.04, 0.0, 0.0], [0.1, -0.2, 0.86], [0.1, 0.9, 0.1, 1.0]),
            geom("cylinder", GeomShape::Cylinder, [0.03, 0.04, 0.0], [0.25, 0.0, 0.86], [0.1, 0.1, 0.9, 1.0]),
            geom("capsule", GeomShape::Capsule, [0.02, 0.04, 0.0], [0.0, 0.0, 0.86], [0.9, 0.9, 0.1, 1.0]),
        ],
    };
    let frame = fpl_app::render::frame_instances(&scene, |_| fpl_app::render::frame::IDENTITY_POSE);
    let (device, queue) = headless_device().unwrap();
    let renderer = SceneRenderer::new(&device);
    let camera = OrbitCamera::default();
    let (w, h) = (320u32, 240u32);
    let image = render_to_image(&device, &queue, &renderer, &frame, &camera, [w, h]).unwrap();
    let vp = camera.view_proj(w as f32 / h as f32);
    let pixel = |p: [f32; 3]| {
        let c = transform(&vp, p);
        let (x, y) = ((c[0] / c[3] * 0.5 + 0.5) * w as f32, (0.5 - c[1] / c[3] * 0.5) * h as f32);
        image.get_pixel(x as u32, y as u32).0.map(i32::from)
    };
    // Which channel dominates at each geom's centre: R box, G sphere, B cylinder, R+G capsule.
    let [r, g, b, _] = pixel([0.1, 0.2, 0.86]);
    assert!(r > g + 60 && r > b + 60, "box {r} {g} {b}");
    let [r, g, b, _] = pixel([0.1, -0.2, 0.86]);
    assert!(g > r + 60 && g > b + 60, "sphere {r} {g} {b}");
    let [r, g, b, _] = pixel([0.25, 0.0, 0.86]);
    assert!(b > r + 60 && b > g + 60, "cylinder {r} {g} {b}");
    // The capsule's end cap (a sphere) at +z half-length.
    let [r, g, b, _] = pixel([0.0, 0.0, 0.86 + 0.04 + 0.01]);
    assert!(r > b + 60 && g > b + 60, "capsule cap {r} {g} {b}");
    // Depth: the image has the floor's grey somewhere below the geoms (the plane is drawn).
    let floor = image.pixels().filter(|p| {
        let [r, g, b, _] = p.0.map(i32::from);
        (r - g).abs() < 12 && (g - b).abs() < 12 && r > 40 && r < 200
    });
    assert!(floor.count() > 1000, "no floor drawn");
    image.save("../screenshots/render_offscreen_primitives.png").unwrap();
}
