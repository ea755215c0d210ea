//! Circle grids: dark dots on white, OpenCV's two patterns. Symmetric
//! (`circles:COLSxROWS`): the centres on a `cols × rows` square grid of pitch
//! `square_mm`, dot (c, r) at (c, r)·pitch. Asymmetric (`acircles:COLSxROWS`): `cols`
//! dots per row two pitches apart, every odd row shifted by one pitch, dot (c, r) at
//! (2c + r mod 2, r)·pitch — OpenCV's object points for `CALIB_CB_ASYMMETRIC_GRID`.
//! Both row-major, as [`Board::points_mm`].
//!
//! The dots are the dark connected regions below an Otsu threshold (from a sample of
//! about 250,000 pixels; the regions as runs of each row joined by union-find, one
//! comparison per pixel: 9 ms on a 2448 × 2048 view here) that are ellipses
//! (their area within 15 % of the ellipse their second moments describe) and of one
//! size with the others. Each centre is the grey-level centroid of its dot, weighted
//! by how dark each pixel is between the white around it and the dot's black: the
//! centre of the imaged ellipse. That is not the image of the circle's centre — under
//! perspective the two differ by a bias that grows with the tilt and the dot's size
//! (the tests measure it) — and `calibrate` takes the points as they are.
//!
//! The order comes from the dots' convex hull: the quadrilateral of its largest area
//! is matched to four vertices of the lattice's own hull (the grid's corners; an
//! asymmetric grid's hull has six), a homography maps the image onto lattice
//! coordinates, is refitted to every dot, and every dot must fall within 0.3 pitch
//! of a lattice point of its own. Of the labellings the grid allows, the one is taken
//! that keeps the board's handedness (its x and y axes turn like the image's u and
//! v) with dot 0 the corner nearest the image's origin. A symmetric grid, or an
//! asymmetric one of an even row count, gives the same picture after a half turn, so
//! a stereo pair is made consistent afterwards, as for symmetric chessboards; an
//! asymmetric grid of an odd row count (OpenCV's 4 × 11) has one labelling.
//!
//! Written here rather than bound to OpenCV (`findCirclesGrid`), which
//! `scripts/circles_opencv.py` compares against.

use std::collections::HashMap;

use nalgebra::{Matrix3, Vector2};
use rayon::prelude::*;

use super::regions::{Blob, DarkRuns, NO_REGION, convex_hull, dark_regions, largest_quadrilateral};

use super::chessboard::Board;
use crate::imgproc::ImageView;

/// A dot seen in an image: the centre of its imaged ellipse and its area.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SeenDot {
    /// The grey-level centroid (px).
    pub centre_px: Vector2<f64>,
    /// Its area (px²): the sum of its pixels' darkness weights (those of the
    /// centroid), which blur and the threshold do not change.
    pub area_px: f64,
}

/// The dot centres of a circle grid, symmetric or asymmetric (px, in the order of
/// [`Board::points_mm`]), or None when the image does not show the whole grid.
pub fn detect_circle_grid(img: &ImageView, board: &Board) -> Option<Vec<Vector2<f64>>> {
    detect_circle_grid_dots(img, board).map(|dots| dots.into_iter().map(|d| d.centre_px).collect())
}

/// The dots of a circle grid with their areas, as [`detect_circle_grid`].
pub fn detect_circle_grid_dots(img: &ImageView, board: &Board) -> Option<Vec<SeenDot>> {
    let threshold = otsu(img)?;
    let (blobs, runs) = dark_regions(img, threshold);
    let mut blobs: Vec<Blob> = blobs
        .into_iter()
        .filter(|b| b.area >= 12.0 && b.is_elliptic())
        .collect();
    let n = board.size.corners();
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
    // A view tilted to 70° shows its near dots 6–7 times the area of its far ones.
    if dots[n - 1].area / dots[0].area > 12.0 {
        return None;
    }
    let seen: Vec<SeenDot> = dots
        .par_iter()
        .map(|b| refined_centre(img, &runs, b, threshold))
        .collect();
    let centres: Vec<Vector2<f64>> = seen.iter().map(|d| d.centre_px).collect();
    let order = grid_order(&centres, &board.lattice())?;
    Some(order.into_iter().map(|k| seen[k]).collect())
}

