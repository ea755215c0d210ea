//! The four-corner marker-grid tracker of the multi-camera papers (ARCHITECTURE.md, method
//! 1), step by step: a homography from the nominal grid plane (mm) to the image, from
//! the four clicked corner markers; the image rectified around every nominal marker at
//! `px_per_mm`; normalised cross-correlation with a dot template; candidate peaks;
//! Kuhn–Munkres assignment of candidates to nominal markers with a gate; sub-pixel
//! refinement by the 1-D parabolas through the peak and its neighbours; the position
//! mapped back by the homography; the homography re-estimated from the matched markers
//! for the next frame (unless kept fixed). A marker not found is a missing
//! observation.
//!
//! [`Refinement::Centroid`] replaces the parabola by the background-subtracted
//! intensity centroid of the marker in the original image (no resampling), corrected
//! for the perspective eccentricity — the image of a circle's centre is not the centre
//! of its image ellipse (up to 0.026 px on the synthetic rig) — computed from the
//! local homography. The window, the background ring and the spot check follow the
//! marker's image ellipse: pixels are placed by how far beyond its outline they lie.
//!
//! A bright spot touching a marker pulls its centroid towards it (a 1 px spot at the
//! rim of a 6 px marker by ≈ 0.2 px) while changing its brightness by only a few per
//! cent, too little for the brightness check. So after the centroid, the pixels about
//! the rim are compared with the rim's profile all round: the median of each
//! quarter-pixel band of distance beyond the outline. Beyond half a pixel, a pixel above
//! the profile by a quarter of the marker's contrast is a spot's core, and what stands
//! above it by 3 σ of the background noise pulls the centroid by its weight times its
//! offset over the marker's weight. Under a blur a spot's light also reaches under the
//! rim, where the profile is steep; there the rim itself is fitted: a blurred edge
//! (its place, blur width and contrast fitted to the band medians) laid on the pixels
//! by the centre shift that fits them best, robustly, so that the spot's pixels do not
//! move it. A marker whose pull exceeds `max_spot_shift_px` (0.03 px), with a spot's
//! core beside it, or whose rim's centre lies further than that (and than 3 σ of the
//! fit) from its centroid is reported missing in that frame (counted in the quality
//! table) rather than wrong. A spot further out touches only the background ring,
//! whose median it barely moves. Checked up to a blur of σ = 1 px
//! (`core/tests/spots_beside_markers.rs`: every reported position within 0.05 px).
//!
//! Frames: plane coordinates are the nominal grid's x, y (mm); pixels in the
//! convention of [`crate::imgproc`] (distorted, as recorded).

use nalgebra::{Matrix3, Vector2, Vector3};

mod spot;

use super::hungarian::assign;
use crate::geometry::{GeometryError, apply_h as apply, homography};
use crate::imgproc::ImageView;
use crate::rig::Grid;
use spot::spot_beside;

/// How a found marker's position is refined.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Refinement {
    /// The papers' 1-D parabolas through the NCC peak in the rectified image.
    Parabola,
    /// Background-subtracted intensity centroid in the original image, corrected for
    /// the perspective eccentricity (default).
    Centroid,
}

/// Settings of the grid tracker.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GridTrackerOptions {
    /// Scale of the rectified image (px per mm of the grid plane).
    pub px_per_mm: f64,
    /// Half-width of the search window around a marker's predicted position (mm; the
    /// prediction extrapolates its last two positions).
    pub search_mm: f64,
    /// Half-width of the search window in the first frame, and for a marker found
    /// again (mm): the four-corner homography ignores the lens distortion, and a
    /// marker's speed is not known yet.
    pub first_search_mm: f64,
    /// Largest distance between a candidate and its predicted marker (mm); at least
    /// the search half-width.
    pub gate_mm: f64,
    /// Smallest NCC of a candidate.
    pub min_ncc: f64,
    /// Sub-pixel refinement.
    pub refinement: Refinement,
    /// Keep the first frame's homography instead of re-estimating it every frame.
    pub fixed_homography: bool,
    /// With [`Refinement::Centroid`]: the largest relative change of a marker's
    /// brightness (background-subtracted grey level summed over the marker, per px² of
    /// its image) from its running mean — or, in its first frame, twice that from the
    /// median of all markers. A bright spot touching the marker, a spot taken for a
    /// lost marker or a partial occlusion changes it: the marker is then reported
    /// missing rather than wrong.
    pub max_brightness_change: f64,
    /// With [`Refinement::Centroid`]: the largest pull on a marker's centroid (px) by
    /// light beside its outline that its rim does not have all round — a bright spot
    /// touching the marker. A marker pulled further is reported missing for that frame
    /// rather than wrong. Infinity turns the check off.
    pub max_spot_shift_px: f64,
}

