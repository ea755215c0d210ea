//! A moving-platform measurement as a session (the dual-stereo paper, 004): each stereo
//! pair's keypoints tracked and triangulated in its own frame (its rig file, from its
//! stereo calibration), the ROI pair's points carried into the global frame that the
//! REF pair's reference points fix ([`crate::dynamics::platform::compensate`]), and the
//! structure's motion in the session's band ([`crate::dynamics::band_motion`]). The
//! results are those of `oscilens platform`: `trajectories.csv` (compensated),
//! `trajectories_banded.csv`, `psd.csv`, `platform_sixdof.csv`, `summary.json`; the
//! results layer then runs on the compensated trajectories.
//!
//! The compensated positions carry no covariance: the global frame's own uncertainty
//! (the reference points' noise carried over the lever arm) is not propagated, and
//! the ROI pair's alone would understate it.

pub use super::inputs::{PairInput, PlatformInput};
use std::path::{Path, PathBuf};

use nalgebra::Vector3;

use super::SessionSettings;
use crate::dynamics::analysis::BandPass;
use crate::dynamics::band_motion::{BandAnalysis, band_motion};
use crate::dynamics::platform::{Compensated, PairTransform, compensate, write_platform};
use crate::pipeline::PipelineError;
use crate::tracks::Trajectories;

/// The groups of `n` reference points by default: the first and the last half,
/// sharing the middle point of an odd count.
pub fn default_groups(n: usize) -> (Vec<usize>, Vec<usize>) {
    ((0..n.div_ceil(2)).collect(), (n / 2..n).collect())
}

/// What a platform measurement gives.
#[derive(Debug, Clone)]
pub struct PlatformOutcome {
    /// The ROI points in the global frame and the platform's pose per frame.
    pub compensated: Compensated,
    /// The ROI points in the REF pair's frame (the platform's motion not taken out).
    pub uncompensated: Trajectories,
    /// The reference points in the REF pair's frame.
    pub reference: Trajectories,
    /// The structure's motion in the band, or why it could not be found.
    pub band: Result<BandAnalysis, String>,
    /// The pair-to-pair transform used.
    pub pair: PairTransform,
    /// The groups used.
    pub groups: (Vec<usize>, Vec<usize>),
}

/// Reads `pair.json`.
pub fn read_pair(path: &Path) -> Result<PairTransform, PipelineError> {
    let text = crate::text::read_text(path).map_err(|source| PipelineError::Io {
        path: path.display().to_string(),
        source,
    })?;
    serde_json::from_str(&text).map_err(|e| PipelineError::Invalid {
        path: path.display().to_string(),
        what: format!("not a pair.json (R, t_mm, …): {e}"),
    })
}

/// The groups checked against `n` reference points.
fn checked_groups(
    groups: Option<&(Vec<usize>, Vec<usize>)>,
    n: usize,
) -> Result<(Vec<usize>, Vec<usize>), PipelineError> {
    let bad = |what: String| PipelineError::Session { what };
    if n < 3 {
        return Err(bad(format!(
            "the REF pair has {n} reference points; the global frame needs three or more"
        )));
    }
    let Some((a, b)) = groups else {
        return Ok(default_groups(n));
    };
    if let Some(k) = a.iter().chain(b).find(|&&k| k >= n) {
        return Err(bad(format!(
            "groups: reference point {k} is not among the {n} the REF pair tracks"
        )));
    }
    if a.is_empty() || b.is_empty() {
        return Err(bad("groups: each needs at least one reference point".into()));
    }
    Ok((a.clone(), b.clone()))
}

