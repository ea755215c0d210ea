//! Dot plates of the stereo-DIC tools (VIC-3D, DICe): dots on a square grid of pitch
//! `square_mm`, black on white or white on black, three of them hollow ("donuts")
//! marking the origin and the x and y axes ([`DonutMarkers`]); the plate may be larger
//! than the view, so a view gives the dots it shows, named by their place on the plate
//! (row-major over all `cols × rows` dots, as [`Board::points_mm`]).
//!
//! The dots are the dark regions below an Otsu threshold (of the image with its uneven
//! lighting divided out, `imgproc::flat_field`; inverted first for white dots) that
//! are ellipses to within their pixels (`Blob::is_elliptic`) and do not touch
//! the image's edge; a hollow dot is a region whose centre
//! is light and enclosed by it. Each centre is the grey-level centroid of the circle
//! grids' detector (`calib::circles`): for a ring as for a disc, the centre of the
//! imaged ellipse, with the same perspective bias.
//!
//! Labelling. Of every three hollow dots and each way of naming them origin, x and y
//! marker, the axes are walked: from the origin towards each marker, the nearest dot
//! within 12° of the direction that remains, step after step; the walk must reach the
//! marker in exactly `x_marker − 1` (`y_marker − 1`) steps over solid dots (DICe counts
//! the origin and the marker). Either handedness is read: DICe's and VIC-3D's plates
//! put y 90° anticlockwise of x as the camera sees them, OpenCV's boards clockwise (a
//! plane's mirror labelling is the same plane seen from its other side); where both
//! namings hold, as when the markers are equally far from the origin, the clockwise
//! one is kept, so that every camera of a rig names the plate alike. The plate then
//! grows from the two axes: each free grid place beside a labelled one is predicted
//! from the labelled dots within two places of it (their homography when there are six
//! or more, else their affine map: local, so that lens distortion does not matter)
//! and takes the nearest free solid dot within 0.3 of the local pitch whose area is
//! within 2.5× of its neighbours'. Last, every dot further than 0.1 pitch from where
//! its neighbours put it is left out (a dot merged with a speck beside it, or partly
//! covered). The naming that labels most dots is kept. No dot is labelled that this
//! growth did not reach: spots, glints and dots off the plate are left out.
//!
//! Written here: no crate reads these plates, and OpenCV has no detector for them.

use std::collections::{HashMap, HashSet, VecDeque};

use nalgebra::{Matrix3, Vector2, Vector3};
use rayon::prelude::*;

use super::board::{Board, BoardKind, DonutMarkers};
use super::circles::{SeenDot, otsu, refined_centre};
use super::regions::{Blob, DarkRuns, NO_REGION, dark_regions};
use crate::geometry::homography;
use crate::imgproc::{GrayImage, ImageView, flat_field::Lighting, sample::bilinear};

/// A dot: its centre (px), its area (px²: its region's pixels), its area as its grey
/// levels weigh it (px², [`SeenDot::area_px`]) and whether it is hollow.
#[derive(Debug, Clone, Copy)]
struct Dot {
    centre: Vector2<f64>,
    area: f64,
    ink_area: f64,
    hollow: bool,
}

/// Most hollow dots considered (every three of them are tried).
const MAX_HOLLOW: usize = 12;

/// Largest angle between a walk's step and the direction to its marker (degrees).
const WALK_ANGLE_DEG: f64 = 12.0;

/// Farthest a dot may lie from its predicted place, in local pitches.
const MATCH_PITCHES: f64 = 0.3;

