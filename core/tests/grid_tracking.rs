//! The grid tracker on rendered frames of the synthetic rig, against the projected
//! marker centres.

use nalgebra::Vector2;
use oscilens_core::camera::Camera;
use oscilens_core::evaluate::displacement_rms;
use oscilens_core::pipeline::{ReconstructOptions, reconstruct};
use oscilens_core::progress::Silent;
use oscilens_core::synth::render::{FrameRenderer, Occlusion, RenderOptions};
use oscilens_core::synth::{Preset, SynthOptions, SyntheticRecording, synthesize};
use oscilens_core::track::grid::{GridTracker, GridTrackerOptions, Refinement, corner_markers};
use oscilens_core::tracks::{MarkerObservation, Tracks2d};
use rayon::prelude::*;

/// Marker diameter giving ≈ 9 px markers on this rig.
const DIAMETER_MM: f64 = 3.8;

fn recording(frames: usize) -> SyntheticRecording {
    let mut rec = synthesize(&SynthOptions {
        frames,
        ..SynthOptions::default()
    })
    .unwrap();
    rec.rig.grid.marker_diameter_mm = Some(DIAMETER_MM);
    rec.true_rig.grid.marker_diameter_mm = Some(DIAMETER_MM);
    rec
}

struct Run {
    /// Per frame and marker: found pixel minus the true projected centre.
    errors: Vec<Vec<Option<Vector2<f64>>>>,
}

impl Run {
    fn rms(&self) -> f64 {
        let e: Vec<f64> = self
            .errors
            .iter()
            .flatten()
            .flatten()
            .map(|e| e.norm_squared())
            .collect();
        (e.iter().sum::<f64>() / e.len() as f64).sqrt()
    }
    fn worst(&self) -> f64 {
        self.errors
            .iter()
            .flatten()
            .flatten()
            .map(|e| e.norm())
            .fold(0.0, f64::max)
    }
    fn found(&self) -> usize {
        self.errors.iter().flatten().flatten().count()
    }
}

fn track(
    rec: &SyntheticRecording,
    camera: usize,
    render: RenderOptions,
    options: GridTrackerOptions,
) -> Run {
    let renderer = FrameRenderer::new(&rec.true_rig, render).unwrap();
    let cam: Camera = rec.true_rig.cameras[camera].camera().unwrap();
    let truth = |f: usize, j: usize| cam.project(&rec.truth.get(f, j).unwrap()).unwrap();
    let corners = corner_markers(&rec.rig.grid).map(|j| truth(0, j) + Vector2::new(0.4, -0.3));
    let mut tracker = GridTracker::new(&rec.rig.grid, corners, options).unwrap();
    let mut errors = Vec::new();
    for f in 0..rec.truth.frames() {
        let markers: Vec<_> = (0..rec.truth.markers)
            .map(|j| rec.truth.get(f, j))
            .collect();
        let img = renderer.render(camera, f, &markers);
        let result = tracker.track(&img.view());
        errors.push(
            result
                .pixels
                .iter()
                .enumerate()
                .map(|(j, p)| p.map(|p| p - truth(f, j)))
                .collect(),
        );
    }
    Run { errors }
}

#[test]
fn both_refinements_find_every_marker_and_the_centroid_is_within_the_budget() {
    let rec = recording(12);
    let render = RenderOptions {
        marker_diameter_mm: Some(DIAMETER_MM),
        ..RenderOptions::default()
    };
    for camera in [0, 3] {
        let parabola = track(
            &rec,
            camera,
            render,
            GridTrackerOptions {
                refinement: Refinement::Parabola,
                ..GridTrackerOptions::default()
            },
        );
        let centroid = track(&rec, camera, render, GridTrackerOptions::default());
        let all = 12 * rec.truth.markers;
        println!(
            "camera {camera}: parabola RMS {:.4} px (worst {:.4}), centroid RMS {:.4} px (worst {:.4})",
            parabola.rms(),
            parabola.worst(),
            centroid.rms(),
            centroid.worst()
        );
        assert_eq!(parabola.found(), all);
        assert_eq!(centroid.found(), all);
        assert!(
            centroid.rms() <= 0.015,
            "centroid RMS {:.4} px",
            centroid.rms()
        );
        assert!(
            parabola.rms() < 0.1,
            "parabola RMS {:.4} px",
            parabola.rms()
        );
    }
}

