//! The Recordings tab: recordings opened by dialog or dropped on the window, a table
//! of what each holds, a viewer with a time slider (video frames, or frames made from
//! events with the chosen method — the live preview of the settings — and the event
//! rate), and the sync check of two event cameras with its correlation curve.
//! Reading a recording's summary and the sync check run on threads of their own; the
//! one frame shown is read where it is drawn.

use std::path::{Path, PathBuf};
use std::sync::mpsc::{Receiver, channel};

use egui::{TextureHandle, Ui};

use super::chooser::{self, Mode, Request};
use egui_plot::{Line, Plot, PlotPoints, VLine};
use oscilens_core::events::reconstruct::Method;
use oscilens_core::events::to_frames::{EventFrameOptions, Timing};
use oscilens_core::events::{EventInfo, OpenOptions};
use oscilens_core::frames::{self, FrameSource, VideoInfo};
use oscilens_core::pipeline::recordings::{EventSync, SyncOptions, SyncSignal, event_summary};
use oscilens_core::progress::Silent;

/// Event-rate bin of the rate plot (µs).
const RATE_BIN_US: f64 = 1000.0;

/// Extensions of event recordings; anything else is opened as frames.
const EVENT_EXTENSIONS: [&str; 5] = ["aedat4", "raw", "dat", "csv", "txt"];

/// What a recording holds, once read.
pub enum Summary {
    /// Frames.
    Video(VideoInfo),
    /// Events, with the rate in events per millisecond.
    Events(Box<EventInfo>, Vec<u32>),
}

/// One opened recording.
pub struct Recording {
    /// The file (or folder).
    pub path: PathBuf,
    /// Its summary; None while it is being read.
    pub summary: Option<Result<Summary, String>>,
    receiver: Option<Receiver<Result<Summary, String>>>,
}

impl Recording {
    fn is_events(&self) -> bool {
        is_event_file(&self.path)
    }
}

fn is_event_file(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| EVENT_EXTENSIONS.iter().any(|k| e.eq_ignore_ascii_case(k)))
}

/// How frames are made from events in the viewer.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EventViewSettings {
    /// Index into [`Method::NAMES`].
    pub method: usize,
    /// Frames per second.
    pub rate_hz: f64,
    /// Overlap of consecutive windows (0 to 0.9).
    pub overlap: f64,
    /// Time-surface time constant (ms).
    pub tau_ms: f64,
    /// High-pass cut-off (Hz).
    pub cutoff_hz: f64,
    /// Anchored image: half-length of its window (ms).
    pub window_ms: f64,
}

impl Default for EventViewSettings {
    fn default() -> Self {
        Self {
            method: 0,
            rate_hz: 100.0,
            overlap: 0.0,
            tau_ms: 5.0,
            cutoff_hz: 5.0,
            window_ms: 30.0,
        }
    }
}

impl EventViewSettings {
    /// The frame options these settings stand for.
    pub fn options(&self) -> EventFrameOptions {
        let name = Method::NAMES[self.method.min(Method::NAMES.len() - 1)];
        let method =
            Method::with_parameters(name, self.tau_ms * 1e3, self.cutoff_hz, 0.2, self.window_ms)
                .expect("a name from Method::NAMES");
        EventFrameOptions {
            timing: Timing::fixed(self.rate_hz, None, Some(self.overlap)).unwrap_or(
                Timing::FixedRate {
                    rate_hz: 100.0,
                    window_us: 10_000.0,
                },
            ),
            method,
            full_scale: None,
        }
    }
}

/// The recording in the viewer opened as frames: its index, the settings it was made
/// with, and the source (or why it did not open).
type OpenSource = (usize, [u64; 6], Result<Box<dyn FrameSource>, String>);

/// The frame shown, with what it was made from.
struct Shown {
    key: (usize, usize, [u64; 6]),
    texture: TextureHandle,
}

