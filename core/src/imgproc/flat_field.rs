//! Uneven lighting taken out of a target's image, so that one threshold parts dark
//! marks from light ground everywhere: each pixel divided by the light level around
//! it. A real photo of a calibration plate is seldom lit evenly — a lamp to one side,
//! the lens's vignetting — and the ground of its dim part can be darker than a global
//! threshold, which then joins that ground into one dark region with the dots in it.
//!
//! The light level is estimated on blocks of 1/24 of the image's longer side: the
//! 90th percentile of each block's grey levels (sampled), then a smooth surface — a
//! polynomial of degree 4 in x and y — fitted to those levels by least squares, the
//! blocks far below it (lying in a mark, not on the ground) left out over three
//! rounds. Smooth matters: a gain that bumps from block to block tilts the grey levels
//! across a mark and moves its centroid. Each pixel is then scaled so that the light
//! level is the surface's brightest: contrasts stay in grey levels.

use nalgebra::{DMatrix, DVector};

use super::{GrayImage, ImageView};

/// Blocks along the image's longer side.
const BLOCKS_ALONG: usize = 24;

/// Percentile of a block's grey levels taken as its light level.
const LIGHT_PERCENTILE: f64 = 0.9;

/// Degree of the light level's polynomial surface.
const DEGREE: usize = 4;

/// Pixels between the knots at which [`Lighting::flatten`] evaluates the surface.
const KNOT_PX: usize = 16;

/// A block below this fraction of the fitted surface lies in a mark: left out.
const GROUND_FRACTION: f64 = 0.85;

/// The light level of an image: a smooth surface over it (see the module doc).
#[derive(Debug, Clone)]
pub struct Lighting {
    size: (usize, usize),
    coefficients: Vec<f64>,
    brightest: f64,
    dimmest: f64,
}

impl Lighting {
    /// The light level of `img`; None for an image too small for the surface, or one
    /// whose fitted light level is not positive somewhere (nothing to divide by).
    pub fn of(img: &ImageView) -> Option<Self> {
        let (w, h) = (img.width(), img.height());
        let block = w.max(h).div_ceil(BLOCKS_ALONG).max(4);
        let (bw, bh) = (w.div_ceil(block), h.div_ceil(block));
        let terms = (DEGREE + 1) * (DEGREE + 2) / 2;
        if bw * bh < 2 * terms {
            return None;
        }
        let step = (block / 16).max(1);
        let mut samples = Vec::with_capacity(bw * bh);
        let mut values = Vec::with_capacity((block / step + 1).pow(2));
        for by in 0..bh {
            for bx in 0..bw {
                values.clear();
                let (x0, y0) = (bx * block, by * block);
                let (x1, y1) = ((x0 + block).min(w), (y0 + block).min(h));
                for y in (y0..y1).step_by(step) {
                    values.extend(img.row(y)[x0..x1].iter().step_by(step));
                }
                let k = ((values.len() - 1) as f64 * LIGHT_PERCENTILE).round() as usize;
                let level = *values.select_nth_unstable_by(k, f32::total_cmp).1;
                let centre = ((x0 + x1 - 1) as f64 / 2.0, (y0 + y1 - 1) as f64 / 2.0);
                samples.push((centre, level as f64));
            }
        }
        let mut lighting = Self {
            size: (w, h),
            coefficients: vec![0.0; terms],
            brightest: 0.0,
            dimmest: 0.0,
        };
        let mut ground: Vec<bool> = vec![true; samples.len()];
        for _ in 0..3 {
            let used: Vec<&((f64, f64), f64)> = samples
                .iter()
                .zip(&ground)
                .filter(|(_, g)| **g)
                .map(|(s, _)| s)
                .collect();
            if used.len() < 2 * terms {
                return None;
            }
            // Normal equations: the basis is scaled to −1…1, well conditioned.
            let mut normal = DMatrix::<f64>::zeros(terms, terms);
            let mut rhs = DVector::<f64>::zeros(terms);
            for ((x, y), level) in used {
                let q = DVector::from_vec(lighting.basis(*x, *y));
                normal += &q * q.transpose();
                rhs += &q * *level;
            }
            let solution = normal.cholesky()?.solve(&rhs);
            lighting.coefficients = solution.iter().copied().collect();
            for (g, ((x, y), level)) in ground.iter_mut().zip(&samples) {
                *g = *level >= GROUND_FRACTION * lighting.level(*x, *y);
            }
        }
        let levels: Vec<f64> = samples
            .iter()
            .map(|((x, y), _)| lighting.level(*x, *y))
            .collect();
        if !levels.iter().all(|&v| v > 0.0 && v.is_finite()) {
            return None;
        }
        lighting.brightest = levels.iter().copied().fold(f64::MIN, f64::max);
        lighting.dimmest = levels.iter().copied().fold(f64::MAX, f64::min);
        Some(lighting)
    }

