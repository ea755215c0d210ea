//! The subset tracker on a real high-speed recording: pyIDI's FASTCAM SA-Z beam strip
//! (75 frames of 640 × 40 px stored at 150 frames/s, the impact at frame 2), ten points
//! on the bars' edges with 51 × 11 px windows and the translation shape, beside OpenCV's
//! pyramidal Lucas–Kanade on the same windows (core/tests/data/fastcam_lk, made by
//! scripts/fastcam_lk.py). The times come from the file; every point is kept in at
//! least 74 of the 75 frames, the impact frame among them; with OpenCV's criterion
//! (SSD) the vertical motion is within 0.005 px RMS of OpenCV's.

use std::path::PathBuf;

use nalgebra::Vector2;
use oscilens_core::frames::FrameSource;
use oscilens_core::pipeline::tracking::recording_times;
use oscilens_core::track::subset::{Criterion, Shape, SubsetOptions, SubsetStatus, SubsetTracker};

fn data() -> PathBuf {
    std::env::var_os("OSCILENS_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/data"))
        .join("pyidi")
}

/// OpenCV's (frame, point) → (u, v) px.
fn opencv() -> Vec<Vec<Vector2<f64>>> {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/fastcam_lk/opencv.csv");
    let text = std::fs::read_to_string(&path).unwrap();
    let mut out = vec![vec![Vector2::zeros(); 10]; 75];
    for l in text.lines().skip(2) {
        let f: Vec<f64> = l.split(',').map(|v| v.parse().unwrap()).collect();
        assert_eq!(f[4], 1.0, "OpenCV kept every position");
        out[f[0] as usize][f[1] as usize] = Vector2::new(f[2], f[3]);
    }
    out
}

/// Every point through the strip with `criterion`: frames kept per point and the RMS
/// of the vertical motion against OpenCV's (px).
fn track(criterion: Criterion) -> ([usize; 10], f64) {
    let mut source = oscilens_core::frames::open(&data().join("data_showcase.cih")).unwrap();
    let reference = opencv();
    let points: Vec<Vector2<f64>> = reference[0].clone();
    let options = SubsetOptions {
        subset: (51, 11),
        shape: Shape::Translation,
        criterion,
        ..SubsetOptions::default()
    };
    let first = source.read(0).unwrap();
    let mut tracker = SubsetTracker::new(&first.view(), &points, options).unwrap();
    let mut kept = [0usize; 10];
    let (mut sq, mut n) = (0.0, 0);
    for (f, opencv) in reference.iter().enumerate() {
        let frame = source.read(f).unwrap();
        for (k, r) in tracker.track(&frame.view()).iter().enumerate() {
            if r.status == SubsetStatus::Ok {
                kept[k] += 1;
                sq += (r.pixel.unwrap().y - opencv[k].y).powi(2);
                n += 1;
            } else {
                assert_ne!(f, 2, "point {k} lost in the impact frame: {r:?}");
            }
        }
    }
    (kept, (sq / n as f64).sqrt())
}

#[test]
fn the_fastcam_strip_keeps_every_point_through_the_impact() {
    let source = oscilens_core::frames::open(&data().join("data_showcase.cih")).unwrap();
    let (times, warning) = recording_times(source.as_ref(), None, "strip").unwrap();
    assert!(warning.is_none());
    assert_eq!(times.len(), 75);
    assert!((times[1] - 1.0 / 150.0).abs() < 1e-12 && (times[74] - 74.0 / 150.0).abs() < 1e-12);
    for criterion in [Criterion::Zncc, Criterion::Ssd] {
        let (kept, rms) = track(criterion);
        println!(
            "{criterion:?}: kept per point {kept:?} of 75 frames; vertical motion against OpenCV's LK: {rms:.4} px RMS"
        );
        assert!(kept.iter().all(|&k| k >= 74), "{criterion:?}: {kept:?}");
        // With OpenCV's criterion the two agree to what remains of the interpolation
        // (cubic B-spline here, bilinear there); ZNCC's own figure (0.009 px) is the
        // criterion's: it ignores the strip's lighting, which SSD follows.
        if criterion == Criterion::Ssd {
            assert!(rms <= 0.005, "SSD against OpenCV's LK: {rms:.4} px RMS");
        }
    }
}
