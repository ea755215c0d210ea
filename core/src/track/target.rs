//! A single-target tracker for the binocular method (000): one marker per view, found
//! frame by frame by normalised cross-correlation (NCC) of a template, refined between
//! pixels, with a template policy that does not drift.
//!
//! - Search: the template's NCC at every whole-pixel offset within ±`search_px` of the
//!   last position, at each of the `scales` (the template resampled about its centre:
//!   a target moving towards or away from the camera); the best (offset, scale).
//! - Sub-pixel: the least-squares quadratic surface through the 3 × 3 NCC values
//!   around the best offset, its vertex; then, against the reference, Gauss–Newton on
//!   the translation with the frame sampled bicubically and its mean and gain matched
//!   (the quadratic alone locks towards whole pixels by a few hundredths).
//! - Templates: the reference (cut from the first frame at the user's pixel) gives the
//!   position whenever it matches (NCC ≥ `anchor_ncc`), so the track never
//!   accumulates the small errors of successive updates (drift); a recent template
//!   (the last frame's patch where the reference still matched) bridges frames where
//!   the appearance changed (glare, blur): the position then comes from it and the
//!   frame is flagged `anchored: false`. Below `lost_ncc` with both, the target is
//!   reported lost and the search stays where it was.
//! - A static light (a lamp's spot fixed in the image while the marker moves under
//!   it): the reference carries the light of the first frame, so the plain fit reads
//!   part of the light's fixed pattern as the marker and the motion short (3 % under
//!   a hot spot on the rim). Beside it, each frame is fitted with the light's
//!   variation across the template free; over the record those terms are fitted as
//!   a linear function of the displacement (what a static light gives to first
//!   order), and each frame's fit is moved to where its cost is least on that line
//!   (its normal matrix kept: no second pass over the frames). That track is taken
//!   where it reads the motion significantly larger than the plain fit (see
//!   `SCALE_DIFFERENCE`); elsewhere the plain fit, the less noisy, stays.
//!
//! Against a learned tracker such as DaSiamRPN (the paper's choice): that network
//! finds a target whose appearance changes a lot, at the cost of a GPU-class model
//! and box regression good to ~1 px; for one high-contrast marker moving sub-pixel
//! amplitudes, NCC against a fixed reference is as robust, runs at thousands of
//! frames/s on a CPU and is unbiased to hundredths of a pixel, and its reference
//! template cannot drift. It fails where the marker's look changes for good (a new
//! glint that stays): then its NCC drops and the frames say so.
//!
//! Pixels: (0, 0) the centre of the top-left pixel.

use nalgebra::{DMatrix, DVector, Matrix6, Vector2, Vector6};

use crate::imgproc::sample::{bicubic, bilinear};
use crate::imgproc::{GrayImage, ImageView};

/// How the target is tracked.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct TargetOptions {
    /// Side of the template (px, odd).
    pub template_px: usize,
    /// How far it is looked for about the last position (px).
    pub search_px: usize,
    /// Template scales tried (1 = as cut).
    pub scales: Vec<f64>,
    /// The reference anchors the position at this NCC or more.
    pub anchor_ncc: f64,
    /// Below this NCC with both templates the target is lost.
    pub lost_ncc: f64,
    /// σ of the Gaussian smoothing of every frame before matching (px; 0 = none):
    /// against interpolation's bias on sharp edges.
    pub smoothing_px: f64,
    /// The sensor's clipping level (e.g. 255): the pixels whose smoothed level is at
    /// it — in the frame or in the reference: a clipped neighbourhood, not a lone
    /// noisy pixel — and those the interpolation reaches from them are left out of
    /// the sub-pixel fit (a clipped pixel no longer says where an edge is). None:
    /// every pixel counts.
    pub clip_level: Option<f32>,
    /// The light model beside the plain sub-pixel fit (a gain and an offset): the
    /// reference times a factor varying across the template as a polynomial of this
    /// order (0 = none, 1 = linear, 2 = quadratic), held static over the frames by
    /// [`TargetTracker::static_light_corrections`] — a lamp's light that stays in
    /// the image while the marker moves under it.
    pub light_order: u8,
}

impl Default for TargetOptions {
    /// A 21 px template, ±8 px search, scales 0.97, 1, 1.03, anchored at NCC ≥ 0.9,
    /// lost below 0.5, 1 px smoothing, the quadratic light model.
    fn default() -> Self {
        Self {
            template_px: 21,
            search_px: 8,
            scales: vec![0.97, 1.0, 1.03],
            anchor_ncc: 0.9,
            lost_ncc: 0.5,
            smoothing_px: 1.0,
            clip_level: None,
            light_order: 2,
        }
    }
}

/// The target in one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TargetTrack {
    /// Its centre (px); the last good one when lost.
    pub pixel: Vector2<f64>,
    /// The NCC of the template that placed it.
    pub ncc: f64,
    /// The template scale that matched best.
    pub scale: f64,
    /// Whether the reference template placed it (else the recent one).
    pub anchored: bool,
    /// Whether it was lost in this frame.
    pub lost: bool,
}

