//! Frame time of the workbench's 3-D view on a 10,000-frame recording (30 markers:
//! 300,000 trajectory vertices), rendered headless with wgpu through OpenGL (Mesa's
//! llvmpipe without a GPU):
//! - the 3-D pipeline alone at the size of the central view, waiting for the GPU:
//!   orbiting with every vertex drawn, orbiting with the interactive detail, playing;
//! - the whole window (UI, 3-D view, egui's render and the read-back of the image that
//!   the headless harness needs and a real window does not);
//! - the whole window while the worker runs a full reconstruction of the demo.
//!
//! Run: `cargo bench -p oscilens --bench view3d`. Prints the mean and worst frame time.

use std::time::{Duration, Instant};

use egui::{Pos2, Rect};
use egui_kittest::Harness;
use oscilens_app::gui::orbit::OrbitCamera;
use oscilens_app::gui::render3d::{Renderer3d, ViewParams};
use oscilens_app::gui::scene::Scene;
use oscilens_app::gui::{OscilensApp, Tab, headless_wgpu_setup};
use oscilens_core::pipeline::session::run::Processed;
use oscilens_core::pipeline::{ReconstructOptions, reconstruct};
use oscilens_core::progress::Silent;
use oscilens_core::synth::{SynthOptions, synthesize};

const FRAMES_TIMED: usize = 60;
const WINDOW: egui::Vec2 = egui::vec2(1280.0, 800.0);

fn harness(app: OscilensApp) -> Harness<'static, OscilensApp> {
    Harness::builder()
        .with_size(WINDOW)
        .wgpu_setup(headless_wgpu_setup())
        .build_eframe(|_| app)
}

fn report(what: &str, times: &[Duration]) {
    let mean = times.iter().sum::<Duration>() / times.len().max(1) as u32;
    let worst = times.iter().max().copied().unwrap_or_default();
    println!(
        "{what}: mean {:.1} ms ({:.1} frames/s), worst {:.1} ms over {} frames",
        mean.as_secs_f64() * 1e3,
        1.0 / mean.as_secs_f64(),
        worst.as_secs_f64() * 1e3,
        times.len()
    );
}

fn scene_of_10k_frames() -> Scene {
    let rec = synthesize(&SynthOptions {
        frames: 10_000,
        ..SynthOptions::default()
    })
    .expect("synthesis");
    let reconstruction = reconstruct(
        &rec.rig,
        &rec.tracks,
        &ReconstructOptions::default(),
        &Silent,
    )
    .expect("reconstruction");
    Scene::new(&Processed {
        rig: rec.rig.clone(),
        reconstruction,
        demo: None,
        tracking: None,
        points: Vec::new(),
        triangulation: None,
        // The view's frame time does not depend on the dynamics.
        dynamics: Err("not analysed for the bench".into()),
        rigid: None,
        platform: None,
        audio: None,
    })
}

/// How the camera and the time cursor change from frame to frame.
#[derive(Clone, Copy)]
enum Motion {
    /// Orbiting: the camera moves every frame, every trajectory vertex is drawn.
    OrbitAllVertices,
    /// Orbiting with the default interactive detail (one block of frames in every k while moving).
    Orbit,
    /// Playing: the camera rests, the time cursor moves (the cached layer).
    Play,
}

fn pipeline_alone(scene: &Scene, motion: Motion, what: &str) {
    let state = egui_kittest::wgpu::create_render_state(headless_wgpu_setup(), Default::default());
    let mut renderer = Renderer3d::new(&state);
    renderer.coarse_while_moving = !matches!(motion, Motion::OrbitAllVertices);
    // The central view of the 1280×800 window.
    let rect = Rect::from_min_size(Pos2::new(238.0, 110.0), egui::vec2(1034.0, 656.0));
    let mut view = oscilens_app::gui::view3d::View3dPanel::default();
    view.fit(scene);
    let mut times = Vec::new();
    let mut coarse = 0;
    for i in 0..FRAMES_TIMED + 2 {
        if !matches!(motion, Motion::Play) {
            view.yaw_rad += 0.01;
        }
        let camera: OrbitCamera = view.camera(scene, rect);
        let t = Instant::now();
        let rendered = renderer.render(
            scene,
            &ViewParams {
                camera: &camera,
                pixels_per_point: 1.0,
                magnification: 10.0,
                frame: i * 100,
                selected: &[3, 14],
                show_trajectories: true,
                background: egui::Color32::from_gray(36),
                line_colour: egui::Color32::GRAY,
                outline_colour: egui::Color32::GRAY,
                ring_colour: egui::Color32::WHITE,
            },
        );
        renderer.wait();
        if i == 0 && matches!(motion, Motion::Play) {
            // Let the first (coarse) layer settle into the full one.
            std::thread::sleep(oscilens_app::gui::render3d::SETTLE);
        }
        // The first frames upload the trajectories and fill the layer.
        if i >= 2 {
            times.push(t.elapsed());
            coarse += rendered.refine_in.is_some() as usize;
        } else if i == 0 && matches!(motion, Motion::OrbitAllVertices) {
            println!(
                "adapter: {} ({:?}); first frame, with the upload of 300,000 vertices: {:.1} ms",
                state.adapter.get_info().name,
                state.adapter.get_info().backend,
                t.elapsed().as_secs_f64() * 1e3
            );
        }
    }
    report(
        &format!("3D pipeline alone, 1034×656 px, {what} ({coarse} coarse frames)"),
        &times,
    );
}

fn main() {
    let scene = scene_of_10k_frames();
    pipeline_alone(
        &scene,
        Motion::OrbitAllVertices,
        "orbiting, all 300,000 vertices every frame",
    );
    pipeline_alone(
        &scene,
        Motion::Orbit,
        "orbiting, one block of frames in every k while moving",
    );
    pipeline_alone(
        &scene,
        Motion::Play,
        "playing, camera at rest (cached layer)",
    );

    let mut app = OscilensApp::new(false);
    app.view3d.fit(&scene);
    app.scene = Some(scene);
    app.tab = Tab::View3d;
    let mut h = harness(app);
    h.run_steps(3);
    let mut times = Vec::new();
    for i in 0..FRAMES_TIMED {
        h.state_mut().view3d.yaw_rad += 0.01;
        h.state_mut().time_s = i as f64 * 0.01;
        let t = Instant::now();
        h.step();
        let _ = h.render().expect("render");
        times.push(t.elapsed());
    }
    report(
        "whole window with the 3D view, 30 markers × 10,000 frames (UI + render + read-back)",
        &times,
    );

    // The UI while the worker reconstructs the demo: the frame must stay short.
    let mut h = harness(OscilensApp::new(true));
    let ctx = h.ctx.clone();
    h.state_mut().open_demo(&ctx);
    let (mut times, mut ui_times) = (Vec::new(), Vec::new());
    while h.state().busy() {
        let t = Instant::now();
        h.step();
        ui_times.push(t.elapsed());
        let _ = h.render().expect("render");
        times.push(t.elapsed());
        std::thread::sleep(Duration::from_millis(5));
    }
    report(
        "whole window while the worker reconstructs (UI + render + read-back)",
        &times,
    );
    report(
        "  of which the UI (egui layout and tessellation)",
        &ui_times,
    );
}
