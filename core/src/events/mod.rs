//! Event-camera recordings: the event type, a streaming interface that every reader
//! implements (events come in chunks; nothing holds a whole recording), and the
//! summary `oscilens events info` prints. Readers: Prophesee EVT 2.0 (`evt2`), EVT 3.0
//! (`evt3`), DAT (`dat`), AEDAT 4.0 (`aedat4`, which also writes) and text (`text`,
//! which also writes). Frames from events: `to_frames`, `reconstruct`, `anchored`; the
//! brightness reversals the sync check can correlate: `reversals`.
//!
//! Units: timestamps in µs (i64), pixel coordinates with (0, 0) the top-left pixel.

pub mod aedat4;
pub mod anchored;
mod blocks;
pub mod dat;
pub mod evt2;
pub mod evt3;
mod flatbuf;
mod header;
mod lz4_frame;
pub mod reconstruct;
pub mod reversals;
pub mod text;
pub mod to_frames;

use std::path::{Path, PathBuf};

/// One change-detection event.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Event {
    /// Timestamp (µs).
    pub t_us: i64,
    /// Column (px).
    pub x: u16,
    /// Row (px).
    pub y: u16,
    /// Brightness went up (ON) or down (OFF).
    pub on: bool,
}

/// An event file that cannot be read.
#[derive(Debug, thiserror::Error)]
pub enum EventError {
    /// The file system said no.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What the system said.
        source: std::io::Error,
    },
    /// A line of a text file is not an event.
    #[error("{path}: line {line}: expected {what}")]
    Line {
        /// The file.
        path: PathBuf,
        /// One-based line number.
        line: u64,
        /// What was expected.
        what: String,
    },
    /// The bytes are not what the format says.
    #[error("{path}: at byte {offset}: {what}")]
    Format {
        /// The file.
        path: PathBuf,
        /// Where.
        offset: u64,
        /// What was expected.
        what: String,
    },
}

/// A recording read in chunks.
pub trait EventSource: Send {
    /// Sensor size (px) when the file says it.
    fn geometry(&self) -> Option<(u16, u16)>;
    /// Appends the next chunk of events to `out`; false at the end of the recording.
    fn next_chunk(&mut self, out: &mut Vec<Event>) -> Result<bool, EventError>;
    /// The file's streams with what has been read of them so far (AEDAT 4 has several;
    /// the single-stream formats list none).
    fn streams(&self) -> Vec<StreamSummary> {
        Vec::new()
    }
    /// The part of the file read so far, in [0, 1], for progress bars.
    fn fraction_read(&self) -> f64;
    /// Adds the next chunk's events to `summary`; false at the end of the recording.
    /// The default reads them with [`EventSource::next_chunk`] into `scratch`; a reader
    /// that can summarise its packets without making [`Event`]s of them overrides it
    /// (what `oscilens events info` waits for).
    fn summarise_next(
        &mut self,
        summary: &mut InfoAccumulator,
        scratch: &mut Vec<Event>,
    ) -> Result<bool, EventError> {
        summarise_by_events(self, summary, scratch)
    }
}

/// [`EventSource::summarise_next`] by decoding the next chunk's events into `scratch`.
pub(crate) fn summarise_by_events<S: EventSource + ?Sized>(
    source: &mut S,
    summary: &mut InfoAccumulator,
    scratch: &mut Vec<Event>,
) -> Result<bool, EventError> {
    scratch.clear();
    let more = source.next_chunk(scratch)?;
    summary.add(scratch);
    Ok(more)
}

/// One stream of a multi-stream recording, as far as it has been read.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct StreamSummary {
    /// The stream's id in the file.
    pub id: i32,
    /// Its type (`EVTS` events, `IMUS` inertial samples, `TRIG` triggers, `FRME` frames).
    pub kind: String,
    /// Its name in the file.
    pub name: String,
    /// Packets read.
    pub packets: u64,
    /// Elements (events, samples, triggers, frames) read.
    pub elements: u64,
    /// Earliest timestamp (µs).
    pub t_first_us: Option<i64>,
    /// Latest timestamp (µs).
    pub t_last_us: Option<i64>,
}

