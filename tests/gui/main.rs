//! UI tests of the workbench, driven through egui_kittest and its accessibility tree,
//! rendered headless with wgpu (Mesa's llvmpipe where there is no GPU). The snapshot
//! test writes the PNGs shown in the README to `screenshots/`.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;
use oscilens_app::gui::{OscilensApp, Tab, headless_wgpu_setup};

mod newcomer;

/// Longest wait for the worker to finish the demo reconstruction.
const JOB_TIMEOUT: Duration = Duration::from_secs(120);
const WINDOW: egui::Vec2 = egui::vec2(1280.0, 800.0);

/// The application as eframe runs it (its wgpu device included), rendered through
/// OpenGL so that the screenshots do not depend on the installed Vulkan drivers.
fn harness() -> Harness<'static, OscilensApp> {
    Harness::builder()
        .with_size(WINDOW)
        .wgpu_setup(headless_wgpu_setup())
        .build_eframe(|_| OscilensApp::new(true))
}

/// Steps the UI until the running job has finished.
fn wait_for_worker(harness: &mut Harness<'static, OscilensApp>) {
    let started = Instant::now();
    while harness.state().busy() {
        assert!(
            started.elapsed() < JOB_TIMEOUT,
            "the worker did not finish within {JOB_TIMEOUT:?}"
        );
        std::thread::sleep(Duration::from_millis(20));
        harness.step();
    }
    harness.run_steps(3);
}

/// The harness's image as the window shows it: egui_kittest clears to transparent
/// where the window clears to the panel colour (the panels paint no background), so
/// the image is composited over that colour, as the window's clear does.
fn as_the_window_shows(image: image::RgbaImage, dark: bool) -> image::RgbaImage {
    let theme = if dark {
        egui::Theme::Dark
    } else {
        egui::Theme::Light
    };
    let clear = egui::Context::default().style_of(theme).visuals.panel_fill;
    let mut out = image;
    for p in out.pixels_mut() {
        let a = p[3] as u32;
        for (c, k) in
            p.0.iter_mut()
                .take(3)
                .zip([clear.r(), clear.g(), clear.b()])
        {
            *c = (*c as u32 + (255 - a) * k as u32 / 255).min(255) as u8;
        }
        p[3] = 255;
    }
    out
}

/// The window as it shows now (dark theme), written to `screenshots/NAME`.
fn save_screenshot(harness: &mut Harness<'static, OscilensApp>, name: &str) {
    let image = harness.render().expect("wgpu renders headless");
    as_the_window_shows(image, true)
        .save(screenshots().join(name))
        .unwrap();
}

fn screenshots() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../screenshots")
}

fn open_demo(harness: &mut Harness<'static, OscilensApp>) {
    harness.get_by_label("Open the demo").click();
    harness.run_steps(2);
    assert!(harness.state().busy(), "the demo runs on the worker");
    wait_for_worker(harness);
    assert!(
        harness.state().scene.is_some(),
        "log: {:?}",
        harness.state().log
    );
}

#[test]
fn demo_opens_and_shows_thirty_markers_in_the_view_and_the_plot() {
    let mut harness = harness();
    open_demo(&mut harness);
    harness.get_by_label("Markers: 30");
    harness.get_by_label("Cameras: 4");

    // Select marker 9 in the session panel; the plot shows its Z history.
    harness.get_by_label("marker 9").click();
    harness.run_steps(2);
    assert_eq!(harness.state().selected, vec![9]);
    harness.get_by_label("Time histories").click();
    harness.run_steps(2);
    harness.get_by_label("Selected markers: 9");
    harness.get_by_label("marker 9 Z");

    // Move the time cursor.
    harness.state_mut().time_s = 0.25;
    harness.run_steps(2);
    harness.get_by_label("frame 250 of 1000");
}

/// Clicks the primary button at a screen position (points).
fn click_at(harness: &mut Harness<'static, OscilensApp>, pos: egui::Pos2) {
    harness.hover_at(pos);
    harness.step();
    for pressed in [true, false] {
        harness.event(egui::Event::PointerButton {
            pos,
            button: egui::PointerButton::Primary,
            pressed,
            modifiers: egui::Modifiers::NONE,
        });
    }
    harness.run_steps(2);
}

#[test]
fn clicking_a_marker_in_the_3d_view_selects_it_where_the_gpu_drew_it() {
    let mut harness = harness();
    open_demo(&mut harness);
    harness.state_mut().time_s = 0.0065;
    harness.run_steps(2);
    let app = harness.state();
    let scene = app.scene.as_ref().unwrap();
    let rect = app.view3d.rect.expect("the 3D view was drawn");
    let frame = scene.frame_at(app.time_s);
    let camera = app.view3d.camera(scene, rect);
    let j = 14;
    let (pos, _) = camera
        .project(&app.view3d.drawn_position(scene, frame, j))
        .unwrap();
    assert!(rect.contains(pos));

    // The window shows the marker's colour where the CPU projection puts it, and the
    // view's background far from everything.
    let image = harness.render().expect("wgpu renders headless");
    let ppp = harness.ctx.pixels_per_point();
    let pixel = |p: egui::Pos2| {
        let px = image.get_pixel((p.x * ppp) as u32, (p.y * ppp) as u32);
        [px[0], px[1], px[2]]
    };
    let app = harness.state();
    let scene = app.scene.as_ref().unwrap();
    let expected = oscilens_app::gui::colour_map::amplitude_colour(
        scene.amplitude_mm[j] / scene.max_amplitude_mm(),
    );
    let got = pixel(pos);
    for (g, e) in got.iter().zip([expected.r(), expected.g(), expected.b()]) {
        assert!(
            g.abs_diff(e) <= 3,
            "marker {j}: drew {got:?}, expected {expected:?}"
        );
    }
    let background =
        oscilens_app::gui::view3d::background(&harness.ctx.style_of(egui::Theme::Dark).visuals);
    let corner = pixel(rect.left_bottom() + egui::vec2(5.0, -5.0));
    assert_eq!(corner, [background.r(), background.g(), background.b()]);

    click_at(&mut harness, pos);
    assert_eq!(harness.state().selected, vec![j]);
    // A click on empty space selects nothing more.
    click_at(&mut harness, rect.left_bottom() + egui::vec2(5.0, -5.0));
    assert_eq!(harness.state().selected, vec![j]);
}

#[test]
fn session_saves_and_reopens_with_the_same_state() {
    let mut harness = harness();
    open_demo(&mut harness);
    harness.state_mut().toggle_marker(4);
    harness.state_mut().toggle_marker(27);
    harness.state_mut().time_s = 0.1;
    harness.state_mut().view3d.magnification = 50.0;
    let path =
        std::env::temp_dir().join(format!("oscilens-gui-session-{}.json", std::process::id()));
    let recent_file =
        std::env::temp_dir().join(format!("oscilens-gui-recent-{}.json", std::process::id()));
    harness.state_mut().remember_recent_in(recent_file.clone());
    harness.state_mut().save_session(&path);
    assert!(path.is_file());

    // A later run remembers the session among the recent ones.
    let mut reopened = self::harness();
    reopened.state_mut().remember_recent_in(recent_file.clone());
    assert_eq!(reopened.state().recent, vec![path.clone()]);
    std::fs::remove_file(&recent_file).unwrap();
    let ctx = reopened.ctx.clone();
    reopened.state_mut().open_session(&ctx, &path);
    wait_for_worker(&mut reopened);
    let (a, b) = (harness.state(), reopened.state());
    assert_eq!(b.selected, vec![4, 27]);
    assert_eq!(b.time_s, a.time_s);
    assert_eq!(b.view3d.magnification, 50.0);
    assert_eq!(b.session.input, a.session.input);
    reopened.get_by_label("Markers: 30");
}

#[test]
fn cancelling_a_running_job_keeps_the_ui_responsive_and_consistent() {
    let mut harness = harness();
    harness.get_by_label("Open the demo").click();
    harness.run_steps(2);
    assert!(harness.state().busy());
    harness.get_by_label("Cancel").click();
    let started = Instant::now();
    while harness.state().busy() {
        assert!(started.elapsed() < JOB_TIMEOUT);
        std::thread::sleep(Duration::from_millis(10));
        // The UI keeps answering while the job winds down.
        harness.step();
    }
    harness.run_steps(2);
    let app = harness.state();
    assert!(app.scene.is_none(), "a cancelled job leaves no half result");
    assert!(
        app.log
            .iter()
            .any(|l| l.error && l.text.contains("cancelled")),
        "log: {:?}",
        app.log
    );
    // And a new job can start.
    harness.state_mut().tab = Tab::View3d;
    let ctx = harness.ctx.clone();
    harness.state_mut().open_demo(&ctx);
    wait_for_worker(&mut harness);
    assert!(harness.state().scene.is_some());
}

#[test]
fn snapshots_of_the_main_views() {
    let mut harness = harness();
    open_demo(&mut harness);
    for j in [2, 14, 29] {
        harness.state_mut().toggle_marker(j);
    }
    harness.state_mut().time_s = 0.0065;
    harness.state_mut().view3d.magnification = 8.0;
    harness.run_steps(3);
    harness.remove_cursor();
    harness.run_steps(2);
    let dir = screenshots();
    std::fs::create_dir_all(&dir).unwrap();
    let save = |harness: &mut Harness<'static, OscilensApp>, name: &str| {
        let dark = harness.state().session.view.dark;
        let image = harness.render().expect("wgpu renders headless");
        as_the_window_shows(image, dark)
            .save(dir.join(name))
            .unwrap();
    };
    save(&mut harness, "3d_view.png");

    harness.state_mut().tab = Tab::TimeHistories;
    harness.state_mut().plot.axes = [true, false, true];
    harness.run_steps(3);
    save(&mut harness, "time_histories.png");

    harness.state_mut().tab = Tab::Log;
    harness.run_steps(3);
    save(&mut harness, "log.png");

    harness.state_mut().session.view.dark = false;
    harness.state_mut().tab = Tab::View3d;
    harness.run_steps(3);
    save(&mut harness, "3d_view_light.png");
}

