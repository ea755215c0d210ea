//! 2-D tracks of cameras whose poses are known (a stereo file through `oscilens rig`,
//! or a grid reconstruction) → 3-D, frame by frame, by the N-view triangulation of
//! `geometry` (`oscilens triangulate`): no grid, no bundle adjustment, any tracker's
//! tracks (markers, keypoints, a single target).
//!
//! A point seen by fewer than two cameras in a frame is missing there. A point whose
//! residual stands out by more than `reject_sigmas` σ of a robust noise estimate (the
//! median of the per-point χ² per degree of freedom, each divided by the median of
//! its χ² distribution) is left out and counted; the σ reported and used for the
//! covariances is then that of the points kept (their residuals' sum of squares over
//! their degrees of freedom). Each point's covariance given the cameras is
//! σ²·(JᵀJ)⁻¹ of its projections; when the rig carries its calibration's covariance
//! (`rig.json`'s `calibration`, from a stereo file), the full covariance adds what the
//! calibration's σ do to the point ([`crate::rig::uncertainty`]), and
//! `covariance.csv`'s full and given-the-cameras columns differ by it. Without it the
//! two are equal, and the summary says the calibration is not included.

use std::path::{Path, PathBuf};

use nalgebra::{Matrix3, Vector2, Vector3};
use serde::Serialize;

use super::PipelineError;
use crate::bundle::PointCovariance;
use crate::camera::Camera;
use crate::geometry::{View, triangulate};
use crate::progress::Progress;
use crate::rig::Rig;
use crate::tracks::{MarkerObservation, Tracks2d, Trajectories, read_points};

/// Settings of the triangulation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TriangulateOptions {
    /// A point whose residual exceeds this many σ is left out.
    pub reject_sigmas: f64,
}

impl Default for TriangulateOptions {
    fn default() -> Self {
        Self { reject_sigmas: 5.0 }
    }
}

/// One camera in the summary.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TriangulatedCamera {
    /// Its name.
    pub name: String,
    /// RMS reprojection error of its observations of the points kept (px).
    pub rms_px: f64,
    /// Its observations in the points kept.
    pub observations: usize,
}

/// What `summary.json` holds for a triangulation.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TriangulationSummary {
    /// Per camera.
    pub cameras: Vec<TriangulatedCamera>,
    /// Frames.
    pub frames: usize,
    /// Markers (or points) per frame.
    pub markers: usize,
    /// 3-D points made.
    pub points: usize,
    /// Points left out for a residual beyond `reject_sigmas` σ.
    pub rejected_points: usize,
    /// Marker × frame seen by one camera only (missing).
    pub single_view: usize,
    /// Pixel noise σ per coordinate estimated from the residuals (px).
    pub noise_sigma_px: f64,
    /// RMS reprojection error over every observation kept (px).
    pub reprojection_rms_px: f64,
    /// Median σ of the positions per axis X, Y, Z (mm), the calibration's included
    /// where the rig has it.
    pub median_sigma_mm: [f64; 3],
    /// Where the calibration's covariance came from (the rig's `calibration`), or why
    /// it is not in the covariances.
    pub calibration_uncertainty: String,
}

/// The result of [`triangulate_tracks`].
#[derive(Debug, Clone)]
pub struct Triangulation {
    /// Positions (mm, the rig's world frame).
    pub trajectories: Trajectories,
    /// Their covariances (mm²), indexed as the trajectories.
    pub covariances: Vec<Option<PointCovariance>>,
    /// The figures.
    pub summary: TriangulationSummary,
}

/// One triangulated point before the rejection: where, its views' residuals (px).
struct Candidate {
    index: usize,
    point: Vector3<f64>,
    residuals: Vec<(usize, Vector2<f64>)>,
    jtj: Matrix3<f64>,
    /// What the calibration's uncertainty adds to the point's covariance (mm²).
    calibration: Option<Matrix3<f64>>,
}