/// A recording with every timestamp moved by `shift_us` (µs): applies a measured
/// clock offset (shift by −offset to put camera B on A's clock).
pub struct Shifted {
    /// The recording.
    pub inner: Box<dyn EventSource>,
    /// Added to every timestamp (µs).
    pub shift_us: i64,
}

impl EventSource for Shifted {
    fn geometry(&self) -> Option<(u16, u16)> {
        self.inner.geometry()
    }
    fn next_chunk(&mut self, out: &mut Vec<Event>) -> Result<bool, EventError> {
        let start = out.len();
        let more = self.inner.next_chunk(out)?;
        out[start..]
            .iter_mut()
            .for_each(|e| e.t_us += self.shift_us);
        Ok(more)
    }
    fn streams(&self) -> Vec<StreamSummary> {
        self.inner.streams()
    }
    fn fraction_read(&self) -> f64 {
        self.inner.fraction_read()
    }
}

/// What `oscilens events info` reports.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct EventInfo {
    /// Number of events.
    pub events: u64,
    /// ON events.
    pub on: u64,
    /// OFF events.
    pub off: u64,
    /// First timestamp (µs).
    pub t_first_us: Option<i64>,
    /// Last timestamp (µs).
    pub t_last_us: Option<i64>,
    /// Sensor width from the file (px).
    pub width: Option<u16>,
    /// Sensor height from the file (px).
    pub height: Option<u16>,
    /// Smallest column seen.
    pub x_min: Option<u16>,
    /// Largest column seen.
    pub x_max: Option<u16>,
    /// Smallest row seen.
    pub y_min: Option<u16>,
    /// Largest row seen.
    pub y_max: Option<u16>,
    /// Every stream of the file (AEDAT 4 only).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub streams: Vec<StreamSummary>,
}

/// Choices for [`open_with`] that the file itself cannot tell.
#[derive(Debug, Clone, Copy, Default)]
pub struct OpenOptions {
    /// Column order and time unit of text files.
    pub text: text::TextLayout,
    /// EVT 3.0: what to do after a TIME_LOW that went backwards.
    pub time_low: evt3::TimeLowPolicy,
}

/// Opens an event recording with the default options; see [`open_with`].
pub fn open(path: &Path) -> Result<Box<dyn EventSource>, EventError> {
    open_with(path, OpenOptions::default())
}

/// Opens an event recording by its kind: Prophesee `.raw` (EVT 2.0 or 3.0 as its
/// header says; a header without a format line is EVT 2.0), Prophesee `.dat`, iniVation
/// `.aedat4` (its first event stream), or text (`.csv`, `.txt`).
pub fn open_with(path: &Path, options: OpenOptions) -> Result<Box<dyn EventSource>, EventError> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase());
    match ext.as_deref() {
        Some("raw") => {
            let file = std::fs::File::open(path).map_err(|source| EventError::Io {
                path: path.to_path_buf(),
                source,
            })?;
            let header = header::PercentHeader::read(&mut std::io::BufReader::new(file), path)?;
            match header.evt_format().as_deref() {
                None | Some("EVT2") => Ok(Box::new(evt2::Evt2Reader::open(path)?)),
                Some("EVT3") => Ok(Box::new(evt3::Evt3Reader::open_with(
                    path,
                    options.time_low,
                )?)),
                Some(other) => Err(EventError::Format {
                    path: path.to_path_buf(),
                    offset: 0,
                    what: format!("EVT 2.0 or EVT 3.0; the header says {other}, which is not read"),
                }),
            }
        }
        Some("dat") => Ok(Box::new(dat::DatReader::open(path)?)),
        Some("aedat4") => Ok(Box::new(aedat4::Aedat4Reader::open(path)?)),
        Some("csv" | "txt") => Ok(Box::new(text::TextReader::open(path, options.text)?)),
        other => Err(EventError::Format {
            path: path.to_path_buf(),
            offset: 0,
            what: format!(
                "an event recording (.aedat4, .raw, .dat, .csv, .txt), not {}",
                other.map_or("a file without extension".to_string(), |e| format!(
                    "a .{e} file"
                ))
            ),
        }),
    }
}

/// Builds an [`EventInfo`] from chunks of events.
#[derive(Debug, Clone)]
pub struct InfoAccumulator {
    info: EventInfo,
}

