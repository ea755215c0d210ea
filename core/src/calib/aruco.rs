//! ArUco markers: the square black-bordered binary codes of OpenCV's predefined
//! dictionaries (their bit tables in [`dictionaries`], taken from OpenCV), found and
//! decoded in an image.
//!
//! Candidates are the dark regions of an adaptive threshold (darker by a contrast
//! margin than the mean of a window around them, at two window sizes, so that both
//! small and large markers separate from their white surround) whose convex hull is
//! a quadrilateral (the hull's largest quadrilateral covers 80 % of it: the corners of a
//! small marker are rounded by the blur; the hull first reduced to its 16 most salient
//! vertices, so that a large region's staircase edges cost nothing), at least
//! two pixels a cell. Each candidate's cells are read through the homography of its
//! four corners — the mean of a 4 × 4 sample grid in each cell's central 60 % — and
//! split at the midpoint of the darkest and lightest cell means; the border cells must
//! be black, and the inner cells, in each of the four turns, are compared with every
//! code of the dictionary: the nearest within OpenCV's correction (60 % of the
//! dictionary's `maxCorrectionBits`) names the marker and which corner is its first.
//!
//! The corners are the hull's, to within a pixel: they start the ChArUco corners'
//! sub-pixel fit and are not measurements themselves. Written here rather than bound
//! to OpenCV (`cv2.aruco.ArucoDetector`), which `scripts/charuco_opencv.py` compares
//! against.

pub mod dictionaries;

use nalgebra::{Matrix3, Vector2};

use super::regions::{convex_hull, dark_regions, largest_quadrilateral, simplified_hull};
use crate::imgproc::{GrayImage, ImageView, sample::bilinear};
use dictionaries::{PREDEFINED, Predefined};

/// A dictionary of markers: OpenCV's predefined one of that name.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Dictionary {
    table: &'static Predefined,
}

impl Dictionary {
    /// OpenCV's predefined dictionary `name` (`DICT_4X4_50` … `DICT_7X7_1000`,
    /// `DICT_ARUCO_ORIGINAL`; the `DICT_` may be left out, case does not matter).
    pub fn named(name: &str) -> Result<Self, String> {
        let upper = name.trim().to_ascii_uppercase();
        let full = if upper.starts_with("DICT_") {
            upper
        } else {
            format!("DICT_{upper}")
        };
        PREDEFINED
            .iter()
            .find(|d| d.name == full)
            .map(|table| Self { table })
            .ok_or_else(|| {
                let names: Vec<&str> = PREDEFINED.iter().map(|d| d.name).collect();
                format!(
                    "{name:?}: not one of OpenCV's dictionaries ({})",
                    names.join(", ")
                )
            })
    }

    /// OpenCV's name, e.g. `DICT_4X4_50`.
    pub fn name(&self) -> &'static str {
        self.table.name
    }

    /// Cells along a marker's side inside its border.
    pub fn side(&self) -> usize {
        self.table.side
    }

    /// Number of markers.
    pub fn len(&self) -> usize {
        self.table.count
    }

    /// Whether the dictionary has no marker (none of OpenCV's).
    pub fn is_empty(&self) -> bool {
        self.table.count == 0
    }

    /// Marker `id`'s inner cells, row-major from its first corner, white true.
    pub fn bits(&self, id: usize) -> Option<Vec<bool>> {
        (0..self.side() * self.side())
            .map(|k| self.bit(id, k))
            .collect()
    }

    /// Cell `k` (row-major from the first corner) of marker `id`: whether it is white.
    pub fn bit(&self, id: usize, k: usize) -> Option<bool> {
        let code = *self.table.codes[..self.table.count].get(id)?;
        let n = self.side() * self.side();
        (k < n).then(|| code >> (n - 1 - k) & 1 == 1)
    }

    /// Bits corrected at most: 60 % of OpenCV's `maxCorrectionBits`, as its detector.
    fn correction(&self) -> u32 {
        (self.table.max_correction_bits as f64 * 0.6).floor() as u32
    }

    /// The marker a code read in some turn is, and which turn: (id, quarter turns
    /// clockwise that bring the read cells to the printed ones).
    fn identify(&self, cells: &[bool]) -> Option<(usize, usize)> {
        let n = self.side();
        let mut best: Option<(u32, usize, usize)> = None;
        let mut turned = cells.to_vec();
        for turn in 0..4 {
            let code = turned.iter().fold(0u64, |c, &b| c << 1 | b as u64);
            for (id, &printed) in self.table.codes[..self.table.count].iter().enumerate() {
                let distance = (code ^ printed).count_ones();
                if best.is_none_or(|(d, _, _)| distance < d) {
                    best = Some((distance, id, turn));
                }
            }
            turned = turn_clockwise(&turned, n);
        }
        best.filter(|&(d, _, _)| d <= self.correction())
            .map(|(_, id, turn)| (id, turn))
    }
}