/// The state of the Recordings tab.
#[derive(Default)]
pub struct RecordingsPanel {
    /// The opened recordings.
    pub recordings: Vec<Recording>,
    /// The one in the viewer.
    pub selected: Option<usize>,
    /// The frame shown.
    pub frame: usize,
    /// How event recordings are made into frames.
    pub settings: EventViewSettings,
    source: Option<OpenSource>,
    shown: Option<Shown>,
    /// The sync check's two cameras (indices into `recordings`).
    pub sync_pair: (Option<usize>, Option<usize>),
    /// Its histogram bin (µs).
    pub sync_bin_us: f64,
    /// Count brightness reversals instead of events (for a vibrating structure).
    pub sync_reversals: bool,
    /// Its result.
    pub sync: Option<Result<EventSync, String>>,
    /// The sync check asked for, until the workbench starts it on the worker.
    sync_request: Option<SyncRequest>,
    /// Whether the sync check runs on the worker.
    sync_running: bool,
}

/// A sync check of two event recordings, for the worker.
#[derive(Debug, Clone)]
pub struct SyncRequest {
    /// The reference recording.
    pub a: PathBuf,
    /// The recording whose lag behind `a` is found.
    pub b: PathBuf,
    /// How they are compared.
    pub options: SyncOptions,
}

impl RecordingsPanel {
    /// Opens recordings: each one's summary is read on a thread.
    pub fn open(&mut self, paths: impl IntoIterator<Item = PathBuf>) {
        for path in paths {
            if self.recordings.iter().any(|r| r.path == path) {
                continue;
            }
            let (tx, rx) = channel();
            let p = path.clone();
            std::thread::spawn(move || {
                let _ = tx.send(read_summary(&p));
            });
            self.recordings.push(Recording {
                path,
                summary: None,
                receiver: Some(rx),
            });
            if self.selected.is_none() {
                self.selected = Some(self.recordings.len() - 1);
            }
        }
        if self.sync_bin_us <= 0.0 {
            self.sync_bin_us = 100.0;
        }
    }

    /// True while a summary or the sync check is being computed.
    pub fn busy(&self) -> bool {
        self.sync_running
            || self.sync_request.is_some()
            || self.recordings.iter().any(|r| r.receiver.is_some())
    }

    fn poll(&mut self) {
        for r in &mut self.recordings {
            if let Some(rx) = &r.receiver
                && let Ok(s) = rx.try_recv()
            {
                r.summary = Some(s);
                r.receiver = None;
            }
        }
    }

    /// Starts the sync check of the chosen pair.
    pub fn check_sync(&mut self) {
        let (Some(a), Some(b)) = self.sync_pair else {
            return;
        };
        let (a, b) = (
            self.recordings[a].path.clone(),
            self.recordings[b].path.clone(),
        );
        let options = SyncOptions {
            bin_us: self.sync_bin_us,
            max_lag_us: (100.0 * self.sync_bin_us).max(10_000.0),
            signal: if self.sync_reversals {
                SyncSignal::Reversals
            } else {
                SyncSignal::Events
            },
            ..SyncOptions::default()
        };
        self.sync = None;
        self.sync_request = Some(SyncRequest { a, b, options });
    }

    /// The sync check asked for, to start on the worker.
    pub fn take_sync_request(&mut self) -> Option<SyncRequest> {
        self.sync_request.take()
    }

    /// Marks the sync check as running on the worker (or not, when it could not start).
    pub fn set_sync_running(&mut self, running: bool) {
        self.sync_running = running;
    }

    /// Takes the sync check's answer from the worker.
    pub fn take_sync(&mut self, answer: Result<EventSync, String>) {
        self.sync_running = false;
        self.sync = Some(answer);
    }