/// Otsu's threshold of the image's grey levels (256 bins over their range), from
/// every `step`-th pixel of every `step`-th row: about 250,000 of them.
pub(super) fn otsu(img: &ImageView) -> Option<f32> {
    let pixels = img.width() * img.height();
    let step = ((pixels as f64 / 250_000.0).sqrt() as usize).max(1);
    let sample = || {
        (0..img.height())
            .step_by(step)
            .flat_map(move |y| img.row(y).iter().step_by(step).copied())
    };
    let (lo, hi) = sample().fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), v| {
        (lo.min(v), hi.max(v))
    });
    if !(hi > lo) {
        return None;
    }
    let bin = |v: f32| (((v - lo) / (hi - lo)) * 255.0).round() as usize;
    let mut histogram = [0.0f64; 256];
    for v in sample() {
        histogram[bin(v)] += 1.0;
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

/// How far beyond its dark pixels a dot's rim is taken (px): the blurred edge.
const RIM_PX: usize = 2;

/// The grey-level centroid of a dot: over its dark pixels and the lighter ones within
/// [`RIM_PX`] of them that belong to no other dark region (a neighbouring dot, the
/// background beyond the board), each weighted by its darkness between the white
/// around the dot and its black (the darkest tenth of its box), 0 at white and 1 at
/// black. The white is the plane fitted to the light pixels of its box beyond every
/// region's rim (the brightest tenth where they are too few): under uneven light one side of a
/// dot's ground is darker than the other, and a single white would weigh it in.
/// Its area is the sum of those weights (px²; the thresholded pixels' count where no
/// contrast shows).
pub(super) fn refined_centre(
    img: &ImageView,
    runs: &DarkRuns,
    blob: &Blob,
    threshold: f32,
) -> SeenDot {
    let unrefined = SeenDot {
        centre_px: blob.centroid(),
        area_px: blob.area,
    };
    let pad = RIM_PX + 1;
    let x0 = blob.min.0.saturating_sub(pad);
    let y0 = blob.min.1.saturating_sub(pad);
    let x1 = (blob.max.0 + pad).min(img.width() - 1);
    let y1 = (blob.max.1 + pad).min(img.height() - 1);
    let labels = runs.window((x0, y0), (x1, y1));
    let (w, h) = (x1 - x0 + 1, y1 - y0 + 1);
    let mine_mask: Vec<bool> = labels.iter().map(|&l| l == blob.label).collect();
    let any_mask: Vec<bool> = labels.iter().map(|&l| l != NO_REGION).collect();
    // Within RIM_PX of this dot's pixels, and of any region's.
    let (near_mine, near_any) = (dilated(&mine_mask, w, h), dilated(&any_mask, w, h));
    let at = |x: usize, y: usize| (y - y0) * w + x - x0;
    let mine = |x: usize, y: usize| mine_mask[at(x, y)];
    let in_rim = |x: usize, y: usize| labels[at(x, y)] == NO_REGION && near_mine[at(x, y)];
    let mut values: Vec<f32> = (y0..=y1)
        .flat_map(|y| (x0..=x1).map(move |x| (x, y)))
        .map(|(x, y)| img.get(x, y))
        .collect();
    values.sort_by(f32::total_cmp);
    let tenth = (values.len() / 10).max(1);
    let black = values[..tenth].iter().sum::<f32>() / tenth as f32;
    let white = values[values.len() - tenth..].iter().sum::<f32>() / tenth as f32;
    if !(white > threshold && threshold > black) {
        return unrefined;
    }
    // Ground: no region's pixel, nor within a rim of one (this dot's or another's).
    let near_region = |x: usize, y: usize| near_any[at(x, y)];
    let ground = ground_plane(img, (x0, y0), (x1, y1), threshold, near_region)
        .filter(|(_, rms)| *rms < GROUND_FIT * (white - black))
        .map(|(plane, _)| plane);
    let white_at = |x: usize, y: usize| ground.as_ref().map_or(white, |g| g(x, y).max(threshold));
    let (mut sum, mut sx, mut sy) = (0.0, 0.0, 0.0);
    for y in y0..=y1 {
        for x in x0..=x1 {
            if !(mine(x, y) || in_rim(x, y)) {
                continue;
            }
            let white = white_at(x, y);
            let weight = (((white - img.get(x, y)) / (white - black)).clamp(0.0, 1.0)) as f64;
            sum += weight;
            sx += weight * x as f64;
            sy += weight * y as f64;
        }
    }
    if sum > 0.0 {
        SeenDot {
            centre_px: Vector2::new(sx / sum, sy / sum),
            area_px: sum,
        }
    } else {
        unrefined
    }
}

/// `mask` (w × h, row-major) grown by [`RIM_PX`] each way (a square), in two
/// one-dimensional passes.
fn dilated(mask: &[bool], w: usize, h: usize) -> Vec<bool> {
    let mut rows = vec![false; w * h];
    for y in 0..h {
        let line = &mask[y * w..(y + 1) * w];
        for x in 0..w {
            let (a, b) = (x.saturating_sub(RIM_PX), (x + RIM_PX).min(w - 1));
            rows[y * w + x] = line[a..=b].iter().any(|&m| m);
        }
    }
    let mut out = vec![false; w * h];
    for y in 0..h {
        let (a, b) = (y.saturating_sub(RIM_PX), (y + RIM_PX).min(h - 1));
        for x in 0..w {
            out[y * w + x] = (a..=b).any(|yy| rows[yy * w + x]);
        }
    }
    out
}

/// Fewest light pixels a ground plane is fitted to.
const GROUND_PIXELS: usize = 12;

/// Largest RMS misfit of a ground plane, in the dot's contrast: ground that is not a
/// plane (the board's edge, a neighbour's blur) is not lighting, and the brightest
/// tenth serves instead.
const GROUND_FIT: f32 = 0.04;

/// The plane v = a + b·(x − x0) + c·(y − y0) fitted to the pixels of box (x0, y0) …
/// (x1, y1) lighter than `threshold` and not `skipped`, and its RMS misfit (grey
/// levels); None when they are fewer than [`GROUND_PIXELS`], or than a quarter of
/// that in a quarter of the box.
fn ground_plane(
    img: &ImageView,
    (x0, y0): (usize, usize),
    (x1, y1): (usize, usize),
    threshold: f32,
    skipped: impl Fn(usize, usize) -> bool,
) -> Option<(impl Fn(usize, usize) -> f32, f32)> {
    let mut normal = nalgebra::Matrix3::<f64>::zeros();
    let mut rhs = nalgebra::Vector3::<f64>::zeros();
    let mut count = 0;
    // Ground pixels per quarter of the box: a plane extrapolated over a quarter with
    // none tilts with the noise.
    let mut quarters = [0usize; 4];
    let (mx, my) = ((x0 + x1) / 2, (y0 + y1) / 2);
    for y in y0..=y1 {
        for x in x0..=x1 {
            let v = img.get(x, y);
            if v <= threshold || skipped(x, y) {
                continue;
            }
            let q = nalgebra::Vector3::new(1.0, (x - x0) as f64, (y - y0) as f64);
            normal += q * q.transpose();
            rhs += q * v as f64;
            count += 1;
            quarters[usize::from(x > mx) + 2 * usize::from(y > my)] += 1;
        }
    }
    if count < GROUND_PIXELS || quarters.iter().any(|&n| n < GROUND_PIXELS / 4) {
        return None;
    }
    let p = normal.try_inverse()? * rhs;
    if !p.iter().all(|v| v.is_finite()) {
        return None;
    }
    let plane =
        move |x: usize, y: usize| (p.x + p.y * (x - x0) as f64 + p.z * (y - y0) as f64) as f32;
    let mut squares = 0.0f64;
    for y in y0..=y1 {
        for x in x0..=x1 {
            let v = img.get(x, y);
            if v > threshold && !skipped(x, y) {
                squares += ((v - plane(x, y)) as f64).powi(2);
            }
        }
    }
    Some((plane, (squares / count as f64).sqrt() as f32))
}

/// The order of `centres` on the board's `lattice` (`order[k]`: the centre of point
/// k), or None when they do not form it. The image hull's largest quadrilateral is
/// matched to every four vertices of the lattice's own hull in the same turning
/// order; a match holds when the homography of those four, refitted to every dot,
/// puts each dot within 0.3 squares of a lattice point of its own.
fn grid_order(centres: &[Vector2<f64>], lattice: &[(i32, i32)]) -> Option<Vec<usize>> {
    let ideal: Vec<Vector2<f64>> = lattice
        .iter()
        .map(|&(x, y)| Vector2::new(x as f64, y as f64))
        .collect();
    let slots: HashMap<(i32, i32), usize> =
        lattice.iter().enumerate().map(|(k, &p)| (p, k)).collect();
    let ideal_hull = convex_hull(&ideal);
    let corners = largest_quadrilateral(centres, &convex_hull(centres))?;
    let src: Vec<Vector2<f64>> = corners.iter().map(|&k| centres[k]).collect();
    let m = ideal_hull.len();
    let mut best: Option<(f64, Vec<usize>)> = None;
    for a in 0..m {
        for b in a + 1..m {
            for c in b + 1..m {
                for d in c + 1..m {
                    let four = [a, b, c, d].map(|k| ideal[ideal_hull[k]]);
                    for turn in 0..4 {
                        let dst: Vec<Vector2<f64>> = (0..4).map(|k| four[(turn + k) % 4]).collect();
                        let Some(order) = matched_order(centres, &src, &dst, &ideal, &slots) else {
                            continue;
                        };
                        let first = centres[order[0]];
                        let key = first.x + first.y;
                        if best.as_ref().is_none_or(|(k, _)| key < *k) {
                            best = Some((key, order));
                        }
                    }
                }
            }
        }
    }
    best.map(|(_, order)| order)
}

/// The order of `centres` on the lattice when the homography taking `src` (px) to
/// `dst` (squares) holds: every centre within 0.45 squares of a lattice point of
/// its own, then, through the homography of all of them, within 0.3; the board's
/// axes turning like the image's.
fn matched_order(
    centres: &[Vector2<f64>],
    src: &[Vector2<f64>],
    dst: &[Vector2<f64>],
    ideal: &[Vector2<f64>],
    slots: &HashMap<(i32, i32), usize>,
) -> Option<Vec<usize>> {
    let h = crate::geometry::homography(src, dst).ok()?;
    let coarse = assign(centres, &h, slots, 0.45)?;
    let refit = crate::geometry::homography(
        centres,
        &coarse.iter().map(|&s| ideal[s]).collect::<Vec<_>>(),
    )
    .ok()?;
    let fine = assign(centres, &refit, slots, 0.3)?;
    let mut order = vec![usize::MAX; ideal.len()];
    for (k, &slot) in fine.iter().enumerate() {
        order[slot] = k;
    }
    // Handedness: the lattice's x then y axes turn as u then v (a board seen from its
    // front), from its three points of the widest triangle at its hull.
    let signed = |p: [Vector2<f64>; 3]| {
        let (e, f) = (p[1] - p[0], p[2] - p[0]);
        e.x * f.y - e.y * f.x
    };
    let (i, j, k) = widest_triangle(ideal);
    let ideal_turn = signed([ideal[i], ideal[j], ideal[k]]);
    let image_turn = signed([centres[order[i]], centres[order[j]], centres[order[k]]]);
    (ideal_turn * image_turn > 0.0).then_some(order)
}

/// Every centre's lattice slot through `h` (px to squares): each within `tolerance`
/// squares of a lattice point no other takes.
fn assign(
    centres: &[Vector2<f64>],
    h: &Matrix3<f64>,
    slots: &HashMap<(i32, i32), usize>,
    tolerance: f64,
) -> Option<Vec<usize>> {
    let mut taken = vec![false; slots.len()];
    centres
        .iter()
        .map(|p| {
            let g = crate::geometry::apply_h(h, p);
            let (x, y) = (g.x.round(), g.y.round());
            if (g - Vector2::new(x, y)).norm() > tolerance {
                return None;
            }
            let slot = *slots.get(&(x as i32, y as i32))?;
            (!std::mem::replace(&mut taken[slot], true)).then_some(slot)
        })
        .collect()
}

/// The first, middle and last points of `points`' hull: a triangle of positive area
/// for any lattice of two rows and two columns or more.
fn widest_triangle(points: &[Vector2<f64>]) -> (usize, usize, usize) {
    let hull = convex_hull(points);
    (hull[0], hull[hull.len() / 2], hull[hull.len() - 1])
}
