//! The Results tabs: Spectra (per marker and axis, linear or log amplitude or PSD, the
//! largest peaks labelled, a cursor read-out with units, the excitation frequency
//! marked and set by a click), Shapes (the operating deflection shape along the beam
//! per line of markers and averaged, 2σ bars, the fitted mode and its MAC), and
//! Comparison (a reference file's overlay, the error trace and the figures). Every
//! number comes from the `DynamicsOutcome` the session's run made: the same one
//! `oscilens process` writes.

use std::path::PathBuf;

use egui::Ui;

use super::chooser::{self, Mode, Request};
use egui_plot::{
    CoordinatesFormatter, Corner, Legend, Line, Plot, PlotPoints, Points, Text, VLine,
};
use oscilens_core::dynamics::analysis::{DynamicsResult, ReferenceSensor, ShapeAbscissa};
use oscilens_core::dynamics::shapes::cantilever_mode;
use oscilens_core::dynamics::spectrum::largest_peaks;
use oscilens_core::pipeline::dynamics::DynamicsOutcome;

/// What the Spectra tab plots.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SpectrumKind {
    /// Amplitude, linear.
    Linear,
    /// Amplitude, log₁₀.
    #[default]
    Log,
    /// Welch's PSD, log₁₀.
    Psd,
}

/// What the user asked the Results tabs for.
#[derive(Debug, Clone, PartialEq)]
pub enum ResultsCommand {
    /// Run the dynamics again at this excitation frequency (Hz); None: find it.
    SetFrequency(Option<f64>),
    /// Compare with this reference (None: no comparison).
    SetReference(Option<ReferenceSensor>),
}

/// State of the Results tabs.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ResultsPanel {
    /// The marker of the spectrum (None: the phase marker).
    pub spectrum_marker: Option<usize>,
    /// The axis of the spectrum (None: the main axis).
    pub spectrum_axis: Option<usize>,
    /// Linear, log or PSD.
    pub spectrum_kind: SpectrumKind,
    /// The axis of the shape (None: the main axis).
    pub shape_axis: Option<usize>,
    /// What the Shapes tab plots along.
    pub shape_abscissa: ShapeAbscissa,
    /// The reference file chosen on the Comparison tab.
    pub reference_file: Option<PathBuf>,
    /// The marker it measured.
    pub reference_marker: usize,
    /// The axis it measured.
    pub reference_axis: usize,
}

/// A combo box of the result's axes.
fn axis_combo(ui: &mut Ui, id: &str, result: &DynamicsResult, axis: &mut usize) {
    egui::ComboBox::from_id_salt(id)
        .selected_text(result.axis_names[*axis])
        .show_ui(ui, |ui| {
            for (a, name) in result.axis_names.iter().enumerate() {
                ui.selectable_value(axis, a, *name);
            }
        });
}

/// A combo box of markers 0…n−1.
fn marker_combo(ui: &mut Ui, id: &str, markers: usize, marker: &mut usize) {
    egui::ComboBox::from_id_salt(id)
        .selected_text(format!("marker {marker}"))
        .show_ui(ui, |ui| {
            for j in 0..markers {
                ui.selectable_value(marker, j, format!("marker {j}"));
            }
        });
}

