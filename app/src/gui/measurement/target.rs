//! Step 3 of the flow and what is measured: the workflow, the marker grid or
//! keypoints, and the event cameras' tracker.

use std::path::PathBuf;

use egui::{Color32, Ui};
use oscilens_core::pipeline::plan::{MeasurementPlan, PlannedTarget, Structure, Workflow};

use crate::gui::chooser::{self, Mode, Request};
use crate::gui::fields::{committed_text, field_error, number_field, path_field};

/// What the measurement gives, and the options of a rigid body or a platform.
pub(super) fn workflow_ui(ui: &mut Ui, plan: &mut MeasurementPlan, markers_text: &mut String) {
    use oscilens_core::dynamics::rigid::RigidReference;
    let mut kind = match plan.workflow {
        Workflow::Trajectories => 0,
        Workflow::RigidBody { .. } => 1,
        Workflow::MovingPlatform { .. } => 2,
        Workflow::SingleTarget { .. } => 3,
    };
    let before = kind;
    ui.horizontal_wrapped(|ui| {
        ui.radio_value(&mut kind, 0, "Displacements (3-D trajectories)");
        ui.radio_value(&mut kind, 1, "Rigid body (6-DOF, two or more cameras)");
        ui.radio_value(&mut kind, 2, "Moving platform (two stereo pairs)");
        ui.radio_value(&mut kind, 3, "Single target (stereo camera)");
    });
    if kind != before {
        plan.workflow = match kind {
            1 => Workflow::RigidBody {
                markers: Vec::new(),
                reference: RigidReference::First,
                targets: None,
            },
            2 => {
                plan.target = oscilens_core::pipeline::plan::PlannedTarget::Keypoints;
                Workflow::MovingPlatform { pair: None }
            }
            3 => Workflow::SingleTarget {
                layout: Default::default(),
                settings: Default::default(),
            },
            _ => Workflow::Trajectories,
        };
        markers_text.clear();
    }
    match &mut plan.workflow {
        Workflow::Trajectories => {}
        Workflow::RigidBody {
            markers,
            reference,
            targets,
        } => {
            ui.horizontal(|ui| {
                ui.label("Markers on the body:");
                let (_, typed) = committed_text(
                    ui,
                    "rigid markers",
                    markers_text,
                    ("all, or e.g. 0, 1, 2, 5", 140.0),
                    "markers on the body",
                );
                if let Some(text) = typed {
                    let parsed: Result<Vec<usize>, _> = text
                        .split(',')
                        .map(str::trim)
                        .filter(|t| !t.is_empty())
                        .map(str::parse)
                        .collect();
                    match parsed {
                        Ok(m) => {
                            *markers = m;
                            *markers_text = text;
                            ui.data_mut(|d| { d.remove::<String>(egui::Id::unique("rigid markers error")); });
                        }
                        Err(_) => {
                            let e = format!("markers on the body: {text:?} is not a list of marker numbers (e.g. 0, 1, 2, 5)");
                            ui.data_mut(|d| d.insert_temp(egui::Id::unique("rigid markers error"), e));
                        }
                    }
                }
                ui.label("from");
                egui::ComboBox::from_id_salt("rigid_reference")
                    .selected_text(reference.to_string())
                    .show_ui(ui, |ui| {
                        ui.selectable_value(reference, RigidReference::First, "first");
                        ui.selectable_value(reference, RigidReference::Mean, "mean");
                    });
            });
            if let Some(e) =
                ui.data(|d| d.get_temp::<String>(egui::Id::unique("rigid markers error")))
            {
                ui.colored_label(ui.visuals().error_fg_color, e);
            }
            file_field(
                ui,
                "One camera: the targets on the body (targets.csv):",
                targets,
                ("marker,x_mm,y_mm,z_mm", "csv"),
            );
            ui.label("The 6-DOF (tx, ty, tz mm; ω, φ, κ °) of the body from its reference pose, with σ, on the Motion tab and in sixdof.csv: from two or more cameras by triangulation, from one by a resection per frame against the targets (picked as keypoints in their order).");
        }
        Workflow::SingleTarget { layout, .. } => {
            use oscilens_core::frames::split::StereoLayout;
            ui.label("One marker seen by a stereo camera: one recording holding both views (a side-by-side camera), or its left and right recordings; calibrated by the camera's stereo file. The marker's 3-D history is in the left camera's frame (its optical centre the origin, mm).");
            if plan.cameras.len() == 1 {
                ui.horizontal(|ui| {
                    ui.label("The frames hold the views");
                    ui.radio_value(layout, StereoLayout::SideBySide, "side by side");
                    ui.radio_value(layout, StereoLayout::TopBottom, "top and bottom");
                });
            }
        }
        Workflow::MovingPlatform { pair } => {
            ui.label("Cameras 1–2: the pair that sees the stationary reference points (REF); cameras 3–4: the pair that sees the structure (ROI); each pair calibrated by its stereo file (left, right).");
            file_field(
                ui,
                "ROI-to-REF transform (pair.json):",
                pair,
                ("from `oscilens platform --target …`", "json"),
            );
        }
    }
}