impl InfoAccumulator {
    /// An empty summary of a sensor of the given size (px).
    pub fn new(geometry: Option<(u16, u16)>) -> Self {
        let (width, height) = geometry.unzip();
        Self {
            info: EventInfo {
                events: 0,
                on: 0,
                off: 0,
                t_first_us: None,
                t_last_us: None,
                width,
                height,
                x_min: None,
                x_max: None,
                y_min: None,
                y_max: None,
                streams: Vec::new(),
            },
        }
    }

    /// Counts a chunk in.
    pub fn add(&mut self, chunk: &[Event]) {
        if let Some(part) = ChunkSummary::of(chunk) {
            self.add_part(&part);
        }
    }

    /// Counts in the summary of the events that follow those counted so far.
    pub fn add_part(&mut self, part: &ChunkSummary) {
        let s = &mut self.info;
        s.events += part.events;
        s.on += part.on;
        s.off += part.events - part.on;
        s.t_first_us.get_or_insert(part.t_first_us);
        s.t_last_us = Some(part.t_last_us);
        s.x_min = Some(s.x_min.map_or(part.x.0, |v| v.min(part.x.0)));
        s.x_max = Some(s.x_max.map_or(part.x.1, |v| v.max(part.x.1)));
        s.y_min = Some(s.y_min.map_or(part.y.0, |v| v.min(part.y.0)));
        s.y_max = Some(s.y_max.map_or(part.y.1, |v| v.max(part.y.1)));
    }

    /// The summary, with the file's streams.
    pub fn finish(mut self, streams: Vec<StreamSummary>) -> EventInfo {
        self.info.streams = streams;
        self.info
    }
}

/// The summary of a run of consecutive events, to be counted into an
/// [`InfoAccumulator`] in file order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ChunkSummary {
    /// Events.
    pub events: u64,
    /// ON events.
    pub on: u64,
    /// Time of the first and of the last (µs).
    pub t_first_us: i64,
    /// See `t_first_us`.
    pub t_last_us: i64,
    /// Smallest and largest earliest and latest time (µs), for stream summaries.
    pub t_range_us: (i64, i64),
    /// Smallest and largest column.
    pub x: (u16, u16),
    /// Smallest and largest row.
    pub y: (u16, u16),
}

impl ChunkSummary {
    /// The summary of `n` events whose fields `at(i)` gives as (t µs, x, y, ON); None
    /// for none. One pass of plain scalar minima and maxima, which the compiler keeps
    /// in registers: this runs once per event of a recording.
    #[inline]
    pub fn of_fields(n: usize, at: impl Fn(usize) -> (i64, u16, u16, bool)) -> Option<Self> {
        if n == 0 {
            return None;
        }
        let (t_first_us, ..) = at(0);
        let (t_last_us, ..) = at(n - 1);
        let (mut on, mut t_lo, mut t_hi) = (0u64, i64::MAX, i64::MIN);
        let (mut x_lo, mut x_hi, mut y_lo, mut y_hi) = (u16::MAX, 0u16, u16::MAX, 0u16);
        for i in 0..n {
            let (t, x, y, is_on) = at(i);
            on += is_on as u64;
            t_lo = t_lo.min(t);
            t_hi = t_hi.max(t);
            x_lo = x_lo.min(x);
            x_hi = x_hi.max(x);
            y_lo = y_lo.min(y);
            y_hi = y_hi.max(y);
        }
        Some(Self {
            events: n as u64,
            on,
            t_first_us,
            t_last_us,
            t_range_us: (t_lo, t_hi),
            x: (x_lo, x_hi),
            y: (y_lo, y_hi),
        })
    }

    /// The summary of decoded events.
    pub fn of(events: &[Event]) -> Option<Self> {
        Self::of_fields(events.len(), |i| {
            let e = &events[i];
            (e.t_us, e.x, e.y, e.on)
        })
    }
}

/// Streams a whole recording into its summary.
pub fn info(source: &mut dyn EventSource) -> Result<EventInfo, EventError> {
    let mut summary = InfoAccumulator::new(source.geometry());
    let mut scratch = Vec::new();
    while source.summarise_next(&mut summary, &mut scratch)? {}
    Ok(summary.finish(source.streams()))
}
