//! The Motion tab: what a session found beyond the markers' trajectories — a rigid
//! body's 6-DOF time histories with their σ bands and the fit's residual; a moving
//! platform's own motion beside the structure's compensated displacement (and the
//! displacement as the moving pair saw it); the cameras' sound aligned by the clock
//! offsets the claps gave. Every number comes from the session's `Processed`, the
//! same one `oscilens process` writes.

use egui::{Color32, Ui};
use egui_plot::{FilledArea, Legend, Line, LineStyle, Plot, PlotPoints};
use oscilens_core::dynamics::rigid::RigidMotion;
use oscilens_core::pipeline::audio_sync::{AudioOutcome, ENVELOPE_BIN_S};
use oscilens_core::pipeline::session::platform::PlatformOutcome;
use oscilens_core::pipeline::session::run::Processed;

/// One colour per axis (x, y, z or ω, φ, κ).
const AXIS_COLOURS: [Color32; 3] = [
    Color32::from_rgb(220, 90, 70),
    Color32::from_rgb(70, 170, 90),
    Color32::from_rgb(80, 130, 230),
];

/// State of the Motion tab.
#[derive(Debug, Clone, PartialEq)]
pub struct MotionPanel {
    /// Half-width of the σ bands, in σ.
    pub sigmas: f64,
    /// The structure point shown for a platform.
    pub marker: usize,
    /// The platform's structure motion through the band-pass (else as compensated).
    pub banded: bool,
    /// The whole sound (else the first clap, ±20 ms).
    pub whole_sound: bool,
}

impl Default for MotionPanel {
    fn default() -> Self {
        Self {
            sigmas: 2.0,
            marker: 0,
            banded: false,
            whole_sound: false,
        }
    }
}

/// A plot's line and, where σ is known, its band.
fn line_with_band(
    plot_ui: &mut egui_plot::PlotUi,
    name: &str,
    colour: Color32,
    samples: &[(f64, f64, f64)],
    sigmas: f64,
) {
    if sigmas > 0.0 && samples.iter().any(|s| s.2 > 0.0) {
        let xs: Vec<f64> = samples.iter().map(|s| s.0).collect();
        let lo: Vec<f64> = samples.iter().map(|s| s.1 - sigmas * s.2).collect();
        let hi: Vec<f64> = samples.iter().map(|s| s.1 + sigmas * s.2).collect();
        plot_ui.add(
            FilledArea::new(format!("{name} ±{sigmas}σ"), &xs, &lo, &hi)
                .fill_color(colour.gamma_multiply(0.3)),
        );
    }
    let points: PlotPoints = samples.iter().map(|s| [s.0, s.1]).collect();
    plot_ui.line(Line::new(name.to_string(), points).color(colour));
}

/// A plot against time (s), `size` (width, height) in points, with a legend.
fn time_plot(id: &str, y_label: impl Into<String>, (width, height): (f32, f32)) -> Plot<'static> {
    Plot::new(id)
        .legend(Legend::default())
        .width(width)
        .height(height)
        .x_axis_label("time t (s)")
        .y_axis_label(y_label.into())
}

impl MotionPanel {
    /// Draws the tab for `processed`.
    pub fn ui(&mut self, ui: &mut Ui, processed: Option<&Processed>) {
        let Some(p) = processed else {
            ui.label("No result yet: run a session (File > Open session…, or the demo).");
            return;
        };
        let sections = usize::from(p.rigid.is_some())
            + usize::from(p.platform.is_some())
            + usize::from(p.audio.is_some());
        if sections == 0 {
            ui.label(
                "Nothing to show here: a session with a rigid body, a moving platform or audio sync shows its motion on this tab.",
            );
            return;
        }
        ui.horizontal_wrapped(|ui| {
            ui.label("σ bands:");
            for k in [0.0, 1.0, 2.0, 3.0] {
                let text = if k == 0.0 {
                    "off".to_string()
                } else {
                    format!("±{k}σ")
                };
                ui.selectable_value(&mut self.sigmas, k, text);
            }
        });
        let height = (ui.available_height() / sections as f32 - 40.0).max(120.0);
        match &p.rigid {
            Some(Ok(m)) => self.rigid_ui(ui, m, height),
            Some(Err(e)) => {
                ui.colored_label(ui.visuals().error_fg_color, format!("Rigid body: {e}"));
            }
            None => {}
        }
        if let Some(o) = &p.platform {
            self.platform_ui(ui, o, height);
        }
        if let Some(a) = &p.audio {
            self.audio_ui(ui, a, height);
        }
    }