impl Default for GridTrackerOptions {
    fn default() -> Self {
        Self {
            px_per_mm: 4.0,
            search_mm: 1.0,
            first_search_mm: 3.0,
            gate_mm: 1.5,
            min_ncc: 0.6,
            refinement: Refinement::Centroid,
            fixed_homography: false,
            max_brightness_change: 0.15,
            max_spot_shift_px: 0.03,
        }
    }
}

/// What went wrong setting the tracker up.
#[derive(Debug, thiserror::Error)]
pub enum GridTrackError {
    /// The clicked corners do not define a homography.
    #[error("the four corner clicks do not define a homography of the grid")]
    Corners(#[source] GeometryError),
    /// The grid cannot be tracked.
    #[error("grid: {what}")]
    Grid {
        /// Why.
        what: String,
    },
}

/// One candidate peak.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Candidate {
    /// Plane position (mm), parabola-refined.
    pub plane: Vector2<f64>,
    /// NCC at the peak.
    pub ncc: f64,
    /// Marker whose window it came from.
    pub window: usize,
}

/// The result of one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameTrack {
    /// Pixel position of each marker; None when not found.
    pub pixels: Vec<Option<Vector2<f64>>>,
    /// NCC of each found marker.
    pub ncc: Vec<Option<f64>>,
    /// Every candidate peak (for display: spurious spots are the unassigned ones).
    pub candidates: Vec<Candidate>,
    /// The candidate assigned to each marker (index into `candidates`).
    pub assigned: Vec<Option<usize>>,
    /// Brightness of each found marker (see
    /// [`GridTrackerOptions::max_brightness_change`]); None with the parabola.
    pub brightness: Vec<Option<f64>>,
    /// Why a marker whose candidate was assigned is reported missing, if it is.
    pub rejected: Vec<Option<Rejection>>,
}

/// Why a marker that was found is reported missing rather than wrong.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Rejection {
    /// A bright spot touches it (see [`GridTrackerOptions::max_spot_shift_px`]).
    Spot,
    /// Its brightness changed (see [`GridTrackerOptions::max_brightness_change`]).
    Brightness,
}

/// Tracks the markers of one camera through its frames.
#[derive(Debug, Clone)]
pub struct GridTracker {
    options: GridTrackerOptions,
    nominal: Vec<Vector2<f64>>,
    radius_mm: f64,
    /// Plane (mm) → pixel, for the next frame.
    homography: Matrix3<f64>,
    template: Template,
    first: bool,
    /// Where each marker was found in the last frame (px); None when it was not.
    last: Vec<Option<Vector2<f64>>>,
    /// Where it was found the frame before.
    before: Vec<Option<Vector2<f64>>>,
    /// Where it was last seen on the plane (mm, by that frame's homography), for a
    /// marker that is lost: it is looked for there again.
    last_seen: Vec<Option<Vector2<f64>>>,
    /// Running mean of each marker's brightness.
    brightness: Vec<Option<f64>>,
}

/// Where a marker is looked for in a frame.
#[derive(Debug, Clone, Copy)]
struct Prediction {
    /// Plane position (mm).
    centre: Vector2<f64>,
    /// Half-width of the search window (mm).
    search_mm: f64,
    /// Largest distance of a candidate from `centre` (mm).
    gate_mm: f64,
}

/// The dot template, zero-mean, with its norm.
#[derive(Debug, Clone)]
struct Template {
    size: usize,
    /// Row length of `values`: `size` rounded up to a multiple of 8, zero-padded, so
    /// that every row's dot product runs in whole SIMD lanes.
    stride: usize,
    values: Vec<f32>,
    norm: f64,
}

