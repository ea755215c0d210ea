//! Cubic B-spline interpolation of a frame from its prefiltered coefficients (Unser's
//! recursive filter, mirror boundaries): the coefficients are computed once per frame
//! (one causal and one anti-causal pass per row and per column) and every sample after
//! that costs 16 multiply–adds, with the interpolant's exact gradient beside it. Cubic
//! B-splines interpolate natural texture with less systematic (sub-pixel) error than
//! Keys' cubic convolution, which is why DIC codes use them.
//!
//! Positions are pixels in the convention of [`crate::imgproc`]; a sample needs the
//! 4 × 4 coefficients around it, so it exists for 1 ≤ x < w − 2 and 1 ≤ y < h − 2.

use super::{GrayImage, ImageView};

/// The pole of the cubic B-spline's prefilter, √3 − 2.
const POLE: f64 = -0.267_949_192_431_122_7;

/// A frame's cubic B-spline coefficients.
#[derive(Debug, Clone)]
pub struct BSplineImage {
    width: usize,
    height: usize,
    coefficients: Vec<f32>,
}

/// The four B-spline weights of the samples at ⌊x⌋ − 1 … ⌊x⌋ + 2, for the fraction t.
#[inline(always)]
fn weights(t: f32) -> [f32; 4] {
    const SIXTH: f32 = 1.0 / 6.0;
    let s = 1.0 - t;
    let t2 = t * t;
    let t3 = t2 * t;
    // Multiplications by ⅙, not divisions: the compiler may not turn one into the other.
    let w0 = s * s * s * SIXTH;
    let w3 = t3 * SIXTH;
    let w1 = 0.5 * t3 - t2 + 2.0 / 3.0;
    [w0, w1, 1.0 - w0 - w1 - w3, w3]
}

/// The derivatives of [`weights`] in t.
#[inline(always)]
fn weight_slopes(t: f32) -> [f32; 4] {
    let s = 1.0 - t;
    [
        -0.5 * s * s,
        1.5 * t * t - 2.0 * t,
        -1.5 * t * t + t + 0.5,
        0.5 * t * t,
    ]
}

/// Prefilters one line in place (mirror boundaries, gain 6).
fn prefilter(line: &mut [f64]) {
    let n = line.len();
    if n < 2 {
        return;
    }
    let z = POLE;
    // Causal initialisation: the mirrored sum, truncated where z^k is negligible.
    let horizon = n.min(30);
    let mut zk = z;
    let mut sum = line[0];
    for v in &line[1..horizon] {
        sum += zk * v;
        zk *= z;
    }
    line[0] = sum;
    for k in 1..n {
        line[k] += z * line[k - 1];
    }
    line[n - 1] = (z / (z * z - 1.0)) * (line[n - 1] + z * line[n - 2]);
    for k in (0..n - 1).rev() {
        line[k] = z * (line[k + 1] - line[k]);
    }
    line.iter_mut().for_each(|v| *v *= 6.0);
}

impl BSplineImage {
    /// The coefficients of `img`.
    pub fn new(img: &ImageView) -> Self {
        let (w, h) = (img.width(), img.height());
        let mut c = vec![0.0f64; w * h];
        let mut line = vec![0.0f64; w.max(h)];
        for y in 0..h {
            let row = img.row(y);
            let l = &mut line[..w];
            l.iter_mut().zip(row).for_each(|(d, s)| *d = *s as f64);
            prefilter(l);
            c[y * w..(y + 1) * w].copy_from_slice(l);
        }
        for x in 0..w {
            let l = &mut line[..h];
            for (y, d) in l.iter_mut().enumerate() {
                *d = c[y * w + x];
            }
            prefilter(l);
            for (y, v) in l.iter().enumerate() {
                c[y * w + x] = *v;
            }
        }
        Self {
            width: w,
            height: h,
            coefficients: c.into_iter().map(|v| v as f32).collect(),
        }
    }

    /// Width (px).
    pub fn width(&self) -> usize {
        self.width
    }

    /// Height (px).
    pub fn height(&self) -> usize {
        self.height
    }

    /// Whether (x, y) can be sampled (its 4 × 4 coefficients lie in the image).
    #[inline(always)]
    pub fn contains(&self, x: f64, y: f64) -> bool {
        x >= 1.0 && y >= 1.0 && x < (self.width as f64 - 2.0) && y < (self.height as f64 - 2.0)
    }

