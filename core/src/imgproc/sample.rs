//! Sub-pixel sampling: bilinear, and bicubic convolution (Keys, a = −½), at positions
//! in the pixel convention of [`crate::imgproc`].

use super::ImageView;

/// Bilinear interpolation at (x, y); None outside [0, w−1] × [0, h−1].
pub fn bilinear(img: &ImageView, x: f64, y: f64) -> Option<f32> {
    let (w, h) = (img.width(), img.height());
    if !(x >= 0.0 && y >= 0.0 && x <= (w - 1) as f64 && y <= (h - 1) as f64) {
        return None;
    }
    let (x0, y0) = (
        (x.floor() as usize).min(w.saturating_sub(2)),
        (y.floor() as usize).min(h.saturating_sub(2)),
    );
    let (fx, fy) = ((x - x0 as f64) as f32, (y - y0 as f64) as f32);
    let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
    let top = img.get(x0, y0) * (1.0 - fx) + img.get(x1, y0) * fx;
    let bottom = img.get(x0, y1) * (1.0 - fx) + img.get(x1, y1) * fx;
    Some(top * (1.0 - fy) + bottom * fy)
}

/// Keys' cubic convolution kernel with a = −½ (exact for quadratics).
fn keys(t: f64) -> f64 {
    let t = t.abs();
    if t < 1.0 {
        (1.5 * t - 2.5) * t * t + 1.0
    } else if t < 2.0 {
        ((-0.5 * t + 2.5) * t - 4.0) * t + 2.0
    } else {
        0.0
    }
}

/// Bicubic interpolation at (x, y) from the 4 × 4 neighbourhood; None where that
/// neighbourhood leaves the image (within 1 px of the border).
pub fn bicubic(img: &ImageView, x: f64, y: f64) -> Option<f32> {
    let (xf, yf) = (x.floor(), y.floor());
    if !(xf >= 1.0
        && yf >= 1.0
        && xf + 2.0 <= (img.width() - 1) as f64
        && yf + 2.0 <= (img.height() - 1) as f64)
    {
        return None;
    }
    let (x0, y0) = (xf as usize - 1, yf as usize - 1);
    let wx: [f64; 4] = std::array::from_fn(|i| keys(x - (x0 + i) as f64));
    let wy: [f64; 4] = std::array::from_fn(|j| keys(y - (y0 + j) as f64));
    let mut sum = 0.0;
    for (j, wyj) in wy.iter().enumerate() {
        let row = &img.row(y0 + j)[x0..x0 + 4];
        let r: f64 = row.iter().zip(&wx).map(|(v, w)| *v as f64 * w).sum();
        sum += r * wyj;
    }
    Some(sum as f32)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::imgproc::GrayImage;

    #[test]
    fn bilinear_is_exact_for_planes_and_bicubic_for_quadratics() {
        let plane = GrayImage::from_fn(8, 6, |x, y| 3.0 + 2.0 * x as f32 - 0.5 * y as f32);
        let v = plane.view();
        let got = bilinear(&v, 2.3, 4.7).unwrap();
        assert!((got - (3.0 + 4.6 - 2.35)).abs() < 1e-5);
        assert_eq!(bilinear(&v, 7.0, 5.0), Some(plane.get(7, 5)));
        assert!(bilinear(&v, -0.01, 1.0).is_none());
        assert!(bilinear(&v, 7.01, 1.0).is_none());

        let q = |x: f64, y: f64| 1.0 + 0.3 * x * x - 0.2 * x * y + 0.1 * y * y;
        let quad = GrayImage::from_fn(10, 10, |x, y| q(x as f64, y as f64) as f32);
        let got = bicubic(&quad.view(), 4.37, 5.81).unwrap() as f64;
        assert!(
            (got - q(4.37, 5.81)).abs() < 1e-4,
            "{got} vs {}",
            q(4.37, 5.81)
        );
        assert!(bicubic(&quad.view(), 0.5, 5.0).is_none());
        assert!(bicubic(&quad.view(), 7.5, 5.0).is_some());
        assert!(bicubic(&quad.view(), 8.01, 5.0).is_none());
    }
}
