//! A round marker's centre from its rim, for over-exposed scenes: where the marker's
//! surroundings clip, the rim's partly covered pixels clip with them on that side, and
//! every centroid (of a mask, or weighted by the levels) is pulled away from it. Here
//! the rim is found along rays from a rough centre — the crossing of the level halfway
//! between the marker's inside and the ray's outside. Where the brighter side clips,
//! its level is unknown: the halfway level is then the darker side's times the
//! marker's contrast ratio (bright / dark) measured on the rays that do not clip —
//! light multiplies both sides alike, so the ratio holds under uneven light (a black
//! level or veiling glare would add to it: taken as none); the darker side's level
//! at the rim comes from a plane through every ray's darker-side samples, the light
//! varying across the marker —, and a ray whose
//! halfway level itself clips is left out. With too few unclipped rays for the ratio,
//! a clipped ray is kept only if its rise is as long beyond its middle as before it
//! (a blurred edge's is; a clipped one ends early). Then a circle is fitted to the
//! crossings (algebraic fit, then geometric Gauss–Newton, then the points beyond 3 robust
//! σ left out and the fit repeated). A marker seen obliquely is an ellipse: this fit
//! is for markers facing the camera, as the binocular method's are.
//!
//! Pixels: (0, 0) the centre of the top-left pixel of the image given.

use nalgebra::{Matrix3, Vector2, Vector3};

use super::GrayImage;
use super::sample::bilinear;

/// Rays cast from the rough centre.
const RAYS: usize = 72;
/// Step along a ray (px).
const STEP: f64 = 0.25;
/// The fewest rays a fit needs.
const MIN_RAYS: usize = 16;
/// Beside a clipped level, with no ratio of the sides known, a ray whose rise beyond
/// its middle is this much shorter (or longer) than before it is left out.
const CLIPPED_ASYMMETRY: f64 = 0.88;

/// The circle fitted to a marker's rim.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RimFit {
    /// Its centre (px, the image's).
    pub centre: Vector2<f64>,
    /// Its radius (px).
    pub radius: f64,
    /// Rays whose crossing was fitted.
    pub rays_used: usize,
    /// Rays left out: no crossing, a halfway level that clips, or beyond 3 robust σ.
    pub rays_left_out: usize,
    /// Rays used whose brighter side clips (placed by the contrast ratio).
    pub rays_clipped: usize,
    /// RMS distance of the fitted crossings from the circle (px).
    pub rms_px: f64,
    /// The contrast ratio (bright / dark side) used, when there was one: the
    /// marker's, to be given to the next frames' fits (exposure changes leave it).
    pub ratio: Option<f32>,
}

/// One ray's samples from 0.4 `r` to `r` + 4 px: (distance, level), and the mean
/// level inside (the 2 px before `r` − 4 px) and outside (from `r` + 2 px).
struct Ray {
    profile: Vec<(f64, f32)>,
    inner: f32,
    outer: f32,
    /// The samples inside and outside (index ranges into `profile`).
    inner_range: std::ops::Range<usize>,
    outer_from: usize,
    /// The darker side's level at the rim, from the plane through every ray's
    /// darker-side samples (the light varies across the marker).
    dark_at_rim: f32,
    /// Whether a sample inside or outside reaches the clipping level.
    clipped: bool,
}

impl Ray {
    fn cast(img: &GrayImage, c: Vector2<f64>, d: Vector2<f64>, r: f64, clip: f32) -> Option<Self> {
        let view = img.view();
        let (s0, s1) = (0.4 * r, r + 4.0);
        let n = ((s1 - s0) / STEP).ceil() as usize + 1;
        let mut profile = Vec::with_capacity(n);
        for k in 0..n {
            let s = s0 + k as f64 * STEP;
            let p = c + d * s;
            profile.push((s, bilinear(&view, p.x, p.y)?));
        }
        let mean = |v: &[(f64, f32)]| v.iter().map(|p| p.1).sum::<f32>() / v.len().max(1) as f32;
        // Inside: up to 4 px before the rim (beyond the blur's reach and the
        // bilinear samples' neighbours); outside: from 2 px beyond the rim.
        let inner_to = profile
            .iter()
            .position(|(s, _)| *s > r - 4.0)
            .unwrap_or(0)
            .max(1);
        let inner_from = inner_to.saturating_sub(8);
        let outer_from = profile.iter().position(|(s, _)| *s >= r + 2.0)?;
        let (inner, outer) = (
            mean(&profile[inner_from..inner_to]),
            mean(&profile[outer_from..]),
        );
        let clipped = profile[inner_from..inner_to]
            .iter()
            .chain(&profile[outer_from..])
            .any(|p| p.1 >= clip - 0.5);
        ((outer - inner).abs() >= 10.0).then_some(Self {
            profile,
            inner,
            outer,
            inner_range: inner_from..inner_to,
            outer_from,
            dark_at_rim: inner.min(outer),
            clipped,
        })
    }

