//! The background worker: runs one pipeline job at a time on its own thread and
//! reports progress, the result or the error over a channel. The UI thread only polls.
//!
//! The job's parallel work runs on a thread pool of its own whose threads have a lower
//! scheduling priority than the UI (nice +10 on Linux): it uses every core while the
//! UI is idle, and yields them while the UI (and a software rasteriser's threads)
//! draws a frame.

use oscilens_core::pipeline::error_chain;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, Sender, channel};
use std::sync::{Arc, OnceLock};
use std::time::Instant;

use oscilens_core::pipeline::PipelineError;
use oscilens_core::pipeline::session::points::CameraPoints;
use oscilens_core::pipeline::session::run::Processed;
use oscilens_core::progress::Progress;

/// What a job produces.
pub enum JobOutput {
    /// A processed session: tracks (for frames) and the reconstruction.
    Processed(Box<Processed>),
    /// Keypoint tracks of the cameras that have picked points.
    Points(Vec<CameraPoints>),
    /// A detection and calibration of board images, for camera 0 or 1 of the tab.
    Calibration(usize, Box<super::calibration::CalibrationRun>),
    /// A pair calibration.
    Pair(Box<super::calibration::PairRun>),
    /// The dynamics run again with new settings.
    Dynamics(Box<oscilens_core::pipeline::dynamics::DynamicsOutcome>),
    /// A report written into this folder.
    Report(PathBuf),
    /// A demo's recordings written, with the session file to open.
    Scene(PathBuf),
    /// The flow's sync check: each event camera's lag (µs) with its note, or why not.
    Sync(super::measurement::SyncAnswer),
    /// The Recordings tab's sync check of two recordings, or why it failed.
    RecordingsSync(Box<Result<oscilens_core::pipeline::recordings::EventSync, String>>),
}

/// A message from the worker.
pub enum WorkerMessage {
    /// A stage started or advanced.
    Progress {
        /// Stage name.
        stage: String,
        /// Fraction of the stage done, 0..1.
        fraction: f64,
    },
    /// The job finished.
    Done(Box<Result<JobOutput, String>>),
}

/// Progress of the running job, as the UI shows it.
#[derive(Debug, Clone)]
pub struct JobStatus {
    /// What runs.
    pub title: String,
    /// Current stage.
    pub stage: String,
    /// Fraction of the stage.
    pub fraction: f64,
    /// When the job started.
    pub started: Instant,
    /// When the current stage started.
    pub stage_started: Instant,
}

impl JobStatus {
    /// Estimated seconds left in the current stage, from its rate so far; None until
    /// 2 % of it is done.
    pub fn stage_eta_s(&self) -> Option<f64> {
        eta_s(self.stage_started.elapsed().as_secs_f64(), self.fraction)
    }
}

/// Seconds left when `fraction` of the work took `elapsed_s`; None below 2 %.
pub fn eta_s(elapsed_s: f64, fraction: f64) -> Option<f64> {
    (0.02..=1.0)
        .contains(&fraction)
        .then(|| elapsed_s * (1.0 - fraction) / fraction)
}

/// Sends progress over the channel and reads the cancel flag.
struct ChannelProgress {
    sender: Sender<WorkerMessage>,
    cancel: Arc<AtomicBool>,
    repaint: Box<dyn Fn() + Send + Sync>,
}

impl Progress for ChannelProgress {
    fn update(&self, stage: &str, fraction: f64) {
        let _ = self.sender.send(WorkerMessage::Progress {
            stage: stage.to_string(),
            fraction,
        });
        (self.repaint)();
    }
    fn cancelled(&self) -> bool {
        self.cancel.load(Ordering::Relaxed)
    }
}

/// One running job.
pub struct Worker {
    receiver: Receiver<WorkerMessage>,
    cancel: Arc<AtomicBool>,
    /// Its status.
    pub status: JobStatus,
}

impl Worker {
    /// Starts `job` on a new thread; `repaint` wakes the UI.
    pub fn start(
        title: &str,
        job: impl FnOnce(&dyn Progress) -> Result<JobOutput, PipelineError> + Send + 'static,
        repaint: impl Fn() + Send + Sync + 'static,
    ) -> Self {
        let (sender, receiver) = channel();
        let cancel = Arc::new(AtomicBool::new(false));
        let progress = ChannelProgress {
            sender: sender.clone(),
            cancel: cancel.clone(),
            repaint: Box::new(repaint),
        };
        std::thread::spawn(move || {
            lower_priority();
            let result = worker_pool()
                .install(|| job(&progress))
                .map_err(|e| error_chain(&e));
            let _ = sender.send(WorkerMessage::Done(Box::new(result)));
            (progress.repaint)();
        });
        let status = JobStatus {
            title: title.to_string(),
            stage: "starting".into(),
            fraction: 0.0,
            started: Instant::now(),
            stage_started: Instant::now(),
        };
        Self {
            receiver,
            cancel,
            status,
        }
    }

    /// Asks the job to stop at its next check.
    pub fn cancel(&self) {
        self.cancel.store(true, Ordering::Relaxed);
    }

    /// Drains the channel; returns the result once the job is done.
    pub fn poll(&mut self) -> Option<Result<JobOutput, String>> {
        while let Ok(message) = self.receiver.try_recv() {
            match message {
                WorkerMessage::Progress { stage, fraction } => {
                    if stage != self.status.stage {
                        self.status.stage_started = Instant::now();
                    }
                    self.status.stage = stage;
                    self.status.fraction = fraction;
                }
                WorkerMessage::Done(result) => return Some(*result),
            }
        }
        None
    }
}

/// Niceness of the worker's threads (0 is the UI's; 19 the lowest).
const WORKER_NICE: i32 = 10;

/// The worker's thread pool: one thread per core, at [`WORKER_NICE`].
fn worker_pool() -> &'static rayon::ThreadPool {
    static POOL: OnceLock<rayon::ThreadPool> = OnceLock::new();
    POOL.get_or_init(|| {
        rayon::ThreadPoolBuilder::new()
            .thread_name(|i| format!("oscilens-worker-{i}"))
            .start_handler(|_| lower_priority())
            .build()
            .unwrap_or_else(|_| {
                // Without a pool of its own the job runs on the calling thread.
                rayon::ThreadPoolBuilder::new()
                    .num_threads(1)
                    .use_current_thread()
                    .build()
                    .expect("a single-thread pool on the current thread")
            })
    })
}

/// Lowers the calling thread's scheduling priority to [`WORKER_NICE`] (Linux; a no-op
/// elsewhere, and when the system refuses).
fn lower_priority() {
    #[cfg(target_os = "linux")]
    // SAFETY: setpriority only reads its arguments; gettid names the calling thread.
    unsafe {
        let _ = libc::setpriority(
            libc::PRIO_PROCESS,
            libc::gettid() as libc::id_t,
            WORKER_NICE,
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eta_from_the_rate_so_far() {
        assert_eq!(eta_s(10.0, 0.25), Some(30.0));
        assert_eq!(eta_s(4.0, 1.0), Some(0.0));
        assert_eq!(eta_s(1.0, 0.01), None);
        assert_eq!(eta_s(1.0, f64::NAN), None);
    }
}
