//! Stereo from one click on rendered pairs: speckle on a tilted plane and on a
//! cylinder, two cameras 20° apart (one with lens distortion), the surface moved by
//! 50–90 px in the images and stretched. Points picked in the left camera's first frame
//! are found in the right camera (≥ 99 %, against the projections of the true material
//! points), followed through both cameras' frames and triangulated; the 3-D
//! displacements must be within 1.2× the error of the same tracking started from the
//! true correspondences (the floor the tracking and triangulation leave).

use std::path::Path;

use nalgebra::{Vector2, Vector3};
use oscilens_core::camera::Camera;
use oscilens_core::frames::{FrameError, FrameSource};
use oscilens_core::geometry::{View, triangulate};
use oscilens_core::imgproc::GrayImage;
use oscilens_core::pipeline::scenes::speckle_stereo::{SIZE, SpeckleStereo, SpeckleStereoOptions};
use oscilens_core::pipeline::stereo_points::{PointCamera, track_points_in_cameras};
use oscilens_core::progress::Silent;
use oscilens_core::track::stereo_match::StereoMatchOptions;
use oscilens_core::track::subset::{SubsetOptions, SubsetStatus, SubsetTracker};
use oscilens_core::tracks::Tracks2d;

struct Frames(Vec<GrayImage>);

impl FrameSource for Frames {
    fn frames(&self) -> usize {
        self.0.len()
    }
    fn size(&self) -> (usize, usize) {
        SIZE
    }
    fn read(&mut self, index: usize) -> Result<GrayImage, FrameError> {
        Ok(self.0[index].clone())
    }
    fn bit_depth(&self) -> u8 {
        8
    }
}

fn triangulated(cams: &[Camera; 2], a: Vector2<f64>, b: Vector2<f64>) -> Vector3<f64> {
    let views = [
        View {
            camera: cams[0],
            pixel: a,
        },
        View {
            camera: cams[1],
            pixel: b,
        },
    ];
    triangulate(&views).unwrap().point
}

/// RMS error (mm) of the 3-D displacements from the first frame, over the points and
/// frames both cameras keep, against the truth; and the pairs counted.
fn displacement_rms(
    cams: &[Camera; 2],
    left: &[Vec<Option<Vector2<f64>>>],
    right: &[Vec<Option<Vector2<f64>>>],
    truth: &[Vec<Vector3<f64>>],
) -> (f64, usize) {
    let (mut sum, mut n) = (0.0, 0);
    for k in 0..truth.len() {
        let (Some(a0), Some(b0)) = (left[0][k], right[0][k]) else {
            continue;
        };
        let x0 = triangulated(cams, a0, b0);
        for f in 1..left.len() {
            let (Some(a), Some(b)) = (left[f][k], right[f][k]) else {
                continue;
            };
            let d = triangulated(cams, a, b) - x0;
            sum += (d - (truth[k][f] - truth[k][0])).norm_squared();
            n += 1;
        }
    }
    ((sum / n.max(1) as f64).sqrt(), n)
}

/// Per frame and point, the pixel of camera `camera` in `tracks`.
fn by_frame(
    tracks: &Tracks2d,
    camera: u16,
    frames: usize,
    points: usize,
) -> Vec<Vec<Option<Vector2<f64>>>> {
    let mut out = vec![vec![None; points]; frames];
    for o in tracks.observations.iter().filter(|o| o.camera == camera) {
        out[o.frame as usize][o.marker as usize] = Some(o.pixel);
    }
    out
}