/// The Gauss–Newton normal matrix JᵀJ (px²/mm²) of a point's projections, by central
/// differences.
fn normal_matrix(
    views: &[(usize, Camera, Vector2<f64>)],
    p: &Vector3<f64>,
) -> Option<Matrix3<f64>> {
    let h = 1e-3 * p.norm().max(1.0);
    let mut jtj = Matrix3::zeros();
    for (_, camera, _) in views {
        let mut j = nalgebra::Matrix2x3::zeros();
        for a in 0..3 {
            let mut d = Vector3::zeros();
            d[a] = h;
            let plus = camera.project(&(p + d)).ok()?;
            let minus = camera.project(&(p - d)).ok()?;
            j.set_column(a, &((plus - minus) / (2.0 * h)));
        }
        jtj += j.transpose() * j;
    }
    Some(jtj)
}

/// Triangulates every marker of every frame of `tracks` seen by two or more cameras
/// with poses; `markers` per frame.
pub fn triangulate_tracks(
    rig: &Rig,
    tracks: &Tracks2d,
    markers: usize,
    options: TriangulateOptions,
    progress: &dyn Progress,
) -> Result<Triangulation, PipelineError> {
    // Cameras without a pose take no part.
    let cameras: Vec<Option<Camera>> = rig.cameras.iter().map(|c| c.camera()).collect();
    let posed = cameras.iter().flatten().count();
    let calibration = rig.calibration_model();
    if posed < 2 {
        return Err(PipelineError::Session {
            what: format!(
                "triangulation needs two or more cameras with known poses; the rig has {posed} (a stereo file through `oscilens rig`, or a grid reconstruction, gives them)"
            ),
        });
    }
    let frames = tracks.frames();
    if frames.saturating_mul(markers) > crate::tracks::MAX_POSITIONS {
        return Err(PipelineError::Session {
            what: format!(
                "{frames} frames × {markers} markers is more than the {} positions held at once",
                crate::tracks::MAX_POSITIONS
            ),
        });
    }
    let mut by_point: Vec<Vec<(usize, Vector2<f64>)>> = vec![Vec::new(); frames * markers];
    for o in &tracks.observations {
        let (f, j, k) = (o.frame as usize, o.marker as usize, o.camera as usize);
        if j < markers && cameras.get(k).is_some_and(Option::is_some) {
            by_point[f * markers + j].push((k, o.pixel));
        }
    }
    progress.update("triangulation", 0.0);
    use rayon::prelude::*;
    let single_view = by_point.iter().filter(|v| v.len() == 1).count();
    let candidates: Vec<Candidate> = by_point
        .par_iter()
        .enumerate()
        .filter(|(_, v)| v.len() >= 2)
        .filter_map(|(index, v)| {
            let views: Vec<(usize, Camera, Vector2<f64>)> = v
                .iter()
                .filter_map(|(k, px)| Some((*k, cameras[*k]?, *px)))
                .collect();
            let input: Vec<View> = views
                .iter()
                .map(|(_, camera, pixel)| View {
                    camera: *camera,
                    pixel: *pixel,
                })
                .collect();
            let t = triangulate(&input).ok()?;
            let residuals = views
                .iter()
                .map(|(k, camera, px)| Some((*k, camera.project(&t.point).ok()? - px)))
                .collect::<Option<Vec<_>>>()?;
            let seen: Vec<usize> = views.iter().map(|v| v.0).collect();
            Some(Candidate {
                index,
                point: t.point,
                jtj: normal_matrix(&views, &t.point)?,
                residuals,
                calibration: calibration
                    .as_ref()
                    .and_then(|m| m.point_covariance(&seen, &t.point)),
            })
        })
        .collect();
    if progress.cancelled() {
        return Err(PipelineError::Cancelled);
    }
    if candidates.is_empty() {
        return Err(PipelineError::NoObservations);
    }
    // χ² per degree of freedom of each point (2n − 3 of them, in px²).
    let chi = |c: &Candidate| {
        let rss: f64 = c.residuals.iter().map(|r| r.1.norm_squared()).sum();
        rss / (2 * c.residuals.len() - 3) as f64
    };
    // χ²_d/d over its own median: 0.455 for d = 1, Wilson–Hilferty's (1 − 2/9d)³ above.
    let median_per_dof = |d: usize| {
        if d == 1 {
            0.455
        } else {
            (1.0 - 2.0 / (9.0 * d as f64)).powi(3)
        }
    };
    let mut per_dof: Vec<f64> = candidates
        .iter()
        .map(|c| chi(c) / median_per_dof(2 * c.residuals.len() - 3))
        .collect();
    let robust = crate::stats::median(&mut per_dof).unwrap_or(0.0);
    let limit = options.reject_sigmas.powi(2) * robust;
    let (kept, rejected): (Vec<&Candidate>, Vec<&Candidate>) =
        candidates.iter().partition(|c| chi(c) <= limit.max(1e-18));
    let (rss, dof) = kept.iter().fold((0.0, 0usize), |(s, d), c| {
        let r: f64 = c.residuals.iter().map(|r| r.1.norm_squared()).sum();
        (s + r, d + 2 * c.residuals.len() - 3)
    });
    let sigma2 = rss / dof.max(1) as f64;
    let mut trajectories = Trajectories::new(tracks.t_s.clone(), markers);
    let mut covariances = vec![None; frames * markers];
    let mut per_camera = vec![(0.0, 0usize); rig.cameras.len()];
    let mut total = (0.0, 0usize);
    for c in &kept {
        trajectories.set(c.index / markers, c.index % markers, c.point);
        if let Some(inv) = c.jtj.try_inverse() {
            let cov = inv * sigma2;
            covariances[c.index] = Some(PointCovariance {
                full: cov + c.calibration.unwrap_or_default(),
                given_cameras: cov,
            });
        }
        for (k, r) in &c.residuals {
            per_camera[*k].0 += r.norm_squared();
            per_camera[*k].1 += 1;
            total.0 += r.norm_squared();
            total.1 += 1;
        }
    }
    let rms = |(s, n): (f64, usize)| {
        if n > 0 {
            (s / n as f64).sqrt()
        } else {
            f64::NAN
        }
    };
    let summary = TriangulationSummary {
        cameras: rig
            .cameras
            .iter()
            .zip(&per_camera)
            .map(|(c, &acc)| TriangulatedCamera {
                name: c.name.clone(),
                rms_px: rms(acc),
                observations: acc.1,
            })
            .collect(),
        frames,
        markers,
        points: kept.len(),
        rejected_points: rejected.len(),
        single_view,
        noise_sigma_px: sigma2.sqrt(),
        reprojection_rms_px: rms(total),
        median_sigma_mm: super::MedianSigma::of(&covariances).absolute,
        calibration_uncertainty: match (&rig.calibration, &calibration) {
            (Some(c), Some(_)) => format!("included, from {}", c.source),
            _ => "not included: the rig holds no calibration covariance (a stereo file of this version through `oscilens rig` gives it)".into(),
        },
    };
    progress.update("triangulation", 1.0);
    Ok(Triangulation {
        trajectories,
        covariances,
        summary,
    })
}

