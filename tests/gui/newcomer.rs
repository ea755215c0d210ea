//! Issue 29: the workbench as a newcomer meets it at 1280 × 800 with no system file
//! dialog: File > New measurement… through the in-app chooser and typed paths to 3-D
//! trajectories and an exported report, everything the user reads inside the window.

use std::path::Path;

use egui::{Key, Modifiers, Rect};
use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;
use oscilens_app::gui::{OscilensApp, Tab, chooser, headless_wgpu_setup};

use super::{
    WINDOW, click_corners, flow_click, lab_files, run_the_flow, save_screenshot, wait_for_flow,
    wait_for_worker,
};

/// The window at 1280 × 800 with the in-app chooser (as on a PC without an XDG portal
/// or zenity).
fn newcomer_harness() -> Harness<'static, OscilensApp> {
    let harness = Harness::builder()
        .with_size(WINDOW)
        .wgpu_setup(headless_wgpu_setup())
        .build_eframe(|_| OscilensApp::new(false));
    chooser::set_system_dialogs(&harness.ctx, false);
    harness
}

/// Opens menu `menu` and clicks its item `item`, as the user does.
fn menu_item(harness: &mut Harness<'static, OscilensApp>, menu: &str, item: &str) {
    harness.get_by_label(menu).click();
    harness.run_steps(2);
    // An item with a shortcut is named with it ("Open… Ctrl+O").
    match harness.query_by_label(item) {
        Some(node) => node.click(),
        None => harness
            .query_all_by_label_contains(item)
            .find(|n| {
                use egui_kittest::kittest::NodeT;
                n.accesskit_node()
                    .label()
                    .is_some_and(|l| l.starts_with(item) && l.contains("Ctrl"))
            })
            .unwrap_or_else(|| panic!("the menu item {item:?}"))
            .click(),
    }
    harness.run_steps(3);
}

/// Types `text` into the field labelled `label`, replacing what it held, one character
/// per frame (`per_char`) or at once, then presses Enter.
fn type_into(harness: &mut Harness<'static, OscilensApp>, label: &str, text: &str, per_char: bool) {
    harness.get_by_label(label).scroll_to_me();
    harness.run_steps(2);
    harness.get_by_label(label).focus();
    harness.run_steps(1);
    harness.key_press_modifiers(Modifiers::COMMAND, Key::A);
    harness.run_steps(1);
    if per_char {
        for c in text.chars() {
            harness.get_by_label(label).type_text(&c.to_string());
            harness.run_steps(1);
        }
    } else {
        harness.get_by_label(label).type_text(text);
        harness.run_steps(1);
    }
    harness.key_press(Key::Enter);
    harness.run_steps(3);
}

/// Answers the in-app chooser: the path typed (Enter), then the button `ok`.
fn choose(harness: &mut Harness<'static, OscilensApp>, path: &Path, ok: &str) {
    assert!(chooser::is_open(&harness.ctx), "the in-app chooser is open");
    type_into(harness, "Path:", &path.display().to_string(), false);
    harness.get_by_label(ok).click();
    harness.run_steps(3);
    assert!(!chooser::is_open(&harness.ctx), "the chooser closed");
}

/// The node labelled `label` (exactly, or containing it) lies inside the window.
fn assert_inside(harness: &mut Harness<'static, OscilensApp>, label: &str) {
    let window = Rect::from_min_size(egui::Pos2::ZERO, WINDOW);
    let node = harness
        .query_all_by_label(label)
        .next()
        .or_else(|| harness.query_all_by_label_contains(label).next())
        .unwrap_or_else(|| panic!("{label:?} is shown"));
    let rect = node.rect();
    if !window.contains_rect(rect.shrink(0.5)) {
        let shot = std::env::temp_dir().join("oscilens_not_inside.png");
        if let Ok(image) = harness.render() {
            let _ = image.save(&shot);
        }
        panic!(
            "{label:?} at {rect:?} is not inside the {WINDOW:?} window (see {})",
            shot.display()
        );
    }
}