/// The dots of the plate `board` seen in `img`: (dot index, row-major over the plate;
/// the dot), ordered by index; empty when the three markers are not all seen or the
/// board is not a dot plate.
pub fn detect_dot_grid(img: &ImageView, board: &Board) -> Vec<(usize, SeenDot)> {
    let BoardKind::DonutDots(markers) = board.kind else {
        return Vec::new();
    };
    if markers.problem(board.size).is_some() {
        return Vec::new();
    }
    let inverted = markers.white_on_black.then(|| inverted(img));
    let img = inverted.as_ref().map_or(*img, |i| i.view());
    let Some(dots) = find_dots(&img) else {
        return Vec::new();
    };
    let index = SpatialIndex::new(&dots);
    let hollow = marker_candidates(&dots);
    if hollow.len() < 3 || hollow.len() > MAX_HOLLOW {
        return Vec::new();
    }
    // The labelling with most dots; of two alike, the clockwise one.
    let mut best: (usize, bool, HashMap<(i32, i32), usize>) = (0, false, HashMap::new());
    for a in 0..hollow.len() {
        for b in 0..hollow.len() {
            for c in 0..hollow.len() {
                if a == b || b == c || a == c {
                    continue;
                }
                let named = [hollow[a], hollow[b], hollow[c]];
                let clockwise = clockwise(&dots, named);
                if let Some(grid) = label(&dots, &index, named, &markers, board)
                    && (grid.len(), clockwise) > (best.0, best.1)
                {
                    best = (grid.len(), clockwise, grid);
                }
            }
        }
    }
    let best = best.2;
    let cols = board.size.cols;
    let mut out: Vec<(usize, SeenDot)> = best
        .into_iter()
        .map(|((c, r), k)| {
            let dot = SeenDot {
                centre_px: dots[k].centre,
                area_px: dots[k].ink_area,
            };
            (r as usize * cols + c as usize, dot)
        })
        .collect();
    out.sort_by_key(|p| p.0);
    out
}

/// Least and most area of a hollow dot, in the solid dots' typical area: a ring whose
/// hole is half its diameter covers 0.75 of a dot, and a view tilted to 60° images its
/// far dots at a third of its near ones' area; a photo's grain regions are a few
/// hundredths of a dot.
const HOLLOW_AREA: std::ops::RangeInclusive<f64> = 0.1..=4.0;

/// The hollow dots that may be markers: those of about a solid dot's area (a real
/// photo's grain and shading give small hollow-looking regions by the dozen).
fn marker_candidates(dots: &[Dot]) -> Vec<usize> {
    let Some(typical) = typical_area(dots) else {
        return Vec::new();
    };
    (0..dots.len())
        .filter(|&k| dots[k].hollow && HOLLOW_AREA.contains(&(dots[k].area / typical)))
        .collect()
}

/// The area (px²) of the plate's solid dots: the area-weighted median of the solid
/// regions, so that specks, however many, do not count for their number. None
/// without a solid region.
fn typical_area(dots: &[Dot]) -> Option<f64> {
    let mut solid: Vec<f64> = dots.iter().filter(|d| !d.hollow).map(|d| d.area).collect();
    solid.sort_by(f64::total_cmp);
    let half = solid.iter().sum::<f64>() / 2.0;
    let mut below = 0.0;
    solid.into_iter().find(|&a| {
        below += a;
        below >= half
    })
}

/// The image with dark and light swapped (about the mean of its extremes).
fn inverted(img: &ImageView) -> GrayImage {
    let (mut lo, mut hi) = (f32::MAX, f32::MIN);
    for y in 0..img.height() {
        for &v in img.row(y) {
            lo = lo.min(v);
            hi = hi.max(v);
        }
    }
    GrayImage::from_fn(img.width(), img.height(), |x, y| lo + hi - img.get(x, y))
}

/// Light brighter than its dimmest by at most this factor is even enough for one
/// threshold (dots are 5–20 times darker than their ground).
const EVEN_LIGHT: f64 = 1.25;

/// Every dot of the image, solid and hollow, with its refined centre; None when the
/// image has no two grey levels. The regions are those of the image with its lighting
/// made even (where it is not even to within [`EVEN_LIGHT`]); each centre is weighed
/// in the image's own grey levels, against its own ground (`circles::refined_centre`).
fn find_dots(img: &ImageView) -> Option<Vec<Dot>> {
    let lighting = Lighting::of(img)?;
    let flattened = (lighting.spread() > EVEN_LIGHT).then(|| lighting.flatten(img));
    let flat = flattened.as_ref().map_or(*img, |f| f.view());
    let threshold = otsu(&flat)?;
    let (blobs, runs) = dark_regions(&flat, threshold);
    Some(
        blobs
            .par_iter()
            .filter(|b| b.area >= 12.0 && !b.edge)
            .filter_map(|b| {
                let hollow = is_hollow(&runs, b) || light_centre(&flat, b);
                let solid = b.is_elliptic();
                let c = b.centroid();
                let gain = if flattened.is_some() {
                    lighting.gain_at(c.x, c.y)
                } else {
                    1.0
                };
                let local_threshold = threshold / gain;
                (hollow || solid).then(|| {
                    let seen = refined_centre(img, &runs, b, local_threshold);
                    Dot {
                        centre: seen.centre_px,
                        area: b.area,
                        ink_area: seen.area_px,
                        hollow,
                    }
                })
            })
            .collect(),
    )
}