impl Template {
    /// A disc of radius `r_px` on a ring of background, anti-aliased by 8 × 8
    /// subsamples.
    fn disc(r_px: f64) -> Self {
        let size = 2 * (1.35 * r_px).ceil() as usize + 1;
        let c = (size / 2) as f64;
        let mut values = Vec::with_capacity(size * size);
        for y in 0..size {
            for x in 0..size {
                let mut inside = 0;
                for b in 0..8 {
                    for a in 0..8 {
                        let dx = x as f64 - 0.5 + (a as f64 + 0.5) / 8.0 - c;
                        let dy = y as f64 - 0.5 + (b as f64 + 0.5) / 8.0 - c;
                        inside += (dx * dx + dy * dy <= r_px * r_px) as usize;
                    }
                }
                values.push(inside as f64 / 64.0);
            }
        }
        let mean = values.iter().sum::<f64>() / values.len() as f64;
        values.iter_mut().for_each(|v| *v -= mean);
        let norm = values.iter().map(|v| v * v).sum::<f64>().sqrt();
        let stride = size.div_ceil(8) * 8;
        let mut padded = vec![0.0f32; stride * size];
        for y in 0..size {
            for x in 0..size {
                padded[y * stride + x] = values[y * size + x] as f32;
            }
        }
        Self {
            size,
            stride,
            values: padded,
            norm,
        }
    }
}

/// A grid as its four corner clicks place it in an image.
pub(crate) struct PlacedGrid {
    /// The markers' plane positions (mm).
    pub(crate) nominal: Vec<Vector2<f64>>,
    /// Their radius (mm).
    pub(crate) radius_mm: f64,
    /// Plane (mm) → image, from the corners.
    pub(crate) homography: Matrix3<f64>,
}

/// The grid placed by its four corner clicks (pixels, or any image coordinates).
pub(crate) fn corner_homography(
    grid: &Grid,
    corners_px: [Vector2<f64>; 4],
) -> Result<PlacedGrid, GridTrackError> {
    let bad = |what: String| GridTrackError::Grid { what };
    if grid.rows < 2 || grid.cols < 2 || grid.nominal_mm.len() != grid.rows * grid.cols {
        return Err(bad(format!(
            "{} × {} markers with {} positions: need at least 2 × 2, one position each, for four corners",
            grid.rows,
            grid.cols,
            grid.nominal_mm.len()
        )));
    }
    let radius_mm = grid
        .marker_diameter_mm
        .ok_or_else(|| bad("the rig gives no marker diameter".into()))?
        / 2.0;
    let nominal: Vec<Vector2<f64>> = grid
        .nominal_mm
        .iter()
        .map(|p| Vector2::new(p[0], p[1]))
        .collect();
    let plane = corner_markers(grid).map(|j| nominal[j]);
    let homography = homography(&plane, &corners_px).map_err(GridTrackError::Corners)?;
    Ok(PlacedGrid {
        nominal,
        radius_mm,
        homography,
    })
}

/// The plane points of the four corner markers, in click order.
pub fn corner_markers(grid: &Grid) -> [usize; 4] {
    [
        0,
        grid.cols - 1,
        grid.rows * grid.cols - 1,
        (grid.rows - 1) * grid.cols,
    ]
}

impl GridTracker {
    /// A tracker for `grid` from the pixel positions of its four corner markers in the
    /// first frame, in the order of [`corner_markers`].
    pub fn new(
        grid: &Grid,
        corners_px: [Vector2<f64>; 4],
        options: GridTrackerOptions,
    ) -> Result<Self, GridTrackError> {
        if !(options.px_per_mm > 0.0 && options.search_mm > 0.0 && options.gate_mm > 0.0) {
            return Err(GridTrackError::Grid {
                what: format!("bad tracker options {options:?}"),
            });
        }
        let PlacedGrid {
            nominal,
            radius_mm,
            homography,
        } = corner_homography(grid, corners_px)?;
        Ok(Self {
            options,
            nominal,
            radius_mm,
            homography,
            template: Template::disc(radius_mm * options.px_per_mm),
            first: true,
            last: vec![None; grid.markers()],
            before: vec![None; grid.markers()],
            last_seen: vec![None; grid.markers()],
            brightness: vec![None; grid.markers()],
        })
    }

    /// The current plane → pixel homography.
    pub fn homography(&self) -> &Matrix3<f64> {
        &self.homography
    }