#[test]
fn spurious_spots_are_never_taken_for_markers_and_an_occluded_marker_comes_back() {
    // The case: 20 spots in every frame, one marker hidden for 100 frames.
    // (With seed 12, a spot lands on the hidden marker's place in frame 22; without
    // the brightness check it would be taken for the marker, 3.8 px off.)
    let rec = recording(110);
    for seed in [1, 12] {
        check_spots_and_occlusion(&rec, seed);
    }
}

fn check_spots_and_occlusion(rec: &SyntheticRecording, seed: u64) {
    let render = RenderOptions {
        seed,
        marker_diameter_mm: Some(DIAMETER_MM),
        clutter: 20,
        occlusion: Some(Occlusion {
            marker: 13,
            first_frame: 3,
            frames: 100,
            fraction: 1.0,
        }),
        ..RenderOptions::default()
    };
    // Search widely where a marker is (re)acquired, so that the spots beside the
    // markers, and any on the hidden marker's place, become candidates.
    let wide = GridTrackerOptions {
        first_search_mm: 6.0,
        ..GridTrackerOptions::default()
    };
    let run = track(rec, 1, render, wide);
    for (f, frame) in run.errors.iter().enumerate() {
        for (j, e) in frame.iter().enumerate() {
            if j == 13 && (3..103).contains(&f) {
                assert!(
                    e.is_none(),
                    "seed {seed} frame {f}: hidden marker reported at {e:?}"
                );
            } else {
                // A spot taken for a marker would put it pixels away.
                let e = e.unwrap_or_else(|| panic!("seed {seed} frame {f}: marker {j} lost"));
                assert!(
                    e.norm() < 0.1,
                    "seed {seed} frame {f} marker {j}: {e:?} px off"
                );
            }
        }
    }
}

#[test]
fn a_spot_touching_a_marker_makes_it_missing_not_wrong() {
    let rec = recording(1);
    let render = RenderOptions {
        marker_diameter_mm: Some(DIAMETER_MM),
        ..RenderOptions::default()
    };
    let renderer = FrameRenderer::new(&rec.true_rig, render).unwrap();
    let cam = rec.true_rig.cameras[0].camera().unwrap();
    let markers: Vec<_> = (0..rec.truth.markers)
        .map(|j| rec.truth.get(0, j))
        .collect();
    let truth = |j: usize| cam.project(&markers[j].unwrap()).unwrap();
    let mut img = renderer.render(0, 0, &markers);
    // A 3 px glare spot on the rim of marker 8 (radius ≈ 4.5 px), right of its centre.
    let (c, bright) = (
        truth(8) + Vector2::new(5.5, 0.0),
        img.get(truth(8).x.round() as usize, truth(8).y.round() as usize),
    );
    for y in (c.y - 4.0) as usize..=(c.y + 4.0) as usize {
        for x in (c.x - 4.0) as usize..=(c.x + 4.0) as usize {
            if (Vector2::new(x as f64, y as f64) - c).norm() <= 3.0 {
                img.set(x, y, bright);
            }
        }
    }
    let corners = corner_markers(&rec.rig.grid).map(truth);
    let mut tracker =
        GridTracker::new(&rec.rig.grid, corners, GridTrackerOptions::default()).unwrap();
    let result = tracker.track(&img.view());
    assert_eq!(
        result.pixels[8], None,
        "the damaged marker is reported missing"
    );
    for (j, p) in result.pixels.iter().enumerate().filter(|(j, _)| *j != 8) {
        let e = (p.unwrap() - truth(j)).norm();
        assert!(e < 0.05, "marker {j}: {e:.4} px off");
    }
    // Without the check it would have been reported wrong, not missing.
    let mut unchecked = GridTracker::new(
        &rec.rig.grid,
        corners,
        GridTrackerOptions {
            max_brightness_change: f64::INFINITY,
            max_spot_shift_px: f64::INFINITY,
            ..GridTrackerOptions::default()
        },
    )
    .unwrap();
    let e = (unchecked.track(&img.view()).pixels[8].unwrap() - truth(8)).norm();
    assert!(e > 0.25, "{e:.4} px");
}