/// Whether a region is a ring: its centroid light, and the region met before its box
/// ends whichever way one goes from there along the rows and columns.
fn is_hollow(runs: &DarkRuns, blob: &Blob) -> bool {
    if blob.ellipse_fill() > 0.9 {
        return false;
    }
    let labels = runs.window(blob.min, blob.max);
    let w = blob.max.0 - blob.min.0 + 1;
    let h = blob.max.1 - blob.min.1 + 1;
    let c = blob.centroid();
    let (cx, cy) = (c.x.round() as i64, c.y.round() as i64);
    let at = |x: i64, y: i64| -> Option<u32> {
        let (dx, dy) = (x - blob.min.0 as i64, y - blob.min.1 as i64);
        (dx >= 0 && dy >= 0 && (dx as usize) < w && (dy as usize) < h)
            .then(|| labels[dy as usize * w + dx as usize])
    };
    if at(cx, cy) != Some(NO_REGION) {
        return false;
    }
    [(1, 0), (-1, 0), (0, 1), (0, -1)].iter().all(|&(dx, dy)| {
        (1..)
            .map(|k| at(cx + k * dx, cy + k * dy))
            .take_while(Option::is_some)
            .any(|l| l == Some(blob.label))
    })
}

/// Whether a small ring, its hole blurred into it below the threshold, shows it in
/// its grey levels: the centroid lighter than the region's darkest by 40 % of the way
/// to the lightest grey around it.
fn light_centre(img: &ImageView, blob: &Blob) -> bool {
    let (x0, y0) = (blob.min.0.saturating_sub(2), blob.min.1.saturating_sub(2));
    let x1 = (blob.max.0 + 2).min(img.width() - 1);
    let y1 = (blob.max.1 + 2).min(img.height() - 1);
    let (mut black, mut white) = (f32::MAX, f32::MIN);
    for y in y0..=y1 {
        for &v in &img.row(y)[x0..=x1] {
            black = black.min(v);
            white = white.max(v);
        }
    }
    let c = blob.centroid();
    bilinear(img, c.x, c.y).is_some_and(|v| white > black && v > black + 0.4 * (white - black))
}

/// Dots by place, for nearest-dot queries.
struct SpatialIndex {
    cell: f64,
    cells: HashMap<(i64, i64), Vec<usize>>,
    centres: Vec<Vector2<f64>>,
}

impl SpatialIndex {
    fn new(dots: &[Dot]) -> Self {
        let cell = 4.0 * typical_area(dots).unwrap_or(16.0).sqrt();
        let mut cells: HashMap<(i64, i64), Vec<usize>> = HashMap::new();
        for (k, d) in dots.iter().enumerate() {
            cells.entry(Self::key(cell, d.centre)).or_default().push(k);
        }
        Self {
            cell,
            cells,
            centres: dots.iter().map(|d| d.centre).collect(),
        }
    }

    fn key(cell: f64, p: Vector2<f64>) -> (i64, i64) {
        ((p.x / cell).floor() as i64, (p.y / cell).floor() as i64)
    }

    /// The dots within `radius` of `p`.
    fn within(&self, p: Vector2<f64>, radius: f64) -> Vec<usize> {
        let (x0, y0) = Self::key(self.cell, p - Vector2::repeat(radius));
        let (x1, y1) = Self::key(self.cell, p + Vector2::repeat(radius));
        let mut out = Vec::new();
        for cy in y0..=y1 {
            for cx in x0..=x1 {
                if let Some(list) = self.cells.get(&(cx, cy)) {
                    out.extend(
                        list.iter()
                            .filter(|&&k| (self.centres[k] - p).norm() <= radius),
                    );
                }
            }
        }
        out
    }
}

/// Whether hollow dots `named` (origin, x and y marker) turn clockwise from x to y
/// in the image (its y axis pointing down).
fn clockwise(dots: &[Dot], [origin, x_end, y_end]: [usize; 3]) -> bool {
    let o = dots[origin].centre;
    let (ex, ey) = (dots[x_end].centre - o, dots[y_end].centre - o);
    ex.x * ey.y - ex.y * ey.x > 0.0
}

