//! Circle grids, OpenCV's symmetric pattern: dark dots on white, their centres on a
//! `cols × rows` square grid of pitch `square_mm` (dot (c, r) at (c, r)·pitch in the
//! board's plane, row-major, as [`super::calibrate::board_points`]).
//!
//! The dots are the dark connected regions below an Otsu threshold that are ellipses
//! (their area within 15 % of the ellipse their second moments describe) and of one
//! size with the others. Each centre is the grey-level centroid of its dot, weighted
//! by how dark each pixel is between the white around it and the dot's black: the
//! centre of the imaged ellipse. That is not the image of the circle's centre — under
//! perspective the two differ by a bias that grows with the tilt and the dot's size
//! (the tests measure it) — and `calibrate` takes the points as they are.
//!
//! The order comes from the dots' convex hull: the quadrilateral of its largest area
//! gives the grid's four corner dots, a homography maps the image onto grid
//! coordinates, and every dot must fall within 0.3 pitch of a grid point of its own.
//! Of the labellings the grid allows, the one is taken that keeps the board's
//! handedness (its x and y axes turn like the image's u and v) with dot 0 the corner
//! nearest the image's origin; a half turn gives the same picture, so a stereo pair
//! is made consistent afterwards, as for symmetric chessboards.
//!
//! Written here rather than bound to OpenCV (`findCirclesGrid`), which
//! `scripts/circles_opencv.py` compares against.

use nalgebra::{Matrix3, Vector2};

use super::chessboard::BoardSize;
use crate::imgproc::ImageView;

/// A dark region: its label, pixel count, sums of x, y, x², y², xy and its bounding
/// box.
#[derive(Debug, Clone, Copy, Default)]
struct Blob {
    label: u32,
    area: f64,
    sums: [f64; 5],
    min: (usize, usize),
    max: (usize, usize),
}

impl Blob {
    fn centroid(&self) -> Vector2<f64> {
        Vector2::new(self.sums[0], self.sums[1]) / self.area
    }

    /// Area over that of the ellipse of the same second moments (1 for an ellipse).
    fn ellipse_fill(&self) -> f64 {
        let c = self.centroid();
        let sxx = self.sums[2] / self.area - c.x * c.x + 1.0 / 12.0;
        let syy = self.sums[3] / self.area - c.y * c.y + 1.0 / 12.0;
        let sxy = self.sums[4] / self.area - c.x * c.y;
        let det = sxx * syy - sxy * sxy;
        self.area / (4.0 * std::f64::consts::PI * det.max(1e-12).sqrt())
    }
}

/// The dot centres of a `size` circle grid (px, row-major), or None when the image
/// does not show the whole grid.
pub fn detect_circle_grid(img: &ImageView, size: BoardSize) -> Option<Vec<Vector2<f64>>> {
    let threshold = otsu(img)?;
    let (blobs, labels) = dark_regions(img, threshold);
    let mut blobs: Vec<Blob> = blobs
        .into_iter()
        .filter(|b| b.area >= 12.0 && (0.85..=1.15).contains(&b.ellipse_fill()))
        .collect();
    let n = size.corners();
    if blobs.len() < n {
        return None;
    }
    // The grid's dots are the n of most similar size.
    blobs.sort_by(|a, b| a.area.total_cmp(&b.area));
    let best = (0..=blobs.len() - n)
        .min_by(|&i, &j| {
            let spread = |k: usize| blobs[k + n - 1].area / blobs[k].area;
            spread(i).total_cmp(&spread(j))
        })
        .unwrap_or(0);
    let dots = &blobs[best..best + n];
    if dots[n - 1].area / dots[0].area > 6.0 {
        return None;
    }
    let centres: Vec<Vector2<f64>> = dots
        .iter()
        .map(|b| refined_centre(img, &labels, b, threshold))
        .collect();
    let order = grid_order(&centres, size)?;
    Some(order.into_iter().map(|k| centres[k]).collect())
}

/// Otsu's threshold of the image's grey levels (256 bins over its range).
fn otsu(img: &ImageView) -> Option<f32> {
    let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
    for y in 0..img.height() {
        for &v in img.row(y) {
            lo = lo.min(v);
            hi = hi.max(v);
        }
    }
    if !(hi > lo) {
        return None;
    }
    let bin = |v: f32| (((v - lo) / (hi - lo)) * 255.0).round() as usize;
    let mut histogram = [0.0f64; 256];
    for y in 0..img.height() {
        for &v in img.row(y) {
            histogram[bin(v)] += 1.0;
        }
    }
    let total: f64 = histogram.iter().sum();
    let sum: f64 = histogram
        .iter()
        .enumerate()
        .map(|(k, h)| k as f64 * h)
        .sum();
    let (mut below, mut below_sum, mut best, mut best_k) = (0.0, 0.0, -1.0, 0);
    for (k, h) in histogram.iter().enumerate() {
        below += h;
        below_sum += k as f64 * h;
        let above = total - below;
        if below == 0.0 || above == 0.0 {
            continue;
        }
        let (m0, m1) = (below_sum / below, (sum - below_sum) / above);
        let between = below * above * (m0 - m1) * (m0 - m1);
        if between > best {
            best = between;
            best_k = k;
        }
    }
    Some(lo + (best_k as f32 + 0.5) / 255.0 * (hi - lo))
}

