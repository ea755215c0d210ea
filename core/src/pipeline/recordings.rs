//! Recordings in and out: converting event recordings between formats (any reader to
//! AEDAT 4.0 or CSV) and exporting the frames of any frame source as PNG files, shared
//! by `oscilens events convert`, `oscilens video export` and the Recordings panel.

use std::path::{Path, PathBuf};

use super::PipelineError;
use crate::events::aedat4::{Aedat4Writer, Compression};
use crate::events::reversals::Reversals;
use crate::events::text::TextWriter;
use crate::events::to_frames::{EventFrameOptions, EventFrames};
use crate::events::{self, Event, EventError, EventSource, OpenOptions};
use crate::frames::FrameSource;
use crate::imgproc::{BitDepth, write_png};
use crate::progress::{Progress, Staged};

/// Choices for [`convert_events`].
#[derive(Debug, Clone, Copy)]
pub struct ConvertOptions {
    /// How the reader interprets the input.
    pub open: OpenOptions,
    /// AEDAT 4 packet compression.
    pub compression: Compression,
    /// Sensor size written to AEDAT 4 (px); by default the input's, or the smallest
    /// that holds every event (which takes one more pass over the input).
    pub geometry: Option<(u16, u16)>,
    /// Added to every timestamp (µs), e.g. minus a measured sync offset.
    pub shift_us: i64,
}

impl Default for ConvertOptions {
    fn default() -> Self {
        Self {
            open: OpenOptions::default(),
            compression: Compression::Lz4,
            geometry: None,
            shift_us: 0,
        }
    }
}

/// Where converted events go.
enum Sink {
    Aedat4(Aedat4Writer),
    Text(TextWriter),
}

impl Sink {
    fn write(&mut self, events: &[Event]) -> Result<(), EventError> {
        match self {
            Self::Aedat4(w) => w.write(events),
            Self::Text(w) => w.write(events),
        }
    }

    fn finish(self) -> Result<u64, EventError> {
        match self {
            Self::Aedat4(w) => w.finish(),
            Self::Text(w) => w.finish(),
        }
    }
}

/// Converts the event recording `input` into `output` (`.aedat4`, or `.csv`/`.txt`
/// with `t_us,x,y,on` lines); returns the events written.
pub fn convert_events(
    input: &Path,
    output: &Path,
    options: ConvertOptions,
    progress: &dyn Progress,
) -> Result<u64, PipelineError> {
    let ext = output
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    let mut source = events::open_with(input, options.open)?;
    let mut sink = match ext.as_deref() {
        Some("aedat4") => {
            let (w, h) = match options.geometry.or(source.geometry()) {
                Some(g) => g,
                None => {
                    let s = events::info(source.as_mut())?;
                    source = events::open_with(input, options.open)?;
                    (
                        s.x_max.map_or(1, |x| x.saturating_add(1)),
                        s.y_max.map_or(1, |y| y.saturating_add(1)),
                    )
                }
            };
            Sink::Aedat4(Aedat4Writer::create(output, w, h, options.compression)?)
        }
        Some("csv" | "txt") => Sink::Text(TextWriter::create(output)?),
        _ => {
            return Err(PipelineError::Session {
                what: format!(
                    "{}: the output of a conversion is .aedat4, .csv or .txt",
                    output.display()
                ),
            });
        }
    };
    let mut source = events::Shifted {
        inner: source,
        shift_us: options.shift_us,
    };
    pump(&mut source, progress, "converting events", |chunk| {
        sink.write(chunk)
    })?;
    Ok(sink.finish()?)
}

/// Streams every chunk of `source` into `each`, reporting progress and stopping when
/// cancelled.
pub fn pump(
    source: &mut dyn EventSource,
    progress: &dyn Progress,
    stage: &str,
    mut each: impl FnMut(&[Event]) -> Result<(), EventError>,
) -> Result<(), PipelineError> {
    let mut chunk = Vec::new();
    loop {
        if progress.cancelled() {
            return Err(PipelineError::Cancelled);
        }
        chunk.clear();
        let more = source.next_chunk(&mut chunk)?;
        each(&chunk)?;
        progress.update(stage, source.fraction_read());
        if !more {
            return Ok(());
        }
    }
}

