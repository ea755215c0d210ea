//! Separable Gaussian blur (borders: nearest pixel repeated).

use super::GrayImage;

/// The image blurred by a Gaussian of standard deviation `sigma_px` (kernel ±3σ);
/// a copy when σ ≤ 0.
pub fn gaussian_blur(img: &GrayImage, sigma_px: f64) -> GrayImage {
    if !(sigma_px > 0.0) {
        return img.clone();
    }
    let radius = (3.0 * sigma_px).ceil() as isize;
    let mut kernel: Vec<f32> = (-radius..=radius)
        .map(|i| (-(i * i) as f64 / (2.0 * sigma_px * sigma_px)).exp() as f32)
        .collect();
    let sum: f32 = kernel.iter().sum();
    kernel.iter_mut().for_each(|k| *k /= sum);
    let (w, h) = (img.width(), img.height());
    let clamp = |v: isize, n: usize| v.clamp(0, n as isize - 1) as usize;
    let horizontal = GrayImage::from_fn(w, h, |x, y| {
        kernel
            .iter()
            .enumerate()
            .map(|(k, c)| c * img.get(clamp(x as isize + k as isize - radius, w), y))
            .sum()
    });
    GrayImage::from_fn(w, h, |x, y| {
        kernel
            .iter()
            .enumerate()
            .map(|(k, c)| c * horizontal.get(x, clamp(y as isize + k as isize - radius, h)))
            .sum()
    })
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