/// No region: a pixel of the label map at or above the threshold.
const NO_REGION: u32 = u32::MAX;

/// The 4-connected regions darker than `threshold` that touch no image edge, and the
/// map of every dark pixel's region (its index in the regions found, edge-touching
/// ones included, [`NO_REGION`] for the others).
fn dark_regions(img: &ImageView, threshold: f32) -> (Vec<Blob>, Vec<u32>) {
    let (w, h) = (img.width(), img.height());
    let mut labels = vec![NO_REGION; w * h];
    let mut stack = Vec::new();
    let mut blobs = Vec::new();
    let mut label = 0u32;
    for y0 in 0..h {
        for x0 in 0..w {
            if labels[y0 * w + x0] != NO_REGION || img.get(x0, y0) >= threshold {
                continue;
            }
            let mut blob = Blob {
                min: (x0, y0),
                max: (x0, y0),
                label,
                ..Blob::default()
            };
            let mut edge = false;
            labels[y0 * w + x0] = label;
            stack.push((x0, y0));
            while let Some((x, y)) = stack.pop() {
                let (fx, fy) = (x as f64, y as f64);
                blob.area += 1.0;
                blob.sums[0] += fx;
                blob.sums[1] += fy;
                blob.sums[2] += fx * fx;
                blob.sums[3] += fy * fy;
                blob.sums[4] += fx * fy;
                blob.min = (blob.min.0.min(x), blob.min.1.min(y));
                blob.max = (blob.max.0.max(x), blob.max.1.max(y));
                edge |= x == 0 || y == 0 || x + 1 == w || y + 1 == h;
                let neighbours = [
                    (x.wrapping_sub(1), y),
                    (x + 1, y),
                    (x, y.wrapping_sub(1)),
                    (x, y + 1),
                ];
                for (nx, ny) in neighbours {
                    if nx < w
                        && ny < h
                        && labels[ny * w + nx] == NO_REGION
                        && img.get(nx, ny) < threshold
                    {
                        labels[ny * w + nx] = label;
                        stack.push((nx, ny));
                    }
                }
            }
            if !edge {
                blobs.push(blob);
            }
            label += 1;
        }
    }
    (blobs, labels)
}

/// How far beyond its dark pixels a dot's rim is taken (px): the blurred edge.
const RIM_PX: usize = 2;

/// The grey-level centroid of a dot: over its dark pixels and the lighter ones within
/// [`RIM_PX`] of them that belong to no other dark region (a neighbouring dot, the
/// background beyond the board), each weighted by its darkness between the white
/// around the dot (the brightest tenth of its box) and its black (the darkest tenth),
/// 0 at white and 1 at black.
fn refined_centre(img: &ImageView, labels: &[u32], blob: &Blob, threshold: f32) -> Vector2<f64> {
    let w = img.width();
    let pad = RIM_PX + 1;
    let x0 = blob.min.0.saturating_sub(pad);
    let y0 = blob.min.1.saturating_sub(pad);
    let x1 = (blob.max.0 + pad).min(w - 1);
    let y1 = (blob.max.1 + pad).min(img.height() - 1);
    let mine = |x: usize, y: usize| labels[y * w + x] == blob.label;
    let in_rim = |x: usize, y: usize| {
        labels[y * w + x] == NO_REGION
            && (y.saturating_sub(RIM_PX)..=(y + RIM_PX).min(y1))
                .any(|yy| (x.saturating_sub(RIM_PX)..=(x + RIM_PX).min(x1)).any(|xx| mine(xx, yy)))
    };
    let mut values: Vec<f32> = (y0..=y1)
        .flat_map(|y| (x0..=x1).map(move |x| (x, y)))
        .map(|(x, y)| img.get(x, y))
        .collect();
    values.sort_by(f32::total_cmp);
    let tenth = (values.len() / 10).max(1);
    let black = values[..tenth].iter().sum::<f32>() / tenth as f32;
    let white = values[values.len() - tenth..].iter().sum::<f32>() / tenth as f32;
    if !(white > threshold && threshold > black) {
        return blob.centroid();
    }
    let (mut sum, mut sx, mut sy) = (0.0, 0.0, 0.0);
    for y in y0..=y1 {
        for x in x0..=x1 {
            if !(mine(x, y) || in_rim(x, y)) {
                continue;
            }
            let weight = (((white - img.get(x, y)) / (white - black)).clamp(0.0, 1.0)) as f64;
            sum += weight;
            sx += weight * x as f64;
            sy += weight * y as f64;
        }
    }
    if sum > 0.0 {
        Vector2::new(sx / sum, sy / sum)
    } else {
        blob.centroid()
    }
}