/// Why the tracker cannot start.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TargetError {
    /// The template leaves the frame, or is not odd.
    #[error(
        "a {side} px template at ({x:.1}, {y:.1}) px does not fit the {w}×{h} px frame (or its side is even)"
    )]
    Template {
        /// Side.
        side: usize,
        /// Where.
        x: f64,
        /// Where.
        y: f64,
        /// Frame width.
        w: usize,
        /// Frame height.
        h: usize,
    },
    /// The template is flat: nothing to correlate.
    #[error("the template at ({x:.1}, {y:.1}) px is flat: pick the marker itself")]
    Flat {
        /// Where.
        x: f64,
        /// Where.
        y: f64,
    },
}

/// A template: its values, mean removed, and their norm.
#[derive(Debug, Clone)]
struct Template {
    values: Vec<f64>,
    mean: f64,
    norm: f64,
    side: usize,
}

impl Template {
    /// The patch of `side` × `side` centred at `centre`, the frame sampled at
    /// `scale`× the template's spacing (bilinear); None off the frame or flat.
    fn cut(frame: &ImageView, centre: Vector2<f64>, side: usize, scale: f64) -> Option<Self> {
        let half = (side / 2) as f64;
        let mut values = Vec::with_capacity(side * side);
        for j in 0..side {
            for i in 0..side {
                let x = centre.x + (i as f64 - half) * scale;
                let y = centre.y + (j as f64 - half) * scale;
                values.push(bilinear(frame, x, y)? as f64);
            }
        }
        let mean = values.iter().sum::<f64>() / values.len() as f64;
        values.iter_mut().for_each(|v| *v -= mean);
        let norm = values.iter().map(|v| v * v).sum::<f64>().sqrt();
        (norm > 1e-9).then_some(Self {
            values,
            mean,
            norm,
            side,
        })
    }

    /// NCC against the frame's whole-pixel patch centred at (`x`, `y`).
    fn ncc_at(&self, frame: &ImageView, x: i64, y: i64) -> Option<f64> {
        let half = (self.side / 2) as i64;
        let (x0, y0) = (x - half, y - half);
        if x0 < 0 || y0 < 0 {
            return None;
        }
        let patch = frame.window(x0 as usize, y0 as usize, self.side, self.side)?;
        let n = (self.side * self.side) as f64;
        let mut sum = 0.0;
        for j in 0..self.side {
            for &v in patch.row(j) {
                sum += v as f64;
            }
        }
        let mean = sum / n;
        let (mut dot, mut sq) = (0.0, 0.0);
        for j in 0..self.side {
            for (i, &v) in patch.row(j).iter().enumerate() {
                let d = v as f64 - mean;
                dot += d * self.values[j * self.side + i];
                sq += d * d;
            }
        }
        (sq > 1e-12).then(|| dot / (sq.sqrt() * self.norm))
    }
}

/// The frame's bicubic sample at (`x`, `y`) and its gradient (central differences
/// half a pixel either side); None off the frame.
fn sample_with_gradient(view: &ImageView, x: f64, y: f64) -> Option<(f64, Vector2<f64>)> {
    let v = bicubic(view, x, y)? as f64;
    let gx = (bicubic(view, x + 0.5, y)? - bicubic(view, x - 0.5, y)?) as f64;
    let gy = (bicubic(view, x, y + 0.5)? - bicubic(view, x, y - 0.5)?) as f64;
    Some((v, Vector2::new(gx, gy)))
}

/// `p` refined by Gauss–Newton on the translation: the frame sampled (bicubic) on the
/// template's grid about `p`, its mean taken off and its gain matched to the
/// template's, against the template; five steps at most, each under ±1 px; None when
/// the patch leaves the frame.
fn refine(
    view: &ImageView,
    t: &Template,
    scale: f64,
    mut p: Vector2<f64>,
    valid: Option<(&[bool], &Clipped)>,
) -> Option<Vector2<f64>> {
    let half = (t.side / 2) as f64;
    let spacing = 1.0 / scale;
    for _ in 0..5 {
        let mut values = Vec::with_capacity(t.values.len());
        let mut gradients = Vec::with_capacity(t.values.len());
        let mut reference = Vec::with_capacity(t.values.len());
        for j in 0..t.side {
            for i in 0..t.side {
                let x = p.x + (i as f64 - half) * spacing;
                let y = p.y + (j as f64 - half) * spacing;
                let k = j * t.side + i;
                if let Some((template_ok, clipped)) = valid
                    && (!template_ok[k] || clipped.near(x, y))
                {
                    continue;
                }
                let (v, g) = sample_with_gradient(view, x, y)?;
                values.push(v);
                gradients.push(g);
                reference.push(t.values[k]);
            }
        }
        if values.len() < 8 {
            return None;
        }
        // The reference over the pixels kept, its mean off again.
        let n = values.len() as f64;
        let reference_mean = reference.iter().sum::<f64>() / n;
        reference.iter_mut().for_each(|v| *v -= reference_mean);
        let reference_norm = reference.iter().map(|v| v * v).sum::<f64>().sqrt();
        let mean = values.iter().sum::<f64>() / n;
        let norm = values
            .iter()
            .map(|v| (v - mean).powi(2))
            .sum::<f64>()
            .sqrt();
        if norm < 1e-9 || reference_norm < 1e-9 {
            return None;
        }
        let gain = reference_norm / norm;
        let (mut h, mut b) = (nalgebra::Matrix2::zeros(), Vector2::zeros());
        for ((v, g), tv) in values.iter().zip(&gradients).zip(&reference) {
            let r = (v - mean) * gain - tv;
            let jg = g * gain;
            h += jg * jg.transpose();
            b += jg * r;
        }
        let step = h.lu().solve(&(-b))?;
        if step.norm() > 1.0 {
            return None;
        }
        p += step;
        if step.norm() < 1e-4 {
            break;
        }
    }
    Some(p)
}

