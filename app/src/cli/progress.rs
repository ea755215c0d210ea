//! Progress of a long command on stderr. On a terminal: a bar per stage with the
//! stage, the fraction done, the rate (per cent per second) and the time left, redrawn
//! in place (stages that run at once, such as one camera each, get a bar each); a
//! finished stage's bar stays as its line. Otherwise (a log, a pipe, CI): one line per
//! stage as it starts.

use std::collections::HashMap;
use std::io::{IsTerminal, Write};
use std::sync::Mutex;

use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressState, ProgressStyle};
use oscilens_core::progress::Progress;

/// Positions of a bar: the fraction in steps of 0.1 %.
const STEPS: u64 = 1000;

/// Reports each stage on stderr (see the module doc).
pub(crate) struct StderrProgress {
    /// The bars, on a terminal.
    bars: Option<MultiProgress>,
    /// Every stage seen, with its bar on a terminal.
    stages: Mutex<HashMap<String, Option<ProgressBar>>>,
}

impl StderrProgress {
    pub(crate) fn new() -> Self {
        let terminal = std::io::stderr().is_terminal();
        Self {
            bars: terminal.then(|| MultiProgress::with_draw_target(ProgressDrawTarget::stderr())),
            stages: Mutex::new(HashMap::new()),
        }
    }

    fn bar(bars: &MultiProgress, stage: &str) -> ProgressBar {
        let style = ProgressStyle::with_template(
            "{msg:>24} [{bar:32}] {percent:>3} % {rate} {eta:>4} left",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .with_key("rate", |s: &ProgressState, w: &mut dyn std::fmt::Write| {
            let _ = write!(w, "{:6.1} %/s", s.per_sec() * 100.0 / STEPS as f64);
        })
        .progress_chars("=> ");
        let bar = bars.add(ProgressBar::new(STEPS));
        bar.set_style(style);
        bar.set_message(stage.to_string());
        bar
    }
}

impl Progress for StderrProgress {
    fn update(&self, stage: &str, fraction: f64) {
        let Ok(mut stages) = self.stages.lock() else {
            return;
        };
        let bar = stages
            .entry(stage.to_string())
            .or_insert_with(|| match &self.bars {
                Some(bars) => Some(Self::bar(bars, stage)),
                None => {
                    let _ = writeln!(std::io::stderr(), "… {stage}");
                    None
                }
            });
        if let Some(bar) = bar {
            bar.set_position((fraction.clamp(0.0, 1.0) * STEPS as f64).round() as u64);
            if fraction >= 1.0 {
                bar.finish();
            }
        }
    }

    fn cancelled(&self) -> bool {
        false
    }
}

impl Drop for StderrProgress {
    fn drop(&mut self) {
        if let Ok(stages) = self.stages.get_mut() {
            for bar in stages.values().flatten() {
                bar.finish();
            }
        }
    }
}