    /// Draws the tab.
    pub fn ui(&mut self, ui: &mut Ui) {
        self.poll();
        if self.busy() {
            ui.ctx()
                .request_repaint_after(std::time::Duration::from_millis(50));
        }
        let dropped = dropped_paths(ui.ctx());
        if !dropped.is_empty() {
            self.open(dropped);
        }
        ui.horizontal_wrapped(|ui| {
            let open = ui.button("Open recordings...").clicked();
            if let Some(files) = chooser::pick(ui.ctx(), open, "recordings tab", || {
                Request::new(Mode::Files, "Open recordings").filter(
                    "recordings",
                    &[
                        "aedat4", "raw", "dat", "csv", "txt", "cih", "cihx", "mraw", "cine", "avi",
                        "png", "tif", "tiff", "jpg", "bmp",
                    ],
                )
            }) {
                self.open(files);
            }
            ui.label(format!(
                "{} recordings (or drop files on the window)",
                self.recordings.len()
            ));
        });
        ui.separator();
        self.table(ui);
        ui.separator();
        ui.columns(2, |cols| {
            self.viewer(&mut cols[0]);
            self.sync_ui(&mut cols[1]);
        });
    }

    fn table(&mut self, ui: &mut Ui) {
        egui::Grid::new("recordings")
            .striped(true)
            .num_columns(6)
            .show(ui, |ui| {
                for h in [
                    "recording",
                    "kind",
                    "size",
                    "rate / events",
                    "duration",
                    "time range",
                ] {
                    ui.strong(h);
                }
                ui.end_row();
                for (i, r) in self.recordings.iter().enumerate() {
                    let name = r.path.file_name().map_or_else(
                        || r.path.display().to_string(),
                        |n| n.to_string_lossy().into_owned(),
                    );
                    if ui
                        .selectable_label(self.selected == Some(i), name)
                        .clicked()
                    {
                        self.selected = Some(i);
                        self.frame = 0;
                    }
                    match &r.summary {
                        None => {
                            ui.label(if r.is_events() { "events" } else { "frames" });
                            ui.label("reading...");
                            ui.end_row();
                        }
                        Some(Err(e)) => {
                            ui.label("error");
                            ui.colored_label(ui.visuals().error_fg_color, e);
                            ui.end_row();
                        }
                        Some(Ok(Summary::Video(v))) => {
                            ui.label(format!("frames, {} bit", v.bit_depth));
                            ui.label(format!("{}×{} px", v.width, v.height));
                            ui.label(v.fps.map_or("-".into(), |f| format!("{f} frames/s")));
                            ui.label(v.duration_s.map_or(format!("{} frames", v.frames), |d| {
                                format!("{d:.3} s, {} frames", v.frames)
                            }));
                            ui.label("-");
                            ui.end_row();
                        }
                        Some(Ok(Summary::Events(s, _))) => {
                            ui.label("events");
                            ui.label(match (s.width, s.height) {
                                (Some(w), Some(h)) => format!("{w}×{h} px"),
                                _ => "-".into(),
                            });
                            ui.label(format!("{} events ({} ON)", s.events, s.on));
                            let span = s.t_first_us.zip(s.t_last_us).map(|(a, b)| b - a);
                            ui.label(
                                span.map_or("-".into(), |d| format!("{:.3} s", d as f64 * 1e-6)),
                            );
                            ui.label(match (s.t_first_us, s.t_last_us) {
                                (Some(a), Some(b)) => format!("{a} .. {b} µs"),
                                _ => "-".into(),
                            });
                            ui.end_row();
                        }
                    }
                }
            });
    }

    fn settings_key(&self) -> [u64; 6] {
        let s = &self.settings;
        [
            s.method as u64,
            s.rate_hz.to_bits(),
            s.overlap.to_bits(),
            s.tau_ms.to_bits(),
            s.cutoff_hz.to_bits(),
            s.window_ms.to_bits(),
        ]
    }