/// An n × n row-major grid turned a quarter clockwise.
fn turn_clockwise(cells: &[bool], n: usize) -> Vec<bool> {
    (0..n * n)
        .map(|k| {
            let (r, c) = (k / n, k % n);
            cells[(n - 1 - c) * n + r]
        })
        .collect()
}

/// A marker found in an image: its id and its corners (px) in OpenCV's order — the
/// printed marker's top-left, top-right, bottom-right, bottom-left.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Marker {
    /// The marker's index in its dictionary.
    pub id: usize,
    /// Corners (px), to within about a pixel.
    pub corners: [Vector2<f64>; 4],
}

impl Marker {
    /// The centre of the four corners (px).
    pub fn centre(&self) -> Vector2<f64> {
        self.corners.iter().sum::<Vector2<f64>>() / 4.0
    }

    /// The shortest side (px).
    pub fn shortest_side(&self) -> f64 {
        (0..4)
            .map(|k| (self.corners[(k + 1) % 4] - self.corners[k]).norm())
            .fold(f64::INFINITY, f64::min)
    }
}

/// Every marker of `dictionary` in `img`, at most one per id (the largest where a
/// candidate is read twice), ordered by id.
pub fn detect_markers(img: &ImageView, dictionary: &Dictionary) -> Vec<Marker> {
    use rayon::prelude::*;
    let contrast = contrast_margin(img);
    // A large image is searched for candidates at half its size (a quarter of the
    // pixels to threshold and label; its markers keep several pixels a cell), and
    // each candidate read in the image itself.
    let half = (img.width().min(img.height()) >= HALVE_FROM_PX).then(|| halved(img));
    let (search, scale) = match &half {
        Some(h) => (h.view(), 2.0),
        None => (*img, 1.0),
    };
    let sums = integral(&search);
    let smaller = search.width().min(search.height());
    let read: Vec<Vec<Marker>> = [(smaller / 80).max(3), (smaller / 20).max(7)]
        .par_iter()
        .map(|&radius| {
            let binary = adaptive_threshold(&search, &sums, radius, contrast);
            quadrilaterals(&binary.view(), dictionary.side())
                .into_iter()
                .map(|quad| quad.map(|p| p * scale + Vector2::repeat(0.5 * (scale - 1.0))))
                .filter_map(|corners| read_marker(img, corners, dictionary, contrast))
                .collect()
        })
        .collect();
    let mut markers: Vec<Marker> = Vec::new();
    for marker in read.into_iter().flatten() {
        match markers.iter_mut().find(|m| m.id == marker.id) {
            Some(m) if m.shortest_side() < marker.shortest_side() => *m = marker,
            Some(_) => {}
            None => markers.push(marker),
        }
    }
    markers.sort_by_key(|m| m.id);
    markers
}

/// Images whose shorter side has this many pixels or more are searched for marker
/// candidates at half their size.
const HALVE_FROM_PX: usize = 1200;

/// `img` at half its size, each pixel the mean of a 2 × 2 block (pixel (x, y) centred
/// on (2x + 0.5, 2y + 0.5) of `img`).
fn halved(img: &ImageView) -> GrayImage {
    GrayImage::from_fn(img.width() / 2, img.height() / 2, |x, y| {
        let (r0, r1) = (img.row(2 * y), img.row(2 * y + 1));
        0.25 * (r0[2 * x] + r0[2 * x + 1] + r1[2 * x] + r1[2 * x + 1])
    })
}

