//! The 3-D view: marker grid, trajectories (magnified about each marker's mean), the
//! markers at the time cursor coloured by displacement amplitude, the cameras as
//! frusta, axes with mm labels; orbit (left drag), pan (right drag), zoom (wheel),
//! click to select a marker.
//!
//! The geometry is drawn by the wgpu pipeline of [`super::render3d`] with its own depth
//! buffer; the labels and the colour bar are painted by egui on top, projected by the
//! same [`OrbitCamera`]. World frame: the nominal grid's, mm.

use egui::{Color32, Pos2, Rect, Sense, Ui, Vec2};
use nalgebra::Vector3;

use super::colour_map::amplitude_colour;
use super::orbit::{FOV_Y_RAD, OrbitCamera};
use super::render3d::geometry::{AXIS_COLOURS, AXIS_MM, FRUSTUM_MM};
use super::render3d::{Renderer3d, ViewParams};
use super::scene::Scene;

/// The view's background: a dark grey in the dark theme, so that the dark end of the
/// colour map stays visible, near-white in the light theme.
pub fn background(visuals: &egui::Visuals) -> Color32 {
    if visuals.dark_mode {
        Color32::from_gray(36)
    } else {
        Color32::from_gray(248)
    }
}

/// Pixels within which a click selects a marker.
const PICK_RADIUS_PX: f32 = 12.0;

/// What the view asks the application to do.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum View3dCommand {
    /// Select (toggle) a marker.
    ToggleMarker(usize),
}

/// View state of the 3-D view.
#[derive(Debug, Clone, PartialEq)]
pub struct View3dPanel {
    /// Orbit angle about the vertical (rad).
    pub yaw_rad: f64,
    /// Orbit elevation (rad).
    pub pitch_rad: f64,
    /// Distance of the eye from the target (mm).
    pub distance_mm: f64,
    /// Point looked at (mm); None = the scene centre.
    pub target: Option<Vector3<f64>>,
    /// Displacement magnification.
    pub magnification: f64,
    /// Draw the trajectories.
    pub show_trajectories: bool,
    /// Where the view was drawn last frame (points).
    pub rect: Option<Rect>,
}

impl Default for View3dPanel {
    fn default() -> Self {
        Self {
            yaw_rad: 0.5,
            pitch_rad: 0.6,
            distance_mm: 1400.0,
            target: None,
            magnification: 10.0,
            show_trajectories: true,
            rect: None,
        }
    }
}

impl View3dPanel {
    /// The default orientation, looking at the markers' centre from a distance at which
    /// they fill most of the view (the cameras may lie outside it: "Cameras" shows them).
    pub fn fit(&mut self, scene: &Scene) {
        self.fit_to(scene, false);
    }

    /// The default orientation at a distance at which the markers fill most of the
    /// view, and the cameras too when `cameras` (all from the markers' centre).
    fn fit_to(&mut self, scene: &Scene, cameras: bool) {
        let defaults = Self::default();
        let centre = scene.centre();
        let watching = scene.cameras.iter().filter(|_| cameras).map(|c| c.centre);
        let extent = scene
            .mean
            .iter()
            .copied()
            .chain(watching)
            .map(|m| (m - centre).norm())
            .fold(10.0, f64::max);
        self.yaw_rad = defaults.yaw_rad;
        self.pitch_rad = defaults.pitch_rad;
        self.target = None;
        let margin = if cameras { 1.1 } else { 1.5 };
        self.distance_mm = margin * extent / (FOV_Y_RAD / 2.0).tan();
    }

    /// The virtual camera of this view state for a scene and a screen rectangle.
    pub fn camera(&self, scene: &Scene, rect: Rect) -> OrbitCamera {
        let target = self.target.unwrap_or_else(|| scene.centre());
        OrbitCamera::new(self.yaw_rad, self.pitch_rad, self.distance_mm, target, rect)
    }