#[test]
fn the_preview_rectifies_the_frame_and_separates_detections_from_spurious_spots() {
    use oscilens_core::track::preview::preview_grid;
    let rec = recording(1);
    let render = RenderOptions {
        marker_diameter_mm: Some(DIAMETER_MM),
        clutter: 60,
        ..RenderOptions::default()
    };
    let renderer = FrameRenderer::new(&rec.true_rig, render).unwrap();
    let cam = rec.true_rig.cameras[1].camera().unwrap();
    let markers: Vec<_> = (0..rec.truth.markers)
        .map(|j| rec.truth.get(0, j))
        .collect();
    let truth = |j: usize| cam.project(&markers[j].unwrap()).unwrap();
    let img = renderer.render(1, 0, &markers);
    let corners = corner_markers(&rec.rig.grid).map(truth);
    let wide = GridTrackerOptions {
        first_search_mm: 6.0,
        ..GridTrackerOptions::default()
    };
    let p = preview_grid(&rec.rig.grid, corners, &img.view(), wide, 10.0).unwrap();
    let grid = &rec.rig.grid;
    let (w, h) = (p.rectified.width() as f64, p.rectified.height() as f64);
    let span = |k: usize| {
        let v: Vec<f64> = grid.nominal_mm.iter().map(|q| q[k]).collect();
        v.iter().cloned().fold(f64::MIN, f64::max) - v.iter().cloned().fold(f64::MAX, f64::min)
    };
    assert!((w - ((span(0) + 20.0) * p.px_per_mm).ceil() - 1.0).abs() < 1.0);
    assert!((h - ((span(1) + 20.0) * p.px_per_mm).ceil() - 1.0).abs() < 1.0);
    for j in 0..grid.markers() {
        let d = p.detections_mm[j].unwrap_or_else(|| panic!("marker {j} not detected"));
        // At rest the markers sit on their nominal places, to the beam's deflection.
        assert!((d - p.nominal_mm[j]).norm() < 1.0, "marker {j}: {d:?}");
        assert!((p.pixels[j].unwrap() - truth(j)).norm() < 0.05);
        // The rectified image shows the marker there: bright against the face.
        let c = p.rectified_px(d);
        let centre = p.rectified.get(c.x.round() as usize, c.y.round() as usize);
        // (the darkest of four places beside it: a spot may lie on one)
        let face = [(1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0)]
            .iter()
            .map(|&(a, b)| {
                let q = p.rectified_px(d + Vector2::new(a, b) * DIAMETER_MM);
                p.rectified.get(q.x.round() as usize, q.y.round() as usize)
            })
            .fold(f32::MAX, f32::min);
        assert!(centre > face + 150.0, "marker {j}: {centre} vs {face}");
    }
    println!("{} spurious candidates rejected", p.rejected_mm.len());
    assert!(
        p.rejected_mm.len() >= 3,
        "spots beside markers are candidates"
    );
    for (q, ncc) in &p.rejected_mm {
        let nearest = p
            .detections_mm
            .iter()
            .flatten()
            .map(|d| (d - q).norm())
            .fold(f64::MAX, f64::min);
        assert!(
            nearest > DIAMETER_MM / 2.0,
            "rejected {q:?} (NCC {ncc:.2}) on a marker"
        );
    }
}