/// The plate labelled from hollow dots `named` taken as the origin, x and y markers:
/// grid place (column, row) → dot; None when the naming does not hold.
fn label(
    dots: &[Dot],
    index: &SpatialIndex,
    [origin, x_end, y_end]: [usize; 3],
    markers: &DonutMarkers,
    board: &Board,
) -> Option<HashMap<(i32, i32), usize>> {
    let (x_steps, y_steps) = markers.steps();
    let along_x = walk(dots, index, origin, x_end, x_steps)?;
    let along_y = walk(dots, index, origin, y_end, y_steps)?;
    let (oc, or) = (markers.origin.0 as i32, markers.origin.1 as i32);
    let mut grid: HashMap<(i32, i32), usize> = HashMap::new();
    grid.insert((oc, or), origin);
    for (k, &d) in along_x.iter().enumerate() {
        grid.insert((oc + 1 + k as i32, or), d);
    }
    grid.insert((oc + x_steps as i32, or), x_end);
    for (k, &d) in along_y.iter().enumerate() {
        grid.insert((oc, or + 1 + k as i32), d);
    }
    grid.insert((oc, or + y_steps as i32), y_end);
    grow(dots, index, &mut grid, board);
    prune_inconsistent(dots, &mut grid);
    Some(grid)
}

/// Farthest a dot may lie from where its neighbours put it, in local pitches: the
/// homography of the neighbours within two places predicts a clean dot to 0.015 pitch
/// (median; 0.04 at the 99th percentile, 0.08 at worst, where lens distortion bends
/// the grid: rendered views to 60°); a dot merged with a speck beside it, or partly
/// covered, moves by more.
const NEIGHBOUR_PITCHES: f64 = 0.1;

/// Leaves out every labelled dot (but the markers, which the walks fixed) further
/// than [`NEIGHBOUR_PITCHES`] from where its labelled neighbours within two places
/// put it ([`local_prediction`]).
fn prune_inconsistent(dots: &[Dot], grid: &mut HashMap<(i32, i32), usize>) {
    let off: Vec<(i32, i32)> = grid
        .iter()
        .filter(|&(&place, &k)| {
            if dots[k].hollow {
                return false;
            }
            let support: Vec<((i32, i32), usize)> = neighbours(grid, place);
            local_prediction(&support, dots, place).is_some_and(|(predicted, pitch)| {
                (predicted - dots[k].centre).norm() > NEIGHBOUR_PITCHES * pitch
            })
        })
        .map(|(&place, _)| place)
        .collect();
    for place in off {
        grid.remove(&place);
    }
}

/// The labelled places within two of `place` (not itself) and their dots.
fn neighbours(grid: &HashMap<(i32, i32), usize>, place: (i32, i32)) -> Vec<((i32, i32), usize)> {
    (-2..=2)
        .flat_map(|dr| (-2..=2).map(move |dc| (place.0 + dc, place.1 + dr)))
        .filter(|&p| p != place)
        .filter_map(|p| grid.get(&p).map(|&k| (p, k)))
        .collect()
}

/// The solid dots met walking from dot `from` to dot `to` in `steps` steps (the
/// `steps − 1` between them), or None when the walk does not reach `to` in exactly
/// that many.
fn walk(
    dots: &[Dot],
    index: &SpatialIndex,
    from: usize,
    to: usize,
    steps: usize,
) -> Option<Vec<usize>> {
    let target = dots[to].centre;
    let pitch = (target - dots[from].centre).norm() / steps as f64;
    let cos_limit = WALK_ANGLE_DEG.to_radians().cos();
    let mut at = from;
    let mut between = Vec::with_capacity(steps - 1);
    for step in 1..=steps {
        let here = dots[at].centre;
        let towards = (target - here).normalize();
        let next = index
            .within(here, 1.8 * pitch)
            .into_iter()
            .filter(|&k| k != at)
            .filter(|&k| {
                let d = dots[k].centre - here;
                d.norm() > 0.4 * pitch && d.dot(&towards) >= cos_limit * d.norm()
            })
            .min_by(|&a, &b| {
                (dots[a].centre - here)
                    .norm()
                    .total_cmp(&(dots[b].centre - here).norm())
            })?;
        if step == steps {
            return (next == to).then_some(between);
        }
        if dots[next].hollow {
            return None;
        }
        between.push(next);
        at = next;
    }
    None
}