impl ResultsPanel {
    /// The Spectra tab.
    pub fn spectra_ui(
        &mut self,
        ui: &mut Ui,
        outcome: &DynamicsOutcome,
        busy: bool,
    ) -> Option<ResultsCommand> {
        let r = &outcome.result;
        let u = r.unit;
        let mut command = None;
        let mut marker = self.spectrum_marker.unwrap_or(r.phase_marker);
        let mut axis = self.spectrum_axis.unwrap_or_else(|| r.main_axis());
        ui.horizontal_wrapped(|ui| {
            marker_combo(ui, "spectrum marker", r.rest.len(), &mut marker);
            axis_combo(ui, "spectrum axis", r, &mut axis);
            ui.separator();
            ui.selectable_value(&mut self.spectrum_kind, SpectrumKind::Linear, "Amplitude");
            ui.selectable_value(&mut self.spectrum_kind, SpectrumKind::Log, "Log amplitude");
            ui.selectable_value(&mut self.spectrum_kind, SpectrumKind::Psd, "PSD");
            ui.separator();
            ui.label(format!(
                "Excitation {:.4} Hz ({})",
                r.freq_hz,
                if r.freq_estimated { "found" } else { "set" }
            ));
            if !r.freq_estimated
                && ui
                    .add_enabled(!busy, egui::Button::new("Find it"))
                    .clicked()
            {
                command = Some(ResultsCommand::SetFrequency(None));
            }
            ui.label("— click the plot to set it");
        });
        self.spectrum_marker = Some(marker);
        self.spectrum_axis = Some(axis);
        let list = if self.spectrum_kind == SpectrumKind::Psd {
            &r.psd
        } else {
            &r.spectra
        };
        let Some((_, _, s)) = list.iter().find(|(j, a, _)| *j == marker && *a == axis) else {
            ui.label(format!(
                "marker {marker} {}: no spectrum (more than 5 % of its frames missing)",
                r.axis_names[axis]
            ));
            return command;
        };
        let (log, y_unit) = match self.spectrum_kind {
            SpectrumKind::Linear => (false, format!("amplitude ({u})")),
            SpectrumKind::Log => (true, format!("amplitude ({u}), log₁₀")),
            SpectrumKind::Psd => (true, format!("PSD ({u}²/Hz), log₁₀")),
        };
        let floor = s.values.iter().skip(1).cloned().fold(0.0, f64::max) * 1e-9;
        let y = move |v: f64| {
            if log {
                v.max(floor.max(1e-300)).log10()
            } else {
                v
            }
        };
        let value_unit = if self.spectrum_kind == SpectrumKind::Psd {
            format!("{u}²/Hz")
        } else {
            u.to_string()
        };
        let read_out = value_unit.clone();
        let plot = Plot::new("spectrum")
            .legend(Legend::default())
            .x_axis_label("frequency (Hz)")
            .y_axis_label(y_unit)
            .y_axis_formatter(move |mark, _| {
                if log {
                    format!("{:.1e}", 10f64.powf(mark.value))
                } else {
                    format!("{:.3}", mark.value)
                }
            })
            .allow_double_click_reset(true)
            .coordinates_formatter(
                Corner::LeftTop,
                CoordinatesFormatter::new(move |p, _| {
                    let v = if log { 10f64.powf(p.y) } else { p.y };
                    format!("{:.3} Hz, {v:.4e} {read_out}", p.x)
                }),
            );
        let name = format!("marker {marker} {}", r.axis_names[axis]);
        let freq = r.freq_hz;
        let peaks = largest_peaks(s, 3);
        let ui_background = ui.visuals().extreme_bg_color.gamma_multiply(0.85);
        let response = plot.show(ui, |plot_ui| {
            let points: PlotPoints = s
                .freq_hz
                .iter()
                .zip(&s.values)
                .map(|(f, v)| [*f, y(*v)])
                .collect();
            plot_ui.line(Line::new(name.clone(), points));
            plot_ui.vline(VLine::new(format!("excitation {freq:.4} Hz"), freq));
            // Each peak's label above it (the curve ends below the text), readable.
            for (f, v) in &peaks {
                let text = format!("{f:.2} Hz\n{} {value_unit}", readable(*v));
                plot_ui.text(
                    Text::new(
                        "peaks",
                        [*f, y(*v)].into(),
                        egui::RichText::new(text)
                            .size(14.0)
                            .background_color(ui_background),
                    )
                    .anchor(egui::Align2::CENTER_BOTTOM),
                );
            }
            plot_ui.pointer_coordinate()
        });
        if response.response.clicked()
            && !busy
            && let Some(p) = response.inner
            && p.x > 0.0
            && p.x < 0.5 * r.fs_hz
        {
            command = Some(ResultsCommand::SetFrequency(Some(p.x)));
        }
        command
    }