#[test]
fn a_newcomer_measures_at_1280_by_800_with_the_in_app_chooser_only() {
    let dir = std::env::temp_dir().join(format!("oscilens-gui-newcomer-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let lab = lab_files(&dir, 32);
    let mut harness = newcomer_harness();
    // File > New measurement… opens the flow at once; its folder is the first field.
    menu_item(&mut harness, "File", "New measurement…");
    harness.get_by_label("1. Cameras and recordings");
    harness.get_by_label_contains("choose the measurement's folder");
    harness
        .get_by_label("Choose the measurement's folder")
        .click();
    harness.run_steps(3);
    let folder = dir.join("measurement");
    choose(&mut harness, &folder, "Choose this folder");
    assert_eq!(
        harness
            .state()
            .measurement
            .as_ref()
            .unwrap()
            .folder
            .as_deref(),
        Some(folder.as_path())
    );
    // Four cameras: the first recording typed character by character, the others
    // through the chooser.
    for _ in 0..4 {
        harness.get_by_label("Add camera").click();
        harness.run_steps(2);
    }
    let typed = lab.videos[0].display().to_string();
    type_into(&mut harness, "cam1 recording", &typed, true);
    assert_eq!(
        harness.state().session.plan.as_ref().unwrap().cameras[0]
            .recording
            .as_deref(),
        Some(lab.videos[0].as_path()),
        "the typed path is kept whole"
    );
    for (k, video) in lab.videos.iter().enumerate().skip(1).take(2) {
        harness
            .get_by_label(&format!("Choose cam{}'s recording", k + 1))
            .click();
        harness.run_steps(3);
        choose(&mut harness, video, "Open");
    }
    // cam4's recording dropped on its field: that camera's, not a fifth one.
    let field = harness.get_by_label("cam4 recording").rect();
    harness.hover_at(field.center());
    harness.run_steps(1);
    super::drop_files(&mut harness, &lab.videos[3..]);
    let cameras = &harness.state().session.plan.as_ref().unwrap().cameras;
    assert_eq!(cameras.len(), 4, "no camera added by the drop");
    assert_eq!(
        cameras[3].recording.as_deref(),
        Some(lab.videos[3].as_path())
    );
    wait_for_flow(&mut harness);
    assert_eq!(
        harness
            .query_all_by_label_contains("frames, 640×480 px, 8 bit, 32 frames")
            .count(),
        4
    );
    assert_inside(&mut harness, "cam4 recording");
    save_screenshot(&mut harness, "newcomer_recordings.png");
    // Step 2: cam1 from the Calibration tab (its board images through the chooser),
    // a wrong camera file for cam2: both problems of the step at once.
    harness.get_by_label("Calibration").click();
    harness.run_steps(2);
    harness.get_by_label("Add images...").click();
    harness.run_steps(3);
    type_into(
        &mut harness,
        "Path:",
        &dir.join("boards").display().to_string(),
        false,
    );
    harness.get_by_label("Select every file shown").click();
    harness.run_steps(2);
    harness.get_by_label("Open").click();
    harness.run_steps(3);
    assert_eq!(harness.state().calibration.images.len(), lab.boards.len());
    harness.get_by_label("Detect and calibrate").click();
    harness.run_steps(2);
    wait_for_worker(&mut harness);
    assert_inside(&mut harness, "RMS reprojection error");
    assert_inside(&mut harness, "fx");
    save_screenshot(&mut harness, "newcomer_calibration.png");
    let wrong = dir.join("wrong_size.json");
    let mut file: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&lab.camera_files[0]).unwrap()).unwrap();
    file["width"] = 1280.into();
    std::fs::write(&wrong, file.to_string()).unwrap();
    type_into(
        &mut harness,
        "cam2 calibration",
        &wrong.display().to_string(),
        false,
    );
    wait_for_flow(&mut harness);
    harness.get_by_label_contains("cam1: no intrinsics");
    harness.get_by_label_contains("cam2: the intrinsics are for 1280×480 px images");
    harness.get_by_label_contains("cam3: no intrinsics");
    harness
        .query_all_by_label("From the Calibration tab")
        .next()
        .expect("cam1's button")
        .click();
    harness.run_steps(2);
    for (k, file) in lab.camera_files.iter().enumerate() {
        type_into(
            &mut harness,
            &format!("cam{} calibration", k + 2),
            &file.display().to_string(),
            false,
        );
    }
    wait_for_flow(&mut harness);
    let checked = &harness.state().measurement.as_ref().unwrap().checked;
    assert!(matches!(checked, Some(Ok(_))), "{checked:?}");
    // Step 3: the structure, a cantilever clamped before marker 0's row (the
    // synthetic beam: its clamp x0 before the first row, 210 mm long).
    let beam = lab.rec.rig.grid.beam.expect("the synthetic rig's beam");
    flow_click(&mut harness, "cantilever beam along the grid's longer side");
    harness.get_by_label_contains("the beam: give its free length (mm)");
    type_into(
        &mut harness,
        "clamp to the nearest markers (mm)",
        &format!("{}", -beam.clamp_x_mm),
        false,
    );
    type_into(&mut harness, "free length (mm)", "9999x", false);
    harness.get_by_label_contains("free length (mm): \"9999x\" is not a number");
    type_into(
        &mut harness,
        "free length (mm)",
        &format!("{}", beam.length_mm),
        false,
    );
    wait_for_flow(&mut harness);
    let checked = &harness.state().measurement.as_ref().unwrap().checked;
    assert!(matches!(checked, Some(Ok(_))), "{checked:?}");
    // Step 4: the clicks on the Tracking tab, its instruction and table in the window.
    flow_click(&mut harness, "Click on the frames (Tracking tab)");
    harness.run_steps(2);
    assert_eq!(harness.state().tab, Tab::Tracking);
    assert_inside(
        &mut harness,
        "Click the markers 0, 2, 29 and 27 in this order",
    );
    let names: Vec<String> = lab.rec.rig.cameras.iter().map(|c| c.name.clone()).collect();
    click_corners(&mut harness, &names, |k| lab.corners.cameras[&names[k]]);
    harness.run_steps(2);
    save_screenshot(&mut harness, "newcomer_clicks.png");
    // Run: 3-D trajectories of the 30 markers.
    let result = run_the_flow(&mut harness);
    assert_eq!(result.reconstruction.trajectories.markers, 30);
    // Shapes along the beam: mode 1 with MAC ≥ 0.999, the report's shape.png in mm.
    let dynamics = &result.dynamics.as_ref().expect("dynamics").result;
    let z = dynamics
        .modes
        .iter()
        .find(|m| m.axis == 2)
        .expect("a mode fitted on z");
    println!(
        "flow: mode {} fitted on z, MAC {:.6}",
        z.fit.mode, z.fit.mac
    );
    assert_eq!(z.fit.mode, 1);
    assert!(z.fit.mac >= 0.999, "MAC {}", z.fit.mac);
    std::fs::create_dir_all(dir.join("figures")).unwrap();
    let figures = oscilens_core::dynamics::figures::write_figures(dynamics, &dir.join("figures"))
        .expect("figures");
    let shape = figures.iter().find(|f| f.name == "shape.png").unwrap();
    assert_eq!(shape.x_desc, "distance from the clamp along y (mm)");
    harness.get_by_label("Shapes").click();
    harness.run_steps(3);
    harness.get_by_label_contains("fitted: mode 1 × ");
    assert_inside(&mut harness, "fitted: mode 1 × ");
    save_screenshot(&mut harness, "newcomer_shapes.png");
    harness.get_by_label("Tracking").click();
    harness.run_steps(3);
    assert_inside(&mut harness, "Grid track quality");
    assert_inside(&mut harness, "mean NCC");
    // File > Export report… through the chooser.
    let report = dir.join("report");
    menu_item(&mut harness, "File", "Export report…");
    choose(&mut harness, &report, "Choose this folder");
    harness.run_steps(2);
    wait_for_worker(&mut harness);
    assert_eq!(
        harness.state().report_dir.as_deref(),
        Some(report.as_path()),
        "log: {:?}",
        harness.state().log
    );
    for name in [
        "trajectories.csv",
        "tracks2d.csv",
        "tracking_quality.csv",
        "spectra.csv",
        "shape.png",
        "report.uff",
    ] {
        assert!(report.join(name).is_file(), "{name} in the report");
    }
    assert_inside(&mut harness, "report written to");
    harness.get_by_label("Log").click();
    harness.run_steps(3);
    assert_inside(&mut harness, "Log");
    harness.state_mut().tab = Tab::View3d;
    harness.remove_cursor();
    harness.run_steps(3);
    save_screenshot(&mut harness, "newcomer_result.png");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn every_menu_shortcut_does_what_its_menu_item_does() {
    let dir = std::env::temp_dir().join(format!("oscilens-gui-shortcuts-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let mut harness = newcomer_harness();
    harness.run_steps(2);
    let press = |harness: &mut Harness<'static, OscilensApp>, key: Key| {
        harness.key_press_modifiers(Modifiers::COMMAND, key);
        harness.run_steps(2);
    };
    // Ctrl+B and View > Side panel.
    assert!(harness.state().side_panel);
    press(&mut harness, Key::B);
    assert!(!harness.state().side_panel, "Ctrl+B hides the side panel");
    menu_item(&mut harness, "View", "Side panel");
    assert!(harness.state().side_panel, "View > Side panel shows it");
    press(&mut harness, Key::B);
    harness.get_by_label("»").click();
    harness.run_steps(2);
    assert!(harness.state().side_panel, "» shows it");
    // Ctrl+O and File > Open…: the chooser of a session file.
    for open in [true, false] {
        if open {
            press(&mut harness, Key::O);
        } else {
            menu_item(&mut harness, "File", "Open…");
        }
        assert!(chooser::is_open(&harness.ctx));
        harness.get_by_label("Open a session");
        harness.key_press(Key::Escape);
        harness.run_steps(2);
        assert!(!chooser::is_open(&harness.ctx), "Escape closes the chooser");
    }
    // Ctrl+S and File > Save: without a session file, the chooser saves one; with
    // one, it is written again.
    press(&mut harness, Key::S);
    harness.get_by_label("Save the session");
    choose(&mut harness, &dir, "Save");
    let saved = dir.join("session.json");
    assert!(saved.is_file(), "Ctrl+S saved {}", saved.display());
    for shortcut in [true, false] {
        std::fs::remove_file(&saved).unwrap();
        if shortcut {
            press(&mut harness, Key::S);
        } else {
            menu_item(&mut harness, "File", "Save");
        }
        assert!(
            !chooser::is_open(&harness.ctx),
            "no chooser once it has a file"
        );
        assert!(saved.is_file(), "saved again (shortcut: {shortcut})");
    }
    // Ctrl+D and File > Open demo: the demo runs on the worker.
    menu_item(&mut harness, "File", "Open demo");
    assert!(harness.state().busy(), "File > Open demo starts the demo");
    harness.get_by_label("Cancel").click();
    wait_for_worker(&mut harness);
    assert!(harness.state().scene.is_none());
    press(&mut harness, Key::D);
    assert!(harness.state().busy(), "Ctrl+D starts the demo");
    wait_for_worker(&mut harness);
    assert!(harness.state().scene.is_some());
    // Space plays and pauses (no field has the keyboard).
    harness.key_press(Key::Space);
    harness.run_steps(1);
    assert!(harness.state().playing);
    harness.key_press(Key::Space);
    harness.run_steps(1);
    assert!(!harness.state().playing);
    // Ctrl+Q and File > Quit ask the window to close.
    harness.key_press_modifiers(Modifiers::COMMAND, Key::Q);
    harness.step();
    assert!(harness.state().quit_requested, "Ctrl+Q closes the window");
    harness.state_mut().quit_requested = false;
    menu_item(&mut harness, "File", "Quit");
    assert!(
        harness.state().quit_requested,
        "File > Quit closes the window"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