    fn viewer(&mut self, ui: &mut Ui) {
        let Some(i) = self.selected.filter(|&i| i < self.recordings.len()) else {
            ui.label("Open a recording to view it.");
            return;
        };
        let events = self.recordings[i].is_events();
        if events {
            ui.horizontal(|ui| {
                egui::ComboBox::from_id_salt("method")
                    .selected_text(Method::NAMES[self.settings.method])
                    .show_ui(ui, |ui| {
                        for (k, name) in Method::NAMES.iter().enumerate() {
                            ui.selectable_value(&mut self.settings.method, k, *name);
                        }
                    });
                ui.add(
                    egui::DragValue::new(&mut self.settings.rate_hz)
                        .update_while_editing(false)
                        .range(1.0..=20_000.0)
                        .suffix(" frames/s"),
                );
                ui.add(
                    egui::DragValue::new(&mut self.settings.overlap)
                        .update_while_editing(false)
                        .range(0.0..=0.9)
                        .speed(0.01)
                        .prefix("overlap "),
                );
            });
            ui.horizontal(|ui| match self.settings.method {
                1 => {
                    ui.add(
                        egui::DragValue::new(&mut self.settings.tau_ms)
                            .update_while_editing(false)
                            .range(0.01..=1000.0)
                            .prefix("τ ")
                            .suffix(" ms"),
                    );
                }
                2 => {
                    ui.add(
                        egui::DragValue::new(&mut self.settings.cutoff_hz)
                            .update_while_editing(false)
                            .range(0.0..=1000.0)
                            .prefix("cut-off ")
                            .suffix(" Hz"),
                    );
                }
                3 => {
                    ui.add(
                        egui::DragValue::new(&mut self.settings.window_ms)
                            .update_while_editing(false)
                            .range(0.1..=1000.0)
                            .prefix("anchor window ± ")
                            .suffix(" ms"),
                    )
                    .on_hover_text("at least one vibration period");
                }
                _ => {
                    ui.label("signed sum of the window's events");
                }
            });
        }
        let key = self.settings_key();
        let reopen = !matches!(&self.source, Some((j, k, _)) if *j == i && (*k == key || !events));
        if reopen {
            let path = &self.recordings[i].path;
            let source =
                frames::open_with(path, self.settings.options()).map_err(|e| e.to_string());
            self.source = Some((i, key, source));
            self.shown = None;
        }
        let Some((_, _, source)) = &mut self.source else {
            return;
        };
        let source = match source {
            Ok(s) => s,
            Err(e) => {
                ui.colored_label(ui.visuals().error_fg_color, e.as_str());
                return;
            }
        };
        let count = source.frames();
        if count == 0 {
            ui.label("no frames");
            return;
        }
        self.frame = self.frame.min(count - 1);
        ui.spacing_mut().slider_width = (ui.available_width() - 120.0).max(100.0);
        ui.add(egui::Slider::new(&mut self.frame, 0..=count - 1).text("frame"));
        if let Some(t) = source.frame_time_s(self.frame) {
            ui.label(format!("t = {:.4} s", t));
        }
        let want = (i, self.frame, key);
        if self.shown.as_ref().is_none_or(|s| s.key != want) {
            match source.read(self.frame) {
                Ok(img) => {
                    let full = ((1u32 << source.bit_depth()) - 1) as f32;
                    let texture = super::tracking::frames::grey_texture_to(
                        ui.ctx(),
                        "recording frame",
                        &img,
                        full,
                    );
                    self.shown = Some(Shown { key: want, texture });
                }
                Err(e) => {
                    ui.colored_label(ui.visuals().error_fg_color, e.to_string());
                    return;
                }
            }
        }
        if let Some(shown) = &self.shown {
            let size = shown.texture.size_vec2();
            let scale = (ui.available_width() / size.x)
                .min(340.0 / size.y)
                .max(0.05);
            ui.image((shown.texture.id(), size * scale));
        }
        if let Some(Ok(Summary::Events(_, rate))) = &self.recordings[i].summary {
            let t = source.frame_time_s(self.frame).unwrap_or(0.0) * 1e3;
            let points: PlotPoints = rate
                .iter()
                .enumerate()
                .map(|(k, &n)| [k as f64, n as f64])
                .collect();
            Plot::new("event rate")
                .height(110.0)
                .x_axis_label("time from the first event (ms)")
                .y_axis_label("events / ms")
                .show(ui, |plot| {
                    plot.line(Line::new("events per ms", points));
                    plot.vline(VLine::new("frame", t));
                });
        }
    }

