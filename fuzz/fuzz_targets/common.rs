//! What every fuzz target shares: the input written where the readers (which open
//! paths) can read it, and reading a source to its end.

use std::path::PathBuf;

use oscilens_core::events::{EventError, EventSource};
use oscilens_core::frames::{FrameError, FrameSource};

/// A file in shared memory named for this process, holding `bytes`.
pub fn input_file(name: &str, bytes: &[u8]) -> PathBuf {
    let dir = if std::path::Path::new("/dev/shm").is_dir() {
        PathBuf::from("/dev/shm")
    } else {
        std::env::temp_dir()
    };
    let path = dir.join(format!("oscilens-fuzz-{}-{name}", std::process::id()));
    std::fs::write(&path, bytes).expect("the fuzz input can be written");
    path
}

/// Reads every chunk (errors end the reading; they are expected).
#[allow(dead_code)]
pub fn drain_events(source: Result<impl EventSource, EventError>) {
    let Ok(mut source) = source else { return };
    let mut chunk = Vec::new();
    for _ in 0..100_000 {
        chunk.clear();
        if !matches!(source.next_chunk(&mut chunk), Ok(true)) {
            return;
        }
    }
}

/// Reads the first 64 frames (errors are expected).
#[allow(dead_code)]
pub fn drain_frames(source: Result<impl FrameSource, FrameError>) {
    let Ok(mut source) = source else { return };
    for k in 0..source.frames().min(64) {
        let _ = source.read(k);
    }
}