    /// Where marker j is drawn at `frame` (mm): its mean plus the magnified displacement.
    pub fn drawn_position(&self, scene: &Scene, frame: usize, j: usize) -> Vector3<f64> {
        let mean = scene.mean[j];
        scene
            .position(frame, j)
            .map_or(mean, |p| mean + (p - mean) * self.magnification)
    }

    /// Draws the view; returns what the user asked for. Without a GPU renderer (a glow
    /// or headless context) it says so instead of drawing.
    pub fn ui(
        &mut self,
        ui: &mut Ui,
        scene: &Scene,
        frame: usize,
        selected: &[usize],
        renderer: Option<&mut Renderer3d>,
    ) -> Option<View3dCommand> {
        ui.horizontal(|ui| {
            ui.label(format!("Markers: {}", scene.markers));
            ui.separator();
            ui.label(format!("Cameras: {}", scene.cameras.len()));
            ui.separator();
            ui.add(
                egui::Slider::new(&mut self.magnification, 1.0..=1000.0)
                    .logarithmic(true)
                    .suffix("×")
                    .text("magnification"),
            );
            ui.checkbox(&mut self.show_trajectories, "Trajectories");
            if ui
                .button("Reset view")
                .on_hover_text("Zoom onto the markers")
                .clicked()
            {
                self.fit(scene);
            }
            if ui
                .button("Cameras")
                .on_hover_text("Zoom out until the cameras are in view")
                .clicked()
            {
                self.fit_to(scene, true);
            }
        });
        let (response, painter) = ui.allocate_painter(ui.available_size(), Sense::click_and_drag());
        let rect = response.rect;
        self.rect = Some(rect);
        self.handle_input(ui, &response, scene);
        let camera = self.camera(scene, rect);
        let visuals = ui.visuals();
        let Some(renderer) = renderer else {
            painter.rect_filled(rect, 0.0, background(visuals));
            painter.text(
                rect.center(),
                egui::Align2::CENTER_CENTER,
                "The 3D view needs the wgpu renderer",
                egui::FontId::proportional(14.0),
                visuals.error_fg_color,
            );
            return None;
        };
        let rendered = renderer.render(
            scene,
            &ViewParams {
                camera: &camera,
                pixels_per_point: ui.ctx().pixels_per_point(),
                magnification: self.magnification,
                frame,
                selected,
                show_trajectories: self.show_trajectories,
                background: background(visuals),
                line_colour: visuals.weak_text_color(),
                outline_colour: visuals.text_color().gamma_multiply(0.6),
                ring_colour: visuals.selection.stroke.color,
            },
        );
        if let Some(delay) = rendered.refine_in {
            // Draw every frame of the trajectories once the camera rests.
            ui.ctx().request_repaint_after(delay);
        }
        painter.add(rendered.callback);
        self.draw_labels(&painter, &camera, scene, frame, selected, visuals);
        draw_colour_bar(
            &painter,
            rect,
            scene.max_amplitude_mm(),
            visuals.text_color(),
        );

        if response.clicked()
            && let Some(pos) = response.interact_pointer_pos()
        {
            return self
                .pick(&camera, scene, frame, pos)
                .map(View3dCommand::ToggleMarker);
        }
        None
    }

    /// Orbit (left drag), pan (right drag), zoom (wheel).
    fn handle_input(&mut self, ui: &Ui, response: &egui::Response, scene: &Scene) {
        if response.dragged_by(egui::PointerButton::Primary) {
            let d = response.drag_delta();
            self.yaw_rad -= d.x as f64 * 0.01;
            self.pitch_rad = (self.pitch_rad + d.y as f64 * 0.01).clamp(-1.5, 1.5);
        }
        if response.dragged_by(egui::PointerButton::Secondary) {
            let d = response.drag_delta();
            let camera = self.camera(scene, response.rect);
            let scale = self.distance_mm / camera.focal_pt;
            let target = self.target.unwrap_or_else(|| scene.centre());
            self.target = Some(
                target - camera.right * (d.x as f64 * scale) + camera.up * (d.y as f64 * scale),
            );
        }
        if response.hovered() {
            let scroll = ui.input(|i| i.smooth_scroll_delta.y);
            if scroll != 0.0 {
                self.distance_mm =
                    (self.distance_mm * (-scroll as f64 * 0.002).exp()).clamp(50.0, 20_000.0);
            }
        }
    }