/// Writes frames `range` (clamped to the recording) of `source` into `dir` as
/// `frame_NNNNNN.png` (numbered by frame index): 8-bit PNG for 8-bit sources, 16-bit
/// PNG holding the stored values otherwise. Returns the frames written.
pub fn export_frames(
    source: &mut dyn FrameSource,
    dir: &Path,
    range: std::ops::Range<usize>,
    progress: &dyn Progress,
) -> Result<usize, PipelineError> {
    let range = range.start.min(source.frames())..range.end.min(source.frames());
    let frames: Vec<usize> = range.collect();
    Ok(write_frames(source, dir, &frames, "exporting frames", progress)?.len())
}

/// Writes `frames` of `source` into `dir` as `frame_NNNNNN.png` (numbered by frame
/// index; 8-bit PNG for 8-bit sources, 16-bit holding the stored values otherwise),
/// reporting progress as `stage`; returns the files written.
pub fn write_frames(
    source: &mut dyn FrameSource,
    dir: &Path,
    frames: &[usize],
    stage: &str,
    progress: &dyn Progress,
) -> Result<Vec<std::path::PathBuf>, PipelineError> {
    super::files::ensure_dir(dir)?;
    let depth = if source.bit_depth() <= 8 {
        BitDepth::Eight
    } else {
        BitDepth::Sixteen
    };
    let mut written = Vec::with_capacity(frames.len());
    for (done, &f) in frames.iter().enumerate() {
        if progress.cancelled() {
            return Err(PipelineError::Cancelled);
        }
        let path = dir.join(super::frames::frame_file_name(f));
        write_png(&path, &source.read(f)?, depth)?;
        written.push(path);
        progress.update(stage, (done + 1) as f64 / frames.len() as f64);
    }
    Ok(written)
}

/// Makes frames from the event recording `input` and writes frames `range` into
/// `dir` as `frame_NNNNNN.png` with `times.csv` (frame, t_us on the recording's clock).
pub fn export_event_frames(
    input: &Path,
    open: OpenOptions,
    options: EventFrameOptions,
    dir: &Path,
    range: std::ops::Range<usize>,
    progress: &dyn Progress,
) -> Result<usize, PipelineError> {
    let mut frames = EventFrames::open(input, open, options)?;
    let range = range.start.min(frames.frames())..range.end.min(frames.frames());
    let n = export_frames(&mut frames, dir, range.clone(), progress)?;
    let mut times = String::from("frame,t_us\n");
    for k in range {
        let t = frames.frame_time_us(k).expect("made by the export");
        times.push_str(&format!("{k},{t}\n"));
    }
    let path = dir.join("times.csv");
    std::fs::write(&path, times).map_err(|source| PipelineError::Io {
        path: path.display().to_string(),
        source,
    })?;
    Ok(n)
}

/// What the Recordings panel shows of an event recording: its summary and its event
/// rate (events per `bin_us` from the first event), from one pass.
pub fn event_summary(
    path: &Path,
    open: OpenOptions,
    bin_us: f64,
    progress: &dyn Progress,
) -> Result<(events::EventInfo, Vec<u32>), PipelineError> {
    let mut source = events::open_with(path, open)?;
    let mut summary = events::InfoAccumulator::new(source.geometry());
    let mut rate: Vec<u32> = Vec::new();
    let mut first = None;
    // The rate is kept to 10⁷ bins (an hour at 1 ms bins); later events only count.
    const MAX_BINS: usize = 10_000_000;
    pump(source.as_mut(), progress, "reading events", |chunk| {
        summary.add(chunk);
        for e in chunk {
            let t0 = *first.get_or_insert(e.t_us);
            let k = ((e.t_us - t0) as f64 / bin_us).floor();
            if k >= 0.0 && (k as usize) < MAX_BINS {
                let k = k as usize;
                if k >= rate.len() {
                    rate.resize(k + 1, 0);
                }
                rate[k] += 1;
            }
        }
        Ok(())
    })?;
    Ok((summary.finish(source.streams()), rate))
}