    /// The Shapes tab: `grid` is (rows, cols) with marker j = row·cols + col.
    pub fn shapes_ui(&mut self, ui: &mut Ui, outcome: &DynamicsOutcome, grid: (usize, usize)) {
        let r = &outcome.result;
        let u = r.unit;
        let mut axis = self.shape_axis.unwrap_or_else(|| r.main_axis());
        let fit = |a: usize| r.modes.iter().find(|m| m.axis == a).map(|m| m.fit);
        ui.horizontal_wrapped(|ui| {
            axis_combo(ui, "shape axis", r, &mut axis);
            let names = |a: ShapeAbscissa| match a {
                ShapeAbscissa::Structure if r.beam.is_some() => "along the beam".to_string(),
                ShapeAbscissa::Structure => "along the long axis".to_string(),
                ShapeAbscissa::Axis(k) => format!("along {}", ["x", "y", "z"][k]),
            };
            egui::ComboBox::from_id_salt("shape abscissa")
                .selected_text(names(self.shape_abscissa))
                .show_ui(ui, |ui| {
                    for a in [
                        ShapeAbscissa::Structure,
                        ShapeAbscissa::Axis(0),
                        ShapeAbscissa::Axis(1),
                        ShapeAbscissa::Axis(2),
                    ] {
                        ui.selectable_value(&mut self.shape_abscissa, a, names(a));
                    }
                });
            ui.label(format!(
                "at {:.4} Hz, signed against marker {}",
                r.freq_hz, r.phase_marker
            ));
            ui.separator();
            match fit(axis) {
                Some(m) => ui.label(format!(
                    "fitted: mode {} × {:.4} {u}, MAC {:.6}, residual {:.5} {u}",
                    m.mode, m.scale, m.mac, m.residual_rms
                )),
                None => ui.label(
                    "no mode fitted: the structure is not a known beam (its clamp and length: the flow's step 3, or --beam)",
                ),
            };
        });
        self.shape_axis = Some(axis);
        let (abscissa, x_label) = r.shape_abscissa(self.shape_abscissa);
        let along = |j: usize| -> Option<f64> { abscissa.get(j).copied().flatten() };
        let (rows, cols) = grid;
        // The lines of markers run along the abscissa: the grid's columns (a row
        // index each) or its rows.
        use oscilens_core::stats::spread;
        let by_columns = spread((0..rows).filter_map(|row| along(row * cols)))
            >= spread((0..cols).filter_map(along));
        let (lines, points_per_line) = if by_columns {
            (cols, rows)
        } else {
            (rows, cols)
        };
        let marker = |line: usize, k: usize| {
            if by_columns {
                k * cols + line
            } else {
                line * cols + k
            }
        };
        Plot::new("shape")
            .legend(Legend::default().position(Corner::RightBottom))
            .x_axis_label(x_label)
            .y_axis_label(format!("signed amplitude ({u})"))
            .show(ui, |plot_ui| {
                let mut average: Vec<(f64, f64, usize)> = vec![(0.0, 0.0, 0); points_per_line];
                for l in 0..lines {
                    let line: Vec<[f64; 2]> = (0..points_per_line)
                        .filter_map(|k| {
                            let j = marker(l, k);
                            let h = r.harmonic(j, axis)?;
                            let x = along(j)?;
                            let a = &mut average[k];
                            *a = (a.0 + x, a.1 + h.signed_amp, a.2 + 1);
                            Some([x, h.signed_amp])
                        })
                        .collect();
                    plot_ui.points(
                        Points::new(
                            format!("line {l} (markers {}, {}, …)", marker(l, 0), marker(l, 1)),
                            line,
                        )
                        .radius(3.0),
                    );
                }
                for j in 0..r.rest.len() {
                    if let (Some(h), Some(x)) = (r.harmonic(j, axis), along(j)) {
                        let e = 2.0 * h.amp_std();
                        plot_ui.line(
                            Line::new("2σ", vec![[x, h.signed_amp - e], [x, h.signed_amp + e]])
                                .width(1.0),
                        );
                    }
                }
                let mean: Vec<[f64; 2]> = average
                    .iter()
                    .filter(|a| a.2 > 0)
                    .map(|a| [a.0 / a.2 as f64, a.1 / a.2 as f64])
                    .collect();
                plot_ui.line(Line::new("average over the lines", mean).width(1.5));
                if let (Some(m), Some(b), ShapeAbscissa::Structure) =
                    (fit(axis), r.beam, self.shape_abscissa)
                {
                    let curve: Vec<[f64; 2]> = (0..=200)
                        .map(|k| {
                            let s = b.length_mm * k as f64 / 200.0;
                            [s, m.scale * cantilever_mode(m.mode, s, b.length_mm).0]
                        })
                        .collect();
                    plot_ui.line(
                        Line::new(format!("mode {} fitted, MAC {:.5}", m.mode, m.mac), curve)
                            .width(2.0),
                    );
                }
            });
    }