    /// The interpolated value at (x, y); the caller has checked [`Self::contains`].
    #[inline(always)]
    pub fn sample_unchecked(&self, x: f64, y: f64) -> f32 {
        // x, y ≥ 1 here, so truncation is the floor (and needs no libm call).
        let (xi, yi) = (x as usize, y as usize);
        let wx = weights((x - xi as f64) as f32);
        let wy = weights((y - yi as f64) as f32);
        let (x0, y0) = (xi - 1, yi - 1);
        let w = self.width;
        // One slice over the 4 × 4 neighbourhood: one bounds check, not four.
        let start = y0 * w + x0;
        let c = &self.coefficients[start..start + 3 * w + 4];
        let row = |j: usize| {
            let r: &[f32; 4] = c[j * w..j * w + 4].try_into().expect("4 coefficients");
            r[0] * wx[0] + r[1] * wx[1] + r[2] * wx[2] + r[3] * wx[3]
        };
        wy[0] * row(0) + wy[1] * row(1) + wy[2] * row(2) + wy[3] * row(3)
    }

    /// The interpolated value at (x, y), None outside the sampled area.
    pub fn sample(&self, x: f64, y: f64) -> Option<f32> {
        self.contains(x, y).then(|| self.sample_unchecked(x, y))
    }

    /// The value and its gradient (∂/∂x, ∂/∂y, grey levels per px) at (x, y), None
    /// outside the sampled area.
    pub fn sample_with_gradient(&self, x: f64, y: f64) -> Option<(f32, f32, f32)> {
        if !self.contains(x, y) {
            return None;
        }
        let (xf, yf) = (x.floor(), y.floor());
        let (tx, ty) = ((x - xf) as f32, (y - yf) as f32);
        let (wx, dx) = (weights(tx), weight_slopes(tx));
        let (wy, dy) = (weights(ty), weight_slopes(ty));
        let (x0, y0) = (xf as usize - 1, yf as usize - 1);
        let (mut v, mut gx, mut gy) = (0.0f32, 0.0f32, 0.0f32);
        for j in 0..4 {
            let start = (y0 + j) * self.width + x0;
            let r = &self.coefficients[start..start + 4];
            let along: f32 = r.iter().zip(&wx).map(|(c, w)| c * w).sum();
            let slope: f32 = r.iter().zip(&dx).map(|(c, w)| c * w).sum();
            v += wy[j] * along;
            gx += wy[j] * slope;
            gy += dy[j] * along;
        }
        Some((v, gx, gy))
    }

    /// The interpolant's gradient at every pixel (∂/∂x, ∂/∂y; zero in the 1–2 px
    /// border where it cannot be sampled).
    pub fn pixel_gradients(&self) -> (GrayImage, GrayImage) {
        let (w, h) = (self.width, self.height);
        let mut gx = GrayImage::filled(w, h, 0.0);
        let mut gy = GrayImage::filled(w, h, 0.0);
        for y in 1..h.saturating_sub(2) {
            for x in 1..w.saturating_sub(2) {
                if let Some((_, a, b)) = self.sample_with_gradient(x as f64, y as f64) {
                    gx.set(x, y, a);
                    gy.set(x, y, b);
                }
            }
        }
        (gx, gy)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn texture(x: f64, y: f64) -> f64 {
        100.0 + 40.0 * (0.37 * x + 0.11 * y).sin() + 25.0 * (0.19 * x - 0.41 * y).cos()
    }

    #[test]
    fn interpolates_the_pixels_and_smooth_texture_between_them() {
        let img = GrayImage::from_fn(64, 48, |x, y| texture(x as f64, y as f64) as f32);
        let s = BSplineImage::new(&img.view());
        // Exact at the pixels.
        for (x, y) in [(5, 7), (30, 20), (60, 44)] {
            let got = s.sample(x as f64, y as f64).unwrap();
            assert!((got - img.get(x, y)).abs() < 1e-3, "({x},{y}) {got}");
        }
        // Between them, close to the band-limited texture.
        for (x, y) in [(10.3, 12.7), (33.51, 25.02), (50.9, 40.4)] {
            let got = s.sample(x, y).unwrap() as f64;
            assert!((got - texture(x, y)).abs() < 0.05, "({x},{y}) {got}");
            let (v, gx, gy) = s.sample_with_gradient(x, y).unwrap();
            assert!((v as f64 - got).abs() < 1e-4);
            let h = 1e-3;
            let ngx = (texture(x + h, y) - texture(x - h, y)) / (2.0 * h);
            let ngy = (texture(x, y + h) - texture(x, y - h)) / (2.0 * h);
            assert!((gx as f64 - ngx).abs() < 0.05 && (gy as f64 - ngy).abs() < 0.05);
        }
        assert!(s.sample(0.5, 10.0).is_none() && s.sample(10.0, 46.0).is_none());
        assert!(s.sample(10.0, 45.5).is_some());
        assert!(s.sample(61.99, 45.99).is_some());
    }
}
