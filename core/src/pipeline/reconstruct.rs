//! 2-D marker tracks of K calibrated cameras → 3-D marker trajectories (mm), by the
//! papers' three stages: per-camera resection on the reference frame (linear, planar
//! homography or DLT), partial bundle adjustment (exterior only, nominal grid as ground
//! control), full bundle adjustment over every frame (exterior + every marker in every
//! frame, intrinsics fixed, distortion modelled).
//!
//! Reference: `rest:N` uses frame N (the beam at rest); `mean` uses each marker's
//! median image position for the resection and ties the gauge to each marker's mean
//! position over time (event cameras have no rest frame).
//!
//! Robustness (default): outliers in the reference frame are dropped from the
//! resection; start points come from the views that agree (see `robust`); the first
//! full adjustment runs under a Cauchy (or Huber) loss scaled to the data; points that
//! still have a residual beyond [`ReconstructOptions::reject_sigmas`] robust σ are
//! triangulated again with the refined cameras, then such observations are rejected
//! and counted; a final least-squares adjustment on the rest gives the result and its
//! covariances.
//!
//! Gauge: weak priors hold the reference points at their nominal positions with
//! [`ReconstructOptions::prior_sigma_mm`] (mean reference: the prior acts on each
//! marker's frames with σ·√n, which pins its mean and leaves the motion free).

use std::collections::HashMap;
use std::str::FromStr;
use std::time::Instant;

use nalgebra::{Vector2, Vector3};
use rayon::prelude::*;
use serde::Serialize;

use crate::bundle::models::{PoseModel, block_pose, pose_block};
use crate::bundle::{
    self, BundleMode, BundleOptions, BundleProblem, Loss, Observation, PointCovariance, PointPrior,
};
use crate::camera::{Camera, Pose};
use crate::progress::{Progress, Staged};

use super::robust;
use super::summary::{CameraSummary, Iterations, MedianSigma, StageRms, Summary};
use crate::rig::uncertainty::{CalibrationModel, SensitivityFile};
use crate::rig::{PoseJson, Rig};
use crate::stats::median;
use crate::tracks::{MarkerObservation, Tracks2d, Trajectories};

use super::PipelineError;

/// Residual beyond which a view is dropped when triangulating the start points with
/// the partial-BA cameras (px); those cameras carry the nominal grid's errors (~1 px).
const START_OUTLIER_PX: f64 = 5.0;
/// Iteration cap of the robust stage: it only has to bring the cameras close (Huber's
/// linear tail converges slowly, ~70 iterations on the 1 % outlier rig).
const ROBUST_STAGE_MAX_ITERATIONS: usize = 25;
/// Relative cost reduction at which the robust stage stops.
const ROBUST_STAGE_FUNCTION_TOLERANCE: f64 = 1e-6;
/// Degrees of freedom of the similarity gauge (rotation, translation, scale).
const GAUGE_DOF: usize = 7;
/// Cauchy/Huber scale as a multiple of the robust residual σ.
const LOSS_SCALE_SIGMAS: f64 = 3.0;
/// Smallest loss scale (px), so that exact data do not make the loss singular.
const MIN_LOSS_SCALE_PX: f64 = 0.01;

/// Which frame defines the reference (rest) geometry.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reference {
    /// Frame N is the rest state.
    Rest(usize),
    /// Each marker's mean position over time is its reference.
    Mean,
}

impl FromStr for Reference {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        if s == "mean" {
            return Ok(Reference::Mean);
        }
        s.strip_prefix("rest:")
            .and_then(|n| n.parse().ok())
            .map(Reference::Rest)
            .ok_or_else(|| format!("expected rest:N (a frame number) or mean, found {s:?}"))
    }
}

impl std::fmt::Display for Reference {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Reference::Rest(n) => write!(f, "rest:{n}"),
            Reference::Mean => write!(f, "mean"),
        }
    }
}

/// The robust loss of the full adjustment.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum RobustLoss {
    /// Cauchy loss, then rejection (default).
    Cauchy,
    /// Huber loss, then rejection.
    Huber,
    /// Plain least squares, no rejection.
    None,
}