    /// The brightest light level over the dimmest (over the blocks' centres): 1 for
    /// an evenly lit image.
    pub fn spread(&self) -> f64 {
        self.brightest / self.dimmest
    }

    /// The monomials x^i·y^j (i + j ≤ [`DEGREE`]) at pixel (x, y), the coordinates
    /// scaled to −1…1 over the image.
    fn basis(&self, x: f64, y: f64) -> Vec<f64> {
        let (w, h) = (self.size.0 as f64, self.size.1 as f64);
        let (u, v) = (2.0 * x / w - 1.0, 2.0 * y / h - 1.0);
        let mut out = Vec::with_capacity(self.coefficients.len());
        for degree in 0..=DEGREE {
            for j in 0..=degree {
                out.push(u.powi((degree - j) as i32) * v.powi(j as i32));
            }
        }
        out
    }

    /// The fitted light level at pixel (x, y).
    fn level(&self, x: f64, y: f64) -> f64 {
        self.basis(x, y)
            .iter()
            .zip(&self.coefficients)
            .map(|(b, c)| b * c)
            .sum()
    }

    /// The factor that brings the light level at pixel (x, y) to the brightest, the
    /// level floored at 5 % of it (where the surface dips beyond the outer blocks).
    pub fn gain_at(&self, x: f64, y: f64) -> f32 {
        self.gain_of(self.level(x, y))
    }

    fn gain_of(&self, level: f64) -> f32 {
        (self.brightest / level.max(0.05 * self.brightest)) as f32
    }

    /// `img` (the image this lighting is of) with its light level made even; rows
    /// in parallel.
    pub fn flatten(&self, img: &ImageView) -> GrayImage {
        use rayon::prelude::*;
        let (w, h) = (img.width(), img.height());
        let mut data = vec![0.0f32; w * h];
        data.par_chunks_mut(w.max(1))
            .enumerate()
            .for_each(|(y, out)| {
                // Along a row the surface is a polynomial in u alone: its coefficients.
                let v = 2.0 * y as f64 / self.size.1 as f64 - 1.0;
                let mut along = [0.0f64; DEGREE + 1];
                let mut k = 0;
                for degree in 0..=DEGREE {
                    for j in 0..=degree {
                        along[degree - j] += self.coefficients[k] * v.powi(j as i32);
                        k += 1;
                    }
                }
                // The gain at knots KNOT_PX apart, linear between them: the surface is
                // smooth enough that this misses by under 1e-5 of it.
                let gain = |x: usize| {
                    let u = 2.0 * x as f64 / self.size.0 as f64 - 1.0;
                    self.gain_of(along.iter().rev().fold(0.0, |acc, c| acc * u + c))
                };
                for (k, (o, value)) in out
                    .chunks_mut(KNOT_PX)
                    .zip(img.row(y).chunks(KNOT_PX))
                    .enumerate()
                {
                    let x = k * KNOT_PX;
                    let (g0, g1) = (gain(x), gain(x + KNOT_PX));
                    let slope = (g1 - g0) / KNOT_PX as f32;
                    for (i, (o, &v)) in o.iter_mut().zip(value).enumerate() {
                        *o = v * (g0 + slope * i as f32);
                    }
                }
            });
        GrayImage::from_vec(w, h, data).expect("one value per pixel")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Dark dots on ground lit from 40 to 100 left to right (2.5× uneven): flattened,
    /// the ground is within 10 % of even and the dots keep their contrast.
    #[test]
    fn a_lighting_gradient_is_taken_out_and_the_dots_kept() {
        let (w, h) = (480, 240);
        let dot = |x: usize, y: usize| {
            let (dx, dy) = ((x % 60) as f64 - 30.0, (y % 60) as f64 - 30.0);
            dx * dx + dy * dy < 100.0
        };
        let img = GrayImage::from_fn(w, h, |x, y| {
            let ground = 40.0 + 60.0 * x as f32 / (w - 1) as f32;
            if dot(x, y) { 0.1 * ground } else { ground }
        });
        let flat = Lighting::of(&img.view()).unwrap().flatten(&img.view());
        let (mut lo, mut hi) = (f32::MAX, f32::MIN);
        for y in 0..h {
            for x in 0..w {
                if !dot(x, y) && (x % 60).abs_diff(30) > 14 && (y % 60).abs_diff(30) > 14 {
                    lo = lo.min(flat.get(x, y));
                    hi = hi.max(flat.get(x, y));
                }
            }
        }
        assert!(hi / lo < 1.10, "ground {lo}..{hi}");
        assert!(flat.get(30, 30) < 0.15 * lo && flat.get(450, 30) < 0.15 * lo);
    }
}