    /// Tracks the markers in the next frame.
    pub fn track(&mut self, frame: &ImageView) -> FrameTrack {
        if self.first {
            // The four-corner homography ignores the lens: search wide, re-estimate
            // the homography from every marker, then search as in any frame.
            let wide = self.find(frame);
            self.update_homography(&wide.pixels);
            self.last = wide.pixels;
        }
        let result = self.find(frame);
        if !self.options.fixed_homography {
            self.update_homography(&result.pixels);
        }
        for (mean, b) in self.brightness.iter_mut().zip(&result.brightness) {
            if let Some(b) = b {
                *mean = Some(mean.map_or(*b, |m| 0.8 * m + 0.2 * b));
            }
        }
        if let Some(hi) = self.homography.try_inverse() {
            for (seen, p) in self.last_seen.iter_mut().zip(&result.pixels) {
                if let Some(p) = p {
                    *seen = Some(apply(&hi, p));
                }
            }
        }
        let last = std::mem::replace(&mut self.last, result.pixels.clone());
        // Two positions in the same (first) frame give no velocity.
        self.before = if self.first {
            vec![None; last.len()]
        } else {
            last
        };
        self.first = false;
        result
    }

    /// Where to look for each marker (plane, mm), how far (search half-width, mm) and
    /// how far a candidate may be from there (gate, mm): where its last two positions
    /// extrapolate to — the bending of the beam is no homography; for a marker seen
    /// once, around that place, by its full speed; for a lost marker, widely around
    /// where it was last seen, but gated as tightly as a tracked one (a spot beside
    /// its place is not it); in the first frame widely around its nominal place.
    fn predictions(&self) -> Vec<Prediction> {
        let o = &self.options;
        let inverse = self.homography.try_inverse();
        let tracked = |centre, search_mm: f64| Prediction {
            centre,
            search_mm,
            gate_mm: o.gate_mm.max(search_mm),
        };
        self.nominal
            .iter()
            .enumerate()
            .map(|(j, q)| match (self.last[j], &inverse) {
                (Some(p), Some(hi)) => match self.before[j] {
                    Some(b) => tracked(apply(hi, &(2.0 * p - b)), o.search_mm),
                    None => tracked(apply(hi, &p), o.first_search_mm),
                },
                _ => match self.last_seen[j] {
                    Some(seen) => Prediction {
                        centre: seen,
                        search_mm: o.first_search_mm,
                        gate_mm: o.gate_mm,
                    },
                    None => tracked(*q, o.first_search_mm),
                },
            })
            .collect()
    }

    fn update_homography(&mut self, pixels: &[Option<Vector2<f64>>]) {
        let (src, dst): (Vec<_>, Vec<_>) = pixels
            .iter()
            .zip(&self.nominal)
            .filter_map(|(p, q)| p.map(|p| (*q, p)))
            .unzip();
        if src.len() >= 4
            && let Ok(h) = homography(&src, &dst)
        {
            self.homography = h;
        }
    }

    fn find(&self, frame: &ImageView) -> FrameTrack {
        let o = &self.options;
        let predictions = self.predictions();
        let mut candidates = Vec::new();
        for (j, p) in predictions.iter().enumerate() {
            let s = (p.search_mm * o.px_per_mm).round().max(1.0) as usize;
            candidates.extend(self.window_candidates(frame, j, &p.centre, s));
        }
        let unassigned = 1.0 + (1.0 - o.min_ncc);
        let matches = assign(
            self.nominal.len(),
            candidates.len(),
            |j, c| {
                let p = &predictions[j];
                let gate = p.gate_mm;
                let d = (candidates[c].plane - p.centre).norm();
                if d <= gate {
                    (d / gate).powi(2) + (1.0 - candidates[c].ncc)
                } else {
                    f64::INFINITY
                }
            },
            unassigned,
        );
        let markers = self.nominal.len();
        let (mut pixels, mut brightness) = (vec![None; markers], vec![None; markers]);
        let mut rejected = vec![None; markers];
        for (j, m) in matches.iter().enumerate() {
            let Some(c) = m else { continue };
            let plane = candidates[*c].plane;
            let parabola = apply(&self.homography, &plane);
            match o.refinement {
                Refinement::Parabola => pixels[j] = Some(parabola),
                Refinement::Centroid => match self.centroid(frame, plane, parabola) {
                    Some(fit) if fit.spot => rejected[j] = Some(Rejection::Spot),
                    Some(fit) => {
                        pixels[j] = Some(fit.position);
                        brightness[j] = Some(fit.brightness);
                    }
                    None => {}
                },
            }
        }
        if o.refinement == Refinement::Centroid {
            let mut found: Vec<f64> = brightness.iter().flatten().copied().collect();
            let median = if found.is_empty() {
                f64::NAN
            } else {
                let mid = found.len() / 2;
                *found.select_nth_unstable_by(mid, f64::total_cmp).1
            };
            for j in 0..markers {
                let Some(b) = brightness[j] else { continue };
                let (reference, tolerance) = match self.brightness[j] {
                    Some(mean) => (mean, o.max_brightness_change),
                    None => (median, 2.0 * o.max_brightness_change),
                };
                if !((b / reference - 1.0).abs() <= tolerance) {
                    pixels[j] = None;
                    brightness[j] = None;
                    rejected[j] = Some(Rejection::Brightness);
                }
            }
        }
        let ncc = (0..markers)
            .map(|j| pixels[j].and(matches[j].map(|c| candidates[c].ncc)))
            .collect();
        FrameTrack {
            pixels,
            ncc,
            candidates,
            assigned: matches,
            brightness,
            rejected,
        }
    }