impl FromStr for RobustLoss {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "cauchy" => Ok(RobustLoss::Cauchy),
            "huber" => Ok(RobustLoss::Huber),
            "none" => Ok(RobustLoss::None),
            _ => Err(format!("expected cauchy, huber or none, found {s:?}")),
        }
    }
}

/// Settings of the reconstruction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReconstructOptions {
    /// Reference geometry.
    pub reference: Reference,
    /// Robust loss of the full adjustment.
    pub loss: RobustLoss,
    /// Rejection threshold on ‖r‖ in robust σ of the residual coordinates.
    pub reject_sigmas: f64,
    /// Uncertainty of the nominal grid coordinates used as gauge priors (mm).
    pub prior_sigma_mm: f64,
    /// Iteration limit of each adjustment.
    pub max_iterations: usize,
}

impl Default for ReconstructOptions {
    fn default() -> Self {
        Self {
            reference: Reference::Rest(0),
            loss: RobustLoss::Cauchy,
            reject_sigmas: 5.0,
            prior_sigma_mm: 0.5,
            max_iterations: 100,
        }
    }
}

/// The result of [`reconstruct`].
#[derive(Debug, Clone)]
pub struct Reconstruction {
    /// Estimated camera poses cam_from_world, in rig order.
    pub poses: Vec<Pose>,
    /// Marker trajectories (mm).
    pub trajectories: Trajectories,
    /// Covariances of each reconstructed position (mm²), same indexing as the
    /// trajectories (frame·markers + marker).
    pub covariances: Vec<Option<PointCovariance>>,
    /// Figures for `summary.json`.
    pub summary: Summary,
    /// Per marker, how the calibration moves its displacements, where the rig carries
    /// the calibration's covariance (`calibration_sensitivity.json`).
    pub calibration: Option<SensitivityFile>,
}

