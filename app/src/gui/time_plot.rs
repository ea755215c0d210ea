//! Time histories: X, Y, Z displacement (mm, each minus the marker's mean) of the
//! selected markers against time (s), with the time cursor.

use egui::Ui;
use egui_plot::{Legend, Line, Plot, PlotPoints, VLine};

use super::scene::Scene;

/// View state of the time plot.
#[derive(Debug, Clone, PartialEq)]
pub struct TimePlotPanel {
    /// Which axes are drawn.
    pub axes: [bool; 3],
}

impl Default for TimePlotPanel {
    fn default() -> Self {
        Self {
            axes: [false, false, true],
        }
    }
}

const AXIS_NAMES: [&str; 3] = ["X", "Y", "Z"];

impl TimePlotPanel {
    /// Draws the plot for the selected markers; with none selected, the marker that
    /// moves most, until the user picks one.
    pub fn ui(&mut self, ui: &mut Ui, scene: &Scene, selected: &[usize], time_s: f64) {
        let largest = (0..scene.markers)
            .max_by(|&a, &b| scene.amplitude_mm[a].total_cmp(&scene.amplitude_mm[b]));
        let shown: Vec<usize> = if selected.is_empty() {
            largest.into_iter().collect()
        } else {
            selected.to_vec()
        };
        ui.horizontal(|ui| {
            for (on, name) in self.axes.iter_mut().zip(AXIS_NAMES) {
                ui.checkbox(on, format!("{name} displacement"));
            }
            ui.separator();
            if let (true, Some(j)) = (selected.is_empty(), largest) {
                ui.label(format!(
                    "Marker {j}, the one that moves most ({:.4} mm): click markers in the 3D view or the session panel for others",
                    scene.amplitude_mm[j]
                ));
            } else {
                ui.label(format!(
                    "Selected markers: {}",
                    selected
                        .iter()
                        .map(|j| j.to_string())
                        .collect::<Vec<_>>()
                        .join(", ")
                ));
            }
        });
        let plot = Plot::new("time_histories")
            .legend(Legend::default())
            .x_axis_label("time t (s)")
            .y_axis_label("displacement (mm)");
        plot.show(ui, |plot_ui| {
            for &j in &shown {
                for axis in (0..3).filter(|&a| self.axes[a]) {
                    let points: PlotPoints = (0..scene.frames())
                        .filter_map(|f| {
                            scene
                                .position(f, j)
                                .map(|p| [scene.t_s[f], p[axis] - scene.mean[j][axis]])
                        })
                        .collect();
                    plot_ui.line(Line::new(
                        format!("marker {j} {}", AXIS_NAMES[axis]),
                        points,
                    ));
                }
            }
            plot_ui.vline(VLine::new("time cursor", time_s));
        });
    }
}