    /// NCC peaks of the rectified window around nominal marker j (search ±s px).
    fn window_candidates(
        &self,
        frame: &ImageView,
        j: usize,
        q: &Vector2<f64>,
        s: usize,
    ) -> Vec<Candidate> {
        let o = &self.options;
        let t = &self.template;
        let half = t.size / 2;
        let side = 2 * s + t.size;
        let width = 2 * s + t.stride;
        let offset = (s + half) as f64;
        let Some(patch) = rectified_patch(
            frame,
            &self.homography,
            q,
            offset,
            (width, side),
            o.px_per_mm,
        ) else {
            return Vec::new();
        };
        let n = 2 * s + 1;
        let count = (t.size * t.size) as f64;
        // Window sums of v and v² from integral images; the template is zero-mean, so
        // the cross term needs no window mean.
        let stride = width + 1;
        let cells = stride * (side + 1);
        let (mut integral, mut integral2) = (vec![0.0; cells], vec![0.0; cells]);
        for y in 0..side {
            let (mut row, mut row2) = (0.0, 0.0);
            for x in 0..width {
                let v = patch[y * width + x] as f64;
                row += v;
                row2 += v * v;
                integral[(y + 1) * stride + x + 1] = integral[y * stride + x + 1] + row;
                integral2[(y + 1) * stride + x + 1] = integral2[y * stride + x + 1] + row2;
            }
        }
        let window = |table: &[f64], x: usize, y: usize| {
            let k = t.size;
            table[(y + k) * stride + x + k]
                - table[y * stride + x + k]
                - table[(y + k) * stride + x]
                + table[y * stride + x]
        };
        let mut map = vec![f64::NEG_INFINITY; n * n];
        for dy in 0..n {
            for dx in 0..n {
                let sum = window(&integral, dx, dy);
                let var = window(&integral2, dx, dy) - sum * sum / count;
                if var <= 1e-9 {
                    continue;
                }
                let mut cross = 0.0f32;
                for y in 0..t.size {
                    let start = (dy + y) * width + dx;
                    let row = &patch[start..start + t.stride];
                    let trow = &t.values[y * t.stride..(y + 1) * t.stride];
                    cross += dot(row, trow);
                }
                map[dy * n + dx] = cross as f64 / (var.sqrt() * t.norm);
            }
        }
        let mut out = Vec::new();
        for dy in 1..n - 1 {
            for dx in 1..n - 1 {
                let c = map[dy * n + dx];
                if c < o.min_ncc {
                    continue;
                }
                let neighbours = [
                    (0, 1),
                    (2, 1),
                    (1, 0),
                    (1, 2),
                    (0, 0),
                    (2, 2),
                    (0, 2),
                    (2, 0),
                ];
                if neighbours
                    .iter()
                    .any(|&(a, b)| map[(dy + b - 1) * n + dx + a - 1] > c)
                {
                    continue;
                }
                let l = map[dy * n + dx - 1];
                let r = map[dy * n + dx + 1];
                let u = map[(dy - 1) * n + dx];
                let d = map[(dy + 1) * n + dx];
                let sub = |m: f64, c: f64, p: f64| {
                    let den = m - 2.0 * c + p;
                    if den < 0.0 {
                        (0.5 * (m - p) / den).clamp(-0.5, 0.5)
                    } else {
                        0.0
                    }
                };
                let (fx, fy) = (
                    dx as f64 + sub(l, c, r) - s as f64,
                    dy as f64 + sub(u, c, d) - s as f64,
                );
                out.push(Candidate {
                    plane: q + Vector2::new(fx, fy) / o.px_per_mm,
                    ncc: c,
                    window: j,
                });
            }
        }
        out
    }