/// Runs resection → partial BA → full BA.
pub fn reconstruct(
    rig: &Rig,
    tracks: &Tracks2d,
    options: &ReconstructOptions,
    progress: &dyn Progress,
) -> Result<Reconstruction, PipelineError> {
    let started = Instant::now();
    let (n_cams, markers, frames) = (rig.cameras.len(), rig.grid.markers(), tracks.frames());
    if tracks.observations.is_empty() {
        return Err(PipelineError::NoObservations);
    }
    if let Reference::Rest(n) = options.reference
        && n >= frames
    {
        let what = format!(
            "reference frame {n} is beyond the last frame {}",
            frames - 1
        );
        return Err(PipelineError::Reference { what });
    }
    let model = PoseModel {
        intrinsics: rig.cameras.iter().map(|c| c.intrinsics()).collect(),
    };

    progress.update("resection", 0.0);
    let resection = resect_cameras(rig, tracks, options.reference)?;
    if progress.cancelled() {
        return Err(PipelineError::Cancelled);
    }
    let (partial_cams, partial_report) =
        partial_adjustment(&model, rig, &resection, options, progress)?;

    progress.update("triangulation", 0.0);
    let (mut problem, point_keys) = initial_full_problem(tracks, markers, &partial_cams)?;
    let mut full_iterations = 0;
    let mut rejected = 0;
    if options.loss != RobustLoss::None {
        let before = observations_per_camera(&problem, n_cams);
        let robust = robust_adjustment(&model, &mut problem, &point_keys, rig, options, progress)?;
        full_iterations += robust.iterations;
        rejected = robust.rejected;
        // A camera whose observations the robust fit mostly left out does not fit the
        // others: its result would be the others' alone, or wrong.
        let after = observations_per_camera(&problem, n_cams);
        for (k, (b, a)) in before.iter().zip(&after).enumerate() {
            if *b > 0 && (b - a) as f64 > MAX_REJECTED_FRACTION * *b as f64 {
                return Err(PipelineError::Session {
                    what: format!(
                        "{}: the robust fit left out {} of its {b} observations ({:.0} %): its tracks do not fit the other cameras' (a wrong camera file, another camera's tracks, repeated rows, or a clock offset)",
                        rig.cameras[k].name,
                        b - a,
                        100.0 * (b - a) as f64 / *b as f64
                    ),
                });
            }
        }
    }
    let sigma_now = pixel_noise_px(&problem, &bundle::residuals(&model, &problem), n_cams);
    set_priors(&mut problem, &point_keys, rig, options, sigma_now);
    let opts = BundleOptions {
        mode: BundleMode::Full,
        max_iterations: options.max_iterations,
        covariance: true,
        gauge_dof: Some(GAUGE_DOF),
        ..Default::default()
    };
    let staged = Staged {
        inner: progress,
        stage: "full bundle adjustment",
    };
    let full = bundle::solve(&model, &mut problem, &opts, &staged)?;
    full_iterations += full.iterations;

    // Collect; a point that lost its second view to rejection is no longer determined.
    let mut trajectories = Trajectories::new(tracks.t_s.clone(), markers);
    let mut covariances = vec![None; frames * markers];
    let counts = observations_per_point(&problem);
    for (i, &(f, j)) in point_keys.iter().enumerate() {
        if counts[i] >= 2 {
            trajectories.set(f, j, problem.points[i]);
            covariances[f * markers + j] = full.point_covariances.as_ref().and_then(|c| c[i]);
        }
    }
    let poses: Vec<Pose> = problem.cameras.iter().map(block_pose).collect();
    let cameras = rig
        .cameras
        .iter()
        .zip(&poses)
        .enumerate()
        .map(|(k, (c, p))| {
            let pj = PoseJson::from(p);
            let centre = p.centre();
            CameraSummary {
                name: c.name.clone(),
                r: pj.r,
                t: pj.t,
                centre_mm: [centre.x, centre.y, centre.z],
                rms_px: full.camera_rms_px[k],
                stage_rms_px: StageRms {
                    resection: resection.camera_rms_px[k],
                    partial_ba: partial_report.camera_rms_px[k],
                    full_ba: full.camera_rms_px[k],
                },
                observations: full.camera_observations[k],
            }
        })
        .collect();
    let (calibration, calibration_uncertainty) =
        grid_calibration(rig, tracks, options, &poses, &trajectories);
    let summary = Summary {
        calibration_uncertainty,
        reprojection_rms_px: StageRms {
            resection: resection.rms_px,
            partial_ba: partial_report.rms_px,
            full_ba: full.rms_px,
        },
        cameras,
        frames,
        markers,
        reference: options.reference.to_string(),
        loss: options.loss,
        observations: tracks.observations.len(),
        observations_used: problem.observations.len(),
        rejected_observations: rejected,
        rejected_reference_observations: resection.rejected,
        points: counts.iter().filter(|&&c| c >= 2).count(),
        redundancy: redundancy(&problem, n_cams),
        noise_sigma_px: pixel_noise_px(&problem, &bundle::residuals(&model, &problem), n_cams),
        median_sigma_mm: MedianSigma::of(&covariances),
        datum: datum_uncertainty(&problem, options),
        clock_offsets_s: Default::default(),
        iterations: Iterations {
            partial_ba: partial_report.iterations,
            full_ba: full_iterations,
        },
        seconds: started.elapsed().as_secs_f64(),
    };
    Ok(Reconstruction {
        poses,
        trajectories,
        covariances,
        summary,
        calibration,
    })
}

