//! The keypoint tracker on pyIDI's synthetic speckle sequence (shared data: 10 frames of
//! 256 × 128 px, 16-bit, rigid sub-pixel motion with ground truth in
//! data_synthetic_generated.npy), at the 12 points of pyIDI's showcase notebook with a
//! 25 × 25 px ROI. pyIDI 1.4's LucasKanade (int_order 1) reaches 0.00054 px RMS in x and
//! 0.00063 px in y on this machine (scripts/pyidi_lk.py); this tracker must do as well.

use std::path::PathBuf;

use nalgebra::Vector2;
use oscilens_core::imgproc::read_png;
use oscilens_core::track::keypoint::{Interpolation, KeypointOptions, KeypointTracker, Resample};

/// The showcase notebook's points as (row, col).
const POINTS: [(f64, f64); 12] = [
    (31.0, 35.0),
    (91.0, 35.0),
    (31.0, 215.0),
    (91.0, 215.0),
    (31.0, 126.0),
    (91.0, 126.0),
    (66.0, 71.0),
    (35.0, 71.0),
    (95.0, 71.0),
    (66.0, 191.0),
    (35.0, 191.0),
    (95.0, 191.0),
];

/// pyIDI's RMS errors (x, y) on the same points and frames (px).
const PYIDI_RMS_PX: (f64, f64) = (0.00054, 0.00063);

fn data() -> PathBuf {
    std::env::var_os("OSCILENS_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/data"))
        .join("pyidi")
}

/// Reads a (3, N) little-endian float64 .npy array: rows t, x, y.
fn read_npy(path: &std::path::Path) -> Vec<Vec<f64>> {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert_eq!(&bytes[..6], b"\x93NUMPY");
    let header_len = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
    let header = std::str::from_utf8(&bytes[10..10 + header_len]).unwrap();
    assert!(
        header.contains("'<f8'") && header.contains("False") && header.contains("(3, "),
        "{header}"
    );
    let values: Vec<f64> = bytes[10 + header_len..]
        .chunks_exact(8)
        .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
        .collect();
    let n = values.len() / 3;
    values.chunks(n).map(|r| r.to_vec()).collect()
}

#[test]
fn speckle_motion_at_least_as_accurate_as_pyidi() {
    let dir = data();
    let truth = read_npy(&dir.join("data_synthetic_generated.npy"));
    let frames: Vec<_> = (0..10)
        .map(|i| {
            read_png(&dir.join(format!("data_synthetic_img_{i}.png")))
                .unwrap()
                .0
        })
        .collect();
    assert_eq!((frames[0].width(), frames[0].height()), (256, 128));
    let points: Vec<Vector2<f64>> = POINTS.iter().map(|&(r, c)| Vector2::new(c, r)).collect();
    // The settings pyIDI runs with: bilinear interpolation of the reference frame.
    let options = KeypointOptions {
        roi: (25, 25),
        interpolation: Interpolation::Bilinear,
        resample: Resample::Reference,
        ..KeypointOptions::default()
    };
    let mut tracker = KeypointTracker::new(&frames[0].view(), &points, options).unwrap();
    let (mut sx, mut sy, mut n) = (0.0, 0.0, 0.0);
    for (f, frame) in frames.iter().enumerate() {
        for (track, p) in tracker.track(&frame.view()).iter().zip(&points) {
            assert!(!track.lost, "frame {f}: {track:?}");
            let d = track.pixel - p;
            sx += (d.x - truth[1][f]).powi(2);
            sy += (d.y - truth[2][f]).powi(2);
            n += 1.0;
        }
    }
    let (rx, ry) = ((sx / n).sqrt(), (sy / n).sqrt());
    println!("keypoint tracker RMS x {rx:.6} px, y {ry:.6} px (pyIDI {PYIDI_RMS_PX:?})");
    assert!(
        rx <= PYIDI_RMS_PX.0 && ry <= PYIDI_RMS_PX.1,
        "RMS x {rx:.6}, y {ry:.6} px"
    );
}