/// Which clock two event recordings are compared on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SyncClock {
    /// Both stamp time on one clock (synchronised cameras, or a small unknown offset):
    /// the histograms cover the span both recorded.
    #[default]
    Shared,
    /// Each recording's first event is its time zero (unrelated clocks).
    OwnStarts,
}

/// The sync check of two event cameras.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct EventSync {
    /// B's lag behind A (µs): B's timestamps minus this are on A's clock.
    pub offset_us: f64,
    /// The AR(1) coefficient of the pre-whitening filter.
    pub alpha: f64,
    /// Normalised cross-correlation at the peak.
    pub peak: f64,
    /// Histogram bin (µs) and bins compared.
    pub bin_us: f64,
    /// Bins in each histogram.
    pub bins: usize,
    /// The correlation curve: (lag µs, normalised correlation).
    pub curve: Vec<(f64, f64)>,
    /// Other peaks nearly as high (lag µs, correlation), highest first: the offset is
    /// ambiguous (a steady vibration repeats every half period) unless the clocks are
    /// known to be closer than their spacing (see [`EventSync::nearest_zero_us`]).
    pub rivals_us: Vec<(f64, f64)>,
    /// The rivals' even spacing (µs): the lag is known only up to its multiples.
    pub period_us: Option<f64>,
}

impl EventSync {
    /// The lag moved by whole periods to the one nearest zero (µs): the lag when the
    /// clocks are known to be within half a period.
    pub fn nearest_zero_us(&self) -> f64 {
        crate::sync::nearest_zero(self.offset_us, self.period_us)
    }

    /// What a user must know when the correlation repeats; None when it does not.
    pub fn ambiguity(&self) -> Option<String> {
        let period = self.period_us?;
        Some(format!(
            "the correlation repeats every {period:.1} µs (a steady vibration): the lag is known only up to whole multiples of it; nearest zero {:.1} µs (right when the clocks are within ±{:.0} µs), highest peak {:.1} µs. Sync on a transient (a tap, a flash) when the clocks may be further apart.",
            self.nearest_zero_us(),
            period / 2.0,
            self.offset_us
        ))
    }
}

/// Counts the events (or the brightness reversals) of `path` in bins of `bin_us` from
/// `t0` over `bins` bins.
fn event_histogram(
    path: &Path,
    open: OpenOptions,
    signal: SyncSignal,
    (t0, bin_us, bins): (i64, f64, usize),
    progress: &dyn Progress,
) -> Result<Vec<f64>, PipelineError> {
    let mut h = vec![0.0; bins];
    let mut count = |t_us: f64| {
        let k = ((t_us - t0 as f64) / bin_us).floor();
        if k >= 0.0 && (k as usize) < bins {
            h[k as usize] += 1.0;
        }
    };
    let mut source = events::open_with(path, open)?;
    let (width, height) = source.geometry().unwrap_or((0, 0));
    let mut reversals = Reversals::new(width, height);
    pump(source.as_mut(), progress, "event histogram", |chunk| {
        for e in chunk {
            match signal {
                SyncSignal::Events => count(e.t_us as f64),
                SyncSignal::Reversals => {
                    if let Some(t) = reversals.push(e) {
                        count(t);
                    }
                }
            }
        }
        Ok(())
    })?;
    Ok(h)
}

/// What is counted in the histograms two event cameras are compared by.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SyncSignal {
    /// Every event (the papers' choice): for a shared sharp stimulus, such as a flash,
    /// whitened by the AR(1) filter.
    #[default]
    Events,
    /// The pixels' brightness reversals (`events::reversals`): for a vibrating
    /// structure seen from different sides, whose event rates lag its turning points
    /// differently in each view while the turning points themselves are shared.
    Reversals,
}