    /// The marker drawn nearest a screen position, within the pick radius.
    pub fn pick(
        &self,
        camera: &OrbitCamera,
        scene: &Scene,
        frame: usize,
        pos: Pos2,
    ) -> Option<usize> {
        (0..scene.markers)
            .filter_map(|j| {
                let (s, _) = camera.project(&self.drawn_position(scene, frame, j))?;
                Some((j, s.distance(pos)))
            })
            .filter(|(_, d)| *d <= PICK_RADIUS_PX)
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(j, _)| j)
    }

    /// Axis names with their length, camera names and the numbers of selected markers.
    fn draw_labels(
        &self,
        painter: &egui::Painter,
        camera: &OrbitCamera,
        scene: &Scene,
        frame: usize,
        selected: &[usize],
        visuals: &egui::Visuals,
    ) {
        let font = egui::FontId::proportional(12.0);
        for (axis, (name, colour)) in ["X", "Y", "Z"].iter().zip(AXIS_COLOURS).enumerate() {
            if let Some((e, _)) = camera.project(&Vector3::ith(axis, AXIS_MM)) {
                painter.text(
                    e,
                    egui::Align2::LEFT_CENTER,
                    format!(" {name} {AXIS_MM:.0} mm"),
                    font.clone(),
                    colour,
                );
            }
        }
        for cam in &scene.cameras {
            let front = cam.centre + cam.world_from_cam.column(2) * (FRUSTUM_MM * 0.5);
            if let Some((c, _)) = camera.project(&front) {
                painter.text(
                    c,
                    egui::Align2::CENTER_BOTTOM,
                    &cam.name,
                    font.clone(),
                    visuals.weak_text_color(),
                );
            }
        }
        for &j in selected.iter().filter(|&&j| j < scene.markers) {
            if let Some((s, _)) = camera.project(&self.drawn_position(scene, frame, j)) {
                painter.text(
                    s + Vec2::new(10.0, -10.0),
                    egui::Align2::LEFT_BOTTOM,
                    format!("{j}"),
                    egui::FontId::proportional(13.0),
                    visuals.text_color(),
                );
            }
        }
    }
}

fn draw_colour_bar(painter: &egui::Painter, rect: Rect, max_amp_mm: f64, text: Color32) {
    const STEPS: usize = 32;
    let bar = Rect::from_min_size(
        Pos2::new(rect.right() - 34.0, rect.top() + 30.0),
        Vec2::new(14.0, (rect.height() - 80.0).max(40.0)),
    );
    for i in 0..STEPS {
        let f0 = i as f32 / STEPS as f32;
        let band = Rect::from_min_max(
            Pos2::new(
                bar.left(),
                bar.bottom() - bar.height() * (f0 + 1.0 / STEPS as f32),
            ),
            Pos2::new(bar.right(), bar.bottom() - bar.height() * f0),
        );
        painter.rect_filled(band, 0.0, amplitude_colour(f0 as f64));
    }
    let font = egui::FontId::proportional(11.0);
    painter.text(
        bar.left_top() - Vec2::new(4.0, 4.0),
        egui::Align2::RIGHT_BOTTOM,
        format!("{max_amp_mm:.3} mm"),
        font.clone(),
        text,
    );
    painter.text(
        bar.left_bottom() - Vec2::new(4.0, 0.0),
        egui::Align2::RIGHT_BOTTOM,
        "0 mm",
        font.clone(),
        text,
    );
    painter.text(
        bar.center_top() - Vec2::new(0.0, 18.0),
        egui::Align2::CENTER_BOTTOM,
        "amplitude",
        font,
        text,
    );
}
