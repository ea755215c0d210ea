//! Sub-pixel marker motion straight from events: the first moment of each marker's
//! brightness change.
//!
//! A marker that moves by less than a pixel makes events only on its rim, too few to
//! reconstruct an image a template tracker can use. Its motion is in those events
//! all the same: if a marker's log-brightness pattern g moves rigidly by δ, the
//! change of the first moment of the log image over a window that holds the marker,
//! Σᵢ (xᵢ − c)·(Lᵢ(t) − Lᵢ(0)), is δ times the pattern's mass Σᵢ (gᵢ − g_face), and the
//! log change at a pixel is what its events count: Lᵢ(t) − Lᵢ(0) = C·ñᵢ(t), ñ the net
//! count (plus half a step towards the last polarity, where the level lies on
//! average). So
//!
//! δ(t) = Σᵢ (xᵢ − c)·ñᵢ(t) / (κ·A_eff),
//!
//! with κ = ln(I_marker / I_face) / C the marker's full contrast in events (measured:
//! the runs of events of the pixels that swept from face to marker, [`full_contrast`]) and
//! A_eff its image area (px²) with the rim's partly covered pixels weighted by the log
//! of their mixture ([`effective_area`]); no reference image is needed, and the
//! estimate is linear in the events, so it has no threshold below which a motion is
//! not seen. It needs the marker alone in its window (neighbours, face edges and
//! clutter outside) and motion small against the window's margin. Written here; not
//! from the papers (which reconstruct images with E2VID).
//!
//! Units: pixels with (0, 0) the centre of the top-left pixel; moments in px·events.

use nalgebra::{Vector2, Vector3};

use crate::camera::Intrinsics;
use crate::events::Event;
use crate::rig::Grid;
use crate::track::grid::{GridTrackError, corner_homography};

/// One marker as the moment tracker sees it.
#[derive(Debug, Clone, PartialEq)]
pub struct MomentMarker {
    /// Where its centre is at the start of the recording (px).
    pub centre_px: Vector2<f64>,
    /// Its outline there (px), a closed polygon (the projected circle).
    pub outline_px: Vec<Vector2<f64>>,
}

impl MomentMarker {
    /// The pixels inside the outline or within `margin_px` of it (the outline dilated:
    /// a marker foreshortened along one direction gets a narrow window along it), on a
    /// `width × height` sensor; false with them when some fell off the sensor.
    pub fn window(
        &self,
        margin_px: f64,
        (width, height): (usize, usize),
    ) -> (Vec<[usize; 2]>, bool) {
        let (mut lo, mut hi) = (self.centre_px, self.centre_px);
        for p in &self.outline_px {
            lo = lo.inf(p);
            hi = hi.sup(p);
        }
        let (lo, hi) = (
            lo.add_scalar(-margin_px).map(f64::ceil),
            hi.add_scalar(margin_px).map(f64::floor),
        );
        let mut pixels = Vec::new();
        let mut on_sensor = true;
        for y in lo.y as i64..=hi.y as i64 {
            for x in lo.x as i64..=hi.x as i64 {
                let p = Vector2::new(x as f64, y as f64);
                if !near_outline(&self.outline_px, p, margin_px) {
                    continue;
                }
                if x < 0 || y < 0 || x as usize >= width || y as usize >= height {
                    on_sensor = false;
                    continue;
                }
                pixels.push([x as usize, y as usize]);
            }
        }
        (pixels, on_sensor)
    }
}

/// Whether `p` lies inside the closed polygon `outline` or within `margin` of it.
fn near_outline(outline: &[Vector2<f64>], p: Vector2<f64>, margin: f64) -> bool {
    let n = outline.len();
    let mut inside = false;
    for k in 0..n {
        let (a, b) = (outline[k], outline[(k + 1) % n]);
        if (a.y > p.y) != (b.y > p.y) && p.x < a.x + (p.y - a.y) / (b.y - a.y) * (b.x - a.x) {
            inside = !inside;
        }
        let ab = b - a;
        let t = ((p - a).dot(&ab) / ab.norm_squared().max(1e-12)).clamp(0.0, 1.0);
        if (a + ab * t - p).norm() <= margin {
            return true;
        }
    }
    inside
}

