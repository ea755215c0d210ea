//! The subset tracker over a record: 1,000 points (a 40 × 25 grid, 11 px apart) × 200
//! frames of a 512 × 512 speckle pattern vibrating by a sub-pixel sine (the frames
//! resampled from the reference by its B-spline before the bench), 21 × 21 subsets,
//! translation and affine. One iteration tracks all 200 frames.
//!
//! Run: `cargo bench -p oscilens-core --bench subset_tracker`. Points × frames per
//! second = 200,000 / the median time.

use nalgebra::Vector2;
use oscilens_core::imgproc::GrayImage;
use oscilens_core::imgproc::bspline::BSplineImage;
use oscilens_core::synth::speckle::speckle_image;
use oscilens_core::track::subset::{Shape, SubsetOptions, SubsetTracker};

const FRAMES: usize = 200;
const SIZE: usize = 512;

fn frames() -> Vec<GrayImage> {
    let reference = speckle_image(SIZE, SIZE, 2.0, 7, |q| q);
    let spline = BSplineImage::new(&reference.view());
    (0..FRAMES)
        .map(|k| {
            let t = k as f64 / 1000.0;
            let tau = std::f64::consts::TAU;
            let d = Vector2::new(0.15 * (tau * 37.0 * t).sin(), 0.4 * (tau * 37.0 * t).sin());
            GrayImage::from_fn(SIZE, SIZE, |x, y| {
                spline
                    .sample(x as f64 - d.x, y as f64 - d.y)
                    .unwrap_or(reference.get(x, y))
            })
        })
        .collect()
}

fn points() -> Vec<Vector2<f64>> {
    (0..25)
        .flat_map(|j| {
            (0..40).map(move |i| Vector2::new(40.0 + 11.0 * i as f64, 100.0 + 11.0 * j as f64))
        })
        .collect()
}

fn main() {
    divan::main();
}

#[divan::bench(args = ["translation", "affine"], sample_count = 3, sample_size = 1)]
fn thousand_points_two_hundred_frames(bencher: divan::Bencher, shape: &str) {
    let frames = frames();
    let points = points();
    let options = SubsetOptions {
        subset: (21, 21),
        shape: Shape::parse(shape).unwrap(),
        ..SubsetOptions::default()
    };
    bencher.bench_local(|| {
        let mut tracker = SubsetTracker::new(&frames[0].view(), &points, options).unwrap();
        let mut kept = 0usize;
        for f in &frames {
            kept += tracker
                .track(&f.view())
                .iter()
                .filter(|r| r.pixel.is_some())
                .count();
        }
        divan::black_box(kept)
    });
}