/// How the rig's calibration moves the reconstructed displacements, per marker at its
/// mean position: only the intrinsics' covariance takes part (the grid, not the
/// calibration, poses the cameras), and with each intrinsic moved by ±σ the cameras are
/// posed again by this reconstruction made on the markers' median observations (one
/// frame: resection, partial and full adjustment, the same options)
/// ([`CalibrationModel::reposed`]); with what `summary.json` says of it.
fn grid_calibration(
    rig: &Rig,
    tracks: &Tracks2d,
    options: &ReconstructOptions,
    poses: &[Pose],
    trajectories: &Trajectories,
) -> (Option<SensitivityFile>, String) {
    let Some(covariance) = &rig.calibration else {
        return (
            None,
            "not included: the rig carries no calibration covariance".into(),
        );
    };
    let markers = rig.grid.markers();
    // The markers' median observations as a recording of one frame.
    let median = reference_pixels(tracks, rig.cameras.len(), markers, Reference::Mean);
    let still = Tracks2d {
        t_s: vec![0.0],
        observations: median
            .iter()
            .enumerate()
            .flat_map(|(k, by_marker)| {
                by_marker.iter().enumerate().filter_map(move |(j, px)| {
                    Some(MarkerObservation {
                        frame: 0,
                        camera: k as u16,
                        marker: j as u32,
                        pixel: (*px)?,
                    })
                })
            })
            .collect(),
    };
    let still_options = ReconstructOptions {
        reference: Reference::Rest(0),
        ..*options
    };
    let pose = |cameras: &[Option<Camera>]| -> Result<Vec<Pose>, String> {
        let mut moved = rig.clone();
        moved.calibration = None;
        for (c, k) in moved.cameras.iter_mut().zip(cameras) {
            if let Some(k) = k {
                let i = &k.intrinsics;
                (c.fx, c.fy, c.cx, c.cy, c.skew, c.dist) = (i.fx, i.fy, i.cx, i.cy, i.skew, i.dist);
            }
        }
        reconstruct(&moved, &still, &still_options, &crate::progress::Silent)
            .map(|r| r.poses)
            .map_err(|e| format!("the cameras could not be posed again: {e}"))
    };
    let cameras = rig
        .cameras
        .iter()
        .zip(poses)
        .map(|(c, pose)| {
            Some(Camera {
                intrinsics: c.intrinsics(),
                pose: *pose,
            })
        })
        .collect();
    let model = match CalibrationModel::reposed(covariance, &rig.camera_names(), cameras, &pose) {
        Ok(m) => m,
        Err(e) => return (None, format!("not included: {e}")),
    };
    let per_marker: Vec<_> = (0..trajectories.markers)
        .map(|j| {
            let seen: Vec<Vector3<f64>> = (0..trajectories.frames())
                .filter_map(|f| trajectories.get(f, j))
                .collect();
            let mean = seen.iter().sum::<Vector3<f64>>() / seen.len().max(1) as f64;
            (!seen.is_empty())
                .then(|| model.displacement_sensitivity(&mean))
                .flatten()
        })
        .collect();
    let method = format!(
        "included: the intrinsics' covariance from {}, the cameras posed again on the grid for each",
        if covariance.source.is_empty() {
            "the rig"
        } else {
            covariance.source.as_str()
        }
    );
    let file = SensitivityFile::of(&method, model.parameters(), &per_marker);
    (Some(file), method)
}

/// Stage 1: the linear resections of every camera on the reference observations.
struct Resection {
    /// Linear pose per camera.
    poses: Vec<Pose>,
    /// The reference observations kept (point index = marker).
    observations: Vec<Observation>,
    /// RMS over all cameras (px).
    rms_px: f64,
    /// RMS per camera (px).
    camera_rms_px: Vec<f64>,
    /// Reference observations left out as outliers.
    rejected: usize,
}

fn resect_cameras(
    rig: &Rig,
    tracks: &Tracks2d,
    reference: Reference,
) -> Result<Resection, PipelineError> {
    let pixels = reference_pixels(tracks, rig.cameras.len(), rig.grid.markers(), reference);
    let mut out = Resection {
        poses: vec![],
        observations: vec![],
        rms_px: 0.0,
        camera_rms_px: vec![],
        rejected: 0,
    };
    let mut sq_sum = 0.0;
    for (k, by_marker) in pixels.iter().enumerate() {
        let seen: Vec<(usize, Vector2<f64>)> = by_marker
            .iter()
            .enumerate()
            .filter_map(|(j, p)| p.map(|p| (j, p)))
            .collect();
        let fit = robust::robust_resection(rig, k, &seen)?;
        out.rejected += seen.len() - fit.inliers.len();
        sq_sum += fit.linear_sq_sum;
        out.camera_rms_px
            .push((fit.linear_sq_sum / fit.inliers.len() as f64).sqrt());
        let camera = k as u32;
        out.observations
            .extend(fit.inliers.iter().map(|&(j, pixel)| Observation {
                camera,
                point: j as u32,
                pixel,
            }));
        out.poses.push(fit.pose);
    }
    out.rms_px = (sq_sum / out.observations.len() as f64).sqrt();
    Ok(out)
}