/// A labelled file path (`hint` in the empty field) with a Browse… button for files
/// ending in `extension`; empty is None.
pub(super) fn file_field(
    ui: &mut Ui,
    label: &str,
    path: &mut Option<PathBuf>,
    (hint, extension): (&str, &str),
) {
    ui.horizontal(|ui| {
        ui.label(label);
        path_field(ui, ("file field", label), path, (hint, 200.0), label);
        let browse = ui.button("Browse…").clicked();
        if let Some(p) = chooser::pick_one(ui.ctx(), browse, ("file field", label), || {
            Request::new(Mode::File, label.trim_end_matches(':')).filter(extension, &[extension])
        }) {
            *path = Some(p);
        }
    });
}

/// The target step; `clicks` are the first camera's corner clicks, when made (they
/// orient the grid's drawing).
pub(super) fn target_ui(ui: &mut Ui, plan: &mut MeasurementPlan, clicks: Option<[[f64; 2]; 4]>) {
    let mut grid = matches!(plan.target, PlannedTarget::Grid { .. });
    ui.horizontal(|ui| {
        ui.radio_value(&mut grid, true, "Marker grid");
        ui.radio_value(&mut grid, false, "Natural keypoints");
    });
    match (&mut plan.target, grid) {
        (PlannedTarget::Keypoints, true) => plan.target = MeasurementPlan::default().target,
        (PlannedTarget::Grid { .. }, false) => plan.target = PlannedTarget::Keypoints,
        _ => {}
    }
    if let PlannedTarget::Grid {
        rows,
        cols,
        spacing_mm,
        spacing_y_mm,
        marker_mm,
        dark_markers,
    } = &mut plan.target
    {
        egui::Grid::new("grid target")
            .num_columns(2)
            .show(ui, |ui| {
                ui.label("Rows × columns");
                ui.horizontal(|ui| {
                    ui.add(
                        egui::DragValue::new(rows)
                            .update_while_editing(false)
                            .range(2..=100),
                    );
                    ui.label("×");
                    ui.add(
                        egui::DragValue::new(cols)
                            .update_while_editing(false)
                            .range(2..=100),
                    );
                });
                ui.end_row();
                ui.label("Along a row");
                ui.add(
                    egui::DragValue::new(spacing_mm)
                        .update_while_editing(false)
                        .range(0.01..=10_000.0)
                        .suffix(" mm"),
                );
                ui.end_row();
                ui.label("Between rows");
                ui.add(
                    egui::DragValue::new(spacing_y_mm)
                        .update_while_editing(false)
                        .range(0.01..=10_000.0)
                        .suffix(" mm"),
                );
                ui.end_row();
                ui.label("Marker diameter");
                ui.add(
                    egui::DragValue::new(marker_mm)
                        .update_while_editing(false)
                        .range(0.01..=1000.0)
                        .suffix(" mm"),
                );
                ui.end_row();
            });
        ui.horizontal(|ui| {
            ui.radio_value(dark_markers, false, "White markers on a dark face");
            ui.radio_value(dark_markers, true, "Dark markers on a light face");
        });
        grid_drawing(ui, *rows, *cols, clicks);
        structure_ui(ui, &mut plan.structure);
    } else {
        ui.label("Keypoints: two or more cameras with known poses (a stereo file).");
    }
}