/// An impossible set-up for the moment tracker.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum MomentError {
    /// The markers' windows overlap, or a marker lies off the sensor.
    #[error("marker {marker}: {what}")]
    Marker {
        /// The marker.
        marker: usize,
        /// What is wrong.
        what: String,
    },
}

/// The markers of `grid` as camera `intrinsics` sees them at the start of a recording,
/// from the pixel positions of its four corner markers then (in the order of
/// [`corner_markers`](crate::track::grid::corner_markers)): each centre and its circle
/// (the grid's marker diameter) mapped through the plane → image homography of the
/// corners in undistorted coordinates, then distorted (exact for a flat grid; a
/// pixel homography would be off by up to a pixel or two inside the grid under a
/// lens's barrel distortion).
pub fn markers_from_corners(
    grid: &Grid,
    intrinsics: &Intrinsics,
    corners_px: [Vector2<f64>; 4],
) -> Result<Vec<MomentMarker>, GridTrackError> {
    let placed = placement(grid, intrinsics, corners_px)?;
    Ok(place_markers(
        intrinsics,
        &placed.nominal,
        placed.radius_mm,
        &placed.homography,
    ))
}

/// The grid placed on the normalised image plane by its four corners' pixels.
fn placement(
    grid: &Grid,
    intrinsics: &Intrinsics,
    corners_px: [Vector2<f64>; 4],
) -> Result<crate::track::grid::PlacedGrid, GridTrackError> {
    let mut corners = [Vector2::zeros(); 4];
    for (n, p) in corners.iter_mut().zip(corners_px) {
        *n = intrinsics
            .normalised_from_pixel(p)
            .map_err(|e| GridTrackError::Grid {
                what: format!("corner ({:.1}, {:.1}) px: {e}", p.x, p.y),
            })?;
    }
    corner_homography(grid, corners)
}

/// Each marker's centre and circle on the plane (`plane` mm, radius `radius_mm`)
/// through the plane → normalised image homography `h`, then distorted.
fn place_markers(
    intrinsics: &Intrinsics,
    plane: &[Vector2<f64>],
    radius: f64,
    h: &nalgebra::Matrix3<f64>,
) -> Vec<MomentMarker> {
    let map = |p: Vector2<f64>| {
        let q = h * Vector3::new(p.x, p.y, 1.0);
        intrinsics.pixel_from_normalised(Vector2::new(q.x / q.z, q.y / q.z))
    };
    plane
        .iter()
        .map(|&c| MomentMarker {
            centre_px: map(c),
            outline_px: (0..OUTLINE_POINTS)
                .map(|k| {
                    let a = k as f64 * std::f64::consts::TAU / OUTLINE_POINTS as f64;
                    map(c + radius * Vector2::new(a.cos(), a.sin()))
                })
                .collect(),
        })
        .collect()
}

/// Fewest centred markers to refit the placement on.
pub const MIN_REFIT_MARKERS: usize = 6;

/// The markers placed again by the homography fitted to the `centred` ones' centres
/// (at least [`MIN_REFIT_MARKERS`]; None with fewer): the four corner clicks' errors —
/// a person's half pixel, more at the far side of the grid — no longer carry into
/// where the others are looked for.
pub fn markers_refitted(
    grid: &Grid,
    intrinsics: &Intrinsics,
    corners_px: [Vector2<f64>; 4],
    (markers, centred): (&[MomentMarker], &[bool]),
) -> Result<Option<Vec<MomentMarker>>, GridTrackError> {
    let picked: Vec<usize> = (0..markers.len()).filter(|&j| centred[j]).collect();
    if picked.len() < MIN_REFIT_MARKERS {
        return Ok(None);
    }
    let placed = placement(grid, intrinsics, corners_px)?;
    let mut image = Vec::with_capacity(picked.len());
    for &j in &picked {
        let p = markers[j].centre_px;
        image.push(
            intrinsics
                .normalised_from_pixel(p)
                .map_err(|e| GridTrackError::Grid {
                    what: format!("marker {j} at ({:.1}, {:.1}) px: {e}", p.x, p.y),
                })?,
        );
    }
    let plane: Vec<Vector2<f64>> = picked.iter().map(|&j| placed.nominal[j]).collect();
    let Ok(h) = crate::geometry::homography(&plane, &image) else {
        return Ok(None);
    };
    Ok(Some(place_markers(
        intrinsics,
        &placed.nominal,
        placed.radius_mm,
        &h,
    )))
}