/// Render → track (every camera, in parallel) → reconstruct; the worst displacement
/// RMS error against the truth per axis (mm) and the worst 2-D error RMS (px).
fn end_to_end(preset: Preset, frames: usize) -> ([f64; 3], f64) {
    let mut rec = synthesize(&SynthOptions {
        preset,
        frames,
        ..SynthOptions::default()
    })
    .unwrap();
    rec.rig.grid.marker_diameter_mm = Some(DIAMETER_MM);
    rec.true_rig.grid.marker_diameter_mm = Some(DIAMETER_MM);
    let render = RenderOptions {
        marker_diameter_mm: Some(DIAMETER_MM),
        ..RenderOptions::default()
    };
    let renderer = FrameRenderer::new(&rec.true_rig, render).unwrap();
    let per_camera: Vec<(Vec<MarkerObservation>, f64)> = (0..rec.rig.cameras.len())
        .into_par_iter()
        .map(|k| {
            let cam = rec.true_rig.cameras[k].camera().unwrap();
            let truth = |f: usize, j: usize| cam.project(&rec.truth.get(f, j).unwrap()).unwrap();
            let corners = corner_markers(&rec.rig.grid).map(|j| truth(0, j));
            let mut tracker =
                GridTracker::new(&rec.rig.grid, corners, GridTrackerOptions::default()).unwrap();
            let (mut obs, mut sq) = (Vec::new(), 0.0);
            for f in 0..frames {
                let markers: Vec<_> = (0..rec.truth.markers)
                    .map(|j| rec.truth.get(f, j))
                    .collect();
                let result = tracker.track(&renderer.render(k, f, &markers).view());
                for (j, p) in result.pixels.iter().enumerate() {
                    let p = p.unwrap_or_else(|| panic!("camera {k} frame {f}: marker {j} lost"));
                    sq += (p - truth(f, j)).norm_squared();
                    obs.push(MarkerObservation {
                        frame: f as u32,
                        camera: k as u16,
                        marker: j as u32,
                        pixel: p,
                    });
                }
            }
            (obs, (sq / (frames * rec.truth.markers) as f64).sqrt())
        })
        .collect();
    let worst_px = per_camera.iter().map(|(_, r)| *r).fold(0.0, f64::max);
    let tracks = Tracks2d {
        t_s: rec.tracks.t_s.clone(),
        observations: per_camera.into_iter().flat_map(|(o, _)| o).collect(),
    };
    let result = reconstruct(&rec.rig, &tracks, &ReconstructOptions::default(), &Silent).unwrap();
    let rms = displacement_rms(&result.trajectories, &rec.truth, None);
    let worst = [0, 1, 2].map(|a| rms.iter().map(|e| e[a]).fold(0.0, f64::max));
    println!(
        "{}: {frames} frames, 2-D RMS worst camera {worst_px:.4} px, displacement RMS worst marker X {:.4} Y {:.4} Z {:.4} mm; full BA RMS {:.4} px",
        preset.name(),
        worst[0],
        worst[1],
        worst[2],
        result.summary.reprojection_rms_px.full_ba
    );
    (worst, worst_px)
}

#[test]
fn rendered_mode1_rig_end_to_end_within_three_hundredths_of_a_millimetre() {
    let (worst, px) = end_to_end(Preset::BeamMode1, 200);
    assert!(px <= 0.015, "2-D RMS {px:.4} px");
    assert!(
        worst.iter().all(|e| *e <= 0.03),
        "displacement RMS {worst:?} mm"
    );
}

#[test]
fn rendered_mode2_rig_end_to_end_within_three_hundredths_of_a_millimetre() {
    let (worst, px) = end_to_end(Preset::BeamMode2, 200);
    assert!(px <= 0.015, "2-D RMS {px:.4} px");
    assert!(
        worst.iter().all(|e| *e <= 0.03),
        "displacement RMS {worst:?} mm"
    );
}

/// The figure: 1,000 frames (run with `--ignored`; about a minute).
#[test]
#[ignore]
fn rendered_mode1_rig_end_to_end_1000_frames() {
    let (worst, px) = end_to_end(Preset::BeamMode1, 1000);
    assert!(px <= 0.015, "2-D RMS {px:.4} px");
    assert!(
        worst.iter().all(|e| *e <= 0.03),
        "displacement RMS {worst:?} mm"
    );
}