/// Stage 2: exterior orientation only, the nominal grid as fixed ground control.
fn partial_adjustment(
    model: &PoseModel,
    rig: &Rig,
    resection: &Resection,
    options: &ReconstructOptions,
    progress: &dyn Progress,
) -> Result<(Vec<Camera>, bundle::BundleReport), PipelineError> {
    let mut partial = BundleProblem {
        cameras: resection.poses.iter().map(pose_block).collect(),
        points: (0..rig.grid.markers())
            .map(|j| rig.grid.nominal(j))
            .collect(),
        observations: resection.observations.clone(),
        priors: vec![],
        fixed_cameras: vec![],
    };
    let opts = BundleOptions {
        mode: BundleMode::Partial,
        max_iterations: options.max_iterations,
        ..Default::default()
    };
    let staged = Staged {
        inner: progress,
        stage: "partial bundle adjustment",
    };
    let report = bundle::solve(model, &mut partial, &opts, &staged)?;
    Ok((model.cameras(&partial.cameras), report))
}

/// What the robust stage did.
struct RobustOutcome {
    iterations: usize,
    rejected: usize,
}

/// Stage 3a: the full adjustment under a robust loss scaled to the data, suspects
/// triangulated again, then the rejection of the observations that stay beyond
/// `reject_sigmas` robust σ (and of points left with one view).
fn robust_adjustment(
    model: &PoseModel,
    problem: &mut BundleProblem<6>,
    keys: &[(usize, usize)],
    rig: &Rig,
    options: &ReconstructOptions,
    progress: &dyn Progress,
) -> Result<RobustOutcome, PipelineError> {
    let n_cams = rig.cameras.len();
    let initial_sigma = bundle::robust_sigma_px(&bundle::residuals(model, problem));
    let scale_px = (LOSS_SCALE_SIGMAS * initial_sigma).max(MIN_LOSS_SCALE_PX);
    let loss = match options.loss {
        RobustLoss::Huber => Loss::Huber { scale_px },
        _ => Loss::Cauchy { scale_px },
    };
    set_priors(problem, keys, rig, options, initial_sigma);
    // The final least-squares stage polishes, so the robust stage may stop early.
    let opts = BundleOptions {
        mode: BundleMode::Full,
        loss,
        max_iterations: options.max_iterations.min(ROBUST_STAGE_MAX_ITERATIONS),
        function_tolerance: ROBUST_STAGE_FUNCTION_TOLERANCE,
        ..Default::default()
    };
    let staged = Staged {
        inner: progress,
        stage: "robust bundle adjustment",
    };
    let iterations = bundle::solve(model, problem, &opts, &staged)?.iterations;
    let res = bundle::residuals(model, problem);
    let threshold = options.reject_sigmas * pixel_noise_px(problem, &res, n_cams);
    // A point whose start took the wrong pair of views (an outlier that happens to sit
    // near the epipolar line of an inlier) stays wrong under a robust loss: with the now
    // accurate cameras, triangulate such points again.
    retriangulate_suspects(model, problem, keys, &res, threshold);
    let res = bundle::residuals(model, problem);
    let before = problem.observations.len();
    let mut residual = res.iter();
    problem
        .observations
        .retain(|_| residual.next().is_some_and(|r| r.norm() <= threshold));
    let rejected = before - problem.observations.len();
    let counts = observations_per_point(problem);
    problem
        .observations
        .retain(|o| counts[o.point as usize] >= 2);
    Ok(RobustOutcome {
        iterations,
        rejected,
    })
}

/// Per camera and marker, the reference pixel: the rest frame's observation or the
/// per-coordinate median over all frames.
fn reference_pixels(
    tracks: &Tracks2d,
    n_cams: usize,
    markers: usize,
    reference: Reference,
) -> Vec<Vec<Option<Vector2<f64>>>> {
    let mut out = vec![vec![None; markers]; n_cams];
    match reference {
        Reference::Rest(n) => {
            for o in tracks.observations.iter().filter(|o| o.frame as usize == n) {
                out[o.camera as usize][o.marker as usize] = Some(o.pixel);
            }
        }
        Reference::Mean => {
            let mut us = vec![vec![Vec::new(); markers]; n_cams];
            let mut vs = vec![vec![Vec::new(); markers]; n_cams];
            for o in &tracks.observations {
                us[o.camera as usize][o.marker as usize].push(o.pixel.x);
                vs[o.camera as usize][o.marker as usize].push(o.pixel.y);
            }
            for k in 0..n_cams {
                for j in 0..markers {
                    if let (Some(u), Some(v)) = (median(&mut us[k][j]), median(&mut vs[k][j])) {
                        out[k][j] = Some(Vector2::new(u, v));
                    }
                }
            }
        }
    }
    out
}

