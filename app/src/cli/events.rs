//! `oscilens events …`: what a recording holds, conversion between formats, frames,
//! the sync check; `synth events`; `track events` (the moment tracker).

use std::path::PathBuf;

use anyhow::{Context, bail};
use clap::{Args, Subcommand};
use oscilens_core::events::aedat4::Compression;
use oscilens_core::events::evt3::TimeLowPolicy;
use oscilens_core::events::reconstruct::Method;
use oscilens_core::events::text::{TextLayout, TimeUnit};
use oscilens_core::events::to_frames::{EventFrameOptions, Timing};
use oscilens_core::events::{self, OpenOptions};
use oscilens_core::pipeline::event_tracking::{CameraEvents, MomentOptions, track_event_cameras};
use oscilens_core::pipeline::frames::Corners;
use oscilens_core::pipeline::recordings::{
    ConvertOptions, SyncClock, SyncOptions, SyncSignal, convert_events, export_event_frames,
    sync_events, write_synthetic_events,
};
use oscilens_core::rig::Rig;
use oscilens_core::sync::PeakFit;
use oscilens_core::synth::events::EventSimOptions;
use oscilens_core::synth::{SynthOptions, synthesize};

use super::StderrProgress;

#[derive(Debug, Subcommand)]
pub(crate) enum EventsCommand {
    /// Counts, time range and pixel range of a recording (streams the whole file);
    /// for AEDAT 4 every stream with its packets and elements.
    Info {
        /// The recording: .aedat4, Prophesee .raw (EVT 2.0/3.0) or .dat, or .csv/.txt.
        file: PathBuf,
        #[command(flatten)]
        input: InputArgs,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
    /// Converts a recording to AEDAT 4.0 (.aedat4) or text (.csv: t_us,x,y,on).
    Convert(ConvertArgs),
    /// Makes frames from a recording and writes them as PNG (frame_NNNNNN.png, grey
    /// 128 = no change) with times.csv (frame, t_us).
    Frames(FramesArgs),
    /// The clock offset of camera B against A from cross-correlated event-count
    /// histograms (AR(1) pre-whitened, parabolic peak): B's times minus the offset are
    /// on A's clock.
    Sync(SyncArgs),
}

#[derive(Debug, Args)]
pub(crate) struct FramesArgs {
    /// The recording.
    input: PathBuf,
    /// The folder to write.
    #[arg(long)]
    out: PathBuf,
    #[command(flatten)]
    read: InputArgs,
    /// Frames per second (fixed rate).
    #[arg(long, default_value_t = 1000.0)]
    rate_hz: f64,
    /// Window of each frame (ms); by default one frame period, or as --overlap says.
    #[arg(long)]
    window_ms: Option<f64>,
    /// Overlap of consecutive windows, 0 to below 1 (e.g. 0.5).
    #[arg(long)]
    overlap: Option<f64>,
    /// Instead of a fixed rate: one frame per this many events.
    #[arg(long, conflicts_with_all = ["window_ms", "overlap"])]
    events_per_frame: Option<usize>,
    /// accumulate, time-surface, high-pass or anchored (range-anchored counts: whole
    /// markers, needs --anchor-ms of at least one vibration period).
    #[arg(long, default_value = "high-pass")]
    method: String,
    /// Time-surface time constant (ms).
    #[arg(long, default_value_t = 1.0)]
    tau_ms: f64,
    /// High-pass cut-off frequency (Hz).
    #[arg(long, default_value_t = 5.0)]
    cutoff_hz: f64,
    /// High-pass log-intensity step per event.
    #[arg(long, default_value_t = 0.2)]
    contrast: f64,
    /// Anchored image: half-length of its window (ms).
    #[arg(long, default_value_t = 30.0)]
    anchor_ms: f64,
    /// The value shown white (its negative black); by default per method.
    #[arg(long)]
    full_scale: Option<f32>,
    /// Frames A..B only (B excluded).
    #[arg(long)]
    range: Option<String>,
}

/// How to read inputs whose files do not say it.
#[derive(Debug, Args)]
pub(crate) struct InputArgs {
    /// Text input: the zero-based fields of t, x, y and polarity.
    #[arg(long, value_delimiter = ',', num_args = 4, default_values_t = [0usize, 1, 2, 3])]
    columns: Vec<usize>,
    /// Text input: the unit of t (s, ms, us, ns).
    #[arg(long, default_value = "us")]
    time_unit: TimeUnit,
    /// EVT 3.0: keep timestamps as written even where a TIME_LOW goes back (by
    /// default time never decreases).
    #[arg(long)]
    as_written: bool,
}

impl InputArgs {
    fn options(&self) -> OpenOptions {
        OpenOptions {
            text: TextLayout {
                columns: [
                    self.columns[0],
                    self.columns[1],
                    self.columns[2],
                    self.columns[3],
                ],
                time_unit: self.time_unit,
            },
            time_low: if self.as_written {
                TimeLowPolicy::AsWritten
            } else {
                TimeLowPolicy::Monotonic
            },
        }
    }
}

#[derive(Debug, Args)]
pub(crate) struct ConvertArgs {
    /// The recording to read.
    input: PathBuf,
    /// The file to write: .aedat4, .csv or .txt.
    #[arg(long)]
    out: PathBuf,
    #[command(flatten)]
    read: InputArgs,
    /// AEDAT 4 packet compression: lz4, zstd or none.
    #[arg(long, default_value = "lz4")]
    compression: String,
    /// Sensor size written to AEDAT 4, WxH (px); by default the input's.
    #[arg(long)]
    geometry: Option<String>,
    /// Added to every timestamp (µs); minus a sync offset puts camera B on A's clock.
    #[arg(long, default_value_t = 0, allow_hyphen_values = true)]
    shift_us: i64,
}

#[derive(Debug, Args)]
pub(crate) struct SyncArgs {
    /// Camera A's recording.
    a: PathBuf,
    /// Camera B's recording.
    b: PathBuf,
    #[command(flatten)]
    read: InputArgs,
    /// Histogram bin (µs).
    #[arg(long, default_value_t = 100.0)]
    bin_us: f64,
    /// Largest offset looked for (µs).
    #[arg(long, default_value_t = 10_000.0)]
    max_lag_us: f64,
    /// Compare from each recording's first event (for unrelated clocks).
    #[arg(long)]
    own_starts: bool,
    /// Locate the correlation peak with the papers' parabola instead of the triangle
    /// (exact for binned counts).
    #[arg(long)]
    parabola: bool,
    /// Locate a broad correlation peak (of unwhitened counts, --alpha 0) by a
    /// least-squares parabola over its top.
    #[arg(long, conflicts_with = "parabola")]
    broad: bool,
    /// A fixed pre-whitening coefficient (0 = none) instead of the fitted AR(1) one.
    #[arg(long)]
    alpha: Option<f64>,
    /// Count the pixels' brightness reversals instead of the events: for a vibrating
    /// structure seen from different sides (its turning points are shared; the event
    /// rates lag them differently in each view).
    #[arg(long)]
    reversals: bool,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
}

pub(crate) fn run(command: EventsCommand) -> anyhow::Result<()> {
    match command {
        EventsCommand::Info { file, input, json } => info(&file, &input, json),
        EventsCommand::Convert(a) => convert(a),
        EventsCommand::Frames(a) => frames(a),
        EventsCommand::Sync(a) => sync(a),
    }
}

fn sync(a: SyncArgs) -> anyhow::Result<()> {
    let fit = if a.parabola {
        PeakFit::Parabola
    } else if a.broad {
        PeakFit::Broad
    } else {
        PeakFit::Triangle
    };
    let clock = if a.own_starts {
        SyncClock::OwnStarts
    } else {
        SyncClock::Shared
    };
    let options = SyncOptions {
        open: a.read.options(),
        bin_us: a.bin_us,
        max_lag_us: a.max_lag_us,
        clock,
        fit,
        alpha: a.alpha,
        signal: if a.reversals {
            SyncSignal::Reversals
        } else {
            SyncSignal::Events
        },
    };
    let r = sync_events(&a.a, &a.b, options, &StderrProgress::new())?;
    if a.json {
        let v = serde_json::json!({
            "offset_us": r.offset_us,
            "alpha": r.alpha,
            "peak": r.peak,
            "period_us": r.period_us,
            "nearest_zero_us": r.nearest_zero_us(),
        });
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        println!(
            "offset {:.1} µs (B lags A), peak correlation {:.3}, α {:.3}, {} bins of {} µs",
            r.offset_us, r.peak, r.alpha, r.bins, r.bin_us
        );
    }
    if let Some(note) = r.ambiguity() {
        eprintln!("warning: {note}");
    }
    Ok(())
}

fn frames(a: FramesArgs) -> anyhow::Result<()> {
    let timing = match a.events_per_frame {
        Some(events) => Timing::EventCount { events },
        None => Timing::fixed(a.rate_hz, a.window_ms, a.overlap)
            .map_err(|e| anyhow::anyhow!("expected {e}"))?,
    };
    let method = Method::with_parameters(
        &a.method,
        a.tau_ms * 1e3,
        a.cutoff_hz,
        a.contrast,
        a.anchor_ms,
    )
    .ok_or_else(|| {
        anyhow::anyhow!(
            "--method {:?}: one of {}",
            a.method,
            Method::NAMES.join(", ")
        )
    })?;
    let options = EventFrameOptions {
        timing,
        method,
        full_scale: a.full_scale,
    };
    let range = super::video::parse_range(a.range.as_deref())?;
    let n = export_event_frames(
        &a.input,
        a.read.options(),
        options,
        &a.out,
        range,
        &StderrProgress::new(),
    )?;
    println!("wrote {n} frames and times.csv to {}", a.out.display());
    Ok(())
}

fn convert(a: ConvertArgs) -> anyhow::Result<()> {
    let compression = match a.compression.to_ascii_lowercase().as_str() {
        "lz4" => Compression::Lz4,
        "zstd" => Compression::Zstd,
        "none" => Compression::None,
        other => anyhow::bail!("--compression {other:?}: one of lz4, zstd, none"),
    };
    let geometry =
        match &a.geometry {
            None => None,
            Some(g) => {
                let parsed = g
                    .split_once(['x', 'X'])
                    .and_then(|(w, h)| Some((w.trim().parse().ok()?, h.trim().parse().ok()?)));
                Some(parsed.ok_or_else(|| {
                    anyhow::anyhow!("--geometry {g:?}: expected WxH, e.g. 640x480")
                })?)
            }
        };
    let options = ConvertOptions {
        open: a.read.options(),
        compression,
        geometry,
        shift_us: a.shift_us,
    };
    let n = convert_events(&a.input, &a.out, options, &StderrProgress::new())?;
    println!("{}: {n} events written", a.out.display());
    Ok(())
}

fn info(file: &std::path::Path, input: &InputArgs, json: bool) -> anyhow::Result<()> {
    let mut source = events::open_with(file, input.options())?;
    let s = events::info(source.as_mut())?;
    if json {
        println!("{}", serde_json::to_string_pretty(&s)?);
        return Ok(());
    }
    let range = |a: Option<u16>, b: Option<u16>| match (a, b) {
        (Some(a), Some(b)) => format!("{a}..{b}"),
        _ => "-".into(),
    };
    let time = |t: Option<i64>| t.map_or("-".into(), |t| t.to_string());
    println!(
        "{}: {} events ({} ON, {} OFF), t {} .. {} µs, x {}, y {}, sensor {}",
        file.display(),
        s.events,
        s.on,
        s.off,
        time(s.t_first_us),
        time(s.t_last_us),
        range(s.x_min, s.x_max),
        range(s.y_min, s.y_max),
        match (s.width, s.height) {
            (Some(w), Some(h)) => format!("{w}×{h} px"),
            _ => "size not in the file".into(),
        }
    );
    for st in &s.streams {
        println!(
            "  stream {} {} ({}): {} packets, {} elements, t {} .. {} µs",
            st.id,
            st.kind,
            st.name,
            st.packets,
            st.elements,
            time(st.t_first_us),
            time(st.t_last_us)
        );
    }
    Ok(())
}

#[derive(Debug, Args)]
pub(crate) struct SynthEventsArgs {
    /// Preset: beam-mode1 or beam-mode2.
    #[arg(long, default_value = "beam-mode1")]
    preset: String,
    /// Output folder.
    #[arg(long)]
    out: PathBuf,
    /// Length of the recording (s).
    #[arg(long, default_value_t = 0.1)]
    duration_s: f64,
    /// Renders per second the events are interpolated between.
    #[arg(long, default_value_t = EventSimOptions::default().internal_rate_hz)]
    internal_rate_hz: f64,
    /// Number of cameras.
    #[arg(long, default_value_t = SynthOptions::default().cameras)]
    cameras: usize,
    /// ON and OFF contrast threshold (log intensity).
    #[arg(long, default_value_t = 0.2)]
    contrast: f64,
    /// Per-pixel threshold mismatch (σ as a fraction).
    #[arg(long, default_value_t = EventSimOptions::default().mismatch)]
    mismatch: f64,
    /// Refractory period (µs).
    #[arg(long, default_value_t = EventSimOptions::default().refractory_us)]
    refractory_us: f64,
    /// Background noise events per pixel per second.
    #[arg(long, default_value_t = EventSimOptions::default().noise_hz)]
    noise_hz: f64,
    /// Timestamp jitter σ (µs).
    #[arg(long, default_value_t = EventSimOptions::default().jitter_us)]
    jitter_us: f64,
    /// A camera's clock offset, CAMERA:MICROSECONDS (e.g. cam2:130); repeatable.
    #[arg(long)]
    clock_offset: Vec<String>,
    /// Seed of every random draw.
    #[arg(long, default_value_t = 1)]
    seed: u64,
}

pub(crate) fn run_synth_events(a: SynthEventsArgs) -> anyhow::Result<()> {
    let preset = super::preset(&a.preset)?;
    let (_, _, fps) = preset.excitation();
    let rec = synthesize(&SynthOptions {
        preset,
        frames: ((a.duration_s * fps).round() as usize).max(1),
        cameras: a.cameras,
        ..SynthOptions::default()
    })?;
    let mut offsets = vec![0.0; rec.true_rig.cameras.len()];
    for spec in &a.clock_offset {
        let bad = || {
            anyhow::anyhow!("--clock-offset {spec:?}: expected CAMERA:MICROSECONDS, e.g. cam2:130")
        };
        let (name, us) = spec.split_once(':').ok_or_else(bad)?;
        let k = rec
            .true_rig
            .cameras
            .iter()
            .position(|c| c.name == name)
            .ok_or_else(|| anyhow::anyhow!("--clock-offset: no camera {name:?} in the rig"))?;
        offsets[k] = us.trim().parse().map_err(|_| bad())?;
    }
    let options = EventSimOptions {
        duration_s: a.duration_s,
        internal_rate_hz: a.internal_rate_hz,
        contrast: [a.contrast; 2],
        mismatch: a.mismatch,
        refractory_us: a.refractory_us,
        noise_hz: a.noise_hz,
        jitter_us: a.jitter_us,
        clock_offsets_us: offsets,
        seed: a.seed,
        ..EventSimOptions::default()
    };
    let counts = write_synthetic_events(&rec, &options, &a.out, &StderrProgress::new())?;
    for (c, n) in rec.true_rig.cameras.iter().zip(&counts) {
        println!("{}: {n} events", c.name);
    }
    println!(
        "wrote {} event cameras to {}",
        counts.len(),
        a.out.display()
    );
    Ok(())
}

#[derive(Debug, Args)]
pub(crate) struct TrackEventsArgs {
    /// The rig (intrinsics and nominal grid, with the marker diameter).
    #[arg(long)]
    rig: PathBuf,
    /// corners.json: per camera, the pixel positions of the four corner markers at
    /// the recordings' start, in the order of markers 0, cols−1, rows·cols−1,
    /// (rows−1)·cols (as `synth events` writes it).
    #[arg(long)]
    corners: PathBuf,
    /// Folder with one recording per camera of the corners file: <camera>.aedat4 (or
    /// .raw, .dat, .csv); the recordings on one clock.
    #[arg(long)]
    dir: PathBuf,
    /// Samples per second.
    #[arg(long, default_value_t = MomentOptions::default().rate_hz)]
    rate_hz: f64,
    /// Window margin around each marker's outline (px): more than its motion.
    #[arg(long, default_value_t = MomentOptions::default().margin_px)]
    margin_px: f64,
    /// Moving-average window (s) taken off each track after its straight line, for
    /// recordings longer than twice it (0 = none): removes what changes slower than
    /// 1/window.
    #[arg(long, default_value_t = MomentOptions::default().drift_window_s)]
    drift_window_s: f64,
    /// The sensors' nominal contrast threshold (log intensity; only for the markers'
    /// rim correction).
    #[arg(long, default_value_t = MomentOptions::default().threshold)]
    threshold: f64,
    #[command(flatten)]
    read: InputArgs,
    /// tracks2d.csv to write.
    #[arg(long)]
    out: PathBuf,
}

/// `track events`: the moment tracker over every camera of the corners file.
pub(crate) fn track_events(a: TrackEventsArgs) -> anyhow::Result<()> {
    let rig = Rig::read(&a.rig)?;
    let text = oscilens_core::text::read_text(&a.corners)
        .with_context(|| format!("reading {}", a.corners.display()))?;
    let corners: Corners = serde_json::from_str(&text).with_context(|| {
        format!(
            "{}: expected {{\"markers\": [4 indices], \"cameras\": {{name: [[u, v] × 4]}}}}",
            a.corners.display()
        )
    })?;
    let expected = oscilens_core::track::grid::corner_markers(&rig.grid);
    if corners.markers != expected {
        bail!(
            "{}: corner markers {:?}, but the rig's grid has its corners at {:?}",
            a.corners.display(),
            corners.markers,
            expected
        );
    }
    let mut cameras = Vec::new();
    for (name, px) in &corners.cameras {
        let camera = rig.camera_index(name).ok_or_else(|| {
            anyhow::anyhow!(
                "{}: camera {name:?} is not in {}",
                a.corners.display(),
                a.rig.display()
            )
        })?;
        let path = ["aedat4", "raw", "dat", "csv"]
            .iter()
            .map(|ext| a.dir.join(format!("{name}.{ext}")))
            .find(|p| p.exists())
            .ok_or_else(|| {
                anyhow::anyhow!(
                    "{}: no recording of {name} (expected {name}.aedat4, .raw, .dat or .csv)",
                    a.dir.display()
                )
            })?;
        cameras.push(CameraEvents {
            camera,
            path,
            corners_px: px.map(|[u, v]| nalgebra::Vector2::new(u, v)),
            shift_us: 0,
        });
    }
    let options = MomentOptions {
        rate_hz: a.rate_hz,
        margin_px: a.margin_px,
        drift_window_s: a.drift_window_s,
        threshold: a.threshold,
        open: a.read.options(),
    };
    let tracked = track_event_cameras(&rig, &cameras, options, &StderrProgress::new())?;
    tracked.tracks.write(&a.out, &rig)?;
    println!(
        "{} samples at {} Hz from {} µs; full contrast {:.2} events (face to marker); wrote {}",
        tracked.tracks.t_s.len(),
        a.rate_hz,
        tracked.start_us,
        tracked.full_contrast,
        a.out.display()
    );
    for (name, contrast, unseen) in &tracked.per_camera {
        let own = contrast.map_or("none".to_string(), |k| format!("{k:.2} events"));
        println!(
            "  {name}: own full contrast {own}; {} of {} markers seen{}",
            rig.grid.markers() - unseen.len(),
            rig.grid.markers(),
            if unseen.is_empty() {
                String::new()
            } else {
                format!(" (not: {unseen:?}, too little motion)")
            }
        );
    }
    Ok(())
}