/// Moves each marker (centre and outline) to the centroid of the events counted at
/// each pixel (`activity`, row-major, `width` wide) within `margin_px` of its outline,
/// above the window's median (its background of noise events), three times over: the
/// events of a marker that moves rigidly come from its rim in point-symmetric pairs (a
/// rim pixel fires as often as the one opposite), so their centroid is the marker's
/// mean position, which the grid's nominal positions miss by the markers' placement
/// errors. A marker with fewer than `min_events` such events in its window, or whose
/// centroid lies more than half the margin away, stays where it is: it is not seen
/// (an event camera does not see what does not move). Returns which were centred.
pub fn centre_on_events(
    markers: &mut [MomentMarker],
    activity: &[u32],
    width: usize,
    margin_px: f64,
    min_events: u64,
) -> Vec<bool> {
    let height = activity.len() / width.max(1);
    let mut centred = vec![false; markers.len()];
    for (m, centred) in markers.iter_mut().zip(&mut centred) {
        let start = m.centre_px;
        for _ in 0..3 {
            let window: Vec<(Vector2<f64>, u32)> = m
                .window(margin_px, (width, height))
                .0
                .into_iter()
                .map(|[x, y]| (Vector2::new(x as f64, y as f64), activity[y * width + x]))
                .collect();
            let c = m.centre_px;
            let mut counts: Vec<u32> = window.iter().map(|w| w.1).collect();
            counts.sort_unstable();
            let floor = counts.get(counts.len() / 2).copied().unwrap_or(0);
            let (mut total, mut sum) = (0u64, Vector2::zeros());
            for &(p, n) in &window {
                let above = n.saturating_sub(floor);
                total += u64::from(above);
                sum += p * f64::from(above);
            }
            let centroid = sum / total.max(1) as f64;
            if total < min_events.max(1) || (centroid - start).norm() > 0.5 * margin_px {
                let back = start - m.centre_px;
                m.centre_px = start;
                m.outline_px.iter_mut().for_each(|p| *p += back);
                *centred = false;
                break;
            }
            let shift = centroid - c;
            m.centre_px += shift;
            m.outline_px.iter_mut().for_each(|p| *p += shift);
            *centred = true;
        }
    }
    centred
}

/// Points on a marker's outline.
const OUTLINE_POINTS: usize = 64;

/// Streams one camera's events into the markers' moments.
#[derive(Debug, Clone)]
pub struct MomentTracker {
    width: usize,
    /// Which marker's window each pixel lies in (`u32::MAX`: none).
    owner: Vec<u32>,
    /// Each pixel's weights of an ON and of an OFF event (1 and 1 unless balanced).
    weights: Vec<[f32; 2]>,
    /// Each pixel's weighted count ΣON·w_on − ΣOFF·w_off.
    count: Vec<f32>,
    /// Its last event's polarity (+1 ON, −1 OFF, 0 none yet).
    last: Vec<i8>,
    /// The length of each pixel's current run of one polarity, and whether a run
    /// of the other polarity came before it (so that it began at a turn).
    run: Vec<(u16, bool)>,
    /// How many completed runs (a turn before and after) had each length.
    runs: Vec<u64>,
    centres: Vec<Vector2<f64>>,
    /// Σ (x − c)·ñ per marker (px · events).
    sums: Vec<Vector2<f64>>,
}