    /// The darker side's level at the rim and the brighter side's level.
    fn sides(&self) -> (f32, f32) {
        (self.dark_at_rim, self.inner.max(self.outer))
    }

    /// The darker side's samples: inside for a dark marker, else outside.
    fn dark_samples(&self, dark_marker: bool) -> &[(f64, f32)] {
        if dark_marker {
            &self.profile[self.inner_range.clone()]
        } else {
            &self.profile[self.outer_from..]
        }
    }

    /// Where the profile first crosses `level` (px from the centre).
    fn crossing(&self, level: f32) -> Option<f64> {
        let rising = self.outer > self.inner;
        let above = |v: f32| if rising { v > level } else { v < level };
        let p = &self.profile;
        let k = p.windows(2).position(|w| !above(w[0].1) && above(w[1].1))?;
        let ((sa, va), (sb, vb)) = (p[k], p[k + 1]);
        Some(sa + (sb - sa) * ((level - va) / (vb - va)) as f64)
    }

    /// The rim along this ray: the halfway crossing between its sides; where the
    /// brighter side clips, the halfway level from `ratio` (bright / dark) when
    /// given and below the clip, else the ray's own halfway unless its rise ends
    /// early.
    fn rim(&self, clip: f32, ratio: Option<f32>) -> Option<f64> {
        let (dark, bright) = self.sides();
        if !self.clipped {
            return self.crossing(0.5 * (dark + bright));
        }
        if let Some(ratio) = ratio {
            let level = 0.5 * dark * (1.0 + ratio);
            return (level < clip - 1.0).then(|| self.crossing(level)).flatten();
        }
        let q = |f: f32| self.inner + f * (self.outer - self.inner);
        let (s10, s50, s90) = (
            self.crossing(q(0.1))?,
            self.crossing(q(0.5))?,
            self.crossing(q(0.9))?,
        );
        let asymmetry = (s90 - s50) / (s50 - s10).max(1e-6);
        (CLIPPED_ASYMMETRY..1.0 / CLIPPED_ASYMMETRY)
            .contains(&asymmetry)
            .then_some(s50)
    }
}

/// The plane a + b·x + c·y through (point, level) samples, least squares: (a, b, c).
fn fit_plane(samples: &[(Vector2<f64>, f64)]) -> Option<Vector3<f64>> {
    let mut ata = Matrix3::zeros();
    let mut atb = Vector3::zeros();
    for (p, v) in samples {
        let row = Vector3::new(1.0, p.x, p.y);
        ata += row * row.transpose();
        atb += row * *v;
    }
    ata.lu().solve(&atb)
}

/// The algebraic (Kåsa) circle through `points`: centre and radius.
fn algebraic_circle(points: &[Vector2<f64>]) -> Option<(Vector2<f64>, f64)> {
    // x² + y² + D x + E y + F = 0 in the least-squares sense.
    let mut ata = Matrix3::zeros();
    let mut atb = Vector3::zeros();
    for p in points {
        let row = Vector3::new(p.x, p.y, 1.0);
        ata += row * row.transpose();
        atb += row * -(p.x * p.x + p.y * p.y);
    }
    let s = ata.lu().solve(&atb)?;
    let c = Vector2::new(-s.x / 2.0, -s.y / 2.0);
    let r2 = c.norm_squared() - s.z;
    (r2 > 0.0).then(|| (c, r2.sqrt()))
}

