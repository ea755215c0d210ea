//! The pipeline renders headless (llvmpipe through OpenGL without a GPU) and its image
//! is read back: depth ordering, magnification and agreement with the CPU projection.

use egui::{Pos2, Rect};

use super::*;
use crate::gui::colour_map::amplitude_colour;
use crate::gui::scene::tests::small_scene;

fn renderer() -> Renderer3d {
    let state = egui_kittest::wgpu::create_render_state(
        crate::gui::headless_wgpu_setup(),
        Default::default(),
    );
    Renderer3d::new(&state)
}

const BACKGROUND: Color32 = Color32::from_gray(20);

/// Renders the small scene from the eye at azimuth `yaw_rad` (level), 1000 mm from the
/// centre; returns the image and a lookup of the colour at a world point.
fn render(
    renderer: &mut Renderer3d,
    yaw_rad: f64,
    magnification: f64,
) -> (
    OrbitCamera,
    impl Fn(&OrbitCamera, Vector3) -> [u8; 3] + use<>,
) {
    let scene = small_scene();
    let rect = Rect::from_min_size(Pos2::ZERO, egui::vec2(320.0, 200.0));
    let camera = OrbitCamera::new(yaw_rad, 0.0, 1000.0, scene.centre(), rect);
    renderer.render(
        &scene,
        &ViewParams {
            camera: &camera,
            pixels_per_point: 1.0,
            magnification,
            frame: 0,
            selected: &[],
            show_trajectories: false,
            background: BACKGROUND,
            line_colour: Color32::from_gray(120),
            outline_colour: Color32::from_gray(200),
            ring_colour: Color32::WHITE,
        },
    );
    let (w, h, pixels) = renderer.read_back().expect("read back");
    assert_eq!((w, h), (320, 200));
    let lookup = move |camera: &OrbitCamera, p: Vector3| {
        let (s, _) = camera.project(&p.cast()).expect("in front");
        let i = 4 * (s.y as usize * w as usize + s.x as usize);
        [pixels[i], pixels[i + 1], pixels[i + 2]]
    };
    (camera, lookup)
}

type Vector3 = nalgebra::Vector3<f64>;

fn rgb(c: Color32) -> [u8; 3] {
    [c.r(), c.g(), c.b()]
}

#[test]
fn the_nearest_marker_hides_the_others_whatever_the_drawing_order() {
    // The three markers lie on the x axis at x = 0, 100, 200 mm: seen along it they
    // cover each other. Marker 0 is drawn first, marker 2 last.
    let scene = small_scene();
    let colour = |j: usize| {
        rgb(amplitude_colour(
            scene.amplitude_mm[j] / scene.max_amplitude_mm(),
        ))
    };
    let mut renderer = renderer();
    let centre = scene.centre();
    // Eye on the −x side: marker 0 is nearest.
    let (camera, at) = render(&mut renderer, -std::f64::consts::FRAC_PI_2, 1.0);
    assert_eq!(at(&camera, centre), colour(0));
    // Eye on the +x side: marker 2 is nearest.
    let (camera, at) = render(&mut renderer, std::f64::consts::FRAC_PI_2, 1.0);
    assert_eq!(at(&camera, centre), colour(2));
}

#[test]
fn markers_are_drawn_at_the_magnified_displacement() {
    // Frame 0: marker j is displaced by 0.01·(j+1) mm in z; magnified 1000× that is
    // 10, 20, 30 mm. Seen from the front (+z), each is drawn at its magnified place
    // and nothing at its mean.
    let scene = small_scene();
    let mut renderer = renderer();
    let (camera, at) = render(&mut renderer, std::f64::consts::FRAC_PI_2 * 0.5, 1000.0);
    for j in 0..3 {
        let colour = rgb(amplitude_colour(
            scene.amplitude_mm[j] / scene.max_amplitude_mm(),
        ));
        let drawn = scene.mean[j] + (scene.position(0, j).unwrap() - scene.mean[j]) * 1000.0;
        assert_eq!(at(&camera, drawn), colour, "marker {j}");
        assert_ne!(
            at(&camera, scene.mean[j]),
            colour,
            "marker {j} also at its mean"
        );
    }
    assert_eq!(
        at(&camera, Vector3::new(100.0, 150.0, 0.0)),
        rgb(BACKGROUND),
        "background"
    );
}

#[test]
fn a_nearer_trajectory_from_the_cached_layer_hides_a_marker_behind_it() {
    // Marker 0 (x = 0) swings along z through the line of sight (drawn at z = 40 mm,
    // off it); marker 2 (x = 200)
    // rests on it, behind; marker 1 is moved out of the way. Seen from the −x side the
    // trajectory of marker 0 crosses marker 2's disc: the layer's depth, restored in
    // each frame, must keep that line in front of the disc drawn after it.
    // All 80 mm above the origin, away from the axes drawn there; no grid lines.
    let mut scene = small_scene();
    scene.grid = (0, 0);
    scene.mean = vec![
        Vector3::new(0.0, 80.0, 0.0),
        Vector3::new(100.0, 150.0, 0.0),
        Vector3::new(200.0, 80.0, 0.0),
    ];
    for f in 0..4 {
        let z = [40.0, -40.0, 40.0, -40.0][f];
        scene.positions[f * 3] = Some(Vector3::new(0.0, 80.0, z));
        scene.positions[f * 3 + 1] = Some(scene.mean[1]);
        scene.positions[f * 3 + 2] = Some(scene.mean[2]);
    }
    let colour = |j: usize| {
        rgb(amplitude_colour(
            scene.amplitude_mm[j] / scene.max_amplitude_mm(),
        ))
    };
    let rect = Rect::from_min_size(Pos2::ZERO, egui::vec2(320.0, 200.0));
    let camera = OrbitCamera::new(
        -std::f64::consts::FRAC_PI_2,
        0.0,
        1000.0,
        Vector3::new(100.0, 80.0, 0.0),
        rect,
    );
    let mut renderer = renderer();
    let mut render = |show_trajectories| {
        renderer.render(
            &scene,
            &ViewParams {
                camera: &camera,
                pixels_per_point: 1.0,
                magnification: 1.0,
                frame: 0,
                selected: &[],
                show_trajectories,
                background: BACKGROUND,
                line_colour: Color32::from_gray(120),
                outline_colour: Color32::from_gray(200),
                ring_colour: Color32::WHITE,
            },
        );
        renderer.read_back().expect("read back")
    };
    let (centre, _) = camera.project(&scene.mean[2]).unwrap();
    let around = |(w, _, pixels): &(u32, u32, Vec<u8>)| {
        let mut found = Vec::new();
        for dy in -1..=1 {
            for dx in -1..=1 {
                let (x, y) = (
                    (centre.x as i32 + dx) as usize,
                    (centre.y as i32 + dy) as usize,
                );
                let i = 4 * (y * *w as usize + x);
                found.push([pixels[i], pixels[i + 1], pixels[i + 2]]);
            }
        }
        found
    };
    let without = around(&render(false));
    let marker_2 = without.iter().filter(|p| **p == colour(2)).count();
    assert!(marker_2 >= 7, "marker 2 alone: {without:?}");
    assert!(!without.contains(&colour(0)));
    let with = around(&render(true));
    assert!(
        with.contains(&colour(0)),
        "the trajectory of marker 0 is hidden: {with:?}"
    );
    assert!(with.contains(&colour(2)));
}