/// The order of `centres` on the grid (`order[k]`: the centre of dot k, row-major), or
/// None when they do not form the grid.
fn grid_order(centres: &[Vector2<f64>], size: BoardSize) -> Option<Vec<usize>> {
    let hull = convex_hull(centres);
    let corners = largest_quadrilateral(centres, &hull)?;
    let (cols, rows) = (size.cols as f64 - 1.0, size.rows as f64 - 1.0);
    let mut best: Option<(f64, Vec<usize>)> = None;
    // The quadrilateral's corners in hull order (counter-clockwise on screen, with v
    // down: the board's x then y turn the same way as u then v) taken from each start,
    // the first edge along the columns or (for a square grid's other labelling) rows.
    for start in 0..4 {
        for along_rows in [false, true] {
            let grid = if along_rows {
                [(0.0, 0.0), (0.0, rows), (cols, rows), (cols, 0.0)]
            } else {
                [(0.0, 0.0), (cols, 0.0), (cols, rows), (0.0, rows)]
            };
            let src: Vec<Vector2<f64>> =
                (0..4).map(|k| centres[corners[(start + k) % 4]]).collect();
            let dst: Vec<Vector2<f64>> = grid.iter().map(|&(x, y)| Vector2::new(x, y)).collect();
            let Ok(h) = crate::geometry::homography(&src, &dst) else {
                continue;
            };
            let Some(order) = assign(centres, &h, size) else {
                continue;
            };
            let first = centres[order[0]];
            let key = first.x + first.y;
            if best.as_ref().is_none_or(|(k, _)| key < *k) {
                best = Some((key, order));
            }
        }
    }
    best.map(|(_, order)| order)
}

/// Every centre mapped through `h` onto grid coordinates, each within 0.3 of a grid
/// point no other takes; the board's axes must turn like the image's.
fn assign(centres: &[Vector2<f64>], h: &Matrix3<f64>, size: BoardSize) -> Option<Vec<usize>> {
    let mut order = vec![usize::MAX; size.corners()];
    for (k, p) in centres.iter().enumerate() {
        let g = crate::geometry::apply_h(h, p);
        let (c, r) = (g.x.round(), g.y.round());
        if (g - Vector2::new(c, r)).norm() > 0.3
            || c < 0.0
            || r < 0.0
            || c >= size.cols as f64
            || r >= size.rows as f64
        {
            return None;
        }
        let slot = &mut order[r as usize * size.cols + c as usize];
        if *slot != usize::MAX {
            return None;
        }
        *slot = k;
    }
    // Handedness: x (along the columns) then y (along the rows) turn as u then v.
    let origin = centres[order[0]];
    let x = centres[order[size.cols - 1]] - origin;
    let y = centres[order[(size.rows - 1) * size.cols]] - origin;
    (x.x * y.y - x.y * y.x > 0.0).then_some(order)
}

/// The indices of the convex hull's vertices, counter-clockwise (Andrew's chain).
fn convex_hull(points: &[Vector2<f64>]) -> Vec<usize> {
    let mut idx: Vec<usize> = (0..points.len()).collect();
    idx.sort_by(|&a, &b| {
        (points[a].x, points[a].y)
            .partial_cmp(&(points[b].x, points[b].y))
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    let cross = |o: usize, a: usize, b: usize| {
        let (oa, ob) = (points[a] - points[o], points[b] - points[o]);
        oa.x * ob.y - oa.y * ob.x
    };
    let mut hull: Vec<usize> = Vec::with_capacity(2 * idx.len());
    for pass in 0..2 {
        let start = hull.len();
        let order: Box<dyn Iterator<Item = &usize>> = if pass == 0 {
            Box::new(idx.iter())
        } else {
            Box::new(idx.iter().rev())
        };
        for &p in order {
            while hull.len() >= start + 2
                && cross(hull[hull.len() - 2], hull[hull.len() - 1], p) <= 0.0
            {
                hull.pop();
            }
            hull.push(p);
        }
        hull.pop();
    }
    hull
}

/// The four hull vertices spanning the largest quadrilateral, in hull order.
fn largest_quadrilateral(points: &[Vector2<f64>], hull: &[usize]) -> Option<[usize; 4]> {
    let n = hull.len();
    if n < 4 {
        return None;
    }
    let area = |q: [usize; 4]| {
        let p: Vec<Vector2<f64>> = q.iter().map(|&k| points[k]).collect();
        let twice: f64 = (0..4)
            .map(|i| {
                let (a, b) = (p[i], p[(i + 1) % 4]);
                a.x * b.y - a.y * b.x
            })
            .sum();
        twice.abs() / 2.0
    };
    let mut best = (0.0, [0; 4]);
    for a in 0..n {
        for b in a + 1..n {
            for c in b + 1..n {
                for d in c + 1..n {
                    let q = [hull[a], hull[b], hull[c], hull[d]];
                    let s = area(q);
                    if s > best.0 {
                        best = (s, q);
                    }
                }
            }
        }
    }
    (best.0 > 0.0).then_some(best.1)
}