#[test]
fn the_3d_view_and_the_plot_export_as_png() {
    let mut harness = harness();
    open_demo(&mut harness);
    let ctx = harness.ctx.clone();
    let dir = std::env::temp_dir().join(format!("oscilens-gui-png-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for (tab, name) in [(Tab::View3d, "view.png"), (Tab::TimeHistories, "plot.png")] {
        harness.state_mut().tab = tab;
        harness.run_steps(2);
        harness.state_mut().export_view_png(&ctx, dir.join(name));
        // The harness renders the frame and fulfils the screenshot request.
        harness.run_steps(3);
        let bytes = std::fs::read(dir.join(name))
            .unwrap_or_else(|e| panic!("{name}: {e}; log {:?}", harness.state().log));
        assert_eq!(&bytes[1..4], b"PNG");
        let width = u32::from_be_bytes(bytes[16..20].try_into().unwrap());
        assert!(
            width > 800,
            "{name} is {width} px wide: the central view, not the whole window or nothing"
        );
    }
    assert!(
        harness
            .state()
            .log
            .iter()
            .any(|l| l.text.contains("saved") && l.text.contains("plot.png"))
    );
}

/// A frames session of the rendered rig in a temporary folder: `frames` frames per
/// camera with `clutter` spurious spots each; cam1 has no corner clicks (all at the
/// origin), the others the true corners.
struct FramesSession {
    dir: PathBuf,
    path: PathBuf,
    corners: oscilens_core::pipeline::frames::Corners,
}

fn frames_session(name: &str, frames: usize, clutter: usize) -> FramesSession {
    use oscilens_core::pipeline::frames::write_synthetic_frames;
    use oscilens_core::pipeline::session::{CameraFramesInput, Session, SessionInput};
    use oscilens_core::progress::Silent;
    use oscilens_core::synth::render::RenderOptions;
    use oscilens_core::synth::{SynthOptions, synthesize};

    let dir = std::env::temp_dir().join(format!("oscilens-gui-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let mut rec = synthesize(&SynthOptions {
        frames,
        ..SynthOptions::default()
    })
    .unwrap();
    rec.rig.grid.marker_diameter_mm = Some(3.8);
    rec.true_rig.grid.marker_diameter_mm = Some(3.8);
    let render = RenderOptions {
        clutter,
        ..RenderOptions::default()
    };
    let corners = write_synthetic_frames(&rec, &render, &dir, &Silent).unwrap();
    let cameras = rec
        .rig
        .cameras
        .iter()
        .enumerate()
        .map(|(k, c)| CameraFramesInput {
            camera: c.name.clone(),
            frames: dir.join(&c.name),
            points_px: Vec::new(),
            corners_px: if k == 0 {
                [[0.0; 2]; 4]
            } else {
                corners.cameras[&c.name]
            },
        })
        .collect();
    let session = Session {
        input: SessionInput::Frames {
            rig: dir.join("rig.json"),
            cameras,
        },
        ..Session::default()
    };
    let path = dir.join("session.json");
    session.write(&path).unwrap();
    FramesSession { dir, path, corners }
}

/// The error path: corner clicks on one line define no homography; the job fails with
/// that reason in the log and the status bar, and the program goes on.
#[test]
fn corner_clicks_on_one_line_fail_the_job_with_the_reason() {
    use oscilens_core::pipeline::session::{Session, SessionInput};
    let FramesSession { path, .. } = frames_session("collinear", 2, 0);
    let mut session = Session::read(&path).unwrap();
    let SessionInput::Frames { cameras, .. } = &mut session.input else {
        panic!("frames session");
    };
    cameras[0].corners_px = [
        [100.0, 100.0],
        [200.0, 200.0],
        [300.0, 300.0],
        [400.0, 400.0],
    ];
    session.write(&path).unwrap();
    let mut harness = harness();
    let ctx = harness.ctx.clone();
    harness.state_mut().open_session(&ctx, &path);
    wait_for_worker(&mut harness);
    assert!(
        harness
            .state()
            .log
            .iter()
            .any(|l| l.error && l.text.contains("job failed") && l.text.contains("homography")),
        "{:?}",
        harness.state().log
    );
    // The program goes on: the Tracking tab shows the frames.
    harness.get_by_label("Tracking").click();
    harness.run_steps(2);
    harness.get_by_label("Track and reconstruct");
}

#[test]
fn corner_clicks_on_the_tracking_tab_snap_to_the_markers_and_the_session_tracks() {
    use oscilens_core::pipeline::session::SessionInput;
    let FramesSession { dir, path, corners } = frames_session("tracking", 6, 12);
    let mut harness = harness();
    let ctx = harness.ctx.clone();
    harness.state_mut().open_session(&ctx, &path);
    wait_for_worker(&mut harness);
    // Nothing runs before cam1's corners are clicked: the log says what to do.
    let log = &harness.state().log;
    assert!(
        !log.iter().any(|l| l.error)
            && log
                .iter()
                .any(|l| l.text.starts_with("cam1: no corner clicks yet")),
        "{log:?}"
    );
    harness.get_by_label("Tracking").click();
    harness.run_steps(3);
    harness.get_by_label("Corner clicks: 0 of 4");
    // Click on a zoomed and panned view.
    harness.state_mut().tracking.zoom_log2 = 0.5;
    harness.state_mut().tracking.pan = egui::vec2(30.0, -20.0);
    harness.run_steps(2);
    harness.get_by_label("zoom 1.4×");
    let truth = corners.cameras["cam1"];
    for (i, [u, v]) in truth.iter().enumerate() {
        // A click 2 px beside the marker snaps to its centre.
        let at = nalgebra::Vector2::new(u + 2.0, v - 1.5);
        let pos = harness
            .state()
            .tracking
            .screen_from_pixel(at)
            .expect("frame drawn");
        click_at(&mut harness, pos);
        harness.get_by_label(&format!("Corner clicks: {} of 4", i + 1));
    }
    let SessionInput::Frames { cameras, .. } = &harness.state().session.input else {
        panic!("frames session");
    };
    for (got, want) in cameras[0].corners_px.iter().zip(truth) {
        let err = ((got[0] - want[0]).powi(2) + (got[1] - want[1]).powi(2)).sqrt();
        assert!(err < 0.3, "click snapped to {got:?}, marker at {want:?}");
    }
    harness.get_by_label("Fit").click();
    harness.run_steps(2);
    assert_eq!(harness.state().tracking.zoom_log2, 0.0);
    // The magnifier follows the pointer over frame 0: hover on the first corner.
    let [u, v] = truth[0];
    let on_marker = harness
        .state()
        .tracking
        .screen_from_pixel(nalgebra::Vector2::new(u + 1.0, v))
        .expect("frame drawn");
    harness.hover_at(on_marker);
    harness.run_steps(2);
    let shown = harness
        .state()
        .tracking
        .magnified
        .expect("the magnifier is shown");
    assert!(
        (shown - nalgebra::Vector2::new(u + 1.0, v)).norm() < 0.5,
        "{shown:?}"
    );
    save_screenshot(&mut harness, "tracking.png");

    harness.get_by_label("Track and reconstruct").click();
    harness.run_steps(2);
    wait_for_worker(&mut harness);
    let scene = harness
        .state()
        .scene
        .as_ref()
        .expect("tracked and reconstructed");
    assert_eq!((scene.markers, scene.frames()), (30, 6));
    assert!(
        scene.full_rms_px < 0.05,
        "full BA RMS {} px",
        scene.full_rms_px
    );
    // Another frame, with the reconstructed markers reprojected into it.
    harness.state_mut().tab = Tab::Tracking;
    harness.state_mut().tracking.frame = 3;
    harness.run_steps(3);
    harness.get_by_label("reprojected markers: 30");
    harness.get_by_label("(clicks are made on frame 0)");
    // The quality table: every camera found every marker in every frame.
    harness.get_by_label("Grid track quality");
    harness.get_by_label("Markers of cam1 (6 frames)");
    let quality = &harness
        .state()
        .result
        .as_ref()
        .unwrap()
        .tracking
        .as_ref()
        .unwrap()
        .quality;
    assert_eq!(quality.len(), 4);
    // Every marker found, or left out where a spot touches it (the clutter).
    for (name, q) in quality {
        let missing = q.frames * q.markers.len() - q.markers.iter().map(|m| m.found).sum::<usize>();
        assert_eq!(missing, q.spotted(), "{name}");
        assert!(q.overall_found_fraction() > 0.97, "{name}");
    }
    let complete = quality
        .iter()
        .filter(|(_, q)| q.overall_found_fraction() == 1.0)
        .count()
        + quality[0]
            .1
            .markers
            .iter()
            .filter(|m| m.found == quality[0].1.frames)
            .count();
    assert!(harness.query_all_by_label("100.0 %").count() >= complete);
    harness.remove_cursor();
    harness.run_steps(2);
    save_screenshot(&mut harness, "tracking_tracks.png");
    // The rectified view: every marker detected, the spots beside them rejected.
    harness.get_by_label("Rectified").click();
    harness.remove_cursor();
    harness.run_steps(3);
    harness.get_by_label_contains("30 of 30 markers detected");
    save_screenshot(&mut harness, "tracking_rectified.png");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn keypoints_are_picked_proposed_along_the_epipolar_line_and_tracked() {
    use oscilens_core::pipeline::session::SessionInput;
    let FramesSession { dir, path, corners } = frames_session("keypoints", 5, 0);
    let mut harness = harness();
    let ctx = harness.ctx.clone();
    harness.state_mut().open_session(&ctx, &path);
    wait_for_worker(&mut harness);
    harness.get_by_label("Tracking").click();
    harness.run_steps(3);
    // Calibrate the cameras first: cam1 gets its corners, the grid is reconstructed.
    if let SessionInput::Frames { cameras, .. } = &mut harness.state_mut().session.input {
        cameras[0].corners_px = corners.cameras["cam1"];
    }
    harness.get_by_label("Track and reconstruct").click();
    harness.run_steps(2);
    wait_for_worker(&mut harness);
    assert!(
        harness.state().result.is_some(),
        "{:?}",
        harness.state().log
    );
    harness.get_by_label("Keypoints").click();
    harness.run_steps(2);
    // Pick three corner markers of cam2 as keypoints (texture a user would pick).
    harness
        .get_by_role_and_label(egui::accesskit::Role::Button, "cam2")
        .click();
    harness.run_steps(2);
    let picked = corners.cameras["cam2"];
    for [u, v] in &picked[..3] {
        let pos = harness
            .state()
            .tracking
            .screen_from_pixel(nalgebra::Vector2::new(*u, *v))
            .expect("frame drawn");
        click_at(&mut harness, pos);
    }
    harness.get_by_label("Keypoints: 3");
    // cam3 gets them proposed along the epipolar lines of the rig's calibration.
    harness
        .get_by_role_and_label(egui::accesskit::Role::Button, "cam3")
        .click();
    harness.run_steps(2);
    harness.get_by_label("Propose from cam2").click();
    harness.run_steps(2);
    assert_eq!(
        harness.state().tracking.proposal_note.as_deref(),
        Some("3 points proposed from cam2")
    );
    harness.get_by_label("3 points proposed from cam2");
    let SessionInput::Frames { cameras, .. } = &harness.state().session.input else {
        panic!("frames session");
    };
    for (got, want) in cameras[2].points_px.iter().zip(&corners.cameras["cam3"]) {
        let err = ((got[0] - want[0]).powi(2) + (got[1] - want[1]).powi(2)).sqrt();
        // The rig's poses are a calibration's, not the truth: a proposal, to a pixel.
        assert!(err < 1.5, "proposed {got:?}, marker at {want:?}");
    }
    harness.get_by_label("Track keypoints").click();
    harness.run_steps(2);
    wait_for_worker(&mut harness);
    let tracked = &harness.state().tracking.point_tracks;
    let names: Vec<&str> = tracked.iter().map(|c| c.camera.as_str()).collect();
    assert_eq!(names, ["cam2", "cam3"]);
    for c in tracked {
        assert_eq!(c.tracks.len(), 5);
        assert!(c.tracks.iter().flatten().all(|t| !t.lost), "{}", c.camera);
    }
    harness.get_by_label("Keypoints of cam3 (5 frames)");
    harness.remove_cursor();
    harness.run_steps(2);
    save_screenshot(&mut harness, "tracking_keypoints.png");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Stereo from one click in the workbench: speckle seen by a calibrated pair, points
/// picked in the left camera proposed in the right one by the subset match of
/// `track points --rig`, where the truth puts them.
#[test]
fn speckle_points_picked_in_one_camera_are_proposed_in_the_other() {
    use oscilens_core::pipeline::scenes::speckle_stereo::{SpeckleStereo, SpeckleStereoOptions};
    use oscilens_core::pipeline::session::{CameraFramesInput, Session, SessionInput};
    let dir = std::env::temp_dir().join(format!("oscilens-gui-speckle-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let setup = SpeckleStereo::new(SpeckleStereoOptions {
        frames: 2,
        ..SpeckleStereoOptions::default()
    })
    .unwrap();
    setup.write(&dir, &oscilens_core::progress::Silent).unwrap();
    // A 4 × 3 spread of the 15 × 12 grid of picks.
    let picks: Vec<usize> = [0, 5, 11]
        .iter()
        .flat_map(|j| [0, 4, 9, 14].map(|i| 15 * j + i))
        .collect();
    let cameras = ["left", "right"]
        .iter()
        .map(|name| CameraFramesInput {
            camera: name.to_string(),
            frames: dir.join(name),
            points_px: if *name == "left" {
                picks
                    .iter()
                    .map(|&k| [setup.picks[k].x, setup.picks[k].y])
                    .collect()
            } else {
                Vec::new()
            },
            corners_px: [[0.0; 2]; 4],
        })
        .collect();
    let path = dir.join("session.json");
    Session {
        input: SessionInput::Frames {
            rig: dir.join("rig.json"),
            cameras,
        },
        ..Session::default()
    }
    .write(&path)
    .unwrap();
    let mut harness = harness();
    let ctx = harness.ctx.clone();
    harness.state_mut().open_session(&ctx, &path);
    wait_for_worker(&mut harness);
    harness.get_by_label("Tracking").click();
    harness.run_steps(3);
    harness.get_by_label("Keypoints").click();
    harness.run_steps(2);
    harness
        .get_by_role_and_label(egui::accesskit::Role::Button, "right")
        .click();
    harness.run_steps(2);
    harness.get_by_label("Propose from left").click();
    harness.run_steps(2);
    let note = format!("{} points proposed from left", picks.len());
    assert_eq!(
        harness.state().tracking.proposal_note.as_deref(),
        Some(note.as_str())
    );
    let SessionInput::Frames { cameras, .. } = &harness.state().session.input else {
        panic!("frames session");
    };
    let truth = setup.truth();
    for (got, &k) in cameras[1].points_px.iter().zip(&picks) {
        let want = setup.cameras[1].project(&truth.get(0, k).unwrap()).unwrap();
        let err = ((got[0] - want.x).powi(2) + (got[1] - want.y).powi(2)).sqrt();
        assert!(err < 0.05, "point {k}: proposed {got:?}, truth {want:?}");
    }
    harness.remove_cursor();
    harness.run_steps(2);
    save_screenshot(&mut harness, "tracking_stereo_points.png");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Renders six views of `board`, picks `menu` in the Calibration tab's board menu,
/// `set` the rest of the board's settings, calibrates, and checks the focal length.
fn calibrates_a_board_chosen_in_the_menu(
    board: oscilens_core::calib::chessboard::Board,
    menu: &str,
    set: impl FnOnce(&mut oscilens_app::gui::calibration::CalibrationPanel),
    screenshot: Option<&str>,
) {
    use oscilens_core::synth::boards::{BoardRenderOptions, BoardTarget, default_camera};
    let dir = std::env::temp_dir().join(format!(
        "oscilens-gui-{}-{}",
        board.kind.name(),
        std::process::id()
    ));
    oscilens_core::pipeline::calibration::write_synthetic_boards(
        &dir,
        &default_camera(),
        &BoardTarget::of(&board),
        &BoardRenderOptions::default(),
        6,
        4,
        &oscilens_core::progress::Silent,
    )
    .unwrap();
    let images: Vec<PathBuf> = (0..6)
        .map(|k| dir.join(format!("view_{k:02}.png")))
        .collect();
    // A ChArUco board is also used where the image shows part of it: the first view
    // loses its left 40 %.
    let charuco = matches!(
        board.kind,
        oscilens_core::calib::chessboard::BoardKind::Charuco(_)
    );
    if charuco {
        let (mut img, _) = oscilens_core::imgproc::read_image(&images[0]).unwrap();
        for y in 0..img.height() {
            for x in 0..img.width() * 2 / 5 {
                img.set(x, y, 100.0);
            }
        }
        oscilens_core::imgproc::write_png(
            &images[0],
            &img,
            oscilens_core::imgproc::BitDepth::Eight,
        )
        .unwrap();
    }
    let mut harness = harness();
    harness.get_by_label("Calibration").click();
    harness.run_steps(2);
    harness.state_mut().calibration.set_images(images);
    harness.get_by_value("chessboard (inner corners)").click();
    harness.run_steps(2);
    harness.get_by_label(menu).click();
    harness.run_steps(2);
    set(&mut harness.state_mut().calibration);
    harness.run_steps(2);
    harness.get_by_label("Detect and calibrate").click();
    harness.run_steps(2);
    wait_for_worker(&mut harness);
    harness.get_by_label(&oscilens_core::pipeline::calibration::found_summary(
        &board,
        6,
        6,
        usize::from(charuco),
    ));
    let run = harness.state().calibration.run.as_ref().expect("a run");
    let k = run.calibration.as_ref().expect("calibrated").intrinsics;
    assert!((k.fx / 530.0 - 1.0).abs() < 1e-3, "fx {}", k.fx);
    if let Some(name) = screenshot {
        harness.run_steps(2);
        save_screenshot(&mut harness, name);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_calibration_tab_calibrates_a_circle_grid_chosen_in_its_board_menu() {
    use oscilens_core::calib::chessboard::{Board, BoardKind, BoardSize};
    let board = Board {
        kind: BoardKind::Circles,
        size: BoardSize { cols: 9, rows: 6 },
        square_mm: 25.0,
    };
    calibrates_a_board_chosen_in_the_menu(board, "circle grid (dots)", |_| {}, None);
}

#[test]
fn the_calibration_tab_calibrates_a_charuco_board_of_its_dictionary_and_marker_size() {
    use oscilens_core::calib::aruco::Dictionary;
    use oscilens_core::calib::chessboard::{Board, BoardKind, BoardSize, CharucoMarkers};
    let dictionary = Dictionary::named("DICT_5X5_100").unwrap();
    let board = Board {
        kind: BoardKind::Charuco(CharucoMarkers {
            dictionary,
            marker_mm: 22.0,
            legacy: false,
        }),
        size: BoardSize { cols: 4, rows: 6 },
        square_mm: 30.0,
    };
    let set = |panel: &mut oscilens_app::gui::calibration::CalibrationPanel| {
        // The tab counts a ChArUco board's squares.
        (panel.cols, panel.rows, panel.square_mm) = (5, 7, 30.0);
        (panel.dictionary, panel.marker_mm) = (dictionary, 22.0);
    };
    calibrates_a_board_chosen_in_the_menu(
        board,
        "ChArUco board (inner corners)",
        set,
        Some("calibration_charuco.png"),
    );
}

#[test]
fn the_calibration_tab_calibrates_a_dot_plate_of_its_markers() {
    use oscilens_core::calib::board::DonutMarkers;
    use oscilens_core::calib::chessboard::{Board, BoardKind, BoardSize};
    let donut = DonutMarkers {
        origin: (3, 2),
        x_marker: 6,
        y_marker: 5,
        white_on_black: false,
    };
    let board = Board {
        kind: BoardKind::DonutDots(donut),
        size: BoardSize { cols: 12, rows: 9 },
        square_mm: 10.0,
    };
    let set = move |panel: &mut oscilens_app::gui::calibration::CalibrationPanel| {
        (panel.cols, panel.rows, panel.square_mm) = (12, 9, 10.0);
        panel.donut = donut;
    };
    calibrates_a_board_chosen_in_the_menu(
        board,
        "dot plate with hollow markers (DIC)",
        set,
        Some("calibration_dot_plate.png"),
    );
}

#[test]
fn the_calibration_tab_calibrates_board_images_and_leaves_views_out() {
    let sample = |side: &str| -> Vec<PathBuf> {
        [1, 2, 3, 4, 5, 6, 7, 8, 9, 11, 12, 13, 14]
            .iter()
            .map(|v| {
                std::env::var_os("OSCILENS_DATA")
                    .map(PathBuf::from)
                    .unwrap_or_else(|| {
                        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/data")
                    })
                    .join(format!("opencv_stereo_chessboard/{side}{v:02}.jpg"))
            })
            .collect()
    };
    let images = sample("left");
    let mut harness = harness();
    harness.get_by_label("Calibration").click();
    harness.run_steps(2);
    harness.state_mut().calibration.set_images(images);
    harness.run_steps(2);
    harness.get_by_label("13 images");
    harness.get_by_label("Detect and calibrate").click();
    harness.run_steps(2);
    wait_for_worker(&mut harness);
    harness.get_by_label("13 of 13 images with a complete 9x6 board");
    let rms = {
        let run = harness.state().calibration.run.as_ref().expect("a run");
        run.calibration.as_ref().expect("calibrated").rms_px
    };
    assert!(rms <= 0.24, "RMS {rms}");
    harness.get_by_label_contains("RMS reprojection error");
    // Leave view 2 out and recalibrate.
    harness.state_mut().calibration.used[1] = false;
    harness.get_by_label("Recalibrate").click();
    harness.run_steps(2);
    wait_for_worker(&mut harness);
    let run = harness.state().calibration.run.as_ref().unwrap();
    assert_eq!(run.excluded, vec![1]);
    assert_eq!(run.calibration.as_ref().unwrap().view_rms_px.len(), 12);
    harness.state_mut().calibration.selected = 3;
    harness.remove_cursor();
    harness.run_steps(3);
    save_screenshot(&mut harness, "calibration.png");
    // Camera 2 and the pair.
    harness.get_by_label("Camera 2 (stereo pair)").click();
    harness.run_steps(2);
    harness
        .state_mut()
        .calibration_right
        .set_images(sample("right"));
    harness.run_steps(2);
    harness.get_by_label("Detect and calibrate").click();
    harness.run_steps(2);
    wait_for_worker(&mut harness);
    harness.get_by_label("Calibrate pair").click();
    harness.run_steps(2);
    wait_for_worker(&mut harness);
    let pair = harness.state().pair.as_ref().expect("a pair run");
    let (stereo, file) = pair.result.as_ref().expect("the pair calibrates");
    assert_eq!(file.pairs, 12, "view 2 of camera 1 stays out of the pair");
    assert!(
        (stereo.baseline_mm.0 - 82.9).abs() <= 0.5,
        "baseline {}",
        stereo.baseline_mm.0
    );
    harness.get_by_label_contains("pair of 12 views");
    harness.remove_cursor();
    harness.run_steps(3);
    save_screenshot(&mut harness, "calibration_stereo.png");
}

#[test]
fn the_recordings_tab_lists_views_and_syncs_recordings() {
    let shared = |p: &str| {
        std::env::var_os("OSCILENS_DATA")
            .map(PathBuf::from)
            .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/data"))
            .join(p)
    };
    let events = shared("events/dvxplorer_320x240.aedat4");
    // Camera B: the same recording 130 µs late.
    let dir = std::env::temp_dir().join(format!("oscilens-gui-recordings-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let late = dir.join("dvxplorer_late.aedat4");
    let options = oscilens_core::pipeline::recordings::ConvertOptions {
        shift_us: 130,
        ..Default::default()
    };
    oscilens_core::pipeline::recordings::convert_events(
        &events,
        &late,
        options,
        &oscilens_core::progress::Silent,
    )
    .unwrap();
    let mut harness = harness();
    harness.get_by_label("Recordings").click();
    harness.run_steps(2);
    harness.state_mut().recordings.open([
        events.clone(),
        late.clone(),
        shared("pyidi/data_showcase.cih"),
    ]);
    let started = Instant::now();
    while harness.state().recordings.busy() {
        assert!(
            started.elapsed() < JOB_TIMEOUT,
            "the summaries did not come"
        );
        std::thread::sleep(Duration::from_millis(20));
        harness.step();
    }
    harness.run_steps(2);
    assert_eq!(
        harness.get_all_by_label("111954 events (55023 ON)").count(),
        2
    );
    harness.get_by_label("640×40 px");
    harness.get_by_label("150 frames/s");
    // The DVXplorer recording at 200 frames/s, 50 % overlap, accumulated.
    {
        let state = harness.state_mut();
        state.recordings.settings.rate_hz = 200.0;
        state.recordings.settings.overlap = 0.5;
        state.recordings.frame = 60;
    }
    harness.run_steps(3);
    harness.get_by_label_contains("t = 0.3100 s");
    harness.state_mut().recordings.sync_pair = (Some(0), Some(1));
    harness.state_mut().recordings.sync_bin_us = 10.0;
    harness.run_steps(2);
    harness.get_by_label("Check sync").click();
    harness.run_steps(1);
    let started = Instant::now();
    while harness.state().recordings.busy() {
        assert!(
            started.elapsed() < JOB_TIMEOUT,
            "the sync check did not finish"
        );
        std::thread::sleep(Duration::from_millis(20));
        harness.step();
    }
    harness.run_steps(3);
    let offset = match &harness.state().recordings.sync {
        Some(Ok(r)) => r.offset_us,
        other => panic!("sync: {:?}", other.as_ref().map(|r| r.as_ref().err())),
    };
    assert!((offset - 130.0).abs() < 20.0, "offset {offset} µs");
    harness.get_by_label_contains("(B lags A)");
    harness.remove_cursor();
    harness.run_steps(3);
    save_screenshot(&mut harness, "recordings.png");
    // The Photron recording in the viewer.
    harness.state_mut().recordings.selected = Some(2);
    harness.state_mut().recordings.frame = 10;
    harness.run_steps(3);
    harness.get_by_label_contains("t = 0.0667 s");
    std::fs::remove_dir_all(dir).unwrap();
}

/// Decodes a PNG file to its RGB pixels and size.
fn png_rgb(path: &std::path::Path) -> (u32, u32, Vec<u8>) {
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let mut pixels = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut pixels).unwrap();
    pixels.truncate(info.buffer_size());
    (info.width, info.height, pixels)
}

#[test]
fn the_results_tabs_show_the_dynamics_and_process_writes_the_same_figures() {
    let mut harness = harness();
    open_demo(&mut harness);
    let dir = screenshots();
    let save = |harness: &mut Harness<'static, OscilensApp>, name: &str| {
        harness.remove_cursor();
        harness.run_steps(2);
        let dark = harness.state().session.view.dark;
        let image = harness.render().expect("wgpu renders headless");
        as_the_window_shows(image, dark)
            .save(dir.join(name))
            .unwrap();
    };
    let dynamics = |harness: &Harness<'static, OscilensApp>| {
        harness
            .state()
            .result
            .as_ref()
            .unwrap()
            .dynamics
            .clone()
            .unwrap()
    };
    let found = dynamics(&harness).result.freq_hz;
    assert!((found / 37.8919 - 1.0).abs() < 1e-3, "{found} Hz");

    // Spectra: the frequency found, the tip's spectrum; a click sets the frequency
    // and runs the dynamics there; "Find it" goes back.
    harness.get_by_label("Spectra").click();
    harness.run_steps(3);
    harness.get_by_label(&format!("Excitation {found:.4} Hz (found)"));
    save(&mut harness, "spectra.png");
    let plot = harness.state().view_rect().unwrap();
    click_at(&mut harness, plot.center() + egui::vec2(0.0, 40.0));
    harness.run_steps(2);
    wait_for_worker(&mut harness);
    let set = harness
        .state()
        .session
        .dynamics
        .freq_hz
        .expect("the click set a frequency");
    assert!(set > 50.0 && set < 500.0, "{set} Hz");
    assert_eq!(dynamics(&harness).result.freq_hz, set);
    harness.get_by_label_contains("Hz (set)");
    harness.get_by_label("Find it").click();
    harness.run_steps(2);
    wait_for_worker(&mut harness);
    assert_eq!(harness.state().session.dynamics.freq_hz, None);
    assert_eq!(dynamics(&harness).result.freq_hz, found);

    // Shapes: mode 1 fitted with its MAC.
    harness.get_by_label("Shapes").click();
    harness.run_steps(3);
    let mac = dynamics(&harness)
        .result
        .modes
        .iter()
        .find(|m| m.axis == 2)
        .unwrap()
        .fit
        .mac;
    assert!(mac >= 0.999, "MAC {mac}");
    let fitted = harness.get_by_label_contains("fitted: mode 1 × ");
    use egui_kittest::kittest::NodeT;
    let text = fitted
        .value()
        .or(fitted.accesskit_node().label())
        .unwrap_or_default();
    assert!(text.contains(&format!("MAC {mac:.6}")), "{text}");
    save(&mut harness, "shapes.png");

    // Comparison: a vibrometer at the tip, 3 ms ahead, from the demo's truth.
    let temp = std::env::temp_dir().join(format!("oscilens-gui-results-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&temp);
    std::fs::create_dir_all(&temp).unwrap();
    let vibrometer = temp.join("vibrometer.csv");
    {
        let (truth, _) = harness
            .state()
            .result
            .as_ref()
            .unwrap()
            .demo
            .clone()
            .unwrap();
        let mut rows = String::from("t_s,tip_mm\n");
        for f in 0..truth.frames() {
            let z = truth.get(f, 28).unwrap().z;
            rows += &format!("{:.7},{z:.6}\n", truth.t_s[f] + 0.003);
        }
        std::fs::write(&vibrometer, rows).unwrap();
    }
    harness.get_by_label("Comparison").click();
    harness.run_steps(2);
    harness.state_mut().results.reference_file = Some(vibrometer.clone());
    harness.state_mut().results.reference_marker = 28;
    harness.state_mut().results.reference_axis = 2;
    harness.run_steps(2);
    harness.get_by_label("Compare").click();
    harness.run_steps(2);
    wait_for_worker(&mut harness);
    let comparison = dynamics(&harness)
        .result
        .reference
        .clone()
        .expect("compared");
    assert!((comparison.comparison.offset_s - 0.003).abs() < 1e-4);
    harness.get_by_label(&format!("{:.4} ms", 1e3 * comparison.comparison.offset_s));
    save(&mut harness, "comparison.png");

    // The 3-D view in the deflection shape.
    harness.get_by_label("3D view").click();
    harness.state_mut().show_shape = true;
    harness.state_mut().view3d.magnification = 8.0;
    harness.state_mut().time_s = 0.006;
    harness.run_steps(3);
    save(&mut harness, "3d_shape.png");

    // The session saved by the workbench, run by `oscilens process`: the same figures.
    let session = temp.join("session.json");
    harness.state_mut().save_session(&session);
    let out = temp.join("results");
    oscilens_process(&session, &out);
    let figures = dynamics(&harness).figures;
    assert_eq!(
        figures.iter().map(|f| f.name).collect::<Vec<_>>(),
        [
            "time_history.png",
            "spectrum.png",
            "shape.png",
            "comparison.png"
        ]
    );
    for f in &figures {
        let (w, h, pixels) = png_rgb(&out.join(f.name));
        assert_eq!((w, h), oscilens_core::dynamics::figures::FIGURE_SIZE);
        let differing = pixels.iter().zip(&f.rgb).filter(|(a, b)| a != b).count();
        assert_eq!(
            differing, 0,
            "{}: {differing} bytes differ from the tab's result",
            f.name
        );
    }

    // File > Export report writes the same files from the workbench.
    let report = temp.join("report");
    let ctx = harness.ctx.clone();
    harness.state_mut().export_report(&ctx, report.clone());
    wait_for_worker(&mut harness);
    for name in [
        "shapes.csv",
        "spectra.csv",
        "report.uff",
        "comparison.png",
        "trajectories.csv",
    ] {
        assert!(
            report.join(name).is_file(),
            "{name}: {:?}",
            harness.state().log
        );
    }
    assert_eq!(
        harness.state().report_dir.as_deref(),
        Some(report.as_path())
    );
}

/// `oscilens process SESSION --out OUT`, which must succeed.
fn oscilens_process(session: &std::path::Path, out: &std::path::Path) {
    let run = std::process::Command::new(env!("CARGO_BIN_EXE_oscilens"))
        .args([
            "process",
            session.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
}

/// A file dropped on the window.
#[derive(Debug)]
struct DroppedPath(PathBuf);

impl egui::DroppedFile for DroppedPath {
    fn path(&self) -> &std::path::Path {
        &self.0
    }
    fn bytes(&self) -> Result<Vec<u8>, String> {
        std::fs::read(&self.0).map_err(|e| e.to_string())
    }
}

fn drop_files(harness: &mut Harness<'static, OscilensApp>, paths: &[PathBuf]) {
    for p in paths {
        harness
            .input_mut()
            .dropped_files
            .push(std::sync::Arc::new(DroppedPath(p.clone())));
    }
    harness.run_steps(2);
}

/// Clicks a button of the flow, scrolled into view first.
fn flow_click(harness: &mut Harness<'static, OscilensApp>, label: &str) {
    harness.get_by_label(label).scroll_to_me();
    harness.run_steps(3);
    harness.get_by_label(label).click();
    harness.run_steps(2);
}

/// The flow's steps 1–3 hold.
fn assert_flow_checked(harness: &Harness<'static, OscilensApp>) {
    let checked = &harness.state().measurement.as_ref().unwrap().checked;
    assert!(matches!(checked, Some(Ok(_))), "{checked:?}");
}

/// Clicks the flow's Run and waits for the result.
fn run_the_flow(
    harness: &mut Harness<'static, OscilensApp>,
) -> oscilens_core::pipeline::session::run::Processed {
    flow_click(harness, "Run: track and reconstruct");
    harness.run_steps(2);
    wait_for_worker(harness);
    harness
        .state()
        .result
        .as_deref()
        .cloned()
        .expect("reconstructed")
}

/// Steps until the flow has read every recording.
fn wait_for_flow(harness: &mut Harness<'static, OscilensApp>) {
    let started = Instant::now();
    while harness
        .state()
        .measurement
        .as_ref()
        .is_some_and(|f| f.busy())
    {
        assert!(started.elapsed() < JOB_TIMEOUT, "the flow did not finish");
        std::thread::sleep(Duration::from_millis(20));
        harness.step();
    }
    harness.run_steps(3);
}

/// What a lab brings: the rendered rig's four cameras as AVI videos, one camera's
/// chessboard images, the other three cameras' camera files.
struct LabFiles {
    rec: oscilens_core::synth::SyntheticRecording,
    videos: Vec<PathBuf>,
    boards: Vec<PathBuf>,
    camera_files: Vec<PathBuf>,
    corners: oscilens_core::pipeline::frames::Corners,
}

fn lab_files(dir: &std::path::Path, frames: usize) -> LabFiles {
    use oscilens_core::frames::FrameSource;
    use oscilens_core::pipeline::calibration::write_synthetic_boards;
    use oscilens_core::pipeline::frames::write_synthetic_frames;
    use oscilens_core::progress::Silent;
    use oscilens_core::synth::boards::{BoardRenderOptions, default_target};
    use oscilens_core::synth::render::RenderOptions;
    use oscilens_core::synth::{SynthOptions, synthesize};
    use oscilens_core::video::avi_writer::AviWriter;

    let mut rec = synthesize(&SynthOptions {
        frames,
        ..SynthOptions::default()
    })
    .unwrap();
    rec.rig.grid.marker_diameter_mm = Some(3.8);
    rec.true_rig.grid.marker_diameter_mm = Some(3.8);
    let render = dir.join("render");
    let corners =
        write_synthetic_frames(&rec, &RenderOptions::default(), &render, &Silent).unwrap();
    let mut videos = Vec::new();
    for c in &rec.rig.cameras {
        let mut source = oscilens_core::frames::open(&render.join(&c.name)).unwrap();
        let path = dir.join(format!("{}.avi", c.name));
        let mut avi = AviWriter::create(&path, source.size(), rec.rig.fps).unwrap();
        for f in 0..source.frames() {
            avi.write(&source.read(f).unwrap()).unwrap();
        }
        avi.finish().unwrap();
        videos.push(path);
    }
    std::fs::remove_dir_all(&render).unwrap();
    let mut cam1 = rec.true_rig.cameras[0].clone();
    cam1.pose = None;
    let truth = write_synthetic_boards(
        &dir.join("boards"),
        &cam1,
        &default_target(),
        &BoardRenderOptions::default(),
        12,
        5,
        &Silent,
    )
    .unwrap();
    let boards = truth
        .views
        .iter()
        .map(|v| dir.join("boards").join(&v.image))
        .collect();
    let camera_files = camera_files(dir, &rec.true_rig.cameras[1..]);
    LabFiles {
        rec,
        videos,
        boards,
        camera_files,
        corners,
    }
}

/// The intrinsics of `cameras` as camera files `<name>_intrinsics.json` in `dir`.
fn camera_files(dir: &std::path::Path, cameras: &[oscilens_core::rig::RigCamera]) -> Vec<PathBuf> {
    use oscilens_core::calib::files::{CameraFile, StdJson};
    cameras
        .iter()
        .map(|c| {
            let path = dir.join(format!("{}_intrinsics.json", c.name));
            let file = CameraFile {
                camera: oscilens_core::rig::RigCamera {
                    pose: None,
                    ..c.clone()
                },
                model: "k1k2p1p2k3".into(),
                rms_px: 0.1,
                std: StdJson {
                    fx: 0.1,
                    fy: 0.1,
                    cx: 0.1,
                    cy: 0.1,
                    dist: [1e-4; 5],
                },
                warnings: Vec::new(),
                views: Vec::new(),
                dot_radius_mm: None,
                residual_pattern: None,
            };
            file.write(&path).unwrap();
            path
        })
        .collect()
}

/// Clicks each camera's four corners (screen positions of the pixels `corners(k)`)
/// on the Tracking tab, camera by camera.
fn click_corners(
    harness: &mut Harness<'static, OscilensApp>,
    names: &[String],
    corners: impl Fn(usize) -> [[f64; 2]; 4],
) {
    for (k, name) in names.iter().enumerate() {
        // The Tracking tab's camera button (the flow's panel names the cameras too).
        if k > 0 {
            harness
                .query_all_by_label(name.as_str())
                .find(|n| {
                    use egui_kittest::kittest::NodeT;
                    n.accesskit_node().role() != egui::accesskit::Role::Label
                })
                .expect("the camera's button")
                .click();
        }
        harness.run_steps(3);
        assert_eq!(harness.state().tracking.camera, k, "{name} shown");
        for [u, v] in corners(k) {
            let pos = harness
                .state()
                .tracking
                .screen_from_pixel(nalgebra::Vector2::new(u, v))
                .expect("frame drawn");
            click_at(harness, pos);
        }
    }
}

/// A 1600 × 900 window (the flow's panel beside the whole frame) with File > New
/// measurement… answered by `folder`.
fn flow_harness(folder: &std::path::Path) -> Harness<'static, OscilensApp> {
    let mut harness = Harness::builder()
        .with_size(egui::vec2(1600.0, 900.0))
        .wgpu_setup(headless_wgpu_setup())
        .build_eframe(|_| OscilensApp::new(false));
    harness
        .state_mut()
        .new_measurement(Some(folder.to_path_buf()));
    harness.run_steps(2);
    harness.get_by_label("1. Cameras and recordings");
    harness
}

/// The flow's world frame against the synthetic rig's: X along a row is the truth's
/// Y, Y between rows the truth's X — the same grid seen from the other side, so Z is
/// the truth's −Z.
fn as_the_truth(t: &oscilens_core::tracks::Trajectories) -> oscilens_core::tracks::Trajectories {
    let mut turned = t.clone();
    for p in turned.positions.iter_mut().flatten() {
        *p = nalgebra::Vector3::new(p.y, p.x, -p.z);
    }
    turned
}

/// Issue 16: File > New measurement through to 3-D trajectories, from the lab's videos,
/// board images and camera files, with the corner clicks made on the frames; errors
/// shown on their step; the session file it leaves runs under `oscilens process` to the
/// same result.
#[test]
fn a_new_measurement_goes_from_videos_to_3d_trajectories_by_clicks() {
    use oscilens_core::evaluate::displacement_rms;
    use oscilens_core::pipeline::session::{Session, SessionInput};
    let dir = std::env::temp_dir().join(format!("oscilens-gui-flow-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let lab = lab_files(&dir, 6);
    let folder = dir.join("measurement");
    let mut harness = flow_harness(&folder);
    // A recording that does not open: a clear message on step 1.
    let broken = dir.join("broken.avi");
    std::fs::write(&broken, b"RIFF\x04\x00\x00\x00AVI ").unwrap();
    drop_files(&mut harness, std::slice::from_ref(&broken));
    wait_for_flow(&mut harness);
    harness.get_by_label_contains("cam1: the recording does not open");
    harness.get_by_label("Remove").click();
    harness.run_steps(2);
    // The four videos, dropped on the window.
    drop_files(&mut harness, &lab.videos);
    wait_for_flow(&mut harness);
    assert_eq!(
        harness
            .query_all_by_label_contains("frames, 640×480 px, 8 bit, 6 frames")
            .count(),
        4
    );
    // Each recording's first frame, under its summary.
    harness
        .query_all_by_label_contains("frames, 640×480 px, 8 bit, 6 frames")
        .next()
        .unwrap()
        .click();
    harness.run_steps(3);
    harness.get_by_label("cam1: first frame");
    save_screenshot(&mut harness, "measurement_recordings.png");
    // Step 2: cam1 from the Calibration tab's boards, the others from camera files.
    harness.get_by_label_contains("cam1: no intrinsics");
    harness.get_by_label("Calibration").click();
    harness.run_steps(2);
    harness
        .state_mut()
        .calibration
        .set_images(lab.boards.clone());
    harness.run_steps(2);
    harness.get_by_label("Detect and calibrate").click();
    harness.run_steps(2);
    wait_for_worker(&mut harness);
    harness
        .query_all_by_label("From the Calibration tab")
        .next()
        .expect("cam1's button")
        .click();
    harness.run_steps(2);
    // Intrinsics of the wrong image size: a message that names the camera.
    let wrong = dir.join("wrong_size.json");
    let mut file: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&lab.camera_files[0]).unwrap()).unwrap();
    file["width"] = 1280.into();
    std::fs::write(&wrong, file.to_string()).unwrap();
    let mut files = vec![wrong];
    files.extend_from_slice(&lab.camera_files[1..]);
    drop_files(&mut harness, &files);
    wait_for_flow(&mut harness);
    harness.get_by_label_contains("cam2: the intrinsics are for 1280×480 px images");
    harness.state_mut().session.plan.as_mut().unwrap().cameras[1].calibration = None;
    harness.run_steps(2);
    drop_files(&mut harness, &lab.camera_files[..1]);
    wait_for_flow(&mut harness);
    save_screenshot(&mut harness, "measurement_calibration.png");
    // Step 3: the default target is the rig's 10 × 3 grid; the drawing numbers the
    // corners in click order.
    harness.get_by_label("Click order: 1 = marker 0, 2 = marker 2, 3 = marker 29, 4 = marker 27");
    harness.get_by_label("Dark markers on a light face");
    save_screenshot(&mut harness, "measurement_target.png");
    // Step 4: the clicks, on the Tracking tab; a run before them says what is missing.
    flow_click(&mut harness, "Run: track and reconstruct");
    harness.run_steps(2);
    harness.get_by_label_contains("cam1: the four corners are not clicked yet");
    // Corners on one line: the clicks do not fit the grid, said on step 4.
    if let SessionInput::Frames { cameras, .. } = &mut harness.state_mut().session.input {
        for c in cameras.iter_mut() {
            c.corners_px = [
                [100.0, 200.0],
                [200.0, 200.0],
                [300.0, 200.0],
                [400.0, 200.0],
            ];
        }
    }
    flow_click(&mut harness, "Run: track and reconstruct");
    harness.get_by_label_contains("cam1: the clicks do not fit the 10×3 grid");
    flow_click(&mut harness, "Click on the frames (Tracking tab)");
    harness.run_steps(3);
    let names: Vec<String> = lab.rec.rig.cameras.iter().map(|c| c.name.clone()).collect();
    click_corners(&mut harness, &names, |k| lab.corners.cameras[&names[k]]);
    harness.run_steps(2);
    assert!(
        harness
            .query_by_label_contains("the four corners are not clicked yet")
            .is_none(),
        "the clicks' message stays after they are made"
    );
    save_screenshot(&mut harness, "measurement_clicks.png");
    assert!(
        harness
            .state()
            .session
            .input
            .cameras_without_clicks()
            .is_empty()
    );
    // Step 5 (frame cameras on one clock: no offset) and 6: run.
    let result = run_the_flow(&mut harness);
    assert_eq!(result.reconstruction.trajectories.markers, 30);
    let turned = as_the_truth(&result.reconstruction.trajectories);
    let rms = |t: &oscilens_core::tracks::Trajectories| {
        let e = displacement_rms(t, &lab.rec.truth, None);
        let n = e.len() as f64;
        [0, 1, 2].map(|a| (e.iter().map(|x| x[a] * x[a]).sum::<f64>() / n).sqrt())
    };
    let flow = rms(&turned);
    let tracks = &result.tracking.as_ref().expect("grid tracks").tracks;
    let direct = oscilens_core::pipeline::reconstruct(
        &lab.rec.rig,
        tracks,
        &Default::default(),
        &oscilens_core::progress::Silent,
    )
    .unwrap();
    let reference = rms(&direct.trajectories);
    println!(
        "displacement RMS per axis (mm): flow {flow:.4?}, reconstruct on the same tracks {reference:.4?}"
    );
    let norm = |e: [f64; 3]| e.iter().map(|v| v * v).sum::<f64>().sqrt();
    assert!(
        norm(flow) <= 1.5 * norm(reference),
        "{flow:?} vs {reference:?}"
    );
    harness.state_mut().tab = Tab::View3d;
    harness.remove_cursor();
    harness.run_steps(3);
    save_screenshot(&mut harness, "measurement_result.png");
    // The session file the flow wrote as it went, under `oscilens process`.
    let session_path = folder.join("session.json");
    let session = Session::read(&session_path).unwrap();
    assert!(matches!(session.input, SessionInput::Frames { .. }) && session.plan.is_some());
    let out = dir.join("processed");
    oscilens_process(&session_path, &out);
    let written =
        oscilens_core::tracks::Trajectories::read_all(&out.join("trajectories.csv")).unwrap();
    let shown = &result.reconstruction.trajectories;
    for (a, b) in written.positions.iter().zip(&shown.positions) {
        let (a, b) = (a.expect("written"), b.expect("shown"));
        assert!((a - b).norm() < 1e-5, "{a:?} vs {b:?}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Issue 16, event cameras: four simulated event cameras of the mode-2 rig (0.1 s,
/// their clocks 0, +130, −70 and +250 µs apart) and their camera files dropped on the
/// flow; the corners clicked on each recording's first frame made from events; the
/// lags found by the sync button (the steady 237 Hz vibration repeats its correlation
/// every half period: the lags nearest zero, with the note that says so); the moment
/// tracker at 1600 samples/s. Transverse displacement RMS within 0.05 mm of the truth
/// for every marker seen, as `track events` reaches.
#[test]
fn a_new_measurement_with_event_cameras_finds_the_lags_and_tracks_by_moments() {
    use oscilens_core::evaluate::displacement_rms;
    use oscilens_core::pipeline::recordings::write_synthetic_events;
    use oscilens_core::pipeline::session::{EventTracker, Session, SessionInput};
    use oscilens_core::synth::events::EventSimOptions;
    use oscilens_core::synth::{Preset, SynthOptions, synthesize};
    use oscilens_core::track::grid::corner_markers;
    let dir = std::env::temp_dir().join(format!("oscilens-gui-events-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let offsets = [0.0, 130.0, -70.0, 250.0];
    let rec = synthesize(&SynthOptions {
        preset: Preset::BeamMode2,
        frames: 2,
        ..SynthOptions::default()
    })
    .unwrap();
    let sim = EventSimOptions {
        duration_s: 0.1,
        clock_offsets_us: offsets.to_vec(),
        ..EventSimOptions::default()
    };
    let simulated = dir.join("simulated");
    std::fs::create_dir_all(&simulated).unwrap();
    write_synthetic_events(&rec, &sim, &simulated, &oscilens_core::progress::Silent).unwrap();
    let names: Vec<String> = rec.rig.cameras.iter().map(|c| c.name.clone()).collect();
    let recordings: Vec<PathBuf> = names
        .iter()
        .map(|n| simulated.join(format!("{n}.aedat4")))
        .collect();
    let files = camera_files(&dir, &rec.true_rig.cameras);
    let folder = dir.join("measurement");
    let mut harness = flow_harness(&folder);
    drop_files(&mut harness, &recordings);
    wait_for_flow(&mut harness);
    assert_eq!(
        harness
            .query_all_by_label_contains("events, 640×480 px")
            .count(),
        4
    );
    drop_files(&mut harness, &files);
    wait_for_flow(&mut harness);
    harness.get_by_label("Event tracker:");
    harness.state_mut().session.plan.as_mut().unwrap().tracker = match EventTracker::default() {
        EventTracker::Moments {
            margin_px,
            drift_window_s,
            threshold,
            ..
        } => EventTracker::Moments {
            rate_hz: 1600.0,
            margin_px,
            drift_window_s,
            threshold,
        },
        other => other,
    };
    harness.run_steps(2);
    // The corners, clicked where the markers are at each camera's time 0 within half a
    // pixel (a person zoomed in: frames made from events are not snapped on).
    flow_click(&mut harness, "Click on the frames (Tracking tab)");
    harness.run_steps(3);
    harness.get_by_label_contains("Frame made from events: clicks are not snapped");
    let misses = [[0.4, -0.3], [-0.5, 0.2], [0.3, 0.5], [-0.2, -0.4]];
    click_corners(&mut harness, &names, |k| {
        let cam = rec.true_rig.cameras[k].camera().unwrap();
        let t = -offsets[k] * 1e-6;
        let mut i = 0;
        corner_markers(&rec.rig.grid).map(|j| {
            let p = cam.project(&rec.motion.position(j, t)).unwrap();
            let [du, dv] = misses[(i + k) % 4];
            i += 1;
            [p.x + du, p.y + dv]
        })
    });
    // Step 5: the sync button.
    flow_click(&mut harness, "Find the lags (sync check)");
    wait_for_flow(&mut harness);
    let SessionInput::Events { cameras, .. } = &harness.state().session.input else {
        panic!("an event session");
    };
    let lags: Vec<f64> = cameras.iter().map(|c| c.lag_us).collect();
    println!("lags by the sync button (µs): {lags:.1?}, truth {offsets:?}");
    for (lag, truth) in lags.iter().zip(offsets) {
        assert!((lag - truth).abs() <= 5.0, "{lags:?}");
    }
    harness.get_by_label_contains("cam2: the correlation repeats every");
    save_screenshot(&mut harness, "measurement_sync.png");
    // Step 6: run.
    flow_click(&mut harness, "Run: track and reconstruct");
    harness.run_steps(2);
    wait_for_worker(&mut harness);
    if let Some(e) = &harness.state().measurement.as_ref().unwrap().run_error {
        panic!("the run failed: {e}");
    }
    let result = harness
        .state()
        .result
        .as_deref()
        .cloned()
        .expect("reconstructed");
    let found = as_the_truth(&result.reconstruction.trajectories);
    let markers = rec.motion.markers();
    let mut truth = oscilens_core::tracks::Trajectories::new(found.t_s.clone(), markers);
    for (f, &t) in found.t_s.iter().enumerate() {
        for j in 0..markers {
            truth.positions[f * markers + j] = Some(rec.motion.position(j, t));
        }
    }
    let errors = displacement_rms(&found, &truth, None);
    let seen: Vec<&[f64; 3]> = errors.iter().filter(|e| e[2].is_finite()).collect();
    let worst = [0, 1, 2].map(|a| seen.iter().map(|e| e[a]).fold(0.0, f64::max));
    println!(
        "{} of {markers} markers in 3-D, {} samples; displacement RMS worst marker (mm): {worst:.4?}",
        seen.len(),
        found.frames()
    );
    assert!(seen.len() >= 20, "{} markers", seen.len());
    assert!(worst[2] <= 0.05, "transverse displacement RMS {worst:?} mm");
    // The session file holds the lags and the tracker.
    let session = Session::read(&folder.join("session.json")).unwrap();
    let SessionInput::Events {
        cameras, tracker, ..
    } = &session.input
    else {
        panic!("an event session file");
    };
    assert_eq!(cameras.iter().map(|c| c.lag_us).collect::<Vec<_>>(), lags);
    assert!(matches!(tracker, EventTracker::Moments { rate_hz, .. } if *rate_hz == 1600.0));
    assert_eq!(session.settings.reference, "mean");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The welcome panel's demo button `label` clicked: its recordings written on the
/// worker, then its session run.
fn open_scene_demo(label: &str) -> Harness<'static, OscilensApp> {
    let mut harness = harness();
    harness.get_by_label(label).click();
    harness.run_steps(2);
    wait_for_worker(&mut harness);
    wait_for_worker(&mut harness);
    harness
}

/// The rigid-body demo (`core::pipeline::scenes::rigid`, 90 rendered frames of two
/// cameras) from the welcome panel: its recordings written, its keypoint session
/// tracked, triangulated and fitted on the worker; the Motion tab shows the 6-DOF
/// with σ bands and the fit's residual (screenshots/motion_rigid_body.png).
#[test]
fn the_rigid_body_demo_shows_its_six_dof_with_sigma_bands() {
    let mut harness = open_scene_demo("Open the rigid-body demo");
    let state = harness.state();
    let rigid = state
        .result
        .as_ref()
        .and_then(|p| p.rigid.clone())
        .unwrap_or_else(|| Err(format!("no result; log: {:?}", state.log)))
        .unwrap();
    assert_eq!(rigid.poses.iter().flatten().count(), 90);
    assert_eq!(state.tab, Tab::Motion);
    harness.get_by_label_contains("Rigid body of 16 markers: 90 frames posed, from frame 0");
    harness.get_by_label("tx ±2σ");
    harness.get_by_label("rigid fit RMS");
    save_screenshot(&mut harness, "motion_rigid_body.png");
}

/// The moving-platform demo (`core::pipeline::scenes::platform`: four cameras' rendered
/// frames, one camera 7.3 ms late, every camera's claps): the Motion tab shows the
/// platform's motion beside the wall point's compensated displacement, and the
/// cameras' sound aligned by the offsets found (screenshots/motion_platform.png).
#[test]
fn the_moving_platform_demo_shows_the_compensation_and_the_aligned_sound() {
    let mut harness = open_scene_demo("Open the moving-platform demo");
    let state = harness.state();
    let result = state
        .result
        .as_ref()
        .unwrap_or_else(|| panic!("no result; log: {:?}", state.log));
    let audio = result.audio.as_ref().unwrap();
    let late = audio.cameras.iter().find(|c| c.camera == "roi_r").unwrap();
    assert!(
        (late.clock_offset_us - 7300.0).abs() < 100.0,
        "{}",
        late.clock_offset_us
    );
    assert_eq!(
        result
            .platform
            .as_ref()
            .unwrap()
            .compensated
            .platform
            .iter()
            .flatten()
            .count(),
        120
    );
    harness.get_by_label_contains("Moving platform: 120 of 120 frames with a global frame");
    harness.get_by_label_contains("Audio sync on ref_l's clock: ref_r");
    // The legend names the late camera with its offset and match.
    harness.get_by_label_contains("roi_r +7296.9 µs, match 0.51");
    save_screenshot(&mut harness, "motion_platform.png");
    // The 3D view draws the ROI pair's cameras in the points' (global) frame: each
    // looks at the wall's points, within its field of view.
    let scene = harness.state().scene.as_ref().expect("a scene");
    let centre = scene.centre();
    for c in &scene.cameras {
        let towards = (centre - c.centre).normalize();
        let axis = c.world_from_cam * nalgebra::Vector3::z();
        let off = towards.dot(&axis).clamp(-1.0, 1.0).acos();
        let half_fov = c.half_fov_tan[0].max(c.half_fov_tan[1]).atan();
        assert!(
            off < half_fov,
            "{}: the points are {:.1}° off its axis, beyond its {:.1}° half field of view",
            c.name,
            off.to_degrees(),
            half_fov.to_degrees()
        );
    }
}

/// The stereo-camera target demo (`core::pipeline::scenes::binocular`: 2 s of a
/// side-by-side MJPEG AVI, the laser's record): its session tracks the marker in both
/// views and triangulates it on the worker; the Comparison tab shows the camera's X
/// beside the laser's (screenshots/comparison_binocular.png).
#[test]
fn the_stereo_camera_demo_compares_the_marker_with_the_laser() {
    let mut harness = open_scene_demo("Open the stereo-camera target demo");
    let state = harness.state();
    let result = state
        .result
        .as_ref()
        .unwrap_or_else(|| panic!("no result; log: {:?}", state.log));
    let dynamics = result.dynamics.as_ref().unwrap();
    let reference = dynamics.result.reference.as_ref().unwrap();
    assert!(
        reference.comparison.rmse < 0.0077,
        "{:?}",
        reference.comparison
    );
    assert!((dynamics.result.freq_hz - 5.0).abs() < 0.05);
    assert_eq!(state.tab, Tab::Comparison);
    harness.get_by_label_contains("Input: one target seen by a stereo camera");
    save_screenshot(&mut harness, "comparison_binocular.png");
}

/// The new-measurement flow's moving-platform workflow on the platform scene's
/// recordings (`core::pipeline::scenes::platform`, four cameras' frame folders with a
/// WAV beside each, two stereo files, pair.json): the workflow chosen, the recordings
/// and stereo files dropped, the frame rate and the pair.json entered, audio sync
/// ticked; the steps check; the points picked (the scene's true pixels, put in as the
/// Tracking tab's picks would be); Run gives the platform's compensation with the
/// late camera's offset found by its claps (screenshots/measurement_platform.png).
#[test]
fn a_new_measurement_of_a_moving_platform_runs_from_the_flow() {
    use oscilens_core::pipeline::scenes::platform::{PlatformScene, write_platform_scene};
    use oscilens_core::pipeline::session::SessionInput;
    let dir = std::env::temp_dir().join(format!("oscilens-gui-platform-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let lab = dir.join("lab");
    let scene = write_platform_scene(
        &lab,
        PlatformScene {
            frames: 90,
            late_s: 0.0073,
        },
    )
    .unwrap();
    let mut harness = flow_harness(&dir.join("measurement"));
    flow_click(&mut harness, "Moving platform (two stereo pairs)");
    let recordings: Vec<PathBuf> = ["ref_l", "ref_r", "roi_l", "roi_r"]
        .iter()
        .map(|n| lab.join(n))
        .collect();
    drop_files(&mut harness, &recordings);
    wait_for_flow(&mut harness);
    drop_files(
        &mut harness,
        &[lab.join("ref_stereo.json"), lab.join("roi_stereo.json")],
    );
    wait_for_flow(&mut harness);
    harness.get_by_label_contains("the recordings hold no frame rate");
    {
        let plan = harness.state_mut().session.plan.as_mut().unwrap();
        plan.fps = Some(60.0);
    }
    harness.run_steps(3);
    harness.get_by_label_contains("the ROI-to-REF transform: pick the pair.json");
    if let Some(plan) = harness.state_mut().session.plan.as_mut()
        && let oscilens_core::pipeline::plan::Workflow::MovingPlatform { pair } = &mut plan.workflow
    {
        *pair = Some(lab.join("pair.json"));
    }
    harness.run_steps(3);
    flow_click(
        &mut harness,
        "Synchronise by the cameras' sound (claps at the start)",
    );
    harness.run_steps(3);
    assert_flow_checked(&harness);
    assert!(harness.state().session.settings.audio.is_some());
    save_screenshot(&mut harness, "measurement_platform.png");
    // The picks, as the Tracking tab makes them (one pair at a time).
    let SessionInput::Platform(picked) = scene.input else {
        panic!("a platform scene");
    };
    if let SessionInput::Platform(p) = &mut harness.state_mut().session.input {
        for (to, from) in p
            .reference
            .cameras
            .iter_mut()
            .zip(&picked.reference.cameras)
        {
            to.points_px = from.points_px.clone();
        }
        for (to, from) in p.roi.cameras.iter_mut().zip(&picked.roi.cameras) {
            to.points_px = from.points_px.clone();
        }
    }
    flow_click(&mut harness, "Click on the frames (Tracking tab)");
    harness.run_steps(3);
    harness
        .get_by_label("ROI pair: the structure's points")
        .click();
    harness.run_steps(3);
    flow_click(&mut harness, "Run: track and reconstruct");
    wait_for_worker(&mut harness);
    let state = harness.state();
    let result = state
        .result
        .as_ref()
        .unwrap_or_else(|| panic!("no result; log: {:?}", state.log));
    let platform = result.platform.as_ref().expect("the platform's outcome");
    assert_eq!(platform.compensated.platform.iter().flatten().count(), 90);
    let late = &result.audio.as_ref().unwrap().cameras[3];
    assert_eq!(late.camera, "cam4");
    assert!(
        (late.clock_offset_us - 7300.0).abs() < 100.0,
        "{}",
        late.clock_offset_us
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The flow's rigid-body workflow: chosen by its radio button, it asks for the body's
/// markers and the reference pose, and the plan (stored in the session) says so.
#[test]
fn the_flow_offers_the_rigid_body_workflow_with_its_markers() {
    use oscilens_core::pipeline::plan::Workflow;
    let dir = std::env::temp_dir().join(format!("oscilens-gui-rigid-flow-{}", std::process::id()));
    let mut harness = flow_harness(&dir);
    flow_click(&mut harness, "Rigid body (6-DOF, two or more cameras)");
    harness.get_by_label("Markers on the body:");
    let plan = harness.state().session.plan.clone().unwrap();
    assert!(matches!(plan.workflow, Workflow::RigidBody { ref markers, .. } if markers.is_empty()));
    flow_click(&mut harness, "Displacements (3-D trajectories)");
    assert!(harness.query_by_label("Markers on the body:").is_none());
    let _ = std::fs::remove_dir_all(&dir);
}

/// The new-measurement flow's single-target workflow on the stereo camera's scene
/// (`core::pipeline::scenes::binocular`, 1 s of a side-by-side MJPEG AVI and its
/// stereo file): the workflow chosen, the recording and the stereo file dropped, the
/// steps check (the views are `stereo.avi#left` / `#right`); the marker picked in each
/// view 1.5 px off its true centre, the region's preview snapping it back; the
/// magnification previewed beside the original; Run gives the marker's 3-D history
/// against the truth (screenshots/measurement_single_target*.png).
#[test]
fn a_new_measurement_of_a_single_target_runs_from_the_flow() {
    use oscilens_core::pipeline::binocular::{Magnification, MagnifyMethod};
    use oscilens_core::pipeline::plan::Workflow;
    use oscilens_core::pipeline::scenes::binocular::{BinocularScene, write_binocular_scene};
    use oscilens_core::pipeline::session::SessionInput;
    let dir = std::env::temp_dir().join(format!("oscilens-gui-target-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let scene = BinocularScene {
        seconds: 1.0,
        ..BinocularScene::default()
    };
    let files =
        write_binocular_scene(&dir.join("lab"), scene, &oscilens_core::progress::Silent).unwrap();
    let mut harness = flow_harness(&dir.join("measurement"));
    flow_click(&mut harness, "Single target (stereo camera)");
    drop_files(&mut harness, std::slice::from_ref(&files.recording));
    wait_for_flow(&mut harness);
    drop_files(&mut harness, std::slice::from_ref(&files.stereo));
    wait_for_flow(&mut harness);
    assert_flow_checked(&harness);
    harness.get_by_label_contains("to pick: left, right");
    // The picks, as clicks on the first frames make them (1.5 px off).
    if let SessionInput::Target(t) = &mut harness.state_mut().session.input {
        assert!(
            t.left
                .recording
                .to_string_lossy()
                .ends_with("stereo.avi#left")
        );
        assert!(
            t.right
                .recording
                .to_string_lossy()
                .ends_with("stereo.avi#right")
        );
        for (view, truth) in [&mut t.left, &mut t.right].into_iter().zip(files.first_px) {
            view.at_px = [truth.x + 1.5, truth.y - 1.0];
        }
    } else {
        panic!("{:?}", harness.state().session.input);
    }
    wait_for_flow(&mut harness);
    // Each view's preview: the marker's centroid within 0.1 px of the truth.
    for (name, truth) in ["left", "right"].into_iter().zip(files.first_px) {
        let label = {
            use egui_kittest::kittest::NodeT;
            harness
                .get_by_label_contains(&format!("{name}: marker at ("))
                .accesskit_node()
                .value()
                .unwrap_or_default()
                .to_string()
        };
        let numbers: Vec<f64> = label
            .split(['(', ',', ')'])
            .filter_map(|t| t.trim().parse().ok())
            .collect();
        assert!(numbers.len() >= 2, "{label}");
        assert!(
            (numbers[0] - truth.x).abs() < 0.1 && (numbers[1] - truth.y).abs() < 0.1,
            "{label} against {truth}"
        );
    }
    harness.get_by_label("4. Clicks").scroll_to_me();
    harness.run_steps(3);
    save_screenshot(&mut harness, "measurement_single_target.png");
    // The magnification, previewed beside the original.
    if let Some(plan) = harness.state_mut().session.plan.as_mut()
        && let Workflow::SingleTarget { settings, .. } = &mut plan.workflow
    {
        settings.magnify = Some(Magnification {
            method: MagnifyMethod::Linear,
            alpha: 3.0,
            band_hz: (3.0, 8.0),
        });
    }
    harness.run_steps(3);
    flow_click(
        &mut harness,
        "Preview the magnification (left view, first 2 s)",
    );
    wait_for_flow(&mut harness);
    harness.get_by_label("magnified ×4.0").scroll_to_me();
    harness.run_steps(3);
    save_screenshot(&mut harness, "measurement_single_target_magnified.png");
    if let Some(plan) = harness.state_mut().session.plan.as_mut()
        && let Workflow::SingleTarget { settings, .. } = &mut plan.workflow
    {
        settings.magnify = None;
    }
    harness.run_steps(3);
    flow_click(&mut harness, "Run: track and reconstruct");
    wait_for_worker(&mut harness);
    let state = harness.state();
    let result = state
        .result
        .as_ref()
        .unwrap_or_else(|| panic!("no result; log: {:?}", state.log));
    let traj = &result.reconstruction.trajectories;
    assert_eq!(traj.frames(), 60);
    let x: Vec<f64> = (0..60).map(|f| traj.get(f, 0).unwrap().x).collect();
    let truth: Vec<f64> = (0..60).map(|f| files.truth.get(f, 0).unwrap().x).collect();
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let (mx, mt) = (mean(&x), mean(&truth));
    let rmse = (x
        .iter()
        .zip(&truth)
        .map(|(a, b)| ((a - mx) - (b - mt)).powi(2))
        .sum::<f64>()
        / 60.0)
        .sqrt();
    println!("single target from the flow: X RMSE against the truth {rmse:.4} mm");
    assert!(rmse < 0.005, "RMSE against the truth {rmse} mm");
    // The marker vibrates along X, shown first (Z, depth, is the noisiest: an 18 mm
    // baseline).
    assert_eq!(harness.state().plot.axes, [true, false, false]);
    harness.get_by_label("Time histories").click();
    harness.run_steps(3);
    save_screenshot(&mut harness, "measurement_single_target_result.png");
    std::fs::remove_dir_all(&dir).unwrap();
}