    /// The background-subtracted centroid around `start` (px), corrected for the
    /// perspective eccentricity of the disc about plane point `plane`, the marker's
    /// brightness (grey levels summed over it per px² of its image), and whether a
    /// bright spot touches it (see [`spot_beside`]). Pixels are placed by how far they
    /// lie beyond the marker's outline (px; the ellipse of the disc under the
    /// homography, centred on the current estimate): the centroid sums those within
    /// [`WINDOW_PX`], the background is the median of those between [`RING_PX`].
    fn centroid(
        &self,
        frame: &ImageView,
        plane: Vector2<f64>,
        start: Vector2<f64>,
    ) -> Option<CentroidFit> {
        let h = &self.homography;
        let (ellipse_centre, form) = disc_image(h, plane, self.radius_mm)?;
        let outline = Outline::new(form)?;
        let reach = outline.half_extent + Vector2::repeat(RING_PX.1 + 1.0);
        let mut centre = start;
        let mut brightness = 0.0;
        let mut spot = false;
        // The pixels within the ring's outer edge: grey level, offset from the current
        // centre, distance beyond the outline (each computed once per pass).
        let mut near: Vec<NearPixel> = Vec::with_capacity(512);
        let mut ring = Vec::with_capacity(128);
        for pass in 0..3 {
            let (x0, x1) = ((centre.x - reach.x).floor(), (centre.x + reach.x).ceil());
            let (y0, y1) = ((centre.y - reach.y).floor(), (centre.y + reach.y).ceil());
            if x0 < 0.0 || y0 < 0.0 || x1 >= frame.width() as f64 || y1 >= frame.height() as f64 {
                return None;
            }
            let (x0, x1, y0, y1) = (x0 as usize, x1 as usize, y0 as usize, y1 as usize);
            near.clear();
            ring.clear();
            for y in y0..=y1 {
                for (i, v) in frame.row(y)[x0..=x1].iter().enumerate() {
                    let offset = Vector2::new((x0 + i) as f64, y as f64) - centre;
                    let beyond_px = outline.beyond(offset);
                    if beyond_px <= RING_PX.1 {
                        near.push(NearPixel {
                            value: *v,
                            offset,
                            beyond_px,
                        });
                        if beyond_px > RING_PX.0 {
                            ring.push(*v);
                        }
                    }
                }
            }
            if ring.is_empty() {
                return None;
            }
            let background = median_f32(&mut ring) as f64;
            let (mut sum, mut weight) = (Vector2::zeros(), 0.0);
            for p in near.iter().filter(|p| p.beyond_px <= WINDOW_PX) {
                let w = (p.value as f64 - background).max(0.0);
                sum += p.offset * w;
                weight += w;
            }
            if !(weight > 0.0) {
                return None;
            }
            // The spot check on the last pass, about the centre its pixels were placed by.
            let max_shift = self.options.max_spot_shift_px;
            if pass == 2 && max_shift.is_finite() {
                spot = spot_beside(
                    &near,
                    &outline,
                    (background, weight),
                    sum / weight,
                    &ring,
                    max_shift,
                );
            }
            centre += sum / weight;
            brightness = weight / outline.area_px;
        }
        Some(CentroidFit {
            position: centre - (ellipse_centre - apply(h, &plane)),
            brightness,
            spot,
        })
    }
}

/// Pixels up to this far beyond the marker's outline count in its centroid (px): the
/// blurred and anti-aliased rim is inside.
const WINDOW_PX: f64 = 1.5;

/// The background ring: pixels between these distances beyond the outline (px).
const RING_PX: (f64, f64) = (2.0, 3.5);

/// A refined marker position.
#[derive(Debug, Clone, Copy)]
struct CentroidFit {
    /// Pixel position, corrected for the eccentricity (px).
    position: Vector2<f64>,
    /// Grey levels over the background summed over the marker, per px² of its image.
    brightness: f64,
    /// A bright spot touches the marker (it is then not reported).
    spot: bool,
}

/// A marker's outline in the image: the ellipse δᵀ·Q·δ = 1 about its centre.
#[derive(Debug, Clone, Copy)]
struct Outline {
    form: nalgebra::Matrix2<f64>,
    /// Half-width and half-height of the ellipse's bounding box (px).
    half_extent: Vector2<f64>,
    /// Its area (px²).
    area_px: f64,
}