/// Builds the full problem: one point per (frame, marker) seen by ≥ 2 agreeing cameras,
/// initialised by triangulation with the partial-BA cameras; also returns the
/// (frame, marker) of each point.
fn initial_full_problem(
    tracks: &Tracks2d,
    markers: usize,
    cams: &[Camera],
) -> Result<(BundleProblem<6>, Vec<(usize, usize)>), PipelineError> {
    let slots = tracks.frames() * markers;
    let views = robust::views_by_slot(
        tracks.observations.iter().map(|o| {
            (
                o.frame as usize * markers + o.marker as usize,
                o.camera,
                o.pixel,
            )
        }),
        slots,
    );
    let consensus: Vec<robust::Consensus> = views
        .par_iter()
        .map(|v| robust::consensus_triangulate(v, cams, START_OUTLIER_PX))
        .collect();
    let start = robust::settle_all(consensus, markers);
    full_problem(tracks, &start, markers, cams).ok_or(PipelineError::NoObservations)
}

/// The full adjustment's problem: one point per (frame, marker) with a start position
/// (`start[frame·markers + marker]`), the observations of those points, the cameras'
/// pose blocks; also the (frame, marker) of each point. `None` when no point has a start.
pub fn full_problem(
    tracks: &Tracks2d,
    start: &[Option<Vector3<f64>>],
    markers: usize,
    cams: &[Camera],
) -> Option<(BundleProblem<6>, Vec<(usize, usize)>)> {
    let mut index = vec![u32::MAX; start.len()];
    let mut points = Vec::new();
    let mut keys = Vec::new();
    for (i, p) in start.iter().enumerate() {
        if let Some(p) = p {
            index[i] = points.len() as u32;
            points.push(*p);
            keys.push((i / markers, i % markers));
        }
    }
    if points.is_empty() {
        return None;
    }
    let observations = tracks
        .observations
        .iter()
        .filter_map(|o| {
            let p = *index.get(o.frame as usize * markers + o.marker as usize)?;
            (p != u32::MAX).then_some(Observation {
                camera: o.camera as u32,
                point: p,
                pixel: o.pixel,
            })
        })
        .collect();
    Some((
        BundleProblem {
            cameras: cams.iter().map(|c| pose_block(&c.pose)).collect(),
            points,
            observations,
            priors: vec![],
            fixed_cameras: vec![],
        },
        keys,
    ))
}

/// Redundancy (m − n)/m of a full problem; the weak priors only fix the gauge.
fn redundancy(problem: &BundleProblem<6>, n_cams: usize) -> f64 {
    let m = 2 * problem.observations.len();
    let n = 6 * n_cams + 3 * problem.points.len() - GAUGE_DOF;
    (m as f64 - n as f64) / m as f64
}

/// Pixel noise σ per coordinate estimated from residuals (px), corrected for the
/// shrinking of least-squares residuals.
fn pixel_noise_px(problem: &BundleProblem<6>, residuals: &[Vector2<f64>], n_cams: usize) -> f64 {
    bundle::robust_sigma_px(residuals) / redundancy(problem, n_cams).max(f64::EPSILON).sqrt()
}