/// The 2-D tracks of `points.csv` files, one per camera (camera name, file), as one
/// set of tracks (point k = marker k); their frames must be the same instants.
pub fn tracks_from_points(
    rig: &Rig,
    files: &[(String, PathBuf)],
) -> Result<(Tracks2d, usize), PipelineError> {
    let mut tracks = Tracks2d::default();
    let mut markers = 0;
    let mut first: Option<(&Path, Vec<f64>)> = None;
    for (name, path) in files {
        let camera = rig
            .camera_index(name)
            .ok_or_else(|| PipelineError::Session {
                what: format!("{}: camera {name:?} is not in the rig", path.display()),
            })?;
        let points = read_points(path)?;
        match &first {
            None => first = Some((path, points.t_s.clone())),
            Some((first_path, t)) => {
                let n = t.len().min(points.t_s.len());
                if let Some(f) = (0..n).find(|&f| (t[f] - points.t_s[f]).abs() > 1e-6) {
                    return Err(PipelineError::Invalid {
                        path: path.display().to_string(),
                        what: format!(
                            "frame {f} is at {} s but at {} s in {}: triangulation needs the cameras' frames at the same instants",
                            points.t_s[f],
                            t[f],
                            first_path.display()
                        ),
                    });
                }
            }
        }
        markers = markers.max(points.markers);
        for f in 0..points.frames() {
            tracks.set_time(f, points.t_s[f]);
            for j in 0..points.markers {
                if let Some(p) = points.get(f, j) {
                    tracks.observations.push(MarkerObservation {
                        frame: f as u32,
                        camera: camera as u16,
                        marker: j as u32,
                        pixel: Vector2::new(p.x, p.y),
                    });
                }
            }
        }
    }
    if files.len() < 2 {
        return Err(PipelineError::Session {
            what: format!(
                "{} points file given: triangulation needs two or more cameras' points",
                files.len()
            ),
        });
    }
    Ok((tracks, markers))
}