impl Outline {
    fn new(form: nalgebra::Matrix2<f64>) -> Option<Self> {
        let det = form.determinant();
        let inverse = form.try_inverse()?;
        if !(det > 0.0 && form[(0, 0)] > 0.0) {
            return None;
        }
        Some(Self {
            form,
            half_extent: Vector2::new(inverse[(0, 0)].sqrt(), inverse[(1, 1)].sqrt()),
            area_px: std::f64::consts::PI / det.sqrt(),
        })
    }

    /// How far offset δ from the centre lies beyond the outline along its ray (px;
    /// negative inside).
    fn beyond(&self, d: Vector2<f64>) -> f64 {
        let q = &self.form;
        let rho2 = q[(0, 0)] * d.x * d.x + 2.0 * q[(0, 1)] * d.x * d.y + q[(1, 1)] * d.y * d.y;
        if rho2 <= 1e-18 {
            return f64::NEG_INFINITY;
        }
        d.norm() * (1.0 - rho2.sqrt().recip())
    }
}

/// The median of `values` (reordered; not empty).
fn median_f32(values: &mut [f32]) -> f32 {
    let mid = values.len() / 2;
    *values.select_nth_unstable_by(mid, f32::total_cmp).1
}

/// A pixel near a marker, placed about the marker's current centre.
#[derive(Debug, Clone, Copy)]
struct NearPixel {
    /// Grey level.
    value: f32,
    /// Offset from the centre (px).
    offset: Vector2<f64>,
    /// Distance beyond the outline along the ray from the centre (px; negative inside).
    beyond_px: f64,
}

/// Σ a·b with eight independent partial sums, which the compiler vectorises.
fn dot(a: &[f32], b: &[f32]) -> f32 {
    let mut lanes = [0.0f32; 8];
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let tail: f32 = ca
        .remainder()
        .iter()
        .zip(cb.remainder())
        .map(|(x, y)| x * y)
        .sum();
    for (x, y) in ca.zip(cb) {
        for k in 0..8 {
            lanes[k] += x[k] * y[k];
        }
    }
    lanes.iter().sum::<f32>() + tail
}

/// The image resampled (bilinear) on a width × height grid of the plane with spacing
/// 1/px_per_mm mm, whose sample (offset, offset) is plane point q; None when the grid
/// leaves the image. The homogeneous image coordinates advance linearly along a row.
fn rectified_patch(
    frame: &ImageView,
    h: &Matrix3<f64>,
    q: &Vector2<f64>,
    offset: f64,
    (width, height): (usize, usize),
    px_per_mm: f64,
) -> Option<Vec<f32>> {
    let step = 1.0 / px_per_mm;
    let origin = q - Vector2::repeat(offset * step);
    // The grid maps to a convex quadrilateral: its corners inside means all inside.
    let (far_x, far_y) = ((width - 1) as f64 * step, (height - 1) as f64 * step);
    for corner in [
        origin,
        origin + Vector2::new(far_x, 0.0),
        origin + Vector2::new(0.0, far_y),
        origin + Vector2::new(far_x, far_y),
    ] {
        let p = apply(h, &corner);
        if !(p.x >= 0.0
            && p.y >= 0.0
            && p.x < (frame.width() - 1) as f64
            && p.y < (frame.height() - 1) as f64)
        {
            return None;
        }
    }
    let dx = h.column(0) * step;
    let dy = h.column(1) * step;
    let mut row_start = h * Vector3::new(origin.x, origin.y, 1.0);
    let mut patch = Vec::with_capacity(width * height);
    for _ in 0..height {
        let mut hp = row_start;
        for _ in 0..width {
            let (x, y) = (hp.x / hp.z, hp.y / hp.z);
            // Inside the image (checked above), so truncation is the floor (and much
            // cheaper than a call to it).
            let (x0, y0) = (x as usize, y as usize);
            let (fx, fy) = ((x - x0 as f64) as f32, (y - y0 as f64) as f32);
            let top = frame.row(y0);
            let bottom = frame.row(y0 + 1);
            let t = top[x0] + (top[x0 + 1] - top[x0]) * fx;
            let b = bottom[x0] + (bottom[x0 + 1] - bottom[x0]) * fx;
            patch.push(t + (b - t) * fy);
            hp += dx;
        }
        row_start += dy;
    }
    Some(patch)
}