/// The summed-area table of `img`: `(w + 1) × (h + 1)`, entry (x, y) the sum of the
/// pixels above and left of it.
fn integral(img: &ImageView) -> Vec<f64> {
    let (w, h) = (img.width(), img.height());
    let mut sums = vec![0.0f64; (w + 1) * (h + 1)];
    for y in 0..h {
        let mut row = 0.0;
        for (x, v) in img.row(y).iter().enumerate() {
            row += *v as f64;
            sums[(y + 1) * (w + 1) + x + 1] = sums[y * (w + 1) + x + 1] + row;
        }
    }
    sums
}

/// How much darker than its surround a pixel must be to count as dark: 5 % of the
/// spread between the image's darkest and lightest twentieth (grey levels).
fn contrast_margin(img: &ImageView) -> f32 {
    let step = ((img.width() * img.height()) as f64 / 100_000.0)
        .sqrt()
        .max(1.0) as usize;
    let mut sample: Vec<f32> = (0..img.height())
        .step_by(step)
        .flat_map(|y| img.row(y).iter().step_by(step).copied())
        .collect();
    sample.sort_by(f32::total_cmp);
    let n = sample.len();
    if n == 0 {
        return 1.0;
    }
    ((sample[n - 1 - n / 20] - sample[n / 20]) * 0.05).max(1e-3)
}

/// 0 where a pixel is darker than the mean of the `(2·radius + 1)²` window around it
/// (clipped at the edges) by `contrast`, 1 elsewhere.
fn adaptive_threshold(img: &ImageView, sums: &[f64], radius: usize, contrast: f32) -> GrayImage {
    use rayon::prelude::*;
    let (w, h) = (img.width(), img.height());
    let mut out = GrayImage::filled(w, h, 1.0);
    out.data_mut()
        .par_chunks_mut(w)
        .enumerate()
        .for_each(|(y, out_row)| {
            let (y0, y1) = (y.saturating_sub(radius), (y + radius + 1).min(h));
            let (top, bottom) = (&sums[y0 * (w + 1)..], &sums[y1 * (w + 1)..]);
            for (x, (&v, o)) in img.row(y).iter().zip(out_row).enumerate() {
                let (x0, x1) = (x.saturating_sub(radius), (x + radius + 1).min(w));
                let total = bottom[x1] - bottom[x0] - top[x1] + top[x0];
                let mean = total / ((x1 - x0) * (y1 - y0)) as f64;
                if (v as f64) < mean - contrast as f64 {
                    *o = 0.0;
                }
            }
        });
    out
}

/// The dark regions of a binary image whose hull is a quadrilateral of at least two
/// pixels a cell, each as its four corners turning like the image's axes (top-left,
/// top-right, bottom-right, bottom-left for an upright square).
fn quadrilaterals(binary: &ImageView, side: usize) -> Vec<[Vector2<f64>; 4]> {
    let min_side = 2.0 * (side + 2) as f64;
    let (blobs, runs) = dark_regions(binary, 0.5);
    let mut quads = Vec::new();
    for blob in blobs {
        let (bw, bh) = (blob.max.0 - blob.min.0 + 1, blob.max.1 - blob.min.1 + 1);
        if (bw.min(bh) as f64) < min_side || blob.area < min_side * min_side * 0.3 {
            continue;
        }
        let points = runs.outline(&blob);
        let hull = convex_hull(&points);
        let Some(quad) = largest_quadrilateral(&points, &simplified_hull(&points, &hull, 16))
        else {
            continue;
        };
        let corners = quad.map(|k| points[k]);
        let hull_points: Vec<Vector2<f64>> = hull.iter().map(|&k| points[k]).collect();
        let quad_area = polygon_area(&corners);
        if quad_area < 0.8 * polygon_area(&hull_points).abs() {
            continue;
        }
        let sides = (0..4).map(|k| (corners[(k + 1) % 4] - corners[k]).norm());
        if sides.fold(f64::INFINITY, f64::min) < min_side {
            continue;
        }
        // The hull turns from +x to +y: with v down, top-left, top-right, … .
        quads.push(if quad_area > 0.0 {
            corners
        } else {
            [corners[0], corners[3], corners[2], corners[1]]
        });
    }
    quads
}

