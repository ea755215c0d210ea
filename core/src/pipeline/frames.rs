//! Writing rendered frames of a synthetic recording: `rig.json` (no poses, as a user
//! describes the rig), `truth_rig.json`, `truth.csv`, one folder of PNG frames per
//! camera (`<camera>/frame_000000.png` …) and `corners.json` with, per camera, the true
//! pixel positions in frame 0 of the four corner markers a user would click — in the
//! order marker 0, cols−1, rows·cols−1, (rows−1)·cols.
//!
//! Frames are rendered and written in parallel, one frame (all cameras) per task, and
//! never held together in memory.

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};

use rayon::prelude::*;
use serde::Serialize;

use super::PipelineError;
use super::files::ensure_dir;
use crate::imgproc::write_png;
use crate::progress::Progress;
use crate::report::write_atomic;
use crate::synth::SyntheticRecording;
use crate::synth::render::{FrameRenderer, RenderOptions};

/// `corners.json`.
#[derive(Debug, Clone, Serialize, serde::Deserialize)]
pub struct Corners {
    /// The markers, in click order.
    pub markers: [usize; 4],
    /// Per camera name, their pixel positions in frame 0 (px).
    pub cameras: BTreeMap<String, [[f64; 2]; 4]>,
}

/// The file name of frame `f`.
pub fn frame_file_name(f: usize) -> String {
    format!("frame_{f:06}.png")
}

/// Renders every frame of `rec` with `options` into `dir`; returns the corners.
pub fn write_synthetic_frames(
    rec: &SyntheticRecording,
    options: &RenderOptions,
    dir: &Path,
    progress: &dyn Progress,
) -> Result<Corners, PipelineError> {
    let corners = write_rig_and_truth(rec, options, dir)?;
    for c in &rec.true_rig.cameras {
        ensure_dir(&dir.join(&c.name))?;
    }
    progress.update("preparing the cameras", 0.0);
    let renderer = FrameRenderer::new(&rec.true_rig, *options)?;
    let frames = rec.truth.frames();
    let done = AtomicUsize::new(0);
    (0..frames).into_par_iter().try_for_each(|f| {
        if progress.cancelled() {
            return Err(PipelineError::Cancelled);
        }
        let markers: Vec<_> = (0..rec.truth.markers)
            .map(|j| rec.truth.get(f, j))
            .collect();
        for (k, c) in rec.true_rig.cameras.iter().enumerate() {
            let img = renderer.render(k, f, &markers);
            write_png(
                &dir.join(&c.name).join(frame_file_name(f)),
                &img,
                options.depth,
            )?;
        }
        let n = done.fetch_add(1, Ordering::Relaxed) + 1;
        if n.is_multiple_of(16) || n == frames {
            progress.update("rendering frames", n as f64 / frames as f64);
        }
        Ok(())
    })?;
    Ok(corners)
}

/// Writes rig.json (no poses), truth_rig.json, truth.csv and corners.json of `rec`
/// into `dir`, the rigs naming the marker size `options` renders.
pub(crate) fn write_rig_and_truth(
    rec: &SyntheticRecording,
    options: &RenderOptions,
    dir: &Path,
) -> Result<Corners, PipelineError> {
    ensure_dir(dir)?;
    let (mut rig, mut true_rig) = (rec.rig.clone(), rec.true_rig.clone());
    if let Some(d) = options.marker_diameter_mm {
        rig.grid.marker_diameter_mm = Some(d);
        true_rig.grid.marker_diameter_mm = Some(d);
    }
    rig.write(&dir.join("rig.json"))?;
    true_rig.write(&dir.join("truth_rig.json"))?;
    rec.truth.write(&dir.join("truth.csv"))?;
    let corners = corners(rec);
    let path = dir.join("corners.json");
    let text = serde_json::to_string_pretty(&corners).expect("corners serialise");
    write_atomic(&path, text.as_bytes()).map_err(|source| PipelineError::Io {
        path: path.display().to_string(),
        source,
    })?;
    Ok(corners)
}

/// The true pixel positions of the four corner markers in frame 0.
pub fn corners(rec: &SyntheticRecording) -> Corners {
    let g = &rec.rig.grid;
    let markers = [0, g.cols - 1, g.rows * g.cols - 1, (g.rows - 1) * g.cols];
    let cameras = rec
        .true_rig
        .cameras
        .iter()
        .filter_map(|c| {
            let cam = c.camera()?;
            let px = markers.map(|j| {
                rec.truth
                    .get(0, j)
                    .and_then(|p| cam.project(&p).ok())
                    .map_or([f64::NAN; 2], |p| [p.x, p.y])
            });
            Some((c.name.clone(), px))
        })
        .collect();
    Corners { markers, cameras }
}
