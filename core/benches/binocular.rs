//! The binocular method's per-frame steps at its camera's size (one 1280 × 720 view of
//! a 2560 × 720 side-by-side frame): linear Eulerian magnification of a whole view
//! (frames magnified per second), phase-based magnification of a whole view and of
//! the 96 × 96 region the measurement magnifies, the single-target tracker's step,
//! and the marker's preprocessing in a 200 × 200 region of interest.
//!
//! Run: `cargo bench -p oscilens-core --bench binocular`.

use nalgebra::Vector2;
use oscilens_core::imgproc::GrayImage;
use oscilens_core::imgproc::magnify::{LinearMagnifier, MagnifyOptions};
use oscilens_core::imgproc::phase_magnify::PhaseMagnifier;
use oscilens_core::imgproc::preprocess::{PreprocessOptions, Roi, preprocess};
use oscilens_core::track::target::{TargetOptions, TargetTracker};

fn main() {
    divan::main();
}

/// A 1280 × 720 view with a bright disc (radius 8 px) at `x`, row 360.
fn view(x: f64) -> GrayImage {
    GrayImage::from_fn(1280, 720, |i, j| {
        let d = ((i as f64 - x).powi(2) + (j as f64 - 360.0).powi(2)).sqrt();
        (60.0 + 150.0 * (8.5 - d).clamp(0.0, 1.0)) as f32
    })
}

#[divan::bench(sample_count = 10)]
fn magnify_a_1280x720_view(bencher: divan::Bencher) {
    let frames: Vec<GrayImage> = (0..8).map(|f| view(640.0 + 0.05 * f as f64)).collect();
    let mut m = LinearMagnifier::new(magnify_options()).unwrap();
    let mut k = 0;
    bencher.bench_local(|| {
        k += 1;
        m.push(&frames[k % frames.len()]).unwrap()
    });
}

fn magnify_options() -> MagnifyOptions {
    MagnifyOptions {
        alpha: 19.0,
        band_hz: (3.0, 8.0),
        fps: 60.0,
        order: 2,
        blur_px: 0.0,
    }
}

#[divan::bench(sample_count = 3, sample_size = 1)]
fn phase_magnify_a_1280x720_view(bencher: divan::Bencher) {
    let frames: Vec<GrayImage> = (0..4).map(|f| view(640.0 + 0.05 * f as f64)).collect();
    let mut m = PhaseMagnifier::new(magnify_options()).unwrap();
    let mut k = 0;
    bencher.bench_local(|| {
        k += 1;
        m.push(&frames[k % frames.len()]).unwrap()
    });
}

#[divan::bench(sample_count = 20)]
fn phase_magnify_a_96x96_region(bencher: divan::Bencher) {
    let frames: Vec<GrayImage> = (0..8)
        .map(|f| {
            let v = view(640.0 + 0.05 * f as f64);
            GrayImage::from_fn(96, 96, |x, y| v.get(592 + x, 312 + y))
        })
        .collect();
    let mut m = PhaseMagnifier::new(magnify_options()).unwrap();
    let mut k = 0;
    bencher.bench_local(|| {
        k += 1;
        m.push(&frames[k % frames.len()]).unwrap()
    });
}

#[divan::bench(sample_count = 20)]
fn track_one_target(bencher: divan::Bencher) {
    let frames: Vec<GrayImage> = (0..8).map(|f| view(640.0 + 0.3 * f as f64)).collect();
    let mut t = TargetTracker::new(
        &frames[0],
        Vector2::new(640.0, 360.0),
        TargetOptions::default(),
    )
    .unwrap();
    let mut k = 0;
    bencher.bench_local(|| {
        k += 1;
        t.track(&frames[k % frames.len()])
    });
}

#[divan::bench(sample_count = 20)]
fn preprocess_a_200px_region(bencher: divan::Bencher) {
    let frame = view(640.3);
    let options = PreprocessOptions {
        roi: Some(Roi {
            x: 540,
            y: 260,
            width: 200,
            height: 200,
        }),
        ..PreprocessOptions::default()
    };
    bencher.bench_local(|| preprocess(&frame, &options, None).unwrap());
}
