//! The 3-D view: marker grid, trajectories (magnified about each marker's mean), the
//! markers at the time cursor coloured by displacement amplitude, the cameras as
//! frusta, axes with mm labels; orbit (left drag), pan (right drag), zoom (wheel),
//! click to select a marker.
//!
//! This first version draws with egui's painter (perspective projection, painter's
//! order); the custom wgpu pipeline with its own depth buffer comes with the workbench
//! issue's next step. World frame: the nominal grid's, mm.

use egui::{Color32, Pos2, Rect, Sense, Shape, Stroke, Ui, Vec2};
use nalgebra::Vector3;

use super::scene::Scene;

/// Vertical field of view of the virtual camera (rad).
const FOV_Y_RAD: f64 = 0.6;
/// Pixels within which a click selects a marker.
const PICK_RADIUS_PX: f32 = 12.0;
/// Length of the drawn axes (mm).
const AXIS_MM: f64 = 50.0;
/// Depth of the drawn camera frusta (mm).
const FRUSTUM_MM: f64 = 60.0;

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
        }
    }
}

/// A perspective projection of the orbit camera onto a screen rectangle.
struct Projector {
    eye: Vector3<f64>,
    forward: Vector3<f64>,
    right: Vector3<f64>,
    up: Vector3<f64>,
    focal_px: f64,
    centre: Pos2,
}

impl Projector {
    fn new(panel: &View3dPanel, target: Vector3<f64>, rect: Rect) -> Self {
        let (cy, sy) = (panel.yaw_rad.cos(), panel.yaw_rad.sin());
        let (cp, sp) = (panel.pitch_rad.cos(), panel.pitch_rad.sin());
        let eye = target + Vector3::new(sy * cp, sp, cy * cp) * panel.distance_mm;
        let forward = (target - eye).normalize();
        let right = forward.cross(&Vector3::y()).normalize();
        let up = right.cross(&forward);
        let focal_px = 0.5 * rect.height() as f64 / (FOV_Y_RAD / 2.0).tan();
        Self {
            eye,
            forward,
            right,
            up,
            focal_px,
            centre: rect.center(),
        }
    }

    /// Screen position and depth (mm) of a world point; None behind the eye.
    fn project(&self, p: &Vector3<f64>) -> Option<(Pos2, f64)> {
        let d = p - self.eye;
        let z = d.dot(&self.forward);
        if z < 1.0 {
            return None;
        }
        let x = self.focal_px * d.dot(&self.right) / z;
        let y = self.focal_px * d.dot(&self.up) / z;
        Some((
            Pos2::new(self.centre.x + x as f32, self.centre.y - y as f32),
            z,
        ))
    }
}

/// Amplitude colour map from dark blue through green to yellow (viridis-like).
pub fn amplitude_colour(fraction: f64) -> Color32 {
    const STOPS: [(f64, [u8; 3]); 5] = [
        (0.0, [68, 1, 84]),
        (0.25, [59, 82, 139]),
        (0.5, [33, 145, 140]),
        (0.75, [94, 201, 98]),
        (1.0, [253, 231, 37]),
    ];
    let f = fraction.clamp(0.0, 1.0);
    let i = STOPS
        .iter()
        .position(|(s, _)| *s >= f)
        .unwrap_or(STOPS.len() - 1)
        .max(1);
    let ((s0, c0), (s1, c1)) = (STOPS[i - 1], STOPS[i]);
    let t = if s1 > s0 { (f - s0) / (s1 - s0) } else { 0.0 };
    let mix = |a: u8, b: u8| (a as f64 + (b as f64 - a as f64) * t).round() as u8;
    Color32::from_rgb(mix(c0[0], c1[0]), mix(c0[1], c1[1]), mix(c0[2], c1[2]))
}