/// The Cramér–Rao bound of a marker's position at the rendered noise (σ = 2 grey
/// levels), from the derivative of its noise-free image: per axis, σ / √Σ(∂I/∂x)².
#[test]
fn the_centroid_comes_within_a_small_factor_of_the_cramer_rao_bound() {
    let rec = recording(1);
    let o = RenderOptions {
        marker_diameter_mm: Some(DIAMETER_MM),
        noise: 0.0,
        depth: oscilens_core::imgproc::BitDepth::Sixteen,
        ..RenderOptions::default()
    };
    let renderer = FrameRenderer::new(&rec.true_rig, o).unwrap();
    let sigma = 2.0 * 257.0;
    let cam: Camera = rec.true_rig.cameras[0].camera().unwrap();
    let mut bounds = Vec::new();
    for j in [0, 14, 29] {
        let p = rec.truth.get(0, j).unwrap();
        // A shift of the marker by ±δ px in the image, through the world (mm per px
        // from the projection's Jacobian).
        let px = cam.project(&p).unwrap();
        let eps = 1e-3;
        let dpx_dx = (cam.project(&(p + nalgebra::Vector3::x() * eps)).unwrap() - px) / eps;
        let dpx_dy = (cam.project(&(p + nalgebra::Vector3::y() * eps)).unwrap() - px) / eps;
        let jac = nalgebra::Matrix2::from_columns(&[dpx_dx, dpx_dy])
            .try_inverse()
            .unwrap();
        let mut fisher = nalgebra::Matrix2::zeros();
        let delta = 0.05;
        let derivative = |axis: usize| {
            let shift = jac.column(axis) * delta;
            let at = |s: f64| {
                let mut m: Vec<_> = (0..rec.truth.markers)
                    .map(|k| rec.truth.get(0, k))
                    .collect();
                m[j] = Some(p + nalgebra::Vector3::new(shift.x, shift.y, 0.0) * s);
                renderer.render(0, 0, &m)
            };
            let (plus, minus) = (at(1.0), at(-1.0));
            plus.data()
                .iter()
                .zip(minus.data())
                .map(|(a, b)| (*a as f64 - *b as f64) / (2.0 * delta))
                .collect::<Vec<f64>>()
        };
        let (gx, gy) = (derivative(0), derivative(1));
        for (a, b) in gx.iter().zip(&gy) {
            fisher += nalgebra::Matrix2::new(a * a, a * b, a * b, b * b) / (sigma * sigma);
        }
        let cov = fisher.try_inverse().unwrap();
        bounds.push((cov[(0, 0)] + cov[(1, 1)]).sqrt());
    }
    let crb = bounds.iter().sum::<f64>() / bounds.len() as f64;
    let render = RenderOptions {
        marker_diameter_mm: Some(DIAMETER_MM),
        ..RenderOptions::default()
    };
    let run = track(&recording(12), 0, render, GridTrackerOptions::default());
    println!(
        "Cramér–Rao bound of the 2-D position {crb:.4} px; centroid RMS {:.4} px ({:.2}× the bound)",
        run.rms(),
        run.rms() / crb
    );
    assert!(run.rms() >= crb, "an estimator cannot beat the bound");
    assert!(
        run.rms() <= 4.0 * crb,
        "centroid RMS {:.4} px, bound {crb:.4} px",
        run.rms()
    );
}

/// Frames held in memory, for the tests.
struct MemoryFrames(Vec<oscilens_core::imgproc::GrayImage>);

impl oscilens_core::frames::FrameSource for MemoryFrames {
    fn frames(&self) -> usize {
        self.0.len()
    }
    fn size(&self) -> (usize, usize) {
        (self.0[0].width(), self.0[0].height())
    }
    fn read(
        &mut self,
        index: usize,
    ) -> Result<oscilens_core::imgproc::GrayImage, oscilens_core::frames::FrameError> {
        Ok(self.0[index].clone())
    }
    fn bit_depth(&self) -> u8 {
        8
    }
}

/// Cancels after `after` progress reports.
struct CancelAfter(std::sync::atomic::AtomicUsize, usize);