/// Gauss–Newton on the points' distances from the circle.
fn geometric_circle(
    points: &[Vector2<f64>],
    (mut c, mut r): (Vector2<f64>, f64),
) -> (Vector2<f64>, f64) {
    for _ in 0..10 {
        let mut jtj = Matrix3::zeros();
        let mut jtr = Vector3::zeros();
        for p in points {
            let d = p - c;
            let dist = d.norm().max(1e-12);
            let res = dist - r;
            let j = Vector3::new(-d.x / dist, -d.y / dist, -1.0);
            jtj += j * j.transpose();
            jtr += j * res;
        }
        let Some(step) = jtj.lu().solve(&-jtr) else {
            break;
        };
        c += Vector2::new(step.x, step.y);
        r += step.z;
        if step.norm() < 1e-9 {
            break;
        }
    }
    (c, r)
}

/// The circle of the marker about `rough` (px) of about `radius` px in `img`, whose
/// levels clip at `clip`; `known_ratio`, the marker's contrast ratio from an earlier
/// frame, places the clipped rays when this frame has too few unclipped ones to
/// measure it (an exposure that clips the whole surroundings); None when too few
/// rays give a crossing.
pub fn fit_rim(
    img: &GrayImage,
    rough: Vector2<f64>,
    radius: f64,
    clip: f32,
    known_ratio: Option<f32>,
) -> Option<RimFit> {
    if !(radius > 1.0) {
        return None;
    }
    let mut centre = rough;
    let mut r = radius;
    let mut result = None;
    // Twice: the second pass casts its rays from the first fit's centre.
    for _ in 0..2 {
        let rays: Vec<(Vector2<f64>, Ray)> = (0..RAYS)
            .filter_map(|k| {
                let a = k as f64 * std::f64::consts::TAU / RAYS as f64;
                let d = Vector2::new(a.cos(), a.sin());
                Ray::cast(img, centre, d, r, clip).map(|ray| (d, ray))
            })
            .collect();
        let dark_marker =
            rays.iter().filter(|(_, ray)| ray.inner < ray.outer).count() * 2 >= rays.len();
        let dark_side: Vec<(Vector2<f64>, f64)> = rays
            .iter()
            .flat_map(|(d, ray)| {
                ray.dark_samples(dark_marker)
                    .iter()
                    .map(move |&(s, v)| (centre + d * s, v as f64))
            })
            .collect();
        let plane = fit_plane(&dark_side)?;
        let rays: Vec<(Vector2<f64>, Ray)> = rays
            .into_iter()
            .map(|(d, mut ray)| {
                let p = centre + d * r;
                ray.dark_at_rim = (plane.x + plane.y * p.x + plane.z * p.y) as f32;
                (d, ray)
            })
            .collect();
        // The sides' ratio where nothing clips: the marker's contrast in reflectance,
        // whatever the light on each ray.
        let mut ratios: Vec<f32> = rays
            .iter()
            .filter(|(_, ray)| !ray.clipped)
            .map(|(_, ray)| ray.sides())
            .filter(|(dark, _)| *dark > 1.0)
            .map(|(dark, bright)| bright / dark)
            .collect();
        ratios.sort_by(f32::total_cmp);
        let ratio = (ratios.len() >= MIN_RAYS / 2)
            .then(|| ratios[ratios.len() / 2])
            .or(known_ratio);
        let points: Vec<(Vector2<f64>, bool)> = rays
            .iter()
            .filter_map(|(d, ray)| ray.rim(clip, ratio).map(|s| (centre + d * s, ray.clipped)))
            .collect();
        if points.len() < MIN_RAYS {
            return None;
        }
        let all: Vec<Vector2<f64>> = points.iter().map(|p| p.0).collect();
        let mut fit = geometric_circle(&all, algebraic_circle(&all)?);
        let residual = |p: &Vector2<f64>, fit: &(Vector2<f64>, f64)| (p - fit.0).norm() - fit.1;
        let mut sorted: Vec<f64> = all.iter().map(|p| residual(p, &fit).abs()).collect();
        sorted.sort_by(f64::total_cmp);
        let sigma = (1.4826 * sorted[sorted.len() / 2]).max(0.02);
        let kept: Vec<(Vector2<f64>, bool)> = points
            .iter()
            .filter(|(p, _)| residual(p, &fit).abs() <= 3.0 * sigma)
            .copied()
            .collect();
        if kept.len() < MIN_RAYS {
            return None;
        }
        let kept_points: Vec<Vector2<f64>> = kept.iter().map(|p| p.0).collect();
        fit = geometric_circle(&kept_points, fit);
        let rms = (kept_points
            .iter()
            .map(|p| residual(p, &fit).powi(2))
            .sum::<f64>()
            / kept.len() as f64)
            .sqrt();
        (centre, r) = fit;
        result = Some(RimFit {
            centre,
            radius: r,
            rays_used: kept.len(),
            rays_left_out: RAYS - kept.len(),
            rays_clipped: kept.iter().filter(|p| p.1).count(),
            rms_px: rms,
            ratio,
        });
    }
    result
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A dark disc of radius `r` at `c` on a background lit by `light(x, y)` (× the
    /// plate's level 200), through a 1 px blur, clipped at 255.
    fn lit_disc(c: Vector2<f64>, r: f64, light: impl Fn(f64, f64) -> f64) -> GrayImage {
        let sharp = GrayImage::from_fn(64, 64, |x, y| {
            let mut inside = 0;
            for sy in 0..8 {
                for sx in 0..8 {
                    let px = x as f64 - 0.5 + (sx as f64 + 0.5) / 8.0;
                    let py = y as f64 - 0.5 + (sy as f64 + 0.5) / 8.0;
                    inside += usize::from((Vector2::new(px, py) - c).norm() <= r);
                }
            }
            let f = inside as f64 / 64.0;
            (light(x as f64, y as f64) * (200.0 * (1.0 - f) + 30.0 * f)) as f32
        });
        let mut img = super::super::filter::gaussian_blur(&sharp, 1.0);
        img.data_mut()
            .iter_mut()
            .for_each(|v| *v = v.clamp(0.0, 255.0));
        img
    }

    #[test]
    fn the_centre_holds_where_one_side_of_the_surroundings_clips() {
        let c = Vector2::new(31.37, 30.82);
        // A lamp's hot spot up and to the right: 1.8× the light there.
        let hot = |x: f64, y: f64| {
            1.0 + 0.8 * (-((x - 60.0).powi(2) + (y - 12.0).powi(2)) / (2.0 * 24.0f64.powi(2))).exp()
        };
        let img = lit_disc(c, 9.5, hot);
        let fit = fit_rim(&img, Vector2::new(31.0, 31.0), 9.5, 255.0, None).unwrap();
        assert!((fit.centre - c).norm() < 0.02, "{:?} for {c}", fit.centre);
        assert!(fit.rays_clipped > 10, "the hot side clips: {fit:?}");
        // The weighted centroid of the same pixels is pulled away from the hot side.
        let (mut sw, mut s) = (0.0, Vector2::zeros());
        for y in 0..64 {
            for x in 0..64 {
                let w = (255.0 - img.get(x, y)).max(0.0) as f64;
                sw += w;
                s += Vector2::new(x as f64, y as f64) * w;
            }
        }
        let centroid = s / sw;
        assert!(
            (centroid - c).norm() > 0.1,
            "{centroid}: the case tests nothing"
        );
        // Given the ratio the first fit measured, as good.
        let again = fit_rim(&img, Vector2::new(31.0, 31.0), 9.5, 255.0, fit.ratio).unwrap();
        assert!((again.centre - c).norm() < 0.02, "{:?}", again.centre);
        // Evenly lit, nothing is left out but the fit is as good.
        let even = fit_rim(&lit_disc(c, 9.5, |_, _| 1.0), c, 9.5, 255.0, None).unwrap();
        assert!((even.centre - c).norm() < 0.01, "{:?}", even.centre);
        assert!((even.radius - 9.5).abs() < 0.2, "{even:?}");
        // Nothing there: no fit.
        assert!(fit_rim(&GrayImage::filled(64, 64, 200.0), c, 9.5, 255.0, None).is_none());
    }
}