/// Triangulates again, from all their views and with the current cameras, the points
/// with a residual beyond `threshold_px`; ties are settled by the neighbouring frames.
fn retriangulate_suspects(
    model: &PoseModel,
    problem: &mut BundleProblem<6>,
    keys: &[(usize, usize)],
    residuals: &[Vector2<f64>],
    threshold_px: f64,
) {
    let cams = model.cameras(&problem.cameras);
    let mut suspect = vec![false; problem.points.len()];
    for (o, r) in problem.observations.iter().zip(residuals) {
        suspect[o.point as usize] |= !(r.norm() <= threshold_px);
    }
    // Views are gathered for the suspects only: they are few, the points are many.
    let suspects: Vec<usize> = (0..problem.points.len()).filter(|&i| suspect[i]).collect();
    let row: HashMap<usize, usize> = suspects.iter().enumerate().map(|(r, &i)| (i, r)).collect();
    let views = robust::views_by_slot(
        problem.observations.iter().filter_map(|o| {
            row.get(&(o.point as usize))
                .map(|&r| (r, o.camera as u16, o.pixel))
        }),
        suspects.len(),
    );
    // Neighbours come from the current points, looked up by (frame, marker).
    let point_at: HashMap<(usize, usize), usize> =
        keys.iter().enumerate().map(|(i, k)| (*k, i)).collect();
    let neighbour = |(f, j): (usize, usize), df: isize| {
        let f = f.checked_add_signed(df)?;
        point_at.get(&(f, j)).map(|&i| problem.points[i])
    };
    let settled: Vec<(usize, Option<Vector3<f64>>)> = views
        .par_iter()
        .zip(&suspects)
        .map(|(v, &i)| {
            if v.len() < 3 {
                return (i, None);
            }
            let c = robust::consensus_triangulate(v, &cams, threshold_px);
            (
                i,
                robust::settle(c, neighbour(keys[i], -1), neighbour(keys[i], 1)),
            )
        })
        .collect();
    for (i, p) in settled {
        if let Some(p) = p {
            problem.points[i] = p;
        }
    }
}

fn set_priors(
    problem: &mut BundleProblem<6>,
    keys: &[(usize, usize)],
    rig: &Rig,
    options: &ReconstructOptions,
    sigma_px: f64,
) {
    // Priors are weighted against observations of unit weight, i.e. of σ = sigma_px, so
    // that the prior's σ in mm keeps its meaning in the covariances.
    let scale = 1.0 / sigma_px.max(MIN_LOSS_SCALE_PX);
    let markers = rig.grid.markers();
    problem.priors = match options.reference {
        Reference::Rest(n) => keys
            .iter()
            .enumerate()
            .filter(|(_, (f, _))| *f == n)
            .map(|(i, (_, j))| PointPrior {
                point: i as u32,
                position: rig.grid.nominal(*j),
                sigma_mm: options.prior_sigma_mm * scale,
            })
            .collect(),
        Reference::Mean => {
            let mut count = vec![0usize; markers];
            keys.iter().for_each(|(_, j)| count[*j] += 1);
            keys.iter()
                .enumerate()
                .map(|(i, (_, j))| PointPrior {
                    point: i as u32,
                    position: rig.grid.nominal(*j),
                    sigma_mm: options.prior_sigma_mm * scale * (count[*j] as f64).sqrt(),
                })
                .collect()
        }
    };
}

/// The datum's uncertainty from the markers the gauge priors hold (each marker once).
fn datum_uncertainty(
    problem: &BundleProblem<6>,
    options: &ReconstructOptions,
) -> Option<super::DatumUncertainty> {
    let mut nominal: Vec<Vector3<f64>> = Vec::new();
    for prior in &problem.priors {
        if !nominal.contains(&prior.position) {
            nominal.push(prior.position);
        }
    }
    super::DatumUncertainty::of(&nominal, options.prior_sigma_mm)
}

fn observations_per_point(problem: &BundleProblem<6>) -> Vec<usize> {
    let mut c = vec![0; problem.points.len()];
    problem
        .observations
        .iter()
        .for_each(|o| c[o.point as usize] += 1);
    c
}
/// Most of a camera's observations the robust fit may leave out.
const MAX_REJECTED_FRACTION: f64 = 0.5;

/// Observations per camera of a bundle problem.
fn observations_per_camera(problem: &BundleProblem<6>, cameras: usize) -> Vec<usize> {
    let mut n = vec![0usize; cameras];
    for o in &problem.observations {
        if let Some(c) = n.get_mut(o.camera as usize) {
            *c += 1;
        }
    }
    n
}