/// The compensation of `roi` (ROI pair's frame) by `reference` (REF pair's), and the
/// structure's motion in `band`.
pub fn platform_outcome(
    roi: &Trajectories,
    reference: &Trajectories,
    pair: PairTransform,
    groups: Option<&(Vec<usize>, Vec<usize>)>,
    band: Option<BandPass>,
) -> Result<PlatformOutcome, PipelineError> {
    let groups = checked_groups(groups, reference.markers)?;
    let compensated = compensate(roi, reference, &pair, (&groups.0, &groups.1)).map_err(|e| {
        PipelineError::Session {
            what: format!("the platform's compensation: {e}"),
        }
    })?;
    let mut uncompensated = roi.clone();
    for p in uncompensated.positions.iter_mut().flatten() {
        *p = pair.rotation * *p + pair.translation;
    }
    let band = band_motion(&compensated.trajectories, band).map_err(|e| {
        format!(
            "the structure's motion in the band: {}",
            crate::pipeline::error_chain(&e)
        )
    });
    Ok(PlatformOutcome {
        compensated,
        uncompensated,
        reference: reference.clone(),
        band,
        pair,
        groups,
    })
}

/// RMS about the mean per axis of marker `j` (mm).
fn spread(t: &Trajectories, j: usize) -> [f64; 3] {
    let seen: Vec<Vector3<f64>> = (0..t.frames()).filter_map(|f| t.get(f, j)).collect();
    let n = seen.len().max(1) as f64;
    let mean = seen.iter().sum::<Vector3<f64>>() / n;
    [0, 1, 2].map(|a| (seen.iter().map(|p| (p[a] - mean[a]).powi(2)).sum::<f64>() / n).sqrt())
}

/// The figures of `summary.json`.
pub fn platform_summary(o: &PlatformOutcome, band: Option<BandPass>) -> serde_json::Value {
    let c = &o.compensated;
    let motions = o.band.as_ref().ok();
    let markers: Vec<serde_json::Value> = (0..c.trajectories.markers)
        .map(|j| {
            let motion = motions.and_then(|b| b.motions.iter().find(|m| m.marker == j));
            serde_json::json!({
                "marker": j,
                "rms_about_mean_mm": spread(&c.trajectories, j),
                "uncompensated_rms_about_mean_mm": spread(&o.uncompensated, j),
                "band_rms_mm": motion.map(|m| m.rms_mm),
                "dominant_direction": motion.map(|m| [m.direction.x, m.direction.y, m.direction.z]),
                "along_rms_mm": motion.map(|m| m.along_rms_mm),
                "peaks": motion.map(|m| m.peaks.iter().map(|p| serde_json::json!({
                    "freq_hz": p.freq_hz,
                    "amplitude_mm": p.value,
                })).collect::<Vec<_>>()),
            })
        })
        .collect();
    serde_json::json!({
        "frames": c.platform.len(),
        "frames_with_a_global_frame": c.platform.iter().flatten().count(),
        "groups": [&o.groups.0, &o.groups.1],
        "bandpass": band.map(|b| serde_json::json!({"lo_hz": b.lo_hz, "hi_hz": b.hi_hz, "order": b.order})),
        "settling_frames": motions.map(|b| b.settling_frames),
        "band_error": o.band.as_ref().err(),
        "left_out": motions.map(|b| b.left_out.clone()),
        "pair": o.pair,
        "markers": markers,
    })
}

/// Writes psd.csv: `freq_hz` and each point's PSD along its direction of largest
/// motion (`marker<j>_mm2_per_hz`).
fn write_psd(path: &Path, banded: &BandAnalysis) -> std::io::Result<()> {
    use std::fmt::Write as _;
    let mut text = String::from("freq_hz");
    for m in &banded.motions {
        let _ = write!(text, ",marker{}_mm2_per_hz", m.marker);
    }
    text.push('\n');
    if let Some(first) = banded.motions.first() {
        for (k, f) in first.psd.freq_hz.iter().enumerate() {
            let _ = write!(text, "{f:.6}");
            for m in &banded.motions {
                let v = m.psd.values.get(k).copied().unwrap_or(f64::NAN);
                let _ = write!(text, ",{v:.6e}");
            }
            text.push('\n');
        }
    }
    crate::report::write_atomic(path, text.as_bytes())
}