impl oscilens_core::progress::Progress for CancelAfter {
    fn update(&self, _stage: &str, _fraction: f64) {
        self.0.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    }
    fn cancelled(&self) -> bool {
        self.0.load(std::sync::atomic::Ordering::Relaxed) >= self.1
    }
}

#[test]
fn all_cameras_track_in_parallel_and_can_be_cancelled() {
    use oscilens_core::pipeline::PipelineError;
    use oscilens_core::pipeline::tracking::{CameraFrames, track_grid_cameras};
    let rec = recording(20);
    let render = RenderOptions {
        marker_diameter_mm: Some(DIAMETER_MM),
        ..RenderOptions::default()
    };
    let renderer = FrameRenderer::new(&rec.true_rig, render).unwrap();
    let inputs = || -> Vec<CameraFrames> {
        (0..rec.rig.cameras.len())
            .map(|k| {
                let cam = rec.true_rig.cameras[k].camera().unwrap();
                let frames = (0..20)
                    .map(|f| {
                        let m: Vec<_> = (0..rec.truth.markers)
                            .map(|j| rec.truth.get(f, j))
                            .collect();
                        renderer.render(k, f, &m)
                    })
                    .collect();
                CameraFrames {
                    camera: k,
                    source: Box::new(MemoryFrames(frames)),
                    corners_px: corner_markers(&rec.rig.grid)
                        .map(|j| cam.project(&rec.truth.get(0, j).unwrap()).unwrap()),
                }
            })
            .collect()
    };
    let tracking =
        track_grid_cameras(&rec.rig, inputs(), GridTrackerOptions::default(), &Silent).unwrap();
    let tracks = &tracking.tracks;
    assert_eq!(tracks.observations.len(), 4 * 20 * rec.truth.markers);
    let names: Vec<&str> = tracking.quality.iter().map(|(n, _)| n.as_str()).collect();
    let rig_names: Vec<&str> = rec.rig.cameras.iter().map(|c| c.name.as_str()).collect();
    assert_eq!(names, rig_names);
    for (name, q) in &tracking.quality {
        assert_eq!((q.frames, q.losses()), (20, 0), "{name}");
        assert_eq!(q.overall_found_fraction(), 1.0, "{name}");
        assert!(
            q.overall_mean_ncc() > 0.9,
            "{name}: {}",
            q.overall_mean_ncc()
        );
    }
    assert_eq!(tracks.frames(), 20);
    assert!((tracks.t_s[19] - 19.0 / rec.rig.fps).abs() < 1e-12);
    let cancel = CancelAfter(std::sync::atomic::AtomicUsize::new(0), 1);
    let result = track_grid_cameras(&rec.rig, inputs(), GridTrackerOptions::default(), &cancel);
    assert!(
        matches!(result, Err(PipelineError::Cancelled)),
        "{result:?}"
    );
}

#[test]
fn a_click_near_a_marker_snaps_to_its_centre() {
    use oscilens_core::track::grid::snap_to_marker;
    let rec = recording(1);
    let render = RenderOptions {
        marker_diameter_mm: Some(DIAMETER_MM),
        ..RenderOptions::default()
    };
    let renderer = FrameRenderer::new(&rec.true_rig, render).unwrap();
    let markers: Vec<_> = (0..rec.truth.markers)
        .map(|j| rec.truth.get(0, j))
        .collect();
    let img = renderer.render(2, 0, &markers);
    let cam = rec.true_rig.cameras[2].camera().unwrap();
    for j in [0, 2, 27, 29] {
        let truth = cam.project(&markers[j].unwrap()).unwrap();
        let click = truth + Vector2::new(2.6, -1.8);
        let snapped = snap_to_marker(&img.view(), click, 5.0, 5.0).unwrap();
        assert!(
            (snapped - truth).norm() < 0.15,
            "marker {j}: {snapped:?} vs {truth:?}"
        );
    }
    // A click on the empty background finds nothing to snap to.
    assert!(snap_to_marker(&img.view(), Vector2::new(30.0, 30.0), 5.0, 5.0).is_none());
}