impl View3dPanel {
    /// Draws the view; returns what the user asked for.
    pub fn ui(
        &mut self,
        ui: &mut Ui,
        scene: &Scene,
        frame: usize,
        selected: &[usize],
    ) -> Option<View3dCommand> {
        let mut command = None;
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
            if ui.button("Reset view").clicked() {
                *self = Self {
                    magnification: self.magnification,
                    show_trajectories: self.show_trajectories,
                    ..Self::default()
                };
            }
        });
        let (response, painter) = ui.allocate_painter(ui.available_size(), Sense::click_and_drag());
        let rect = response.rect;
        painter.rect_filled(rect, 0.0, ui.visuals().extreme_bg_color);

        if response.dragged_by(egui::PointerButton::Primary) {
            let d = response.drag_delta();
            self.yaw_rad -= d.x as f64 * 0.01;
            self.pitch_rad = (self.pitch_rad + d.y as f64 * 0.01).clamp(-1.5, 1.5);
        }
        let centre = scene_centre(scene);
        let target = self.target.unwrap_or(centre);
        if response.dragged_by(egui::PointerButton::Secondary) {
            let d = response.drag_delta();
            let proj = Projector::new(self, target, rect);
            let scale = self.distance_mm / proj.focal_px;
            self.target =
                Some(target - proj.right * (d.x as f64 * scale) + proj.up * (d.y as f64 * scale));
        }
        if response.hovered() {
            let scroll = ui.input(|i| i.smooth_scroll_delta.y);
            if scroll != 0.0 {
                self.distance_mm =
                    (self.distance_mm * (-scroll as f64 * 0.002).exp()).clamp(50.0, 20_000.0);
            }
        }
        let proj = Projector::new(self, self.target.unwrap_or(centre), rect);
        let magnified =
            |j: usize, p: Vector3<f64>| scene.mean[j] + (p - scene.mean[j]) * self.magnification;
        let max_amp = scene
            .amplitude_mm
            .iter()
            .cloned()
            .fold(0.0, f64::max)
            .max(1e-9);
        let faint = ui.visuals().weak_text_color();

        self.draw_axes(&painter, &proj, faint);
        for cam in &scene.cameras {
            draw_frustum(&painter, &proj, cam, faint);
        }
        if self.show_trajectories {
            for j in 0..scene.markers {
                let colour = amplitude_colour(scene.amplitude_mm[j] / max_amp).gamma_multiply(0.7);
                let points: Vec<Pos2> = (0..scene.frames())
                    .filter_map(|f| scene.position(f, j))
                    .filter_map(|p| proj.project(&magnified(j, p)).map(|(s, _)| s))
                    .collect();
                if points.len() > 1 {
                    painter.add(Shape::line(points, Stroke::new(1.0, colour)));
                }
            }
        }
        // Markers at the time cursor, far ones first.
        let mut drawn: Vec<(usize, Pos2, f64)> = (0..scene.markers)
            .filter_map(|j| {
                let p = scene.position(frame, j).unwrap_or(scene.mean[j]);
                proj.project(&magnified(j, p)).map(|(s, z)| (j, s, z))
            })
            .collect();
        drawn.sort_by(|a, b| b.2.total_cmp(&a.2));
        for &(j, s, z) in &drawn {
            let radius = (2.5 * proj.focal_px / z).clamp(3.0, 14.0) as f32;
            painter.circle_filled(s, radius, amplitude_colour(scene.amplitude_mm[j] / max_amp));
            if selected.contains(&j) {
                painter.circle_stroke(
                    s,
                    radius + 3.0,
                    Stroke::new(2.0, ui.visuals().selection.bg_fill),
                );
                painter.text(
                    s + Vec2::new(radius + 4.0, -radius - 4.0),
                    egui::Align2::LEFT_BOTTOM,
                    format!("{j}"),
                    egui::FontId::proportional(13.0),
                    ui.visuals().text_color(),
                );
            }
        }
        draw_colour_bar(&painter, rect, max_amp, ui.visuals().text_color());

        if response.clicked()
            && let Some(pos) = response.interact_pointer_pos()
        {
            let nearest = drawn
                .iter()
                .map(|&(j, s, _)| (j, s.distance(pos)))
                .min_by(|a, b| a.1.total_cmp(&b.1));
            if let Some((j, d)) = nearest
                && d <= PICK_RADIUS_PX
            {
                command = Some(View3dCommand::ToggleMarker(j));
            }
        }
        command
    }

    fn draw_axes(&self, painter: &egui::Painter, proj: &Projector, colour: Color32) {
        let origin = Vector3::zeros();
        let Some((o, _)) = proj.project(&origin) else {
            return;
        };
        for (axis, name, c) in [
            (Vector3::x(), "X", Color32::from_rgb(220, 80, 80)),
            (Vector3::y(), "Y", Color32::from_rgb(80, 200, 80)),
            (Vector3::z(), "Z", Color32::from_rgb(90, 140, 240)),
        ] {
            if let Some((e, _)) = proj.project(&(axis * AXIS_MM)) {
                painter.line_segment([o, e], Stroke::new(2.0, c));
                painter.text(
                    e,
                    egui::Align2::LEFT_CENTER,
                    format!(" {name} {AXIS_MM:.0} mm"),
                    egui::FontId::proportional(12.0),
                    colour,
                );
            }
        }
    }
}

fn scene_centre(scene: &Scene) -> Vector3<f64> {
    if scene.mean.is_empty() {
        return Vector3::zeros();
    }
    scene.mean.iter().sum::<Vector3<f64>>() / scene.mean.len() as f64
}

fn draw_frustum(
    painter: &egui::Painter,
    proj: &Projector,
    cam: &super::scene::SceneCamera,
    colour: Color32,
) {
    let [tx, ty] = cam.half_fov_tan;
    let axis = |i: usize| cam.world_from_cam.column(i).into_owned();
    let corner = |sx: f64, sy: f64| {
        cam.centre + (axis(0) * (sx * tx) + axis(1) * (sy * ty) + axis(2)) * FRUSTUM_MM
    };
    let corners = [
        corner(-1.0, -1.0),
        corner(1.0, -1.0),
        corner(1.0, 1.0),
        corner(-1.0, 1.0),
    ];
    let Some((c, _)) = proj.project(&cam.centre) else {
        return;
    };
    let screen: Vec<Pos2> = corners
        .iter()
        .filter_map(|p| proj.project(p).map(|(s, _)| s))
        .collect();
    if screen.len() != 4 {
        return;
    }
    let stroke = Stroke::new(1.2, colour);
    for (i, s) in screen.iter().enumerate() {
        painter.line_segment([c, *s], stroke);
        painter.line_segment([*s, screen[(i + 1) % 4]], stroke);
    }
    painter.text(
        c,
        egui::Align2::CENTER_BOTTOM,
        &cam.name,
        egui::FontId::proportional(12.0),
        colour,
    );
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