    fn rigid_ui(&mut self, ui: &mut Ui, m: &RigidMotion, height: f32) {
        let poses: Vec<_> = m.poses.iter().flatten().collect();
        let rejected: usize = poses.iter().map(|p| p.rejected.len()).sum();
        let median_sigma = |i: usize| m.median_of(|p| p.sigma[i]);
        ui.label(format!(
            "Rigid body of {} markers: {} frames posed, from frame {}; median fit RMS {:.4} mm, {} marker-frames left out",
            m.markers.len(),
            poses.len(),
            m.reference_frame.map_or("–".into(), |r| r.to_string()),
            m.median_of(|p| p.fit_rms_mm),
            rejected
        ));
        ui.label(format!(
            "Median σ: tx {:.4} ty {:.4} tz {:.4} mm, ω {:.5} φ {:.5} κ {:.5}° (the bands are drawn at ±{}σ; zoom in to see them)",
            median_sigma(0),
            median_sigma(1),
            median_sigma(2),
            median_sigma(3),
            median_sigma(4),
            median_sigma(5),
            self.sigmas
        ));
        let width = (ui.available_width() - 16.0) / 3.0;
        let sigmas = self.sigmas;
        ui.horizontal_wrapped(|ui| {
            let translation = time_plot("rigid_translation", "translation (mm)", (width, height));
            translation.show(ui, |plot_ui| {
                for (a, name) in ["tx", "ty", "tz"].iter().enumerate() {
                    let samples: Vec<(f64, f64, f64)> = poses
                        .iter()
                        .map(|p| (p.t_s, p.translation_mm[a], p.sigma[a]))
                        .collect();
                    line_with_band(plot_ui, name, AXIS_COLOURS[a], &samples, sigmas);
                }
            });
            let rotation = time_plot("rigid_rotation", "rotation (°)", (width, height));
            rotation.show(ui, |plot_ui| {
                for (a, name) in ["ω", "φ", "κ"].iter().enumerate() {
                    let samples: Vec<(f64, f64, f64)> = poses
                        .iter()
                        .map(|p| (p.t_s, p.angles_deg[a], p.sigma[3 + a]))
                        .collect();
                    line_with_band(plot_ui, name, AXIS_COLOURS[a], &samples, sigmas);
                }
            });
            let fit = time_plot("rigid_fit", "fit residual RMS (mm)", (width, height));
            fit.show(ui, |plot_ui| {
                let points: PlotPoints = poses.iter().map(|p| [p.t_s, p.fit_rms_mm]).collect();
                plot_ui.line(Line::new("rigid fit RMS", points));
            });
        });
    }