/// The signed area of a polygon (positive when it turns from +x to +y).
fn polygon_area(points: &[Vector2<f64>]) -> f64 {
    let n = points.len();
    (0..n)
        .map(|i| {
            let (a, b) = (points[i], points[(i + 1) % n]);
            a.x * b.y - a.y * b.x
        })
        .sum::<f64>()
        / 2.0
}

/// The marker whose corners in the image are `quad` (turning as u then v), or None
/// when its cells show less than twice `contrast` between the darkest and the
/// lightest, its border is not black or its code is none of the dictionary's.
fn read_marker(
    img: &ImageView,
    quad: [Vector2<f64>; 4],
    dictionary: &Dictionary,
    contrast: f32,
) -> Option<Marker> {
    let n = dictionary.side();
    let cells = n + 2;
    let s = cells as f64;
    let square = [(0.0, 0.0), (s, 0.0), (s, s), (0.0, s)].map(|(x, y)| Vector2::new(x, y));
    let h: Matrix3<f64> = crate::geometry::homography(&square, &quad).ok()?;
    let mut means = Vec::with_capacity(cells * cells);
    for r in 0..cells {
        for c in 0..cells {
            let mut sum = 0.0;
            for k in 0..16 {
                let fx = 0.2 + 0.6 * ((k % 4) as f64 + 0.5) / 4.0;
                let fy = 0.2 + 0.6 * ((k / 4) as f64 + 0.5) / 4.0;
                let p = crate::geometry::apply_h(&h, &Vector2::new(c as f64 + fx, r as f64 + fy));
                sum += bilinear(img, p.x, p.y)? as f64;
            }
            means.push(sum / 16.0);
        }
    }
    let lo = means.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = means.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if !(hi - lo > 2.0 * contrast as f64) {
        return None;
    }
    let threshold = (lo + hi) / 2.0;
    let on_border = |k: usize| {
        let (r, c) = (k / cells, k % cells);
        r == 0 || c == 0 || r == cells - 1 || c == cells - 1
    };
    let white_border = (0..means.len())
        .filter(|&k| on_border(k) && means[k] > threshold)
        .count();
    if white_border > 0 {
        return None;
    }
    let inner: Vec<bool> = (0..means.len())
        .filter(|&k| !on_border(k))
        .map(|k| means[k] > threshold)
        .collect();
    let (id, turn) = dictionary.identify(&inner)?;
    // Turning the read cells clockwise `turn` times brings them upright: the printed
    // marker's first corner is the read grid's corner `turn` places before.
    let corners = std::array::from_fn(|i| quad[(i + 4 - turn) % 4]);
    Some(Marker { id, corners })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_tables_are_opencvs_and_a_turned_marker_is_named_with_its_turn() {
        // cv2.aruco.generateImageMarker(DICT_4X4_50, 0, 6)'s inner cells.
        let dict = Dictionary::named("DICT_4X4_50").unwrap();
        let rows = [[1, 0, 1, 1], [0, 1, 0, 1], [0, 0, 1, 1], [0, 0, 1, 0]];
        let printed: Vec<bool> = rows.iter().flatten().map(|&b| b == 1).collect();
        assert_eq!(dict.bits(0).unwrap(), printed);
        assert_eq!(dict.len(), 50);
        assert!(dict.bits(50).is_none());
        for id in [0, 17, 49] {
            let mut read = dict.bits(id).unwrap();
            for turn in 0..4 {
                assert_eq!(dict.identify(&read), Some((id, turn)), "id {id}");
                // Seen turned a quarter anticlockwise more: three clockwise turns.
                read = turn_clockwise(&turn_clockwise(&turn_clockwise(&read, 4), 4), 4);
            }
        }
        // DICT_4X4_50 corrects nothing (60 % of its 1 bit); DICT_6X6_250 two bits.
        assert_eq!(dict.correction(), 0);
        let six = Dictionary::named("DICT_6X6_250").unwrap();
        let mut read = six.bits(123).unwrap();
        read[7] = !read[7];
        read[20] = !read[20];
        assert_eq!(six.identify(&read), Some((123, 0)));
    }
}