/// How the event cameras' tracks are made: the moment tracker or frames made from the
/// events and the grid tracker, each at its sample rate.
pub(super) fn event_tracker_ui(ui: &mut Ui, plan: &mut MeasurementPlan) {
    use oscilens_core::events::reconstruct::Method;
    use oscilens_core::events::to_frames::{EventFrameOptions, Timing};
    use oscilens_core::pipeline::session::EventTracker;
    let mut moments = matches!(plan.tracker, EventTracker::Moments { .. });
    let rate = match &plan.tracker {
        EventTracker::Moments { rate_hz, .. } => *rate_hz,
        EventTracker::Frames { frames } => match frames.timing {
            Timing::FixedRate { rate_hz, .. } => rate_hz,
            Timing::EventCount { .. } => 1000.0,
        },
    };
    let mut new_rate = rate;
    ui.horizontal(|ui| {
        ui.label("Event tracker:");
        ui.radio_value(&mut moments, true, "moments (motion under a few pixels)")
            .on_hover_text("Each marker's centre from its events, sampled at the rate");
        ui.radio_value(&mut moments, false, "frames + grid tracker (large motion)")
            .on_hover_text(
                "Anchored frames made from the events at the rate, then the grid tracker",
            );
    });
    ui.horizontal(|ui| {
        ui.label("Samples per second");
        ui.add(
            egui::DragValue::new(&mut new_rate)
                .update_while_editing(false)
                .range(1.0..=1e6)
                .suffix(" Hz"),
        );
    });
    if moments == matches!(plan.tracker, EventTracker::Moments { .. }) && new_rate == rate {
        return;
    }
    let Ok(timing) = Timing::fixed(new_rate, None, Some(0.0)) else {
        return;
    };
    let method = Method::Anchored {
        window_ms: oscilens_core::events::reconstruct::DEFAULT_ANCHOR_MS,
    };
    match (&mut plan.tracker, moments) {
        (EventTracker::Moments { rate_hz, .. }, true) => *rate_hz = new_rate,
        (EventTracker::Frames { frames }, false) => frames.timing = timing,
        (_, true) => {
            let mut tracker = EventTracker::default();
            if let EventTracker::Moments { rate_hz, .. } = &mut tracker {
                *rate_hz = new_rate;
            }
            plan.tracker = tracker;
        }
        (_, false) => {
            plan.tracker = EventTracker::Frames {
                frames: EventFrameOptions {
                    timing,
                    method,
                    full_scale: None,
                },
            }
        }
    }
}

/// The grid with its marker numbers; the four corners in click order (1–4).
/// Where marker (row, col) of a `rows` × `cols` grid is drawn, in units of the
/// drawing: as the camera sees it from its corner clicks (marker 0, cols − 1 and
/// (rows − 1)·cols), else with the grid's longer side across, marker 0 top left.
fn grid_layout(rows: usize, cols: usize, clicks: Option<[[f64; 2]; 4]>) -> Vec<egui::Vec2> {
    let from_clicks = clicks.and_then(|c| {
        let d = |a: [f64; 2], b: [f64; 2], n: usize| {
            egui::vec2((b[0] - a[0]) as f32, (b[1] - a[1]) as f32)
                / n.saturating_sub(1).max(1) as f32
        };
        let (u, v) = (d(c[0], c[1], cols), d(c[0], c[3], rows));
        // Clicks on a line (or not made) do not orient anything.
        let turned = (u.x * v.y - u.y * v.x).abs() > 1e-3 * u.length() * v.length()
            && u.length() > 0.0
            && v.length() > 0.0;
        turned.then(|| (u.normalized(), v.normalized()))
    });
    let (u, v) = from_clicks.unwrap_or(if rows > cols {
        (egui::vec2(0.0, 1.0), egui::vec2(1.0, 0.0))
    } else {
        (egui::vec2(1.0, 0.0), egui::vec2(0.0, 1.0))
    });
    (0..rows * cols)
        .map(|j| (j % cols) as f32 * u + (j / cols) as f32 * v)
        .collect()
}