/// How two event cameras are compared.
#[derive(Debug, Clone, Copy)]
pub struct SyncOptions {
    /// How the recordings are read.
    pub open: OpenOptions,
    /// Histogram bin (µs).
    pub bin_us: f64,
    /// Largest offset looked for (µs).
    pub max_lag_us: f64,
    /// Which clock the recordings are compared on.
    pub clock: SyncClock,
    /// How the correlation peak is located between bins.
    pub fit: crate::sync::PeakFit,
    /// A fixed whitening coefficient (0 = none); by default fitted (AR(1)).
    pub alpha: Option<f64>,
    /// What the histograms count.
    pub signal: SyncSignal,
}

impl Default for SyncOptions {
    /// 100 µs bins, offsets up to ±10 ms, a shared clock, the triangle peak fit.
    fn default() -> Self {
        Self {
            open: OpenOptions::default(),
            bin_us: 100.0,
            max_lag_us: 10_000.0,
            clock: SyncClock::Shared,
            fit: crate::sync::PeakFit::Triangle,
            alpha: None,
            signal: SyncSignal::Events,
        }
    }
}

/// Every event camera's lag behind the first (µs) by the sync check of brightness
/// reversals in 20 µs bins — the first's is 0 — with, where the correlation repeats (a
/// steady vibration), the lag nearest zero and the note that says so. The new-measurement
/// flow's sync step; each pair is a stage of `progress`, and a cancel stops it.
pub fn sync_cameras(
    recordings: &[PathBuf],
    progress: &dyn Progress,
) -> Result<Vec<(f64, Option<String>)>, PipelineError> {
    let Some(first) = recordings.first() else {
        return Ok(Vec::new());
    };
    let options = SyncOptions {
        bin_us: 20.0,
        signal: SyncSignal::Reversals,
        ..SyncOptions::default()
    };
    let mut lags = vec![(0.0, None)];
    for b in &recordings[1..] {
        let stage = format!(
            "sync check: {} against {}",
            b.file_name().unwrap_or_default().to_string_lossy(),
            first.file_name().unwrap_or_default().to_string_lossy()
        );
        let s = sync_events(
            first,
            b,
            options,
            &Staged {
                inner: progress,
                stage: &stage,
            },
        )
        .map_err(|e| match e {
            PipelineError::Cancelled => PipelineError::Cancelled,
            e => PipelineError::Invalid {
                path: b.display().to_string(),
                what: e.to_string(),
            },
        })?;
        lags.push((s.nearest_zero_us(), s.ambiguity()));
    }
    Ok(lags)
}