/// `p` refined by Gauss–Newton on the translation with the light modelled: the frame
/// sampled (bicubic) on the template's grid about `p` against the reference times a
/// polynomial of `order` in the template's coordinates (px from its centre, over
/// its half side) plus an offset — a lamp's light that stays in the image while the
/// marker moves under it multiplies the reference by a factor that varies across it
/// with the displacement. The light's terms are solved for each step, the step is
/// the translation's part of the joint Gauss–Newton step; otherwise as [`refine`].
fn refine_lit(
    view: &ImageView,
    t: &Template,
    order: u8,
    mut p: Vector2<f64>,
    valid: Option<(&[bool], &Clipped)>,
) -> Option<LitFit> {
    let half = (t.side / 2) as f64;
    let factors = |u: f64, w: f64| -> ArrayVec6 {
        let all = [1.0, u, w, u * u, u * w, w * w];
        let n = if order >= 2 { 6 } else { 3 };
        ArrayVec6 { values: all, n }
    };
    let light = factors(0.0, 0.0).n;
    let params = 2 + light + 1;
    let mut fit = None;
    for _ in 0..5 {
        // The normal equations, accumulated: each row [∇v, −(light basis, 1)].
        let mut normal = DMatrix::<f64>::zeros(params, params);
        let mut jtv = DVector::<f64>::zeros(params);
        let mut row = vec![0.0; params];
        let mut count = 0;
        for j in 0..t.side {
            for i in 0..t.side {
                let x = p.x + i as f64 - half;
                let y = p.y + j as f64 - half;
                let k = j * t.side + i;
                if let Some((template_ok, clipped)) = valid
                    && (!template_ok[k] || clipped.near(x, y))
                {
                    continue;
                }
                let (v, g) = sample_with_gradient(view, x, y)?;
                let reference = t.values[k] + t.mean;
                let (u, w) = ((i as f64 - half) / half, (j as f64 - half) / half);
                row[0] = g.x;
                row[1] = g.y;
                for (slot, f) in row[2..].iter_mut().zip(factors(u, w)) {
                    *slot = -f * reference;
                }
                row[params - 1] = -1.0;
                for r in 0..params {
                    jtv[r] += row[r] * v;
                    for c in r..params {
                        normal[(r, c)] += row[r] * row[c];
                    }
                }
                count += 1;
            }
        }
        if count < 4 * params {
            return None;
        }
        normal.fill_lower_triangle_with_upper_triangle();
        // The light's terms at this `p` (least squares of the reference's basis on
        // the frame), then the joint step against the residual.
        let light_normal = normal.view((2, 2), (light + 1, light + 1)).clone_owned();
        let light_terms = light_normal
            .lu()
            .solve(&(-jtv.rows(2, light + 1).clone_owned()))?;
        let gradient = &jtv + normal.columns(2, light + 1) * &light_terms;
        let joint = normal.clone().lu().solve(&(-gradient))?;
        let step = Vector2::new(joint[0], joint[1]);
        if step.norm() > 1.0 {
            return None;
        }
        p += step;
        let mut theta = DVector::zeros(params);
        theta[0] = p.x;
        theta[1] = p.y;
        for c in 0..=light {
            theta[2 + c] = light_terms[c] + joint[2 + c];
        }
        fit = Some(LitFit { p, theta, normal });
        if step.norm() < 1e-4 {
            break;
        }
    }
    fit
}

/// Up to six light factors, without allocating.
struct ArrayVec6 {
    values: [f64; 6],
    n: usize,
}

impl IntoIterator for ArrayVec6 {
    type Item = f64;
    type IntoIter = std::iter::Take<std::array::IntoIter<f64, 6>>;
    fn into_iter(self) -> Self::IntoIter {
        self.values.into_iter().take(self.n)
    }
}

/// A frame's sub-pixel fit with the light modelled: the translation, every
/// parameter (translation, the light's terms — the constant first —, the offset)
/// and the fit's normal matrix JᵀJ in those parameters.
struct LitFit {
    p: Vector2<f64>,
    theta: DVector<f64>,
    normal: DMatrix<f64>,
}

/// A tracked frame's [`LitFit`], its displacement from the start (px) and which call
/// of [`TargetTracker::track`] it was.
struct LitFrame {
    call: usize,
    moved: Vector2<f64>,
    fit: LitFit,
    /// The plain fit's position (gain and offset only) less the light-modelled one
    /// (px).
    plain_shift: Vector2<f64>,
}