/// The grid's markers numbered, the four corners to click in order, oriented as
/// `clicks` (the first camera's corner clicks, when made) show the camera sees it.
pub(super) fn grid_drawing(ui: &mut Ui, rows: usize, cols: usize, clicks: Option<[[f64; 2]; 4]>) {
    let at = grid_layout(rows, cols, clicks);
    let (lo, hi) = at.iter().fold(
        (
            egui::vec2(f32::INFINITY, f32::INFINITY),
            egui::vec2(f32::NEG_INFINITY, f32::NEG_INFINITY),
        ),
        |(lo, hi), p| (lo.min(*p), hi.max(*p)),
    );
    let span = (hi - lo).max(egui::vec2(1.0, 1.0));
    // A marker's label ("27 (4)") needs about 40 × 24 points.
    let width = ui.available_width().min(360.0) - 40.0;
    let step = (width / span.x).min(240.0 / span.y).clamp(6.0, 40.0);
    let size = span * step + egui::vec2(40.0, 24.0);
    let (rect, _) = ui.allocate_exact_size(size, egui::Sense::hover());
    let painter = ui.painter_at(rect);
    let origin = rect.min + egui::vec2(20.0, 6.0);
    let corners = oscilens_core::track::grid::corner_markers(&oscilens_core::rig::Grid {
        rows,
        cols,
        nominal_mm: vec![[0.0; 3]; rows * cols],
        marker_diameter_mm: None,
        beam: None,
        dark_markers: false,
    });
    ui.label(format!(
        "Click order: 1 = marker {}, 2 = marker {}, 3 = marker {}, 4 = marker {}",
        corners[0], corners[1], corners[2], corners[3],
    ));
    ui.small(if clicks.is_some() {
        "Drawn as the first camera sees the grid (from its clicks)."
    } else {
        "The grid's longer side across; drawn as the first camera sees it once its corners are clicked."
    });
    let text = ui.visuals().text_color();
    for (j, p) in at.iter().enumerate() {
        let at = origin + (*p - lo) * step;
        let click = corners.iter().position(|&c| c == j);
        let colour = if click.is_some() {
            Color32::from_rgb(255, 160, 40)
        } else {
            text
        };
        painter.circle_filled(at, (step * 0.18).clamp(2.0, 5.0), colour);
        if step >= 14.0 || click.is_some() {
            let label = match click {
                Some(i) => format!("{j} ({})", i + 1),
                None => j.to_string(),
            };
            painter.text(
                at + egui::vec2(0.0, 4.0),
                egui::Align2::CENTER_TOP,
                label,
                egui::FontId::proportional(9.0),
                text,
            );
        }
    }
}

/// How the grid's structure is held: free, or a cantilever beam along the grid's
/// longer side (its clamped end, the clamp's distance to the nearest markers, its free
/// length), for the mode fits on the Shapes tab.
fn structure_ui(ui: &mut Ui, structure: &mut Structure) {
    let mut beam = matches!(structure, Structure::Cantilever { .. });
    ui.horizontal_wrapped(|ui| {
        ui.label("Structure:");
        ui.radio_value(&mut beam, false, "free (no mode fit)");
        ui.radio_value(
            &mut beam,
            true,
            "cantilever beam along the grid's longer side",
        );
    });
    match (beam, &*structure) {
        (true, Structure::Free) => {
            *structure = Structure::Cantilever {
                clamped_at_marker_0: true,
                gap_mm: 0.0,
                // Not given yet: step 3 asks for it.
                length_mm: 0.0,
            };
        }
        (false, Structure::Cantilever { .. }) => *structure = Structure::Free,
        _ => {}
    }
    let Structure::Cantilever {
        clamped_at_marker_0,
        gap_mm,
        length_mm,
    } = structure
    else {
        return;
    };
    ui.horizontal_wrapped(|ui| {
        ui.label("Clamped at");
        ui.radio_value(clamped_at_marker_0, true, "marker 0's end");
        ui.radio_value(clamped_at_marker_0, false, "the far end");
    });
    let positive = |what: &'static str, zero: bool| {
        move |v: f64| {
            if v.is_finite() && (v > 0.0 || (zero && v == 0.0)) {
                Ok(())
            } else {
                Err(format!(
                    "{what}: a number of mm {}, not {v}",
                    if zero { "≥ 0" } else { "> 0" }
                ))
            }
        }
    };
    egui::Grid::new("beam").num_columns(3).show(ui, |ui| {
        ui.label("Clamp to the nearest markers");
        let mut gap = Some(*gap_mm);
        if number_field(
            ui,
            "beam gap",
            &mut gap,
            ("mm", 80.0),
            "clamp to the nearest markers (mm)",
            positive("the clamp's distance", true),
        ) {
            *gap_mm = gap.unwrap_or(0.0);
        }
        ui.label("mm");
        ui.end_row();
        ui.label("Free length");
        let mut length = (*length_mm > 0.0).then_some(*length_mm);
        if number_field(
            ui,
            "beam length",
            &mut length,
            ("mm", 80.0),
            "free length (mm)",
            positive("the free length", false),
        ) {
            *length_mm = length.unwrap_or(0.0);
        }
        ui.label("mm");
        ui.end_row();
    });
    field_error(ui, "beam gap");
    field_error(ui, "beam length");
}