impl MomentTracker {
    /// A tracker for `markers` on a `width × height` sensor; each window holds the
    /// pixels within `margin_px` of the marker's outline.
    pub fn new(
        markers: &[MomentMarker],
        (width, height): (u16, u16),
        margin_px: f64,
    ) -> Result<Self, MomentError> {
        let (w, h) = (width as usize, height as usize);
        let mut owner = vec![u32::MAX; w * h];
        for (j, m) in markers.iter().enumerate() {
            let bad = |what: String| MomentError::Marker { marker: j, what };
            let (pixels, on_sensor) = m.window(margin_px, (w, h));
            if !on_sensor {
                return Err(bad(format!(
                    "its window (its outline and {margin_px} px around ({:.1}, {:.1})) leaves the {w} × {h} sensor",
                    m.centre_px.x, m.centre_px.y
                )));
            }
            for [x, y] in pixels {
                let o = &mut owner[y * w + x];
                if *o != u32::MAX {
                    return Err(bad(format!(
                        "its window overlaps marker {}'s at ({x}, {y}); a smaller margin or a finer grid is needed",
                        *o
                    )));
                }
                *o = j as u32;
            }
        }
        Ok(Self {
            width: w,
            owner,
            weights: vec![[1.0, 1.0]; w * h],
            count: vec![0.0; w * h],
            last: vec![0; w * h],
            run: vec![(0, false); w * h],
            runs: Vec::new(),
            centres: markers.iter().map(|m| m.centre_px).collect(),
            sums: vec![Vector2::zeros(); markers.len()],
        })
    }

    /// Counts one event (events off the sensor or outside every window are skipped).
    pub fn push(&mut self, e: &Event) {
        let (x, y) = (e.x as usize, e.y as usize);
        if x >= self.width {
            return;
        }
        let i = y * self.width + x;
        let Some(&j) = self.owner.get(i) else { return };
        if j == u32::MAX {
            return;
        }
        let sign = if e.on { 1 } else { -1 };
        let previous = self.last[i];
        let old = self.level(i);
        self.count[i] += self.signed_weight(i, sign);
        self.last[i] = sign;
        let new = self.level(i);
        let (length, after_turn) = &mut self.run[i];
        if previous == sign {
            *length = length.saturating_add(1);
        } else {
            if *after_turn {
                let l = *length as usize;
                if self.runs.len() <= l {
                    self.runs.resize(l + 1, 0);
                }
                self.runs[l] += 1;
            }
            *after_turn = previous != 0;
            *length = 1;
        }
        let offset = Vector2::new(x as f64, y as f64) - self.centres[j as usize];
        self.sums[j as usize] += offset * f64::from(new - old);
    }

    /// The weight of an event of polarity `sign` (±1) at pixel `i`, signed.
    fn signed_weight(&self, i: usize, sign: i8) -> f32 {
        self.weights[i][usize::from(sign < 0)] * f32::from(sign)
    }

    /// Pixel `i`'s level ñ: its weighted count plus half its last event's weight.
    fn level(&self, i: usize) -> f32 {
        match self.last[i] {
            0 => self.count[i],
            sign => self.count[i] + 0.5 * self.signed_weight(i, sign),
        }
    }

    /// Balances each window pixel's ON and OFF events by its totals over the whole
    /// recording (`on`, `off`: events per pixel, row-major, from a first pass):
    /// weights 2·N_off/(N_on + N_off) for ON and 2·N_on/(N_on + N_off) for OFF, so that
    /// its count returns to where it began, as a vibration's brightness does. A pixel
    /// whose ON and OFF thresholds differ by a few % otherwise drifts by a few % of its
    /// swing every cycle; a lone noise event, with none of the other polarity, weighs 0.
    pub fn balance(&mut self, on: &[u32], off: &[u32]) {
        for (i, w) in self.weights.iter_mut().enumerate() {
            if self.owner[i] == u32::MAX {
                continue;
            }
            let (n_on, n_off) = (
                f64::from(on.get(i).copied().unwrap_or(0)),
                f64::from(off.get(i).copied().unwrap_or(0)),
            );
            if n_on + n_off > 0.0 {
                let total = n_on + n_off;
                *w = [(2.0 * n_off / total) as f32, (2.0 * n_on / total) as f32];
            }
        }
    }