    /// The Comparison tab.
    pub fn comparison_ui(
        &mut self,
        ui: &mut Ui,
        outcome: &DynamicsOutcome,
        busy: bool,
    ) -> Option<ResultsCommand> {
        let r = &outcome.result;
        let u = r.unit;
        let mut command = None;
        // The session's own reference, until the user loads another.
        if self.reference_file.is_none()
            && let Some(s) = &r.settings.reference
        {
            self.reference_file = Some(s.file.clone());
            self.reference_marker = s.marker;
            if let Some(a) = r.axis_names.iter().position(|n| *n == s.axis) {
                self.reference_axis = a;
            }
        }
        ui.horizontal_wrapped(|ui| {
            let load = ui
                .add_enabled(!busy, egui::Button::new("Load a reference…"))
                .clicked();
            if let Some(path) = chooser::pick_one(ui.ctx(), load, "reference file", || {
                Request::new(Mode::File, "The reference sensor's history")
                    .filter("Reference history (t_s,<name>_<unit>)", &["csv"])
            }) {
                self.reference_file = Some(path);
            }
            match &self.reference_file {
                Some(p) => ui.label(p.display().to_string()),
                None => ui.label("no reference file"),
            };
            marker_combo(
                ui,
                "reference marker",
                r.rest.len(),
                &mut self.reference_marker,
            );
            axis_combo(ui, "reference axis", r, &mut self.reference_axis);
            if ui
                .add_enabled(
                    !busy && self.reference_file.is_some(),
                    egui::Button::new("Compare"),
                )
                .clicked()
            {
                command = Some(ResultsCommand::SetReference(
                    self.reference_file.clone().map(|file| ReferenceSensor {
                        file,
                        marker: self.reference_marker,
                        axis: r.axis_names[self.reference_axis].to_string(),
                        max_offset_s: None,
                    }),
                ));
            }
            if r.reference.is_some() && ui.add_enabled(!busy, egui::Button::new("Clear")).clicked()
            {
                command = Some(ResultsCommand::SetReference(None));
            }
        });
        if let Some(t) = &r.amplitude_reference {
            ui.label(format!(
                "Against the amplitudes of {}: {} markers, RMS difference {:.5} {u}, largest {:.5} {u}",
                t.file.display(),
                t.rows.len(),
                t.rms_difference,
                t.max_difference
            ));
        }
        let Some(reference) = &r.reference else {
            ui.label(
                "Load a reference sensor's history (CSV: t_s,<name>_<unit>, unit m, mm, um, nm or px), \
                 choose the marker and axis it measured, then Compare.",
            );
            return command;
        };
        let c = &reference.comparison;
        egui::Grid::new("comparison figures")
            .num_columns(2)
            .show(ui, |ui| {
                let mut row = |name: &str, value: String| {
                    ui.label(name);
                    ui.label(value);
                    ui.end_row();
                };
                row(
                    "marker, axis",
                    format!("{} {}", reference.sensor.marker, reference.sensor.axis),
                );
                row("clock offset", format!("{:.4} ms", 1e3 * c.offset_s));
                row("correlation", format!("{:.5}", c.correlation));
                row("samples compared", c.samples.to_string());
                row("RMSE", format!("{:.5} {u}", c.rmse));
                row("NRMSE", format!("{:.3} %", 100.0 * c.nrmse));
                row("largest error", format!("{:.5} {u}", c.max_error));
                if let Some((cam, rf)) = c.harmonics {
                    row(
                        "amplitude camera / reference",
                        format!("{:.5} / {:.5} {u}", cam.amplitude, rf.amplitude),
                    );
                    row(
                        "phase difference",
                        format!(
                            "{:.3}°",
                            oscilens_core::dynamics::harmonic::wrap(cam.phase_rad - rf.phase_rad)
                                .to_degrees()
                        ),
                    );
                }
            });
        let height = ui.available_height();
        let overlay = |k: usize| -> Vec<[f64; 2]> {
            reference.overlay.iter().map(|p| [p[0], p[k]]).collect()
        };
        Plot::new("comparison overlay")
            .height(0.6 * height)
            .legend(Legend::default())
            .y_axis_label(format!("displacement ({u})"))
            .show(ui, |plot_ui| {
                plot_ui.line(Line::new("camera", overlay(1)));
                plot_ui.line(Line::new("reference", overlay(2)));
            });
        Plot::new("comparison error")
            .legend(Legend::default())
            .y_axis_formatter(|mark, _| format!("{:.3}", mark.value))
            .x_axis_label("time (s)")
            .y_axis_label(format!("error ({u})"))
            .show(ui, |plot_ui| {
                let error: Vec<[f64; 2]> = reference
                    .overlay
                    .iter()
                    .map(|p| [p[0], p[1] - p[2]])
                    .collect();
                plot_ui.line(Line::new("camera − reference", error));
            });
        command
    }
}

/// A value as a person reads it: four decimals between 0.001 and 10 000, else
/// scientific notation.
fn readable(v: f64) -> String {
    if (1e-3..1e4).contains(&v.abs()) {
        format!("{v:.4}")
    } else {
        format!("{v:.3e}")
    }
}
