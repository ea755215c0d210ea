//! Speckle images for natural-texture (DIC) tests: a seeded random pattern of
//! Gaussian dots, drawn through any map from image pixels to the pattern's plane
//! (a warp, a rotation, a strain field), so a deformed frame is rendered exactly
//! rather than resampled from the reference.

use nalgebra::Vector2;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::imgproc::GrayImage;

/// A grid cell of the speckles' index.
type Cell = (i64, i64);
/// A speckle's centre (px of the pattern) and brightness.
type Speckle = (Vector2<f64>, f64);

/// The image of a smooth random texture: grey levels (8-bit range) of a sum of
/// Gaussian speckles of radius `speckle_px` placed by a seeded draw, sampled at the
/// reference point that `map` sends each pixel to (for warped test frames).
pub fn speckle_image(
    width: usize,
    height: usize,
    speckle_px: f64,
    seed: u64,
    map: impl Fn(Vector2<f64>) -> Vector2<f64> + Sync,
) -> GrayImage {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    // Speckles cover a margin around the view so that a warp never shows bare edges.
    let margin = 0.5 * (width.max(height) as f64);
    let area = (width as f64 + 2.0 * margin) * (height as f64 + 2.0 * margin);
    let count = (area / (speckle_px * speckle_px * 4.0)) as usize;
    let cell = 4.0 * speckle_px;
    let mut grid: std::collections::HashMap<Cell, Vec<Speckle>> = Default::default();
    for _ in 0..count {
        let p = Vector2::new(
            rng.random_range(-margin..width as f64 + margin),
            rng.random_range(-margin..height as f64 + margin),
        );
        let a = rng.random_range(0.5..1.0);
        grid.entry(((p.x / cell).floor() as i64, (p.y / cell).floor() as i64))
            .or_default()
            .push((p, a));
    }
    let s2 = 1.0 / (speckle_px * speckle_px);
    let data: Vec<f32> = (0..width * height)
        .into_par_iter()
        .map(|i| {
            let q = map(Vector2::new((i % width) as f64, (i / width) as f64));
            let (cx, cy) = ((q.x / cell).floor() as i64, (q.y / cell).floor() as i64);
            let mut v = 0.0;
            for gy in cy - 2..=cy + 2 {
                for gx in cx - 2..=cx + 2 {
                    for (p, a) in grid.get(&(gx, gy)).map_or(&[][..], |v| v.as_slice()) {
                        v += a * (-(q - p).norm_squared() * s2).exp();
                    }
                }
            }
            (30.0 + 180.0 * v.min(1.2)) as f32
        })
        .collect();
    GrayImage::from_vec(width, height, data).expect("w × h values")
}