    /// Each marker's moment now: Σ (x − c)·ñ (px · events).
    pub fn moments(&self) -> Vec<Vector2<f64>> {
        self.sums.clone()
    }

    /// How many runs of one polarity, from a turn to a turn, had each length (events):
    /// `runs()[l]` is the number of length l.
    pub fn runs(&self) -> &[u64] {
        &self.runs
    }
}

/// The full contrast κ (events from face to marker) from the run lengths (as
/// [`MomentTracker::runs`] gives them, summed over one or more cameras). A pixel that
/// sweeps from face to marker makes ⌊κ − v⌋ events, v ∈ [0, 1) where its level lay
/// between thresholds when the sweep began, so the runs of full sweeps, within one
/// event of the 99.5th percentile, are κ − 1 on average. None when no run reached 3.
pub fn full_contrast(runs: &[u64]) -> Option<f64> {
    let total: u64 = runs.iter().sum();
    let mut below = 0;
    let top = runs.iter().position(|&n| {
        below += n;
        below as f64 >= 0.995 * total as f64
    })?;
    if top < 3 {
        return None;
    }
    let swept = &runs[top - 1..];
    let count: u64 = swept.iter().sum();
    let sum: f64 = swept
        .iter()
        .enumerate()
        .map(|(k, &n)| (top - 1 + k) as f64 * n as f64)
        .sum();
    Some(sum / count as f64 + 1.0)
}

/// A marker's pixel positions from its moments at `times_s`: `centre_px` plus moment /
/// `scale` (κ·A_eff), less the straight line fitted through the moments over time, so
/// that the track's mean is `centre_px`. That line is the drift of pixels whose ON and
/// OFF thresholds differ (by a few % each: a pixel that swings n events each way gains
/// or loses about n·ΔC/C events per cycle, and after a second its count is off by
/// many); a vibration about a fixed mean has none, and a slow drift of the structure
/// itself is removed with it. Over T seconds a vibration at ω loses up to 6·A/(ω·T) of
/// its amplitude A at the ends (the line through a sine).
///
/// Over a recording longer than twice `drift_window_s` (0 = never) what is left
/// also loses its centred moving average over that window: the slow wander of the
/// counts (noise events, thresholds drifting in and out of a pixel's swing) that no
/// line fits. That removes motion slower than 1/window (10 Hz for 0.1 s) and takes
/// up to 1/(π·f·window) of the amplitude of a vibration at f (1.3 % at 237 Hz).
pub fn marker_track(
    centre_px: Vector2<f64>,
    moments: &[Vector2<f64>],
    times_s: &[f64],
    scale: f64,
    drift_window_s: f64,
) -> Vec<Vector2<f64>> {
    let n = moments.len().min(times_s.len());
    let mut track: Vec<Vector2<f64>> = moments[..n].iter().map(|s| centre_px + s / scale).collect();
    if n < 2 {
        return track;
    }
    let t_mean = times_s[..n].iter().sum::<f64>() / n as f64;
    let p_mean = track.iter().sum::<Vector2<f64>>() / n as f64;
    let (mut stt, mut spt) = (0.0, Vector2::zeros());
    for (p, t) in track.iter().zip(times_s) {
        stt += (t - t_mean).powi(2);
        spt += (p - p_mean) * (t - t_mean);
    }
    let slope = if stt > 0.0 {
        spt / stt
    } else {
        Vector2::zeros()
    };
    for (p, t) in track.iter_mut().zip(times_s) {
        *p -= (p_mean - centre_px) + slope * (t - t_mean);
    }
    let span = times_s[n - 1] - times_s[0];
    if drift_window_s > 0.0 && span > 2.0 * drift_window_s {
        let half = (0.5 * drift_window_s * (n - 1) as f64 / span).round() as usize;
        let mut sums = Vec::with_capacity(n + 1);
        sums.push(Vector2::zeros());
        for p in &track {
            sums.push(sums[sums.len() - 1] + (p - centre_px));
        }
        for (k, p) in track.iter_mut().enumerate() {
            let (lo, hi) = (k.saturating_sub(half), (k + half + 1).min(n));
            *p -= (sums[hi] - sums[lo]) / (hi - lo) as f64;
        }
    }
    track
}

