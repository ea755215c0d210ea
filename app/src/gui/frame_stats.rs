//! Frame times of the real window, for measuring it (`OSCILENS_FRAME_STATS=FILE`):
//! the workbench then repaints continuously and appends one CSV row per frame —
//! `t_s,frame_ms,busy,tab,dragging` — where `frame_ms` is the time since the previous
//! frame began (UI, 3-D view, egui's render and the present of the previous frame),
//! `busy` is 1 while the worker runs and `dragging` while a mouse button is down. `scripts/frame_times.sh` runs it under Xvfb.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::PathBuf;
use std::time::Instant;

/// The environment variable that names the CSV file.
pub const ENV: &str = "OSCILENS_FRAME_STATS";

/// An open frame-time log.
pub struct FrameStats {
    out: BufWriter<File>,
    started: Instant,
    last: Option<Instant>,
}

impl FrameStats {
    /// The log named by [`ENV`], if set; an unwritable path is reported on stderr and
    /// ignored (the workbench runs without it).
    pub fn from_env() -> Option<Self> {
        let path = PathBuf::from(std::env::var_os(ENV)?);
        match File::create(&path) {
            Ok(file) => {
                let mut out = BufWriter::new(file);
                let _ = writeln!(out, "t_s,frame_ms,busy,tab,dragging");
                Some(Self {
                    out,
                    started: Instant::now(),
                    last: None,
                })
            }
            Err(e) => {
                eprintln!("{ENV}: cannot write {}: {e}", path.display());
                None
            }
        }
    }

    /// Records the start of a frame.
    pub fn frame(&mut self, busy: bool, tab: &str, dragging: bool) {
        let now = Instant::now();
        if let Some(last) = self.last {
            let _ = writeln!(
                self.out,
                "{:.4},{:.3},{},{tab},{}",
                now.duration_since(self.started).as_secs_f64(),
                now.duration_since(last).as_secs_f64() * 1e3,
                busy as u8,
                dragging as u8
            );
            let _ = self.out.flush();
        }
        self.last = Some(now);
    }
}
