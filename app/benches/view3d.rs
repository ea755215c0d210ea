//! Frame time of the workbench's 3-D view on a 10,000-frame recording (30 markers:
//! 300,000 trajectory vertices), rendered headless with wgpu (llvmpipe without a GPU),
//! and of the whole UI while the worker runs a full reconstruction.
//!
//! Run: `cargo bench -p oscilens --bench view3d`. Prints the mean and worst frame time.

use std::time::{Duration, Instant};

use egui_kittest::Harness;
use oscilens_app::gui::scene::Scene;
use oscilens_app::gui::{OscilensApp, Tab};
use oscilens_core::pipeline::session::Processed;
use oscilens_core::pipeline::{ReconstructOptions, reconstruct};
use oscilens_core::progress::Silent;
use oscilens_core::synth::{SynthOptions, synthesize};

const FRAMES_TIMED: usize = 30;

fn harness(app: OscilensApp) -> Harness<'static, OscilensApp> {
    Harness::builder()
        .with_size(egui::vec2(1280.0, 800.0))
        .wgpu()
        .build_ui_state(|ui, app: &mut OscilensApp| app.ui(ui), app)
}

fn report(what: &str, times: &[Duration]) {
    let mean = times.iter().sum::<Duration>() / times.len() as u32;
    let worst = times.iter().max().copied().unwrap_or_default();
    println!(
        "{what}: mean {:.1} ms ({:.1} frames/s), worst {:.1} ms over {} frames",
        mean.as_secs_f64() * 1e3,
        1.0 / mean.as_secs_f64(),
        worst.as_secs_f64() * 1e3,
        times.len()
    );
}

fn main() {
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
    let processed = Processed {
        rig: rec.rig.clone(),
        reconstruction,
        demo: None,
    };
    let mut app = OscilensApp::new(false);
    app.scene = Some(Scene::new(&processed));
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
        "3D view, 30 markers × 10,000 frames (UI + tessellation + render)",
        &times,
    );

    // The UI while the worker reconstructs the demo: the frame must stay short.
    let mut h = harness(OscilensApp::new(true));
    let ctx = h.ctx.clone();
    h.state_mut().open_demo(&ctx);
    let mut times = Vec::new();
    while h.state().busy() {
        let t = Instant::now();
        h.step();
        let _ = h.render().expect("render");
        times.push(t.elapsed());
        std::thread::sleep(Duration::from_millis(5));
    }
    report(
        "UI frames while the worker reconstructs (UI + headless render and readback)",
        &times,
    );
}