/// A marker's effective area A_eff (px²) for outline `outline_px`: the polygon's area
/// plus its rim's correction. A rim pixel covered by a fraction c holds the log of the
/// mixture, ln(1 + ρc)/ln(1 + ρ) of the full step rather than c (ρ = I_marker/I_face −
/// 1 = e^(κ·C) − 1, `threshold` = C the sensor's contrast threshold); across a rim
/// that is c = 0…1 over the pixel's footprint across the edge (4/π px on average over
/// orientations) that adds (mean over c of the log mixture − ½)·4/π px per px of
/// perimeter. The correction is a few % of the area and changes little with C.
pub fn effective_area(outline_px: &[Vector2<f64>], kappa: f64, threshold: f64) -> f64 {
    let n = outline_px.len();
    let (mut area, mut perimeter) = (0.0, 0.0);
    for k in 0..n {
        let (a, b) = (outline_px[k], outline_px[(k + 1) % n]);
        area += 0.5 * (a.x * b.y - b.x * a.y);
        perimeter += (b - a).norm();
    }
    let step = kappa * threshold;
    let rho = step.exp() - 1.0;
    let mean_mixture = if rho.abs() < 1e-9 {
        0.5
    } else {
        ((1.0 + rho) * step - rho) / (rho * step)
    };
    area.abs() + perimeter * (mean_mixture - 0.5) * 4.0 / std::f64::consts::PI
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A disc marker of radius `r` px at `c`.
    fn disc(c: Vector2<f64>, r: f64) -> MomentMarker {
        MomentMarker {
            centre_px: c,
            outline_px: circle(c, r),
        }
    }

    fn circle(c: Vector2<f64>, r: f64) -> Vec<Vector2<f64>> {
        (0..64)
            .map(|k| {
                let a = k as f64 * std::f64::consts::TAU / 64.0;
                c + r * Vector2::new(a.cos(), a.sin())
            })
            .collect()
    }

    #[test]
    fn levels_are_counted_in_half_events() {
        let marker = disc(Vector2::new(10.0, 10.0), 3.0);
        let mut t = MomentTracker::new(&[marker], (21, 21), 2.0).unwrap();
        let e = |x: u16, on: bool| Event {
            t_us: 0,
            x,
            y: 10,
            on,
        };
        // ON, ON at x = 13: level 2·2 + 1 = 5 half events, ñ = 2.5.
        t.push(&e(13, true));
        t.push(&e(13, true));
        assert_eq!(t.moments()[0], Vector2::new(3.0 * 2.5, 0.0));
        // OFF: count 1, last OFF: 2·1 − 1 = 1, ñ = 0.5.
        t.push(&e(13, false));
        assert_eq!(t.moments()[0], Vector2::new(3.0 * 0.5, 0.0));
        t.push(&e(13, false));
        t.push(&e(13, false));
        // count −1, last OFF: ñ = −1.5; one run from a turn to a turn: OFF ×3 is
        // still open, ON ×2 began the recording.
        assert_eq!(t.moments()[0], Vector2::new(3.0 * -1.5, 0.0));
        assert!(t.runs().iter().all(|&n| n == 0));
        t.push(&e(13, true));
        assert_eq!(t.runs(), &[0, 0, 0, 1]);
        // Outside the window: nothing.
        t.push(&e(20, true));
        assert_eq!(t.moments()[0], Vector2::new(3.0 * 0.5, 0.0));
    }

    #[test]
    fn a_track_loses_its_linear_drift_and_is_centred() {
        let times: Vec<f64> = (0..200).map(|k| k as f64 * 1e-3).collect();
        let wave = |t: f64| 0.3 * (std::f64::consts::TAU * 50.0 * t).sin();
        // Moments of a 0.3 px, 50 Hz motion along x plus a drift of 2 px/s along y,
        // at scale 100 px·events per px.
        let moments: Vec<Vector2<f64>> = times
            .iter()
            .map(|&t| 100.0 * Vector2::new(wave(t), 2.0 * t))
            .collect();
        let centre = Vector2::new(40.0, 30.0);
        let track = marker_track(centre, &moments, &times, 100.0, 0.0);
        for (p, &t) in track.iter().zip(&times) {
            assert!((p.y - 30.0).abs() < 1e-9, "{p}");
            // Ten periods: the sine loses the line through it, at most 6·A/(ω·T)
            // = 0.029 px at the ends.
            assert!((p.x - 40.0 - wave(t)).abs() < 0.03, "{p} at {t}");
        }
    }

    #[test]
    fn a_marker_moves_to_the_centroid_of_its_rim_events() {
        let truth = Vector2::new(20.4, 15.7);
        // Events on a ring of radius 4 about the true centre.
        let mut activity = vec![0u32; 40 * 30];
        for k in 0..360 {
            let a = f64::from(k).to_radians();
            let p = truth + 4.0 * Vector2::new(a.cos(), a.sin());
            activity[p.y.round() as usize * 40 + p.x.round() as usize] += 1;
        }
        let guess = Vector2::new(21.5, 14.9);
        let mut markers = vec![disc(guess, 4.0)];
        assert_eq!(
            centre_on_events(&mut markers, &activity, 40, 3.0, 20),
            [true]
        );
        assert!(
            (markers[0].centre_px - truth).norm() < 0.05,
            "{}",
            markers[0].centre_px
        );
        assert!(
            (markers[0].outline_px[0] - (markers[0].centre_px + Vector2::new(4.0, 0.0))).norm()
                < 1e-9
        );
        // Too few events: it stays.
        let mut markers = vec![disc(guess, 4.0)];
        assert_eq!(
            centre_on_events(&mut markers, &activity, 40, 3.0, 1000),
            [false]
        );
        assert_eq!(markers[0].centre_px, guess);
    }

    #[test]
    fn a_slow_wander_goes_with_the_moving_average() {
        let times: Vec<f64> = (0..2000).map(|k| k as f64 * 1e-3).collect();
        let wave = |t: f64| 0.3 * (std::f64::consts::TAU * 200.0 * t).sin();
        let wander = |t: f64| 0.2 * (std::f64::consts::TAU * 1.3 * t).sin();
        let moments: Vec<Vector2<f64>> = times
            .iter()
            .map(|&t| 100.0 * Vector2::new(wave(t) + wander(t), 0.0))
            .collect();
        let centre = Vector2::new(40.0, 30.0);
        let plain = marker_track(centre, &moments, &times, 100.0, 0.0);
        let filtered = marker_track(centre, &moments, &times, 100.0, 0.1);
        let rms = |track: &[Vector2<f64>]| {
            let sq: f64 = track
                .iter()
                .zip(&times)
                .map(|(p, &t)| (p.x - 40.0 - wave(t)).powi(2))
                .sum();
            (sq / times.len() as f64).sqrt()
        };
        // A 1.3 Hz wander survives the line (0.2 px, a few % fitted away) but not a
        // 0.1 s moving average; 200 Hz loses at most 1/(π·200·0.1) = 1.6 %.
        assert!(rms(&plain) > 0.1, "{}", rms(&plain));
        assert!(rms(&filtered) < 0.01, "{}", rms(&filtered));
    }

    #[test]
    fn balanced_weights_bring_a_pixel_back_and_ignore_lone_noise() {
        let marker = disc(Vector2::new(10.0, 10.0), 3.0);
        let mut t = MomentTracker::new(&[marker], (21, 21), 2.0).unwrap();
        let (mut on, mut off) = (vec![0u32; 21 * 21], vec![0u32; 21 * 21]);
        // Pixel (13, 10): its OFF threshold is larger, so 3 cycles of 4 ON, 3 OFF.
        let i = 10 * 21 + 13;
        (on[i], off[i]) = (12, 9);
        // Pixel (7, 10): one noise event.
        on[10 * 21 + 7] = 1;
        t.balance(&on, &off);
        let e = |x: u16, on: bool| Event {
            t_us: 0,
            x,
            y: 10,
            on,
        };
        for _ in 0..3 {
            (0..4).for_each(|_| t.push(&e(13, true)));
            (0..3).for_each(|_| t.push(&e(13, false)));
        }
        t.push(&e(7, true));
        // Back where it began but for the half step towards the last OFF:
        // −½·(2·12/21) events at 3 px.
        let expected = 3.0 * -0.5 * (2.0 * 12.0 / 21.0);
        assert!(
            (t.moments()[0].x - expected).abs() < 1e-5,
            "{}",
            t.moments()[0]
        );
    }

    #[test]
    fn windows_must_not_overlap_or_leave_the_sensor() {
        let at = |x: f64| MomentMarker {
            centre_px: Vector2::new(x, 10.0),
            outline_px: circle(Vector2::new(x, 10.0), 3.0),
        };
        assert!(matches!(
            MomentTracker::new(&[at(10.0), at(17.0)], (40, 21), 2.0),
            Err(MomentError::Marker { marker: 1, .. })
        ));
        assert!(MomentTracker::new(&[at(10.0), at(21.0)], (40, 21), 2.0).is_ok());
        assert!(MomentTracker::new(&[at(3.0)], (40, 21), 2.0).is_err());
    }

    #[test]
    fn the_full_contrast_is_one_more_than_the_mean_full_sweep() {
        // κ = 9.3: full sweeps of 8 (70 %) and 9 (30 %) events, shorter partial ones.
        let runs = [0, 500, 400, 300, 200, 100, 100, 50, 700, 300];
        assert!((full_contrast(&runs).unwrap() - 9.3).abs() < 1e-9);
        assert_eq!(full_contrast(&[0, 5, 3]), None);
    }

    /// A disc of radius 4.5 px rendered as the simulator does (pixel-area coverage),
    /// bright marker 225 on face 35, moved by sub-pixel steps: the moment over the
    /// effective area gives the shift to 5 % (the sampling of a pattern whose rim is a
    /// pixel wide: −3.3 … +3.4 % for shifts up to a pixel).
    #[test]
    fn the_moment_over_the_effective_area_is_the_shift() {
        let (face, marker) = (35.0f64, 225.0f64);
        let c = Vector2::new(15.3, 14.6);
        let log_image = |centre: Vector2<f64>| -> Vec<f64> {
            let mut v = Vec::new();
            for y in 0..30 {
                for x in 0..30 {
                    let mut inside = 0;
                    for b in 0..16 {
                        for a in 0..16 {
                            let p = Vector2::new(
                                x as f64 - 0.5 + (a as f64 + 0.5) / 16.0,
                                y as f64 - 0.5 + (b as f64 + 0.5) / 16.0,
                            );
                            inside += ((p - centre).norm() <= 4.5) as usize;
                        }
                    }
                    let cover = inside as f64 / 256.0;
                    v.push((face + (marker - face) * cover).ln());
                }
            }
            v
        };
        let threshold = 0.2;
        let kappa = (marker / face).ln() / threshold;
        let area = effective_area(&circle(c, 4.5), kappa, threshold);
        let before = log_image(c);
        let shifts = (1..=10).flat_map(|k| {
            let k = f64::from(k);
            [
                Vector2::new(0.0, 0.1 * k),
                Vector2::new(0.07 * k, 0.07 * k),
                Vector2::new(-0.08 * k, 0.03 * k),
            ]
        });
        for shift in shifts {
            let after = log_image(c + shift);
            let mut moment = Vector2::zeros();
            for y in 0..30 {
                for x in 0..30 {
                    let i = y * 30 + x;
                    let events = (after[i] - before[i]) / threshold;
                    moment += (Vector2::new(x as f64, y as f64) - c) * events;
                }
            }
            let found = moment / (kappa * area);
            assert!(
                (found - shift).norm() <= 0.05 * shift.norm(),
                "{found} for {shift}"
            );
        }
    }
}