/// When the light-modelled track is taken over the plain fit: its scale larger (a
/// static light drags the plain fit towards rest, never away) by this much at
/// least — on the renderer a hot spot on the rim drags the plain fit by 3 %, and
/// the light model moves the scale by up to 1.6 % where nothing drags it (a broad
/// lamp whose plate clips from frame to frame) —, by this many standard errors,
/// and over a motion of this RMS at least (px, along its main direction): the
/// light's dependence on the displacement is learnt from the motion itself, and
/// under half a pixel RMS it is known too poorly (its scale was off by up to 5 %
/// either way at 0.24 px).
const SCALE_DIFFERENCE: f64 = 0.02;
const SCALE_SIGNIFICANT: f64 = 5.0;
const SCALE_MOTION_RMS_PX: f64 = 0.5;

/// The slope of `y` on `x` (least squares with an intercept) and its value over
/// its standard error; zeros with fewer than 16 points or no spread.
fn slope_significance(x: &[f64], y: &[f64]) -> (f64, f64) {
    let n = x.len().min(y.len());
    if n < 16 {
        return (0.0, 0.0);
    }
    let mean = |v: &[f64]| v[..n].iter().sum::<f64>() / n as f64;
    let (mx, my) = (mean(x), mean(y));
    let sxx: f64 = x[..n].iter().map(|a| (a - mx).powi(2)).sum();
    if sxx <= 0.0 {
        return (0.0, 0.0);
    }
    let slope = x[..n]
        .iter()
        .zip(y)
        .map(|(a, b)| (a - mx) * (b - my))
        .sum::<f64>()
        / sxx;
    let residual = x[..n]
        .iter()
        .zip(y)
        .map(|(a, b)| ((b - my) - slope * (a - mx)).powi(2))
        .sum::<f64>()
        / (n - 2) as f64;
    let error = (residual / sxx).sqrt();
    (
        slope,
        if error > 0.0 {
            slope.abs() / error
        } else {
            0.0
        },
    )
}

/// The translations of `frames` under the constraint that the light is static: each
/// frame's light terms (over its constant) are a linear function of the frame's
/// displacement, fitted over all frames; each fit then moved to where its
/// quadratic cost is least on that line. Returns each frame's change (px); none
/// with fewer than 16 frames.
fn static_light_corrections(frames: &[LitFrame]) -> Vec<(usize, Vector2<f64>)> {
    if frames.len() < 16 {
        return Vec::new();
    }
    let params = frames[0].fit.theta.len();
    let light = params - 3;
    let mut moved: Vec<Vector2<f64>> = frames.iter().map(|f| f.moved).collect();
    let mut changes = vec![Vector2::zeros(); frames.len()];
    for _ in 0..2 {
        // The light's relative terms against the displacement, c = c0 + Γ·d (c0:
        // what the reference's own noise puts in every frame's terms), the weak
        // direction of the motion damped.
        let n = frames.len() as f64;
        let mean = moved.iter().sum::<Vector2<f64>>() / n;
        let mut spread = nalgebra::Matrix2::zeros();
        for d in &moved {
            spread += (d - mean) * (d - mean).transpose();
        }
        spread += nalgebra::Matrix2::identity() * (1e-3 * spread.trace()).max(1e-12);
        let Some(inverse) = spread.try_inverse() else {
            return Vec::new();
        };
        let mut slope = vec![Vector2::zeros(); light - 1];
        let mut intercept = vec![0.0; light - 1];
        for j in 0..light - 1 {
            let relative = |f: &LitFrame| f.fit.theta[3 + j] / f.fit.theta[2];
            let c_mean = frames.iter().map(relative).sum::<f64>() / n;
            let mut cov = Vector2::zeros();
            for (f, d) in frames.iter().zip(&moved) {
                cov += (d - mean) * (relative(f) - c_mean);
            }
            slope[j] = inverse * cov;
            intercept[j] = c_mean - slope[j].dot(&mean);
        }
        for (k, (f, d)) in frames.iter().zip(moved.iter_mut()).enumerate() {
            let theta = &f.fit.theta;
            let a0 = theta[2];
            // θ − θ̂ = M·δ + e, δ = (translation, constant, offset).
            let mut m = DMatrix::zeros(params, 4);
            let mut e = DVector::zeros(params);
            m[(0, 0)] = 1.0;
            m[(1, 1)] = 1.0;
            m[(2, 2)] = 1.0;
            m[(params - 1, 3)] = 1.0;
            for j in 0..light - 1 {
                let on_line = intercept[j] + slope[j].dot(d);
                m[(3 + j, 0)] = a0 * slope[j].x;
                m[(3 + j, 1)] = a0 * slope[j].y;
                m[(3 + j, 2)] = on_line;
                e[3 + j] = a0 * on_line - theta[3 + j];
            }
            let h = &f.fit.normal;
            let reduced = m.transpose() * h * &m;
            let Some(delta) = reduced.lu().solve(&(-(m.transpose() * h * &e))) else {
                continue;
            };
            let change = Vector2::new(delta[0], delta[1]);
            changes[k] = change;
            *d = f.moved + change;
        }
    }
    frames
        .iter()
        .zip(changes)
        .map(|(f, c)| (f.call, c))
        .collect()
}

