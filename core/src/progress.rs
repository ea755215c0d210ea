//! Progress reporting and cancellation for long steps.
//!
//! A long computation receives a `&dyn Progress`; it reports the stage and the fraction
//! done, and polls `cancelled()` between units of work. The GUI's worker and the CLI pass
//! their own sinks; tests pass [`Silent`].

use std::sync::atomic::{AtomicBool, Ordering};

/// Receives progress of a long step and says whether to stop.
pub trait Progress: Sync {
    /// `stage` names the step, `fraction` is in [0, 1].
    fn update(&self, stage: &str, fraction: f64);
    /// True when the user asked to stop.
    fn cancelled(&self) -> bool;
}

/// Ignores progress and never cancels.
#[derive(Debug, Default, Clone, Copy)]
pub struct Silent;

impl Progress for Silent {
    fn update(&self, _stage: &str, _fraction: f64) {}
    fn cancelled(&self) -> bool {
        false
    }
}

/// Cancels when a shared flag is set; reports nothing.
#[derive(Debug)]
pub struct CancelFlag<'a>(pub &'a AtomicBool);

impl Progress for CancelFlag<'_> {
    fn update(&self, _stage: &str, _fraction: f64) {}
    fn cancelled(&self) -> bool {
        self.0.load(Ordering::Relaxed)
    }
}

/// Forwards progress under a fixed stage name, so that a shared step (a bundle
/// adjustment) reports as the pipeline stage that runs it.
pub struct Staged<'a> {
    /// Where the updates go.
    pub inner: &'a dyn Progress,
    /// The stage name reported.
    pub stage: &'a str,
}

impl Progress for Staged<'_> {
    fn update(&self, _stage: &str, fraction: f64) {
        self.inner.update(self.stage, fraction);
    }
    fn cancelled(&self) -> bool {
        self.inner.cancelled()
    }
}