/// Labels every dot reachable from the labelled ones in `grid` (see the module doc).
fn grow(dots: &[Dot], index: &SpatialIndex, grid: &mut HashMap<(i32, i32), usize>, board: &Board) {
    let (cols, rows) = (board.size.cols as i32, board.size.rows as i32);
    let mut used: HashSet<usize> = grid.values().copied().collect();
    let mut seeds: Vec<(i32, i32)> = grid.keys().copied().collect();
    seeds.sort_unstable();
    let mut queue: VecDeque<(i32, i32)> = seeds.into();
    // A place tried with this many labelled neighbours: tried again only with more.
    let mut tried: HashMap<(i32, i32), usize> = HashMap::new();
    while let Some((c, r)) = queue.pop_front() {
        for place in [(c + 1, r), (c - 1, r), (c, r + 1), (c, r - 1)] {
            if place.0 < 0 || place.1 < 0 || place.0 >= cols || place.1 >= rows {
                continue;
            }
            if grid.contains_key(&place) {
                continue;
            }
            let support = neighbours(grid, place);
            if tried.get(&place).is_some_and(|&n| n >= support.len()) {
                continue;
            }
            tried.insert(place, support.len());
            let Some((predicted, pitch)) = local_prediction(&support, dots, place) else {
                continue;
            };
            let area =
                support.iter().map(|&(_, k)| dots[k].area).sum::<f64>() / support.len() as f64;
            let found = index
                .within(predicted, MATCH_PITCHES * pitch)
                .into_iter()
                .filter(|k| !used.contains(k) && !dots[*k].hollow)
                .filter(|&k| (area / 2.5..=area * 2.5).contains(&dots[k].area))
                .min_by(|&a, &b| {
                    (dots[a].centre - predicted)
                        .norm()
                        .total_cmp(&(dots[b].centre - predicted).norm())
                });
            if let Some(k) = found {
                grid.insert(place, k);
                used.insert(k);
                queue.push_back(place);
            }
        }
    }
}

/// Where grid place `place` images, and the local pitch (px): by the homography of
/// `support` (places and their dots) when it has six or more, else by their affine
/// map; None when the support does not span the plane.
fn local_prediction(
    support: &[((i32, i32), usize)],
    dots: &[Dot],
    place: (i32, i32),
) -> Option<(Vector2<f64>, f64)> {
    if support.len() < 6 {
        return local_affine(support, dots, place);
    }
    let grid: Vec<Vector2<f64>> = support
        .iter()
        .map(|&((c, r), _)| Vector2::new((c - place.0) as f64, (r - place.1) as f64))
        .collect();
    let image: Vec<Vector2<f64>> = support.iter().map(|&(_, k)| dots[k].centre).collect();
    let Ok(h) = homography(&grid, &image) else {
        return local_affine(support, dots, place);
    };
    let at = |x: f64, y: f64| {
        let q = h * Vector3::new(x, y, 1.0);
        Vector2::new(q.x / q.z, q.y / q.z)
    };
    let centre = at(0.0, 0.0);
    let pitch = (at(1.0, 0.0) - centre)
        .norm()
        .min((at(0.0, 1.0) - centre).norm());
    (centre.iter().all(|v| v.is_finite()) && pitch.is_finite()).then_some((centre, pitch))
}

/// Where grid place `place` images by the affine map fitted to `support` (places and
/// their dots), and the map's smaller pitch (px); None when the support does not
/// span the plane.
fn local_affine(
    support: &[((i32, i32), usize)],
    dots: &[Dot],
    place: (i32, i32),
) -> Option<(Vector2<f64>, f64)> {
    if support.len() < 3 {
        return None;
    }
    // Least squares of u = a·c + b·r + t (and v alike), about the place.
    let mut normal = Matrix3::zeros();
    let (mut bu, mut bv) = (Vector3::zeros(), Vector3::zeros());
    for &((c, r), k) in support {
        let q = Vector3::new((c - place.0) as f64, (r - place.1) as f64, 1.0);
        normal += q * q.transpose();
        bu += q * dots[k].centre.x;
        bv += q * dots[k].centre.y;
    }
    let inverse = normal.try_inverse()?;
    let (pu, pv) = (inverse * bu, inverse * bv);
    if !(pu.iter().chain(pv.iter()).all(|v| v.is_finite())) {
        return None;
    }
    let along_c = Vector2::new(pu.x, pv.x).norm();
    let along_r = Vector2::new(pu.y, pv.y).norm();
    Some((Vector2::new(pu.z, pv.z), along_c.min(along_r)))
}