/// Centre of the image ellipse of the disc of radius r about plane point q minus the
/// image of q, under the plane → pixel homography h (px).
pub fn eccentricity(h: &Matrix3<f64>, q: Vector2<f64>, r: f64) -> Option<Vector2<f64>> {
    Some(disc_image(h, q, r)?.0 - apply(h, &q))
}

/// The image of the disc of radius r about plane point q under the plane → pixel
/// homography h: the ellipse's centre e (px) and its form Q, the outline being
/// (p − e)ᵀ·Q·(p − e) = 1.
fn disc_image(
    h: &Matrix3<f64>,
    q: Vector2<f64>,
    r: f64,
) -> Option<(Vector2<f64>, nalgebra::Matrix2<f64>)> {
    // Move the disc to the plane origin: pixel ~ g·(u, v, 1).
    let shift = Matrix3::new(1.0, 0.0, q.x, 0.0, 1.0, q.y, 0.0, 0.0, 1.0);
    let g = h * shift;
    let gi = g.try_inverse()?;
    let c = gi.transpose() * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, -r * r)) * gi;
    let a = c.fixed_view::<2, 2>(0, 0).into_owned();
    let b = c.fixed_view::<2, 1>(0, 2).into_owned();
    let centre = -a.try_inverse()? * b;
    // pᵀAp + 2bᵀp + c₃₃ = (p − e)ᵀA(p − e) − eᵀAe + c₃₃.
    let k = (centre.transpose() * a * centre)[(0, 0)] - c[(2, 2)];
    Some((centre, a / k))
}

/// Snaps a click (px) to the centre of the bright marker under it: the brightest pixel
/// within `search_px`, then the background-subtracted intensity centroid of the blob
/// around it (window radius `radius_px` + 2). None when nothing stands out from the
/// background by ten times its noise, or the window leaves the frame.
pub fn snap_to_marker(
    frame: &ImageView,
    click: Vector2<f64>,
    search_px: f64,
    radius_px: f64,
) -> Option<Vector2<f64>> {
    let (w, h) = (frame.width() as f64, frame.height() as f64);
    let lo = (click - Vector2::repeat(search_px)).map(|v| v.floor().max(0.0));
    let hi = (click + Vector2::repeat(search_px)).map(|v| v.ceil());
    let hi = Vector2::new(hi.x.min(w - 1.0), hi.y.min(h - 1.0));
    let (mut best, mut at) = (f32::MIN, Vector2::zeros());
    for y in lo.y as usize..=hi.y as usize {
        for x in lo.x as usize..=hi.x as usize {
            let v = frame.get(x, y);
            if v > best {
                best = v;
                at = Vector2::new(x as f64, y as f64);
            }
        }
    }
    let outer = radius_px + 3.0;
    let mut centre = at;
    for _ in 0..3 {
        let (x0, y0) = ((centre.x - outer).floor(), (centre.y - outer).floor());
        let (x1, y1) = ((centre.x + outer).ceil(), (centre.y + outer).ceil());
        if x0 < 0.0 || y0 < 0.0 || x1 >= w || y1 >= h {
            return None;
        }
        let mut values = Vec::new();
        for y in y0 as usize..=y1 as usize {
            values.extend_from_slice(&frame.row(y)[x0 as usize..=x1 as usize]);
        }
        let max = values.iter().fold(f32::MIN, |a, v| a.max(*v));
        // The window's median is the background around a marker smaller than half of
        // it; the median absolute deviation, its noise.
        let mid = values.len() / 2;
        let background = *values.select_nth_unstable_by(mid, f32::total_cmp).1;
        let mut deviations: Vec<f32> = values.iter().map(|v| (v - background).abs()).collect();
        let sigma = 1.4826 * *deviations.select_nth_unstable_by(mid, f32::total_cmp).1;
        if !(max - background > (10.0 * sigma).max(1.0)) {
            return None;
        }
        let threshold = background + 0.5 * (max - background);
        let (mut sum, mut weight) = (Vector2::zeros(), 0.0);
        for y in y0 as usize..=y1 as usize {
            for (i, v) in frame.row(y)[x0 as usize..=x1 as usize].iter().enumerate() {
                let p = Vector2::new(x0 + i as f64, y as f64);
                if (p - centre).norm() <= radius_px + 2.0 && *v > threshold {
                    let wgt = (*v - background) as f64;
                    sum += p * wgt;
                    weight += wgt;
                }
            }
        }
        if !(weight > 0.0) {
            return None;
        }
        centre = sum / weight;
    }
    Some(centre)
}