/// `frame` smoothed by σ `sigma_px` (a copy as it is for 0).
fn smooth(frame: &GrayImage, sigma_px: f64) -> GrayImage {
    if sigma_px > 0.0 {
        crate::imgproc::filter::gaussian_blur(frame, sigma_px)
    } else {
        frame.clone()
    }
}

/// Where a smoothed frame's pixels are at the clipping level, grown by the reach of
/// the bicubic interpolation (region coordinates).
struct Clipped {
    near: Vec<bool>,
    width: usize,
    height: usize,
}

impl Clipped {
    /// The clipped pixels of `raw` (at or above `level`), grown by `reach` px.
    fn of(raw: &GrayImage, level: f32, reach: usize) -> Self {
        let (w, h) = (raw.width(), raw.height());
        let mut near = vec![false; w * h];
        let r = reach as i64;
        for y in 0..h {
            for x in 0..w {
                if raw.get(x, y) < level {
                    continue;
                }
                for v in (y as i64 - r).max(0)..=(y as i64 + r).min(h as i64 - 1) {
                    for u in (x as i64 - r).max(0)..=(x as i64 + r).min(w as i64 - 1) {
                        near[v as usize * w + u as usize] = true;
                    }
                }
            }
        }
        Self {
            near,
            width: w,
            height: h,
        }
    }

    /// Whether the sample at (`x`, `y`) is within reach of a clipped pixel (or off
    /// the region).
    fn near(&self, x: f64, y: f64) -> bool {
        let (u, v) = (x.round(), y.round());
        if u < 0.0 || v < 0.0 || u >= self.width as f64 || v >= self.height as f64 {
            return true;
        }
        self.near[v as usize * self.width + u as usize]
    }
}

/// How far a clipped pixel of the smoothed frame reaches into its bicubic samples
/// (px).
const CLIP_REACH: usize = 2;
/// A smoothed pixel within this many grey levels of the clipping level is clipped:
/// its neighbourhood is (a lone noisy pixel at the level is smoothed away).
const CLIP_MARGIN: f32 = 2.0;

/// The single-target tracker of one view.
pub struct TargetTracker {
    options: TargetOptions,
    /// The reference template at each scale.
    reference: Vec<(f64, Template)>,
    /// The reference cut on the first frame's own pixels (no interpolation) about the
    /// whole pixel nearest the target, and the target's offset from that pixel: what
    /// the sub-pixel refinement matches.
    exact: (Template, Vector2<f64>),
    /// With a clipping level: which of the exact reference's pixels are free of it.
    exact_valid: Option<Vec<bool>>,
    recent: Option<Template>,
    last: Vector2<f64>,
    /// Where the target started (px).
    start: Vector2<f64>,
    /// Calls of `track` so far.
    calls: usize,
    /// With a light model: each anchored frame's fit.
    lit: Vec<LitFrame>,
}

/// The vertex of the least-squares quadratic through the 3 × 3 values `c[dy][dx]`
/// (offsets −1, 0, 1), clamped to ±1; (0, 0) when it is not a maximum.
fn quadratic_peak(c: &[[f64; 3]; 3]) -> Vector2<f64> {
    // f = a + b·x + c·y + d·x² + e·x·y + g·y².
    let mut m = Matrix6::zeros();
    let mut v = Vector6::zeros();
    for (j, row) in c.iter().enumerate() {
        for (i, &f) in row.iter().enumerate() {
            let (x, y) = (i as f64 - 1.0, j as f64 - 1.0);
            let r = Vector6::new(1.0, x, y, x * x, x * y, y * y);
            m += r * r.transpose();
            v += r * f;
        }
    }
    let Some(p) = m.lu().solve(&v) else {
        return Vector2::zeros();
    };
    let (b, cc, d, e, g) = (p[1], p[2], p[3], p[4], p[5]);
    // Gradient zero: [2d e; e 2g]·[x y] = −[b c]; a maximum needs it negative definite.
    let det = 4.0 * d * g - e * e;
    if !(d < 0.0 && det > 0.0) {
        return Vector2::zeros();
    }
    let x = (-2.0 * g * b + e * cc) / det;
    let y = (-2.0 * d * cc + e * b) / det;
    Vector2::new(x.clamp(-1.0, 1.0), y.clamp(-1.0, 1.0))
}

