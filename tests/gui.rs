//! UI tests of the workbench, driven through egui_kittest and its accessibility tree,
//! rendered headless with wgpu (Mesa's llvmpipe where there is no GPU). The snapshot
//! test writes the PNGs shown in the README to `screenshots/`.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;
use oscilens_app::gui::{OscilensApp, Tab};

/// Longest wait for the worker to finish the demo reconstruction.
const JOB_TIMEOUT: Duration = Duration::from_secs(120);
const WINDOW: egui::Vec2 = egui::vec2(1280.0, 800.0);

fn harness() -> Harness<'static, OscilensApp> {
    Harness::builder().with_size(WINDOW).wgpu().build_ui_state(
        |ui, app: &mut OscilensApp| app.ui(ui),
        OscilensApp::new(true),
    )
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
    harness.state_mut().save_session(&path);
    assert!(path.is_file());

    let mut reopened = self::harness();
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
    let dir = screenshots();
    std::fs::create_dir_all(&dir).unwrap();
    let image = harness.render().expect("wgpu renders headless");
    image.save(dir.join("3d_view.png")).unwrap();

    harness.state_mut().tab = Tab::TimeHistories;
    harness.state_mut().plot.axes = [true, false, true];
    harness.run_steps(3);
    harness
        .render()
        .unwrap()
        .save(dir.join("time_histories.png"))
        .unwrap();

    harness.state_mut().tab = Tab::Log;
    harness.run_steps(3);
    harness.render().unwrap().save(dir.join("log.png")).unwrap();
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