fn one_click(name: &str, options: SpeckleStereoOptions, matching: StereoMatchOptions) {
    let setup = SpeckleStereo::new(options).unwrap();
    let (cams, rig, points) = (&setup.cameras, &setup.rig, &setup.picks);
    let frames: Vec<Vec<GrayImage>> = (0..2)
        .map(|c| (0..options.frames).map(|f| setup.render(c, f)).collect())
        .collect();
    let truth = setup.truth();
    let truth: Vec<Vec<Vector3<f64>>> = (0..points.len())
        .map(|k| {
            (0..options.frames)
                .map(|f| truth.get(f, k).unwrap())
                .collect()
        })
        .collect();
    let true_right: Vec<Vector2<f64>> = truth
        .iter()
        .map(|t| cams[1].project(&t[0]).unwrap())
        .collect();
    let moved: Vec<f64> = (0..points.len())
        .flat_map(|k| {
            let last = options.frames - 1;
            [0, 1].map(|c| {
                (cams[c].project(&truth[k][last]).unwrap() - cams[c].project(&truth[k][0]).unwrap())
                    .norm()
            })
        })
        .collect();
    let max = moved.iter().copied().fold(0.0, f64::max);
    let min = moved.iter().copied().fold(f64::INFINITY, f64::min);
    println!("{name}: the last frame moves the points {min:.1}–{max:.1} px");
    assert!(
        min >= 50.0 && max <= 90.0,
        "{name}: the render moves {min:.1}–{max:.1} px"
    );

    let dir = std::env::temp_dir().join(format!("oscilens-stereo-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("tracks2d.csv");
    let summary = track_points_in_cameras(
        rig,
        frames
            .iter()
            .enumerate()
            .map(|(c, f)| PointCamera {
                camera: c,
                source: Box::new(Frames(f.clone())),
            })
            .collect(),
        points,
        &matching,
        &[0.0, 0.01, 0.02],
        &out,
        &Silent,
    )
    .unwrap();
    let tracks = Tracks2d::read(&out, rig).unwrap();
    let left = by_frame(&tracks, 0, options.frames, points.len());
    let right = by_frame(&tracks, 1, options.frames, points.len());

    // Found in the right camera, where the truth is.
    let found: Vec<(usize, Vector2<f64>)> = (0..points.len())
        .filter_map(|k| Some((k, right[0][k]?)))
        .collect();
    let errors: Vec<f64> = found
        .iter()
        .map(|(k, p)| (p - true_right[*k]).norm())
        .collect();
    let rms = (errors.iter().map(|e| e * e).sum::<f64>() / errors.len() as f64).sqrt();
    let worst = errors.iter().copied().fold(0.0, f64::max);
    println!(
        "{name}: {} of {} found in the right camera, {rms:.4} px RMS from the truth (worst {worst:.4} px), median {:.3} px from the epipolar curve",
        found.len(),
        points.len(),
        summary.cameras[1].median_epipolar_px
    );
    assert!(
        found.len() * 100 >= 99 * points.len(),
        "{name}: {} of {} found",
        found.len(),
        points.len()
    );
    assert!(
        rms <= 0.05 && worst <= 0.2,
        "{name}: matches {rms:.4} px RMS, worst {worst:.4} px"
    );
    for c in 0..2 {
        let kept = summary.cameras[c].statuses.get("ok").copied().unwrap_or(0);
        let rows = options.frames * points.len();
        assert!(
            kept * 100 >= 99 * rows,
            "{name}: camera {c} kept {kept} of {rows}"
        );
    }

    // The floor: the right camera tracked from the true correspondences.
    let mut tracker =
        SubsetTracker::new(&frames[1][0].view(), &true_right, SubsetOptions::default()).unwrap();
    let floor_right: Vec<Vec<Option<Vector2<f64>>>> = frames[1]
        .iter()
        .map(|img| {
            tracker
                .track(&img.view())
                .iter()
                .map(|t| (t.status == SubsetStatus::Ok).then_some(t.pixel).flatten())
                .collect()
        })
        .collect();
    let (floor, n_floor) = displacement_rms(cams, &left, &floor_right, &truth);
    let (measured, n) = displacement_rms(cams, &left, &right, &truth);
    println!(
        "{name}: 3-D displacement error {measured:.4} mm RMS over {n} point-frames; floor from the true correspondences {floor:.4} mm over {n_floor} (ratio {:.3})",
        measured / floor
    );
    assert!(
        n * 100 >= 99 * n_floor,
        "{name}: {n} of {n_floor} displacements"
    );
    assert!(
        floor < 0.05,
        "{name}: the floor {floor:.4} mm says the tracking itself fails"
    );
    assert!(
        measured <= 1.2 * floor,
        "{name}: {measured:.4} mm against a floor of {floor:.4} mm"
    );
    assert!(Path::new(&summary.cameras[1].points_csv).exists());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn points_on_a_tilted_plane_are_found_in_the_second_camera_and_triangulated() {
    // Seen at 25° by the left camera and 5° by the right one.
    one_click(
        "plane",
        SpeckleStereoOptions::default(),
        StereoMatchOptions::default(),
    );
}

#[test]
fn points_on_a_cylinder_are_found_by_a_few_searches_and_propagation() {
    let options = SpeckleStereoOptions::cylinder();
    let matching = StereoMatchOptions {
        max_searched: 12,
        ..StereoMatchOptions::default()
    };
    one_click("cylinder", options, matching);
}

#[test]
fn recordings_given_to_the_wrong_cameras_are_refused() {
    let setup = SpeckleStereo::new(SpeckleStereoOptions {
        frames: 2,
        ..SpeckleStereoOptions::default()
    })
    .unwrap();
    let dir = std::env::temp_dir().join(format!("oscilens-stereo-swapped-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // The right camera's frames as the left camera's, and the other way round.
    let cameras = [1usize, 0]
        .into_iter()
        .enumerate()
        .map(|(camera, recorded_by)| PointCamera {
            camera,
            source: Box::new(Frames(vec![
                setup.render(recorded_by, 0),
                setup.render(recorded_by, 1),
            ])),
        })
        .collect();
    let result = track_points_in_cameras(
        &setup.rig,
        cameras,
        &setup.picks,
        &StereoMatchOptions::default(),
        &[0.0, 0.01],
        &dir.join("tracks2d.csv"),
        &Silent,
    );
    std::fs::remove_dir_all(&dir).ok();
    // The rig is mirror-symmetric, so near the centre the swapped views still fit
    // it; the right lens's distortion puts most matches off their curves.
    let e = result.expect_err("swapped views refused");
    assert!(e.to_string().contains("given to the right cameras"), "{e}");
}