    fn sync_ui(&mut self, ui: &mut Ui) {
        ui.strong("Sync check of two event cameras");
        let events: Vec<usize> = (0..self.recordings.len())
            .filter(|&i| self.recordings[i].is_events())
            .collect();
        let name = |i: Option<usize>| {
            i.and_then(|i| self.recordings.get(i))
                .and_then(|r| r.path.file_name())
                .map_or("choose...".to_string(), |n| {
                    n.to_string_lossy().into_owned()
                })
        };
        let (mut a, mut b) = self.sync_pair;
        ui.horizontal_wrapped(|ui| {
            ui.label("A");
            egui::ComboBox::from_id_salt("sync a")
                .selected_text(name(a))
                .show_ui(ui, |ui| {
                    for &i in &events {
                        ui.selectable_value(&mut a, Some(i), name(Some(i)));
                    }
                });
            ui.label("B");
            egui::ComboBox::from_id_salt("sync b")
                .selected_text(name(b))
                .show_ui(ui, |ui| {
                    for &i in &events {
                        ui.selectable_value(&mut b, Some(i), name(Some(i)));
                    }
                });
        });
        self.sync_pair = (a, b);
        ui.checkbox(&mut self.sync_reversals, "count brightness reversals")
            .on_hover_text(
                "For a vibrating structure seen from different sides: its turning points are \
                 shared by every view, while the event rates lag them differently in each.",
            );
        ui.horizontal_wrapped(|ui| {
            ui.add(
                egui::DragValue::new(&mut self.sync_bin_us)
                    .update_while_editing(false)
                    .range(1.0..=100_000.0)
                    .prefix("bin ")
                    .suffix(" µs"),
            );
            let ready =
                a.is_some() && b.is_some() && !self.sync_running && self.sync_request.is_none();
            if ui
                .add_enabled(ready, egui::Button::new("Check sync"))
                .clicked()
            {
                self.check_sync();
            }
        });
        match &self.sync {
            None if self.sync_running || self.sync_request.is_some() => {
                ui.label("correlating...");
            }
            None => {
                let counted = if self.sync_reversals {
                    "Brightness-reversal"
                } else {
                    "Event-count"
                };
                ui.label(format!(
                    "{counted} histograms, AR(1) pre-whitened, cross-correlated."
                ));
            }
            Some(Err(e)) => {
                ui.colored_label(ui.visuals().error_fg_color, e.as_str());
            }
            Some(Ok(r)) => {
                ui.label(format!("offset {:.1} µs (B lags A)", r.offset_us));
                ui.label(format!(
                    "peak correlation {:.3}, α {:.3}, {} bins of {} µs",
                    r.peak, r.alpha, r.bins, r.bin_us
                ));
                if let Some(note) = r.ambiguity() {
                    ui.colored_label(ui.visuals().warn_fg_color, note);
                }
                let points: PlotPoints = r.curve.iter().map(|&(lag, c)| [lag, c]).collect();
                Plot::new("sync curve")
                    .height(180.0)
                    .x_axis_label("lag of B (µs)")
                    .y_axis_label("correlation")
                    .show(ui, |plot| {
                        plot.line(Line::new("correlation", points));
                        plot.vline(VLine::new("offset", r.offset_us));
                    });
            }
        }
    }
}

/// The paths of the files dropped on the window this frame.
pub(super) fn dropped_paths(ctx: &egui::Context) -> Vec<PathBuf> {
    ctx.input(|i| {
        i.raw
            .dropped_files
            .iter()
            .map(|f| f.path().to_path_buf())
            .filter(|p| !p.as_os_str().is_empty())
            .collect()
    })
}

fn read_summary(path: &Path) -> Result<Summary, String> {
    if is_event_file(path) {
        let (info, rate) = event_summary(path, OpenOptions::default(), RATE_BIN_US, &Silent)
            .map_err(|e| e.to_string())?;
        Ok(Summary::Events(Box::new(info), rate))
    } else {
        let source = frames::open(path).map_err(|e| e.to_string())?;
        Ok(Summary::Video(frames::info(source.as_ref())))
    }
}