/// Writes `trajectories.csv`, `covariance.csv` and `summary.json` into `dir`.
pub fn write_triangulation(t: &Triangulation, dir: &Path) -> Result<(), PipelineError> {
    super::files::ensure_dir(dir)?;
    t.trajectories.write(&dir.join("trajectories.csv"))?;
    super::files::write_covariances(
        &dir.join("covariance.csv"),
        &t.covariances,
        t.trajectories.markers,
    )?;
    let path = dir.join("summary.json");
    let text = serde_json::to_string_pretty(&t.summary).expect("summary serialises");
    crate::report::write_atomic(&path, text.as_bytes()).map_err(|source| PipelineError::Io {
        path: path.display().to_string(),
        source,
    })
}

impl Triangulation {
    /// The triangulation in the shape of a reconstruction, for what draws and analyses
    /// one (the workbench's views, the dynamics): the rig's poses as the cameras, the
    /// triangulation's reprojection RMS as every stage's (there is no adjustment), no
    /// datum (the poses are given, not estimated from a grid). Every camera of `rig`
    /// must have a pose.
    pub fn as_reconstruction(&self, rig: &Rig) -> Result<super::Reconstruction, PipelineError> {
        let poses = rig
            .cameras
            .iter()
            .map(|c| {
                c.camera()
                    .map(|camera| camera.pose)
                    .ok_or_else(|| PipelineError::Session {
                        what: format!("camera {} has no pose in the rig", c.name),
                    })
            })
            .collect::<Result<Vec<_>, _>>()?;
        let s = &self.summary;
        let stage = |rms: f64| super::StageRms {
            resection: rms,
            partial_ba: rms,
            full_ba: rms,
        };
        let cameras = s
            .cameras
            .iter()
            .zip(&poses)
            .map(|(c, pose)| {
                let r = pose.rotation.matrix();
                let centre = pose.centre();
                super::CameraSummary {
                    name: c.name.clone(),
                    r: std::array::from_fn(|i| std::array::from_fn(|j| r[(i, j)])),
                    t: [pose.translation.x, pose.translation.y, pose.translation.z],
                    centre_mm: [centre.x, centre.y, centre.z],
                    rms_px: c.rms_px,
                    stage_rms_px: stage(c.rms_px),
                    observations: c.observations,
                }
            })
            .collect();
        let observations: usize = s.cameras.iter().map(|c| c.observations).sum();
        let summary = super::Summary {
            reprojection_rms_px: stage(s.reprojection_rms_px),
            cameras,
            frames: s.frames,
            markers: s.markers,
            reference: "none (triangulated from known poses)".into(),
            loss: super::RobustLoss::None,
            observations,
            observations_used: observations,
            rejected_observations: 0,
            rejected_reference_observations: 0,
            points: s.points,
            redundancy: if observations > 0 {
                (2 * observations).saturating_sub(3 * s.points) as f64 / (2 * observations) as f64
            } else {
                0.0
            },
            noise_sigma_px: s.noise_sigma_px,
            median_sigma_mm: super::MedianSigma::of(&self.covariances),
            clock_offsets_s: Default::default(),
            datum: None,
            calibration_uncertainty: String::new(),
            iterations: super::Iterations {
                partial_ba: 0,
                full_ba: 0,
            },
            seconds: 0.0,
        };
        Ok(super::Reconstruction {
            poses,
            trajectories: self.trajectories.clone(),
            covariances: self.covariances.clone(),
            summary,
            calibration: None,
        })
    }
}
