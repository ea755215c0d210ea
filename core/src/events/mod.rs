//! Event-camera recordings: the event type, a streaming interface that every reader
//! implements (events come in chunks; nothing holds a whole recording), and the
//! summary `oscilens events info` prints. Readers: Prophesee EVT 2.0 (`evt2`).
//!
//! Units: timestamps in µs (i64), pixel coordinates with (0, 0) the top-left pixel.

pub mod evt2;

use std::path::PathBuf;

/// One change-detection event.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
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
pub trait EventSource {
    /// Sensor size (px) when the file says it.
    fn geometry(&self) -> Option<(u16, u16)>;
    /// Appends the next chunk of events to `out`; false at the end of the recording.
    fn next_chunk(&mut self, out: &mut Vec<Event>) -> Result<bool, EventError>;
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
}

/// Opens an event recording by its kind: Prophesee `.raw` (EVT 2.0). The other
/// formats of the recordings issue (EVT 3.0, DAT, AEDAT 4, CSV) are named in the error
/// until their readers land.
pub fn open(path: &std::path::Path) -> Result<Box<dyn EventSource>, EventError> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase());
    match ext.as_deref() {
        Some("raw") => Ok(Box::new(evt2::Evt2Reader::open(path)?)),
        other => Err(EventError::Format {
            path: path.to_path_buf(),
            offset: 0,
            what: format!(
                "{} files are not read yet: Prophesee EVT 2.0 .raw is (EVT 3.0, DAT, AEDAT 4 and CSV come next)",
                other.map_or("extension-less".to_string(), |e| format!(".{e}"))
            ),
        }),
    }
}

/// Streams a whole recording into its summary.
pub fn info(source: &mut dyn EventSource) -> Result<EventInfo, EventError> {
    let (width, height) = source.geometry().unzip();
    let mut s = EventInfo {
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
    };
    let mut chunk = Vec::new();
    loop {
        chunk.clear();
        let more = source.next_chunk(&mut chunk)?;
        for e in &chunk {
            s.events += 1;
            if e.on {
                s.on += 1;
            } else {
                s.off += 1;
            }
            s.t_first_us.get_or_insert(e.t_us);
            s.t_last_us = Some(e.t_us);
            s.x_min = Some(s.x_min.map_or(e.x, |v| v.min(e.x)));
            s.x_max = Some(s.x_max.map_or(e.x, |v| v.max(e.x)));
            s.y_min = Some(s.y_min.map_or(e.y, |v| v.min(e.y)));
            s.y_max = Some(s.y_max.map_or(e.y, |v| v.max(e.y)));
        }
        if !more {
            return Ok(s);
        }
    }
}
