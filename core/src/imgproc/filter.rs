//! Separable Gaussian blur (borders: nearest pixel repeated) and the Gaussian pyramid
//! built from it.

use super::{GrayImage, ImageView};

/// The image blurred by a Gaussian of standard deviation `sigma_px` (kernel ±3σ);
/// a copy when σ ≤ 0.
pub fn gaussian_blur(img: &GrayImage, sigma_px: f64) -> GrayImage {
    if !(sigma_px > 0.0) {
        return img.clone();
    }
    let radius = (3.0 * sigma_px).ceil() as usize;
    let mut kernel: Vec<f32> = (0..=2 * radius)
        .map(|i| {
            let d = i as f64 - radius as f64;
            (-(d * d) / (2.0 * sigma_px * sigma_px)).exp() as f32
        })
        .collect();
    let sum: f32 = kernel.iter().sum();
    kernel.iter_mut().for_each(|k| *k /= sum);
    let (w, h) = (img.width(), img.height());
    // Rows: each padded by its edge pixels, then convolved.
    let mut horizontal = vec![0.0f32; w * h];
    let mut padded = vec![0.0f32; w + 2 * radius];
    for y in 0..h {
        let row = &img.data()[y * w..(y + 1) * w];
        padded[..radius].fill(row[0]);
        padded[radius..radius + w].copy_from_slice(row);
        padded[radius + w..].fill(row[w - 1]);
        let out = &mut horizontal[y * w..(y + 1) * w];
        for (k, c) in kernel.iter().enumerate() {
            for (o, v) in out.iter_mut().zip(&padded[k..k + w]) {
                *o += c * v;
            }
        }
    }
    // Columns: whole rows at a time, rows beyond the edge repeated.
    let mut out = vec![0.0f32; w * h];
    for y in 0..h {
        let target = &mut out[y * w..(y + 1) * w];
        for (k, c) in kernel.iter().enumerate() {
            let src = (y + k).saturating_sub(radius).min(h - 1);
            for (o, v) in target.iter_mut().zip(&horizontal[src * w..(src + 1) * w]) {
                *o += c * v;
            }
        }
    }
    GrayImage::from_vec(w, h, out).expect("the blurred image has the input's size")
}

/// A Gaussian pyramid: level 0 the image, each next one blurred (σ = 1) and halved
/// (2 × 2 means), until a side would fall below 16 px.
pub fn pyramid(img: &ImageView, levels: usize) -> Vec<GrayImage> {
    let mut out = vec![img.to_image()];
    for _ in 1..levels {
        let prev = out.last().expect("level 0");
        if prev.width() < 16 || prev.height() < 16 {
            break;
        }
        let blurred = gaussian_blur(prev, 1.0);
        let (w, h) = (prev.width() / 2, prev.height() / 2);
        out.push(GrayImage::from_fn(w, h, |x, y| {
            0.25 * (blurred.get(2 * x, 2 * y)
                + blurred.get(2 * x + 1, 2 * y)
                + blurred.get(2 * x, 2 * y + 1)
                + blurred.get(2 * x + 1, 2 * y + 1))
        }));
    }
    out
}

/// Position at level l of a level-0 position (pixel centres of 2 × 2 blocks).
pub fn down(p: nalgebra::Vector2<f64>, level: usize) -> nalgebra::Vector2<f64> {
    let s = (1u32 << level) as f64;
    (p + nalgebra::Vector2::repeat(0.5)) / s - nalgebra::Vector2::repeat(0.5)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blur_keeps_the_mean_and_spreads_a_point_by_sigma() {
        let mut img = GrayImage::filled(41, 41, 0.0);
        img.set(20, 20, 1000.0);
        let b = gaussian_blur(&img, 2.0);
        let total: f32 = b.data().iter().sum();
        assert!((total - 1000.0).abs() < 0.01);
        let var_x: f64 = (0..41)
            .flat_map(|y| (0..41).map(move |x| (x, y)))
            .map(|(x, y)| b.get(x, y) as f64 * (x as f64 - 20.0).powi(2))
            .sum::<f64>()
            / 1000.0;
        assert!((var_x - 4.0).abs() < 0.05, "{var_x}");
        assert_eq!(gaussian_blur(&img, 0.0), img);
    }
}
