//! The grid tracker on rendered frames of the synthetic rig, against the projected
//! marker centres.

use nalgebra::Vector2;
use oscilens_core::camera::Camera;
use oscilens_core::synth::render::{FrameRenderer, Occlusion, RenderOptions};
use oscilens_core::synth::{SynthOptions, SyntheticRecording, synthesize};
use oscilens_core::track::grid::{GridTracker, GridTrackerOptions, Refinement, corner_markers};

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
    let rec = recording(8);
    let render = RenderOptions {
        marker_diameter_mm: Some(DIAMETER_MM),
        clutter: 20,
        occlusion: Some(Occlusion {
            marker: 13,
            first_frame: 2,
            frames: 3,
            fraction: 1.0,
        }),
        ..RenderOptions::default()
    };
    let run = track(&rec, 1, render, GridTrackerOptions::default());
    for (f, frame) in run.errors.iter().enumerate() {
        for (j, e) in frame.iter().enumerate() {
            if j == 13 && (2..5).contains(&f) {
                assert!(e.is_none(), "frame {f}: occluded marker reported at {e:?}");
            } else {
                // A spot taken for a marker would put it pixels away; a spot that
                // touches a marker only disturbs it (0.13 px once here).
                let e = e.unwrap_or_else(|| panic!("frame {f}: marker {j} lost"));
                assert!(e.norm() < 0.5, "frame {f} marker {j}: {e:?} px off");
            }
        }
    }
}