    fn platform_ui(&mut self, ui: &mut Ui, o: &PlatformOutcome, height: f32) {
        let c = &o.compensated;
        let markers = c.trajectories.markers;
        self.marker = self.marker.min(markers.saturating_sub(1));
        let posed = c.platform.iter().flatten().count();
        let band = o.band.as_ref().ok();
        ui.horizontal_wrapped(|ui| {
            ui.label(format!(
                "Moving platform: {posed} of {} frames with a global frame; pair-to-pair residual {:.3} mm.",
                c.platform.len(),
                o.pair.residual_mm
            ));
            egui::ComboBox::from_id_salt("platform_marker")
                .selected_text(format!("point {}", self.marker))
                .show_ui(ui, |ui| {
                    for j in 0..markers {
                        ui.selectable_value(&mut self.marker, j, format!("point {j}"));
                    }
                });
            ui.add_enabled(
                band.is_some_and(|b| b.band.is_some()),
                egui::Checkbox::new(&mut self.banded, "through the band-pass"),
            );
        });
        if let Some(m) = band.and_then(|b| b.motions.iter().find(|m| m.marker == self.marker)) {
            let peaks: Vec<String> = m
                .peaks
                .iter()
                .map(|p| format!("{:.3} Hz ({:.3} mm)", p.freq_hz, p.value))
                .collect();
            ui.label(format!(
                "Point {}: {:.3} mm RMS along its main direction ({:.2}, {:.2}, {:.2}); peaks {}",
                self.marker,
                m.along_rms_mm,
                m.direction.x,
                m.direction.y,
                m.direction.z,
                if peaks.is_empty() {
                    "none".into()
                } else {
                    peaks.join(", ")
                }
            ));
        }
        if let Err(e) = &o.band {
            ui.colored_label(ui.visuals().warn_fg_color, e);
        }
        let width = (ui.available_width() - 8.0) / 2.0;
        let j = self.marker;
        let shown = match band {
            Some(b) if self.banded => &b.filtered,
            _ => &c.trajectories,
        };
        ui.horizontal_wrapped(|ui| {
            time_plot(
                "platform_motion",
                "platform: REF pair's origin (mm, global)",
                (width, height),
            )
            .show(ui, |plot_ui| {
                let first = c.platform.iter().flatten().next().map(|p| p.position_mm);
                for (a, name) in ["x", "y", "z"].iter().enumerate() {
                    let points: PlotPoints = c
                        .platform
                        .iter()
                        .enumerate()
                        .filter_map(|(f, p)| {
                            let p = p.as_ref()?;
                            Some([c.trajectories.t_s[f], p.position_mm[a] - first?[a]])
                        })
                        .collect();
                    plot_ui
                        .line(Line::new(format!("platform {name}"), points).color(AXIS_COLOURS[a]));
                }
            });
            time_plot(
                "platform_structure",
                format!("point {j}: displacement (mm, global)"),
                (width, height),
            )
            .show(ui, |plot_ui| {
                let mean = |t: &oscilens_core::tracks::Trajectories| {
                    let seen: Vec<_> = (0..t.frames()).filter_map(|f| t.get(f, j)).collect();
                    seen.iter().sum::<nalgebra::Vector3<f64>>() / seen.len().max(1) as f64
                };
                let (m, m_without) = (mean(shown), mean(&o.uncompensated));
                for (a, name) in ["u", "v", "w"].iter().enumerate() {
                    let points: PlotPoints = (0..shown.frames())
                        .filter_map(|f| shown.get(f, j).map(|p| [shown.t_s[f], p[a] - m[a]]))
                        .collect();
                    plot_ui.line(
                        Line::new(format!("{name} compensated"), points).color(AXIS_COLOURS[a]),
                    );
                }
                // The REF pair's view without the platform's motion taken out.
                for (a, name) in ["x", "y", "z"].iter().enumerate() {
                    let points: PlotPoints = (0..o.uncompensated.frames())
                        .filter_map(|f| {
                            o.uncompensated
                                .get(f, j)
                                .map(|p| [o.uncompensated.t_s[f], p[a] - m_without[a]])
                        })
                        .collect();
                    plot_ui.line(
                        Line::new(format!("{name} as the moving pair saw it"), points)
                            .color(AXIS_COLOURS[a].gamma_multiply(0.5))
                            .style(LineStyle::dashed_loose()),
                    );
                }
            });
        });
    }

    fn audio_ui(&mut self, ui: &mut Ui, a: &AudioOutcome, height: f32) {
        ui.horizontal_wrapped(|ui| {
            ui.label(format!(
                "Audio sync on {}'s clock: {}",
                a.cameras.first().map_or("", |c| c.camera.as_str()),
                a.describe()
            ));
            ui.checkbox(&mut self.whole_sound, "whole sound");
        });
        // The first clap: where the reference's envelope first passes 30 % of its peak.
        let reference = a.cameras.first().map(|c| &c.envelope[..]).unwrap_or(&[]);
        let peak = reference.iter().copied().fold(0.0f32, f32::max);
        let onset = reference
            .iter()
            .position(|&v| v >= 0.3 * peak)
            .map_or(0.0, |i| i as f64 * ENVELOPE_BIN_S);
        let (from, to) = if self.whole_sound {
            (f64::NEG_INFINITY, f64::INFINITY)
        } else {
            (onset - 0.02, onset + 0.04)
        };
        Plot::new("audio_sync")
            .legend(Legend::default())
            .height(height)
            .x_axis_label("time on the reference clock (s)")
            .y_axis_label("sound amplitude (full scale)")
            .show(ui, |plot_ui| {
                for (k, c) in a.cameras.iter().enumerate() {
                    let shift = 1e-6 * c.clock_offset_us;
                    let points: PlotPoints = c
                        .envelope
                        .iter()
                        .enumerate()
                        .map(|(i, &v)| [i as f64 * ENVELOPE_BIN_S + shift, v as f64])
                        .filter(|p| p[0] >= from && p[0] <= to)
                        .collect();
                    let label = if k == 0 {
                        format!("{} (reference)", c.camera)
                    } else {
                        format!(
                            "{} {:+.1} µs, match {:.2}",
                            c.camera, c.clock_offset_us, c.waveform_match
                        )
                    };
                    plot_ui.line(Line::new(label, points));
                }
            });
    }
}