impl TargetTracker {
    /// Starts on `first` with the target at `at` (px).
    pub fn new(
        first: &GrayImage,
        at: Vector2<f64>,
        options: TargetOptions,
    ) -> Result<Self, TargetError> {
        let side = options.template_px;
        let misfit = TargetError::Template {
            side,
            x: at.x,
            y: at.y,
            w: first.width(),
            h: first.height(),
        };
        if side < 3 || side.is_multiple_of(2) {
            return Err(misfit);
        }
        let smoothed = smooth(first, options.smoothing_px);
        let view = smoothed.view();
        let mut reference = Vec::new();
        for &s in &options.scales {
            match Template::cut(&view, at, side, 1.0 / s) {
                Some(t) => reference.push((s, t)),
                None if Template::cut(&view, at, side, 1.0).is_none() => {
                    let outside = at.x < (side / 2) as f64
                        || at.y < (side / 2) as f64
                        || at.x + (side / 2) as f64 > (first.width() - 1) as f64
                        || at.y + (side / 2) as f64 > (first.height() - 1) as f64;
                    return Err(if outside {
                        misfit
                    } else {
                        TargetError::Flat { x: at.x, y: at.y }
                    });
                }
                None => {}
            }
        }
        let centre = at.map(f64::round);
        let Some(exact) = Template::cut(&view, centre, side, 1.0) else {
            return Err(TargetError::Flat { x: at.x, y: at.y });
        };
        if reference.is_empty() {
            return Err(TargetError::Flat { x: at.x, y: at.y });
        }
        let exact_valid = options.clip_level.map(|level| {
            let clipped = Clipped::of(&smoothed, level - CLIP_MARGIN, CLIP_REACH);
            let half = (side / 2) as f64;
            (0..side * side)
                .map(|k| {
                    let x = centre.x + (k % side) as f64 - half;
                    let y = centre.y + (k / side) as f64 - half;
                    !clipped.near(x, y)
                })
                .collect()
        });
        Ok(Self {
            options,
            recent: None,
            start: at,
            calls: 0,
            lit: Vec::new(),
            reference,
            exact_valid,
            exact: (exact, at - centre),
            last: at,
        })
    }

    /// The best whole-pixel offset of `template` within the search, its NCC and the
    /// 3 × 3 NCC values around it.
    fn search(
        &self,
        view: &ImageView,
        template: &Template,
        centre: Vector2<f64>,
    ) -> Option<(Vector2<i64>, f64, [[f64; 3]; 3])> {
        let r = self.options.search_px as i64;
        let (cx, cy) = (centre.x.round() as i64, centre.y.round() as i64);
        let mut best: Option<(Vector2<i64>, f64)> = None;
        for dy in -r..=r {
            for dx in -r..=r {
                if let Some(c) = template.ncc_at(view, cx + dx, cy + dy)
                    && best.is_none_or(|b| c > b.1)
                {
                    best = Some((Vector2::new(cx + dx, cy + dy), c));
                }
            }
        }
        let (at, ncc) = best?;
        let mut around = [[ncc; 3]; 3];
        for (j, row) in around.iter_mut().enumerate() {
            for (i, v) in row.iter_mut().enumerate() {
                *v = template
                    .ncc_at(view, at.x + i as i64 - 1, at.y + j as i64 - 1)
                    .unwrap_or(ncc - 1.0);
            }
        }
        Some((at, ncc, around))
    }

    /// The target in `frame`.
    pub fn track(&mut self, frame: &GrayImage) -> TargetTrack {
        let track = self.track_one(frame);
        self.calls += 1;
        track
    }

    /// With a light model: the change to each call's position (px; the call's
    /// index, from 0) that holds the light static over the calls so far — where
    /// that reads the motion's scale larger than the plain fit (gain and offset
    /// only, what `track` gives), which a static light drags towards rest, by the
    /// `SCALE_*` limits; none otherwise (the plain fit is the less noisy).
    pub fn static_light_corrections(&self) -> Vec<(usize, Vector2<f64>)> {
        let changes: Vec<(usize, Vector2<f64>)> = static_light_corrections(&self.lit)
            .into_iter()
            .zip(&self.lit)
            .map(|((call, change), f)| (call, change - f.plain_shift))
            .collect();
        let moved: Vec<Vector2<f64>> = self.lit.iter().map(|f| f.moved + f.plain_shift).collect();
        // Along the motion's main direction.
        let n = moved.len().max(1) as f64;
        let mean = moved.iter().sum::<Vector2<f64>>() / n;
        let spread = moved
            .iter()
            .map(|m| (m - mean) * (m - mean).transpose())
            .sum::<nalgebra::Matrix2<f64>>()
            / n;
        let eigen = spread.symmetric_eigen();
        let main = if eigen.eigenvalues[0] >= eigen.eigenvalues[1] {
            0
        } else {
            1
        };
        let axis: Vector2<f64> = eigen.eigenvectors.column(main).into();
        let d: Vec<f64> = moved.iter().map(|m| m.dot(&axis)).collect();
        let c: Vec<f64> = changes.iter().map(|(_, c)| c.dot(&axis)).collect();
        let (slope, significance) = slope_significance(&d, &c);
        let rescales = eigen.eigenvalues[main].sqrt() >= SCALE_MOTION_RMS_PX
            && slope >= SCALE_DIFFERENCE
            && significance >= SCALE_SIGNIFICANT;
        if rescales { changes } else { Vec::new() }
    }

