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

/// Samples of a row filtered at a time by [`BSplineImage::sample_row`].
const ROW_CHUNK: usize = 128;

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

/// Prefilters equal-length lines in place (mirror boundaries, gain 6), their
/// recursions interleaved: each is bound by its latency, so several run side by side.
fn prefilter_rows(rows: &mut [&mut [f64]]) {
    let n = rows.first().map_or(0, |r| r.len());
    if n < 2 {
        return;
    }
    let z = POLE;
    // Causal initialisation: the mirrored sum, truncated where z^k is negligible.
    let horizon = n.min(30);
    for r in rows.iter_mut() {
        let mut zk = z;
        let mut sum = r[0];
        for v in &r[1..horizon] {
            sum += zk * v;
            zk *= z;
        }
        r[0] = sum;
    }
    for k in 1..n {
        for r in rows.iter_mut() {
            r[k] += z * r[k - 1];
        }
    }
    let end = z / (z * z - 1.0);
    for r in rows.iter_mut() {
        r[n - 1] = end * (r[n - 1] + z * r[n - 2]);
    }
    for k in (0..n - 1).rev() {
        for r in rows.iter_mut() {
            r[k] = z * (r[k + 1] - r[k]);
        }
    }
    for r in rows.iter_mut() {
        r.iter_mut().for_each(|v| *v *= 6.0);
    }
}

/// [`prefilter_rows`] down every column of the row-major `w` × `h` values `c` at once, a
/// row at a time, so that the passes run along memory.
fn prefilter_columns(c: &mut [f64], w: usize, h: usize) {
    if h < 2 {
        return;
    }
    let z = POLE;
    let horizon = h.min(30);
    let (first, rest) = c.split_at_mut(w);
    let mut zk = z;
    for r in rest.chunks_exact(w).take(horizon - 1) {
        first.iter_mut().zip(r).for_each(|(a, b)| *a += zk * b);
        zk *= z;
    }
    for y in 1..h {
        let (above, row) = c[(y - 1) * w..(y + 1) * w].split_at_mut(w);
        row.iter_mut()
            .zip(above.iter())
            .for_each(|(a, b)| *a += z * b);
    }
    {
        let (before, last) = c[(h - 2) * w..h * w].split_at_mut(w);
        let k = z / (z * z - 1.0);
        last.iter_mut()
            .zip(before.iter())
            .for_each(|(a, b)| *a = k * (*a + z * b));
    }
    for y in (0..h - 1).rev() {
        let (row, below) = c[y * w..(y + 2) * w].split_at_mut(w);
        row.iter_mut()
            .zip(below.iter())
            .for_each(|(a, b)| *a = z * (b - *a));
    }
    c.iter_mut().for_each(|v| *v *= 6.0);
}

impl BSplineImage {
    /// The coefficients of `img`.
    pub fn new(img: &ImageView) -> Self {
        use rayon::prelude::*;
        let (w, h) = (img.width(), img.height());
        let mut c: Vec<f64> = Vec::with_capacity(w * h);
        (0..h).for_each(|y| c.extend(img.row(y).iter().map(|v| *v as f64)));
        // Rows in parallel, four at a time: each is a recursion along it, bound by its
        // latency, so four run side by side.
        c.par_chunks_mut(4 * w.max(1)).for_each(|block| {
            let mut rows: Vec<&mut [f64]> = block.chunks_mut(w.max(1)).collect();
            prefilter_rows(&mut rows);
        });
        prefilter_columns(&mut c, w, h);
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

    /// The values at (x + i, y) for i = 0 … out.len() − 1: a row shifted by one
    /// fraction shares its weights, so it is filtered separably (8 multiply–adds a
    /// sample, not 16 and the weights); the caller has checked [`Self::contains`] at
    /// both ends.
    pub fn sample_row(&self, x: f64, y: f64, out: &mut [f32]) {
        let n = out.len();
        if n == 0 {
            return;
        }
        let (xi, yi) = (x as usize, y as usize);
        let wx = weights((x - xi as f64) as f32);
        let wy = weights((y - yi as f64) as f32);
        let w = self.width;
        let start = (yi - 1) * w + xi - 1;
        let rows: [&[f32]; 4] =
            std::array::from_fn(|j| &self.coefficients[start + j * w..start + j * w + n + 3]);
        // Down the columns first, into a short buffer, then along the row.
        let mut column = [0.0f32; ROW_CHUNK + 3];
        let mut done = 0;
        while done < n {
            let len = (n - done).min(ROW_CHUNK);
            let col = &mut column[..len + 3];
            let span = done..done + len + 3;
            let down = rows[0][span.clone()]
                .iter()
                .zip(&rows[1][span.clone()])
                .zip(rows[2][span.clone()].iter().zip(&rows[3][span]));
            for (c, ((a, b), (d, e))) in col.iter_mut().zip(down) {
                *c = wy[0] * a + wy[1] * b + wy[2] * d + wy[3] * e;
            }
            for (o, q) in out[done..done + len].iter_mut().zip(col.windows(4)) {
                *o = wx[0] * q[0] + wx[1] * q[1] + wx[2] * q[2] + wx[3] * q[3];
            }
            done += len;
        }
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

    #[test]
    fn a_shifted_row_is_the_samples_along_it() {
        let img = GrayImage::from_fn(300, 20, |x, y| texture(x as f64, y as f64) as f32);
        let s = BSplineImage::new(&img.view());
        // Longer than one chunk, so the chunks' seams are crossed.
        let mut row = vec![0.0f32; 290];
        s.sample_row(3.37, 9.81, &mut row);
        for (i, got) in row.iter().enumerate() {
            let want = s.sample(3.37 + i as f64, 9.81).unwrap();
            assert!((got - want).abs() < 1e-3, "sample {i}: {got} vs {want}");
        }
    }
}
