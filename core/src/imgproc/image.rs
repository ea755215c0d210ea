//! An owned grey image (f32 grey levels, row-major) and borrowed rectangular views.

/// An owned grey image.
#[derive(Debug, Clone, PartialEq)]
pub struct GrayImage {
    width: usize,
    height: usize,
    data: Vec<f32>,
}

impl GrayImage {
    /// A `width` × `height` image filled with `value`.
    pub fn filled(width: usize, height: usize, value: f32) -> Self {
        Self {
            width,
            height,
            data: vec![value; width * height],
        }
    }

    /// An image from row-major data; None when the length is not width·height.
    pub fn from_vec(width: usize, height: usize, data: Vec<f32>) -> Option<Self> {
        (data.len() == width * height).then_some(Self {
            width,
            height,
            data,
        })
    }

    /// An image whose pixel (x, y) is `f(x, y)`.
    pub fn from_fn(width: usize, height: usize, mut f: impl FnMut(usize, usize) -> f32) -> Self {
        let mut data = Vec::with_capacity(width * height);
        for y in 0..height {
            for x in 0..width {
                data.push(f(x, y));
            }
        }
        Self {
            width,
            height,
            data,
        }
    }

    /// Width (pixels).
    pub fn width(&self) -> usize {
        self.width
    }

    /// Height (pixels).
    pub fn height(&self) -> usize {
        self.height
    }

    /// Row-major pixels.
    pub fn data(&self) -> &[f32] {
        &self.data
    }

    /// Row-major pixels, mutable.
    pub fn data_mut(&mut self) -> &mut [f32] {
        &mut self.data
    }

    /// Pixel (x, y); panics outside the image (callers index within bounds).
    pub fn get(&self, x: usize, y: usize) -> f32 {
        self.data[y * self.width + x]
    }

    /// Sets pixel (x, y).
    pub fn set(&mut self, x: usize, y: usize, value: f32) {
        self.data[y * self.width + x] = value;
    }

    /// The whole image as a view.
    pub fn view(&self) -> ImageView<'_> {
        ImageView {
            width: self.width,
            height: self.height,
            stride: self.width,
            data: &self.data,
        }
    }
}

/// A borrowed rectangle of an image.
#[derive(Debug, Clone, Copy)]
pub struct ImageView<'a> {
    width: usize,
    height: usize,
    stride: usize,
    data: &'a [f32],
}

impl<'a> ImageView<'a> {
    /// Width (pixels).
    pub fn width(&self) -> usize {
        self.width
    }

    /// Height (pixels).
    pub fn height(&self) -> usize {
        self.height
    }

    /// Pixel (x, y) of the view; panics outside it.
    pub fn get(&self, x: usize, y: usize) -> f32 {
        assert!(
            x < self.width && y < self.height,
            "pixel ({x}, {y}) outside the view"
        );
        self.data[y * self.stride + x]
    }

    /// Row y of the view.
    pub fn row(&self, y: usize) -> &'a [f32] {
        &self.data[y * self.stride..y * self.stride + self.width]
    }

    /// The sub-rectangle at (x0, y0) of size w × h, clipped to the view; None when it
    /// is empty.
    pub fn window(&self, x0: usize, y0: usize, w: usize, h: usize) -> Option<ImageView<'a>> {
        let w = w.min(self.width.saturating_sub(x0));
        let h = h.min(self.height.saturating_sub(y0));
        (w > 0 && h > 0).then(|| ImageView {
            width: w,
            height: h,
            stride: self.stride,
            data: &self.data[y0 * self.stride + x0..],
        })
    }

    /// A copy as an owned image.
    pub fn to_image(&self) -> GrayImage {
        GrayImage::from_fn(self.width, self.height, |x, y| self.get(x, y))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn views_index_their_own_rectangle() {
        let img = GrayImage::from_fn(6, 4, |x, y| (10 * y + x) as f32);
        let v = img.view().window(2, 1, 3, 2).unwrap();
        assert_eq!((v.width(), v.height()), (3, 2));
        assert_eq!(v.get(0, 0), 12.0);
        assert_eq!(v.row(1), &[22.0, 23.0, 24.0]);
        let clipped = img.view().window(4, 3, 10, 10).unwrap();
        assert_eq!((clipped.width(), clipped.height()), (2, 1));
        assert!(img.view().window(6, 0, 1, 1).is_none());
        assert_eq!(v.to_image().data(), &[12.0, 13.0, 14.0, 22.0, 23.0, 24.0]);
        assert!(GrayImage::from_vec(2, 2, vec![0.0; 3]).is_none());
    }
}