/// The offset between event cameras `a` and `b` from their event-count histograms.
pub fn sync_events(
    a: &Path,
    b: &Path,
    options: SyncOptions,
    progress: &dyn Progress,
) -> Result<EventSync, PipelineError> {
    let SyncOptions {
        open,
        bin_us,
        max_lag_us,
        clock,
        fit,
        alpha,
        signal,
    } = options;
    let bad = |what: String| PipelineError::Session { what };
    if !(bin_us.is_finite() && bin_us > 0.0 && max_lag_us.is_finite() && max_lag_us >= bin_us) {
        return Err(bad(format!(
            "sync: a positive bin and a lag of at least one bin, not {bin_us} µs and {max_lag_us} µs"
        )));
    }
    let span = |path: &Path| -> Result<(i64, i64), PipelineError> {
        let s = events::info(events::open_with(path, open)?.as_mut())?;
        match (s.t_first_us, s.t_last_us) {
            (Some(f), Some(l)) => Ok((f, l)),
            _ => Err(bad(format!("sync: {} holds no events", path.display()))),
        }
    };
    let (sa, sb) = (span(a)?, span(b)?);
    let (ta, tb, length) = match clock {
        SyncClock::Shared => {
            let (lo, hi) = (sa.0.max(sb.0), sa.1.min(sb.1));
            if hi <= lo {
                return Err(bad(format!(
                    "sync: {} and {} recorded at no common time; compare them from their own starts",
                    a.display(),
                    b.display()
                )));
            }
            (lo, lo, hi - lo)
        }
        SyncClock::OwnStarts => (sa.0, sb.0, (sa.1 - sa.0).min(sb.1 - sb.0)),
    };
    let bins = (length as f64 / bin_us).floor() as usize;
    let ha = event_histogram(a, open, signal, (ta, bin_us, bins), progress)?;
    let hb = event_histogram(b, open, signal, (tb, bin_us, bins), progress)?;
    let max_lag = (max_lag_us / bin_us).round() as usize;
    let r = crate::sync::offset(&ha, &hb, bin_us, max_lag, fit, alpha)
        .map_err(|e| bad(format!("sync: {e}")))?;
    let own = match clock {
        SyncClock::Shared => 0.0,
        SyncClock::OwnStarts => (tb - ta) as f64,
    };
    Ok(EventSync {
        rivals_us: r.rivals.iter().map(|&(o, h)| (o + own, h)).collect(),
        period_us: r.period,
        offset_us: r.offset + own,
        alpha: r.alpha,
        peak: r.peak,
        bin_us,
        bins,
        curve: r
            .correlation
            .iter()
            .enumerate()
            .map(|(k, &v)| ((k as f64 - max_lag as f64) * bin_us + own, v))
            .collect(),
    })
}