    fn track_one(&mut self, frame: &GrayImage) -> TargetTrack {
        // Only the region the search can reach is smoothed and searched (frame
        // coordinates = region coordinates + `origin`).
        let margin = (self.options.template_px / 2
            + self.options.search_px
            + 4
            + (3.0 * self.options.smoothing_px).ceil() as usize) as i64;
        let (w, h) = (frame.width() as i64, frame.height() as i64);
        let (cx, cy) = (self.last.x.round() as i64, self.last.y.round() as i64);
        let (x0, y0) = ((cx - margin).clamp(0, w - 1), (cy - margin).clamp(0, h - 1));
        let (x1, y1) = (
            (cx + margin + 1).clamp(x0 + 1, w),
            (cy + margin + 1).clamp(y0 + 1, h),
        );
        let region = GrayImage::from_fn((x1 - x0) as usize, (y1 - y0) as usize, |x, y| {
            frame.get(x0 as usize + x, y0 as usize + y)
        });
        let origin = Vector2::new(x0 as f64, y0 as f64);
        let local = self.last - origin;
        let smoothed = smooth(&region, self.options.smoothing_px);
        let view = smoothed.view();
        let found = |(at, ncc, around): (Vector2<i64>, f64, [[f64; 3]; 3])| {
            (
                Vector2::new(at.x as f64, at.y as f64) + quadratic_peak(&around),
                ncc,
            )
        };
        // The reference at each scale; the best.
        let mut best: Option<(Vector2<f64>, f64, f64)> = None;
        for (s, t) in &self.reference {
            if let Some(hit) = self.search(&view, t, local) {
                let (p, ncc) = found(hit);
                if best.is_none_or(|b| ncc > b.1) {
                    best = Some((p, ncc, *s));
                }
            }
        }
        if let Some((p, ncc, scale)) = best
            && ncc >= self.options.anchor_ncc
        {
            // Refined against the exact reference where the scale has not changed.
            let (exact, offset) = &self.exact;
            let clipped = self
                .options
                .clip_level
                .map(|level| Clipped::of(&smoothed, level - CLIP_MARGIN, CLIP_REACH));
            let valid = self.exact_valid.as_deref().zip(clipped.as_ref());
            let p = if scale == 1.0 {
                let order = self.options.light_order;
                let plain = refine(&view, exact, 1.0, p - offset, valid);
                if let Some(plain) = plain
                    && order > 0
                    && let Some(fit) = refine_lit(&view, exact, order, p - offset, valid)
                {
                    self.lit.push(LitFrame {
                        call: self.calls,
                        moved: fit.p + offset + origin - self.start,
                        plain_shift: plain - fit.p,
                        fit,
                    });
                }
                plain.map_or(p, |c| c + offset)
            } else {
                p
            };
            self.recent = Template::cut(&view, p, self.options.template_px, 1.0);
            self.last = p + origin;
            return TargetTrack {
                pixel: p + origin,
                ncc,
                scale,
                anchored: true,
                lost: false,
            };
        }
        // The recent template bridges a changed look.
        let recent = self
            .recent
            .as_ref()
            .and_then(|t| self.search(&view, t, local))
            .map(found);
        let reference = best.map(|(p, n, _)| (p, n));
        let pick = match (reference, recent) {
            (Some(a), Some(b)) => Some(if b.1 > a.1 { (b, false) } else { (a, true) }),
            (Some(a), None) => Some((a, true)),
            (None, Some(b)) => Some((b, false)),
            (None, None) => None,
        };
        match pick {
            Some(((p, ncc), anchored)) if ncc >= self.options.lost_ncc => {
                self.last = p + origin;
                TargetTrack {
                    pixel: p + origin,
                    ncc,
                    scale: best.map_or(1.0, |b| b.2),
                    anchored,
                    lost: false,
                }
            }
            other => TargetTrack {
                pixel: self.last,
                ncc: other.map_or(0.0, |((_, n), _)| n),
                scale: 1.0,
                anchored: false,
                lost: true,
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};

    /// A bright disc of radius 5 px at `c` on a grey background with a dark square
    /// beside it (texture), 8 × 8 subsamples per pixel, Gaussian noise of `noise`.
    fn frame(c: Vector2<f64>, noise: f64, rng: &mut rand_chacha::ChaCha8Rng) -> GrayImage {
        let normal = Normal::new(0.0, noise.max(1e-12)).unwrap();
        GrayImage::from_fn(96, 72, |x, y| {
            let f = disc_coverage(x, y, c, 5.0, 8) as f32;
            80.0 * (1.0 - f) + 220.0 * f + normal.sample(rng) as f32
        })
    }

    /// The fraction of pixel (`x`, `y`) inside the disc of `radius` px at `c`, from
    /// `sub` × `sub` subsamples.
    fn disc_coverage(x: usize, y: usize, c: Vector2<f64>, radius: f64, sub: usize) -> f64 {
        let mut inside = 0;
        for sy in 0..sub {
            for sx in 0..sub {
                let px = x as f64 - 0.5 + (sx as f64 + 0.5) / sub as f64;
                let py = y as f64 - 0.5 + (sy as f64 + 0.5) / sub as f64;
                inside += usize::from((px - c.x).powi(2) + (py - c.y).powi(2) <= radius * radius);
            }
        }
        inside as f64 / (sub * sub) as f64
    }

    /// 0.4 px at 5 Hz and 0.1 px at 3 Hz, 240 frames, 1 grey level of noise on a 140
    /// level contrast: RMS error 0.0086 px when written (0.045 px with the quadratic
    /// peak alone, 0.025 refined without the smoothing).
    #[test]
    fn a_marker_moving_a_fraction_of_a_pixel_is_tracked_without_drift_and_its_loss_said() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(18);
        let at = |f: usize| {
            let t = f as f64 / 60.0;
            Vector2::new(
                48.2 + 0.4 * (std::f64::consts::TAU * 5.0 * t).sin(),
                35.7 + 0.1 * (std::f64::consts::TAU * 3.0 * t).cos(),
            )
        };
        let first = frame(at(0), 1.0, &mut rng);
        let mut tracker = TargetTracker::new(&first, at(0), TargetOptions::default()).unwrap();
        let mut sq = 0.0;
        let frames = 240;
        for f in 1..frames {
            let t = tracker.track(&frame(at(f), 1.0, &mut rng));
            assert!(!t.lost && t.anchored, "frame {f}: {t:?}");
            sq += (t.pixel - at(f)).norm_squared();
        }
        let rms = (sq / (frames - 1) as f64).sqrt();
        println!("single target, 0.4 px at 5 Hz, 1 grey level of noise: RMS error {rms:.4} px");
        assert!(rms < 0.02, "RMS {rms} px");
        // The marker covered (a flat frame): lost, and found again after.
        let flat = GrayImage::filled(96, 72, 80.0);
        let t = tracker.track(&flat);
        assert!(t.lost, "{t:?}");
        let t = tracker.track(&frame(at(5), 1.0, &mut rng));
        assert!(!t.lost && (t.pixel - at(5)).norm() < 0.1, "{t:?}");
        // A template off the frame, and on a flat spot.
        assert!(matches!(
            TargetTracker::new(&first, Vector2::new(3.0, 3.0), TargetOptions::default()),
            Err(TargetError::Template { .. })
        ));
        assert!(matches!(
            TargetTracker::new(&flat, Vector2::new(48.0, 36.0), TargetOptions::default()),
            Err(TargetError::Flat { .. })
        ));
    }

    /// A dark disc of radius 8 px at `c` (40 grey levels) on a plate (200) under a
    /// lamp's spot fixed in the image at `lamp` (σ 8 px, 2.2× the light at its
    /// centre; none with `None`), 4 × 4 subsamples per pixel, 1 grey level of noise;
    /// nothing clips.
    fn lit_frame(
        c: Vector2<f64>,
        lamp: Option<Vector2<f64>>,
        rng: &mut rand_chacha::ChaCha8Rng,
    ) -> GrayImage {
        let normal = Normal::new(0.0, 1.0).unwrap();
        GrayImage::from_fn(96, 72, |x, y| {
            let f = disc_coverage(x, y, c, 8.0, 4);
            let light = lamp.map_or(1.0, |s| {
                let d2 = (Vector2::new(x as f64, y as f64) - s).norm_squared();
                1.0 + 1.2 * (-d2 / 128.0).exp()
            });
            ((200.0 * (1.0 - f) + 40.0 * f) * light + normal.sample(rng)) as f32
        })
    }

    /// The scale of a track of 1 px at 5 Hz along x under a lamp beside the marker
    /// (`lamp`: its offset from the marker's rest), plain and with the static-light
    /// corrections: (plain, corrected, corrections made).
    fn scales_under(lamp: Option<Vector2<f64>>) -> (f64, f64, usize) {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let rest = Vector2::new(48.3, 35.6);
        let at = |f: usize| {
            rest + Vector2::new((std::f64::consts::TAU * 5.0 * f as f64 / 60.0).sin(), 0.0)
        };
        let lamp = lamp.map(|l| rest + l);
        let options = TargetOptions {
            template_px: 27,
            ..TargetOptions::default()
        };
        let mut tracker =
            TargetTracker::new(&lit_frame(at(0), lamp, &mut rng), at(0), options).unwrap();
        let mut tracked: Vec<Vector2<f64>> = (1..180)
            .map(|f| tracker.track(&lit_frame(at(f), lamp, &mut rng)).pixel)
            .collect();
        let scale = |tracked: &[Vector2<f64>]| {
            let (mut sxy, mut sxx) = (0.0, 0.0);
            for (k, p) in tracked.iter().enumerate() {
                let truth = at(k + 1).x - rest.x;
                sxy += truth * (p.x - rest.x);
                sxx += truth * truth;
            }
            sxy / sxx
        };
        let plain = scale(&tracked);
        let corrections = tracker.static_light_corrections();
        for &(call, change) in &corrections {
            tracked[call] += change;
        }
        (plain, scale(&tracked), corrections.len())
    }

    #[test]
    fn a_static_light_beside_the_marker_does_not_shorten_the_motion() {
        // The spot's centre 3.3 radii from the marker's: 0.9495 and 0.9948 when
        // written.
        let (plain, corrected, n) = scales_under(Some(Vector2::new(26.0, -6.0)));
        println!(
            "under a lamp: scale plain {plain:.4}, with the static light {corrected:.4} ({n} frames)"
        );
        assert!(
            plain < 0.97,
            "the lamp does not drag the plain fit: {plain}"
        );
        assert!(
            (corrected - 1.0).abs() < 0.3 * (plain - 1.0).abs(),
            "{corrected} against {plain}"
        );
        assert_eq!(n, 179);
        // Evenly lit: the plain fit is right, and it stays.
        let (plain, corrected, n) = scales_under(None);
        assert!((plain - 1.0).abs() < 0.005, "{plain}");
        assert_eq!((n, corrected), (0, plain));
    }
}