/// Writes the platform's results into `dir`: trajectories.csv (compensated),
/// trajectories_banded.csv and psd.csv (when the band could be applied),
/// platform_sixdof.csv and summary.json.
pub fn write_platform_results(
    o: &PlatformOutcome,
    band: Option<BandPass>,
    dir: &Path,
) -> Result<(), PipelineError> {
    crate::pipeline::files::ensure_dir(dir)?;
    let io = |path: PathBuf| {
        move |source| PipelineError::Io {
            path: path.display().to_string(),
            source,
        }
    };
    o.compensated
        .trajectories
        .write(&dir.join("trajectories.csv"))?;
    if let Ok(b) = &o.band {
        b.filtered.write(&dir.join("trajectories_banded.csv"))?;
        write_psd(&dir.join("psd.csv"), b).map_err(io(dir.join("psd.csv")))?;
    }
    let path = dir.join("platform_sixdof.csv");
    write_platform(&path, &o.compensated).map_err(io(path.clone()))?;
    let path = dir.join("summary.json");
    let text = serde_json::to_string_pretty(&platform_summary(o, band)).expect("serialises");
    crate::report::write_atomic(&path, text.as_bytes()).map_err(io(path.clone()))
}

/// What a platform session's run gives: the outcome and, for the workbench's views and
/// the results layer, the ROI pair's rig and a reconstruction of the compensated
/// trajectories (no covariances; see the module doc).
pub struct PlatformRun {
    /// The ROI pair's cameras.
    pub rig: crate::rig::Rig,
    /// The compensated trajectories as a reconstruction.
    pub reconstruction: crate::pipeline::Reconstruction,
    /// Each camera's 2-D point tracks (REF pair first).
    pub points: Vec<super::points::CameraPoints>,
    /// The platform's outcome.
    pub outcome: PlatformOutcome,
}

/// Runs a platform session's measurement and writes its results to `results` when
/// given.
pub fn run_platform(
    input: &PlatformInput,
    settings: &SessionSettings,
    band: Option<BandPass>,
    results: Option<&Path>,
    progress: &dyn crate::progress::Progress,
) -> Result<PlatformRun, PipelineError> {
    let options = crate::pipeline::triangulate::TriangulateOptions {
        reject_sigmas: settings.options()?.reject_sigmas,
    };
    let pair = read_pair(&input.pair)?;
    let mut triangulated = Vec::new();
    for (name, p) in [("REF", &input.reference), ("ROI", &input.roi)] {
        progress.update(&format!("{name} pair"), 0.0);
        let rig = crate::rig::Rig::read(&p.rig)?;
        // The clock offsets of this pair's cameras (all on the first camera's clock).
        let mut own = settings.clone();
        own.clock_offsets_us
            .retain(|camera, _| p.cameras.iter().any(|c| &c.camera == camera));
        let k = super::keypoints::triangulate_session_keypoints(
            &rig, &p.cameras, &own, options, progress,
        )
        .map_err(|e| PipelineError::Session {
            what: format!(
                "the {name} pair ({}): {}",
                p.rig.display(),
                crate::pipeline::error_chain(&e)
            ),
        })?;
        triangulated.push(k);
    }
    let roi = triangulated.pop().expect("two pairs");
    let reference = triangulated.pop().expect("two pairs");
    let outcome = platform_outcome(
        &roi.triangulation.trajectories,
        &reference.triangulation.trajectories,
        pair,
        input.groups.as_ref(),
        band,
    )?;
    let mut reconstruction = roi.triangulation.as_reconstruction(&roi.rig)?;
    reconstruction.trajectories = outcome.compensated.trajectories.clone();
    reconstruction.covariances = vec![None; reconstruction.trajectories.positions.len()];
    if let Some(dir) = results {
        write_platform_results(&outcome, band, dir)?;
        for (k, name) in [(&reference, "reference"), (&roi, "roi")] {
            let sub = dir.join(name);
            crate::pipeline::triangulate::write_triangulation(&k.triangulation, &sub)?;
            super::points::write_camera_points(&k.points, &sub, k.rig.fps)?;
        }
    }
    let mut points = reference.points;
    points.extend(roi.points);
    Ok(PlatformRun {
        rig: roi.rig,
        reconstruction,
        points,
        outcome,
    })
}