/// Simulates every camera of `rec` as an event camera and writes `<camera>.aedat4`
/// each, with rig.json, truth_rig.json, truth.csv (the truth at the rig's frame
/// rate) and corners.json (frame 0 = time 0) into `dir`; one camera per core.
/// Returns the events written per camera.
pub fn write_synthetic_events(
    rec: &crate::synth::SyntheticRecording,
    options: &crate::synth::events::EventSimOptions,
    dir: &Path,
    progress: &dyn Progress,
) -> Result<Vec<u64>, PipelineError> {
    use rayon::prelude::*;
    super::frames::write_rig_and_truth(rec, &options.render, dir)?;
    progress.update("preparing the cameras", 0.0);
    let renderer = crate::synth::render::FrameRenderer::new(&rec.true_rig, options.render)?;
    let cameras = rec.true_rig.cameras.len();
    let done: Vec<std::sync::atomic::AtomicU64> =
        (0..cameras).map(|_| Default::default()).collect();
    (0..cameras)
        .into_par_iter()
        .map(|k| {
            let c = &rec.true_rig.cameras[k];
            let path = dir.join(format!("{}.aedat4", c.name));
            let mut writer =
                Aedat4Writer::create(&path, c.width as u16, c.height as u16, Compression::Lz4)?;
            let mut failed = None;
            crate::synth::events::simulate_camera(
                rec,
                &renderer,
                k,
                options,
                |events, fraction| {
                    if let Err(e) = writer.write(events) {
                        failed = Some(PipelineError::from(e));
                        return false;
                    }
                    done[k].store(
                        (fraction * 1e6) as u64,
                        std::sync::atomic::Ordering::Relaxed,
                    );
                    if k == 0 {
                        let total: u64 = done
                            .iter()
                            .map(|d| d.load(std::sync::atomic::Ordering::Relaxed))
                            .sum();
                        progress.update(
                            "simulating event cameras",
                            total as f64 / (1e6 * cameras as f64),
                        );
                    }
                    !progress.cancelled()
                },
            )?;
            if let Some(e) = failed {
                return Err(e);
            }
            if progress.cancelled() {
                return Err(PipelineError::Cancelled);
            }
            Ok(writer.finish()?)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::progress::Silent;

    #[test]
    fn a_text_recording_converts_to_aedat4_and_back_unchanged() {
        let dir = std::env::temp_dir().join(format!("oscilens-convert-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let csv = dir.join("in.csv");
        let lines: String = (0..20_000)
            .map(|i| format!("{},{},{},{}\n", 1000 + i * 3, i % 97, i % 61, i % 2))
            .collect();
        std::fs::write(&csv, format!("t,x,y,p\n{lines}")).unwrap();
        let aedat = dir.join("out.aedat4");
        let n = convert_events(&csv, &aedat, ConvertOptions::default(), &Silent).unwrap();
        assert_eq!(n, 20_000);
        let reader = events::open(&aedat).unwrap();
        assert_eq!(reader.geometry(), Some((97, 61)));
        let back = dir.join("back.csv");
        convert_events(&aedat, &back, ConvertOptions::default(), &Silent).unwrap();
        let text = std::fs::read_to_string(&back).unwrap();
        assert_eq!(
            text.lines().skip(1).collect::<Vec<_>>(),
            lines.lines().collect::<Vec<_>>()
        );
        let e = convert_events(&csv, &dir.join("x.png"), ConvertOptions::default(), &Silent)
            .unwrap_err()
            .to_string();
        assert!(e.contains("x.png") && e.contains(".aedat4"), "{e}");
        std::fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn simulated_event_cameras_write_readable_files_on_their_own_clocks() {
        let dir = std::env::temp_dir().join(format!("oscilens-sim-events-{}", std::process::id()));
        let rec = crate::synth::synthesize(&crate::synth::SynthOptions {
            frames: 10,
            cameras: 2,
            ..Default::default()
        })
        .unwrap();
        let options = crate::synth::events::EventSimOptions {
            duration_s: 0.01,
            clock_offsets_us: vec![0.0, 5000.0],
            ..Default::default()
        };
        let counts = write_synthetic_events(&rec, &options, &dir, &Silent).unwrap();
        assert!(counts.iter().all(|&n| n > 1000), "{counts:?}");
        for f in ["rig.json", "truth_rig.json", "truth.csv", "corners.json"] {
            assert!(dir.join(f).is_file(), "{f}");
        }
        let mut spans = Vec::new();
        for (c, &n) in rec.true_rig.cameras.iter().zip(&counts) {
            let mut source = events::open(&dir.join(format!("{}.aedat4", c.name))).unwrap();
            assert_eq!(source.geometry(), Some((640, 480)));
            let s = events::info(source.as_mut()).unwrap();
            assert_eq!(s.events, n);
            spans.push((s.t_first_us.unwrap(), s.t_last_us.unwrap()));
        }
        // Camera 1 runs on the true clock within the 10 ms; camera 2 5 ms late.
        assert!(spans[0].0 >= 0 && spans[0].1 <= 10_000, "{spans:?}");
        assert!(spans[1].0 >= 5_000 && spans[1].1 <= 15_000, "{spans:?}");
        std::fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn exported_frames_read_back_with_their_values() {
        let dir = std::env::temp_dir().join(format!("oscilens-export-{}", std::process::id()));
        let src = dir.join("src");
        std::fs::create_dir_all(&src).unwrap();
        for f in 0..4 {
            let img =
                crate::imgproc::GrayImage::from_fn(5, 3, |x, y| (1000 * f + 10 * y + x) as f32);
            write_png(&src.join(format!("f{f}.png")), &img, BitDepth::Sixteen).unwrap();
        }
        let mut source = crate::frames::open(&src).unwrap();
        let out = dir.join("out");
        assert_eq!(
            export_frames(source.as_mut(), &out, 1..99, &Silent).unwrap(),
            3
        );
        let back = crate::frames::open(&out).unwrap();
        assert_eq!((back.frames(), back.bit_depth()), (3, 16));
        let (img, _) = crate::imgproc::read_image(&out.join("frame_000003.png")).unwrap();
        assert_eq!(img.get(4, 2), 3024.0);
        std::fs::remove_dir_all(dir).unwrap();
    }
}
