//! Time offsets between recordings: any two sampled signals (event-count histograms of
//! two event cameras, the audio of two videos with a hand clap) are pre-whitened by
//! the first-order filter y(n) = x(n) − α·x(n−1) with α the least-squares AR(1)
//! coefficient of the (mean-removed) signals, cross-correlated over a range of lags,
//! and the peak refined between lags (a parabola as in the papers, or a triangle; see
//! [`PeakFit`]). Also linear
//! interpolation of tracks to sub-frame times, to apply an offset to frame data, and
//! [`align_tracks`]: frame cameras with known clock offsets brought onto the reference
//! camera's times (cubic interpolation of each camera's own tracks).
//!
//! Convention: an `offset` of +d means a happening stamped t in A is stamped t + d in
//! B, so B's times minus d are on A's clock.

/// The tracks with every camera's observations moved onto the reference clock: camera
/// k's frame f was exposed at t_f + `offsets_s[k]` (s; a missing entry is 0), so its
/// position at t_f is interpolated from its own frames at the fractional frame
/// f − offset/Δt — cubic (Lagrange through four consecutive frames: the two on each
/// side, else three after or three before it beside a gap, else — at the camera's
/// first or last frame, less than a frame beyond it — the four nearest, extrapolated),
/// linear between the two around it where only they are, else the observation is
/// missing. Cameras without an offset are kept as they are. Δt comes from the frames
/// with a time; without two of them there is no rate to shift by (`SyncError::NoRate`).
pub fn align_tracks(
    tracks: &crate::tracks::Tracks2d,
    offsets_s: &[f64],
) -> Result<crate::tracks::Tracks2d, SyncError> {
    use crate::tracks::{MarkerObservation, Tracks2d};
    use std::collections::BTreeMap;
    let n = tracks.frames();
    let timed: Vec<(usize, f64)> = (0..n)
        .filter(|&f| tracks.t_s[f].is_finite())
        .map(|f| (f, tracks.t_s[f]))
        .collect();
    let dt = match (timed.first(), timed.last()) {
        (Some(&(f0, t0)), Some(&(f1, t1))) if f1 > f0 && t1 > t0 => (t1 - t0) / (f1 - f0) as f64,
        _ => return Err(SyncError::NoRate),
    };
    let offset = |k: usize| offsets_s.get(k).copied().unwrap_or(0.0);
    let mut out = Tracks2d {
        t_s: tracks.t_s.clone(),
        observations: Vec::with_capacity(tracks.observations.len()),
    };
    // Each shifted camera's tracks, per marker, by frame.
    let mut series: BTreeMap<(u16, u32), Vec<Option<nalgebra::Vector2<f64>>>> = BTreeMap::new();
    for o in &tracks.observations {
        if offset(o.camera as usize) == 0.0 {
            out.observations.push(*o);
        } else {
            series
                .entry((o.camera, o.marker))
                .or_insert_with(|| vec![None; n])[o.frame as usize] = Some(o.pixel);
        }
    }
    for ((camera, marker), values) in &series {
        let shift = offset(*camera as usize) / dt;
        let first = values.iter().position(Option::is_some).unwrap_or(0) as i64;
        let last = values.iter().rposition(Option::is_some).unwrap_or(0) as i64;
        let at = |i: i64| -> Option<nalgebra::Vector2<f64>> {
            usize::try_from(i)
                .ok()
                .and_then(|i| values.get(i).copied().flatten())
        };
        for f in 0..n {
            let x = f as f64 - shift;
            let i0 = x.floor() as i64;
            let u = x - i0 as f64;
            // Lagrange through frames first..first+3, evaluated at x.
            let cubic = |first: i64| -> Option<nalgebra::Vector2<f64>> {
                let mut p = nalgebra::Vector2::zeros();
                for k in first..first + 4 {
                    let w: f64 = (first..first + 4)
                        .filter(|&m| m != k)
                        .map(|m| (x - m as f64) / (k - m) as f64)
                        .product();
                    p += at(k)? * w;
                }
                Some(p)
            };
            let linear = || Some(at(i0)? * (1.0 - u) + at(i0 + 1)? * u);
            // Extrapolation only beyond the camera's first or last frame, not into a gap.
            let before = || (i0 < first).then(|| cubic(i0 + 1)).flatten();
            let after = || (i0 >= last).then(|| cubic(i0 - 3)).flatten();
            let found = cubic(i0 - 1)
                .or_else(|| cubic(i0))
                .or_else(|| cubic(i0 - 2))
                .or_else(before)
                .or_else(after)
                .or_else(linear);
            if let Some(pixel) = found {
                out.observations.push(MarkerObservation {
                    frame: f as u32,
                    camera: *camera,
                    marker: *marker,
                    pixel,
                });
            }
        }
    }
    Ok(out)
}

/// The result of [`offset`].
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SyncResult {
    /// B's lag behind A (in the signals' time unit; see the module's convention).
    pub offset: f64,
    /// The AR(1) coefficient used for pre-whitening.
    pub alpha: f64,
    /// Normalised cross-correlation at the peak (−1 to 1).
    pub peak: f64,
    /// The whitened signals' normalised cross-correlation at lags −max_lag..=max_lag
    /// (samples).
    pub correlation: Vec<f64>,
    /// The other peaks as high as [`RIVAL_FRACTION`] of the highest, each apart from it
    /// by a dip below that: (offset, height), highest first. A steady vibration's
    /// correlation repeats every (half) period, and then any of them may be the offset.
    pub rivals: Vec<(f64, f64)>,
    /// The rivals' even spacing ([`repeat_period`]): the offset is known only up to
    /// whole multiples of it.
    pub period: Option<f64>,
}

/// How high another correlation peak must be, as a fraction of the highest, to make
/// the offset ambiguous.
pub const RIVAL_FRACTION: f64 = 0.8;

/// The spacing of a correlation's repeating peaks: the rivals' distances from the
/// highest peak at `offset` fitted as whole multiples n·P (least squares, n from the
/// nearest rival), each within a tenth of P of its multiple; None without rivals or
/// when they do not repeat evenly.
pub fn repeat_period(offset: f64, rivals: &[(f64, f64)]) -> Option<f64> {
    let first = rivals
        .iter()
        .map(|r| (r.0 - offset).abs())
        .fold(f64::INFINITY, f64::min);
    if !(first.is_finite() && first > 0.0) {
        return None;
    }
    let steps: Vec<(f64, f64)> = rivals
        .iter()
        .map(|r| {
            let d = r.0 - offset;
            ((d / first).round(), d)
        })
        .collect();
    let (num, den) = steps
        .iter()
        .fold((0.0, 0.0), |(a, b), (n, d)| (a + n * d, b + n * n));
    let period = num / den;
    steps
        .iter()
        .all(|(n, d)| *n != 0.0 && (d - n * period).abs() <= 0.1 * period)
        .then_some(period)
}

/// `offset` moved by whole `period`s to the one nearest zero (unchanged without a
/// period): the choice when the clocks are known to be within half a period.
pub fn nearest_zero(offset: f64, period: Option<f64>) -> f64 {
    match period {
        Some(p) if p > 0.0 => offset - (offset / p).round() * p,
        _ => offset,
    }
}

/// The highest sample of every run of `c` at or above `fraction` of `c[best]` except
/// the run holding `best`.
fn rival_peaks(c: &[f64], best: usize, fraction: f64) -> Vec<usize> {
    let level = fraction * c[best];
    let mut rivals = Vec::new();
    let mut k = 0;
    while k < c.len() {
        if c[k] < level {
            k += 1;
            continue;
        }
        let start = k;
        while k < c.len() && c[k] >= level {
            k += 1;
        }
        if !(start..k).contains(&best) {
            let top = (start..k).max_by(|&a, &b| c[a].total_cmp(&c[b]));
            rivals.extend(top);
        }
    }
    rivals
}

/// A sync check that cannot be done.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SyncError {
    /// Too few samples overlap.
    #[error("the two signals overlap in {overlap} samples; at least {needed} are needed")]
    TooShort {
        /// Samples that overlap at the largest lag.
        overlap: usize,
        /// The least accepted.
        needed: usize,
    },
    /// A signal is constant after whitening.
    #[error("a signal has no variation to correlate")]
    Flat,
    /// The tracks' frames have no two times to take the frame interval from.
    #[error("the tracks have fewer than two frames with a time: no frame interval to shift by")]
    NoRate,
}

/// The least-squares AR(1) coefficient pooled over `signals` (each mean-removed).
pub fn ar1_alpha(signals: &[&[f64]]) -> f64 {
    let (mut num, mut den) = (0.0, 0.0);
    for s in signals {
        let mean = s.iter().sum::<f64>() / s.len().max(1) as f64;
        for w in s.windows(2) {
            num += (w[1] - mean) * (w[0] - mean);
            den += (w[0] - mean) * (w[0] - mean);
        }
    }
    if den > 0.0 { num / den } else { 0.0 }
}

/// y(n) = x(n) − α·x(n−1) of the mean-removed signal (one sample shorter).
pub fn whiten(x: &[f64], alpha: f64) -> Vec<f64> {
    let mean = x.iter().sum::<f64>() / x.len().max(1) as f64;
    x.windows(2)
        .map(|w| (w[1] - mean) - alpha * (w[0] - mean))
        .collect()
}

/// The normalised cross-correlation of `a` and `b` at each lag in −max_lag..=max_lag
/// (samples): c(k) = Σ a(n)·b(n+k) / √(Σa² Σb²) over the overlap.
pub fn cross_correlation(a: &[f64], b: &[f64], max_lag: usize) -> Vec<f64> {
    let norm = (a.iter().map(|v| v * v).sum::<f64>() * b.iter().map(|v| v * v).sum::<f64>()).sqrt();
    (-(max_lag as i64)..=max_lag as i64)
        .map(|k| {
            let s: f64 = (0..a.len())
                .filter_map(|n| {
                    let m = n as i64 + k;
                    (m >= 0 && (m as usize) < b.len()).then(|| a[n] * b[m as usize])
                })
                .sum();
            if norm > 0.0 { s / norm } else { 0.0 }
        })
        .collect()
}

/// How the correlation peak is located between samples.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PeakFit {
    /// A parabola through the peak and its neighbours (the papers' choice): exact for
    /// smooth peaks, biased towards whole samples (up to ~0.2 sample) for the
    /// triangular peak of binned, whitened signals.
    Parabola,
    /// The triangle one sample wide on each side — the correlation of two binned,
    /// whitened copies of one signal — through the three: the centroid
    /// (r − l)/(l + m + r) of the peak and its neighbours (negatives taken as 0).
    #[default]
    Triangle,
    /// A least-squares parabola through every sample of the peak's top (within 2 % of
    /// its height above the curve's lowest value): for the broad, noisy peak of
    /// unwhitened counts (α = 0), such as the event rate of a vibrating structure seen
    /// by two cameras, whose shared part is its smooth envelope.
    Broad,
}

impl PeakFit {
    /// The peak's position relative to sample `best` of `c`, the curve's maximum.
    pub fn locate(self, c: &[f64], best: usize) -> f64 {
        if best == 0 || best + 1 >= c.len() {
            return 0.0;
        }
        if self != Self::Broad {
            return self.refine(c[best - 1], c[best], c[best + 1]);
        }
        let lowest = c.iter().copied().fold(f64::INFINITY, f64::min);
        let top = c[best] - 0.02 * (c[best] - lowest);
        let from = (0..best)
            .rev()
            .take_while(|&k| c[k] >= top)
            .last()
            .unwrap_or(best - 1);
        let to = (best + 1..c.len())
            .take_while(|&k| c[k] >= top)
            .last()
            .unwrap_or(best + 1);
        // y = a + b·k + q·k² by least squares, k relative to `best`.
        let mut m = nalgebra::Matrix3::zeros();
        let mut v = nalgebra::Vector3::zeros();
        for (k, &y) in c.iter().enumerate().take(to + 1).skip(from) {
            let x = k as f64 - best as f64;
            let row = nalgebra::Vector3::new(1.0, x, x * x);
            m += row * row.transpose();
            v += row * y;
        }
        match m.lu().solve(&v) {
            Some(p) if p[2] < 0.0 => {
                (-p[1] / (2.0 * p[2])).clamp(from as f64 - best as f64, to as f64 - best as f64)
            }
            _ => 0.0,
        }
    }

    /// The peak's position relative to the middle sample, in (−0.5, 0.5).
    fn refine(self, l: f64, m: f64, r: f64) -> f64 {
        match self {
            Self::Parabola => {
                let d = l - 2.0 * m + r;
                if d < 0.0 { 0.5 * (l - r) / d } else { 0.0 }
            }
            Self::Triangle | Self::Broad => {
                let (l, r) = (l.max(0.0), r.max(0.0));
                let total = l + m + r;
                if total > 0.0 { (r - l) / total } else { 0.0 }
            }
        }
    }
}

/// The offset of `b` against `a`, both sampled every `dt`, looked for within
/// ±`max_lag` samples, the peak located by `fit`; `alpha` fixes the whitening
/// coefficient (0 = none) instead of fitting it.
pub fn offset(
    a: &[f64],
    b: &[f64],
    dt: f64,
    max_lag: usize,
    fit: PeakFit,
    alpha: Option<f64>,
) -> Result<SyncResult, SyncError> {
    let needed = 2 * max_lag.max(8);
    let overlap = a.len().min(b.len()).saturating_sub(max_lag);
    if overlap < needed {
        return Err(SyncError::TooShort { overlap, needed });
    }
    let alpha = alpha.unwrap_or_else(|| ar1_alpha(&[a, b]));
    let (wa, wb) = (whiten(a, alpha), whiten(b, alpha));
    let c = cross_correlation(&wa, &wb, max_lag);
    let (best, &peak) = c
        .iter()
        .enumerate()
        .max_by(|x, y| x.1.total_cmp(y.1))
        .ok_or(SyncError::Flat)?;
    if peak <= 0.0 {
        return Err(SyncError::Flat);
    }
    let at = |k: usize| (k as f64 - max_lag as f64 + fit.locate(&c, k)) * dt;
    let mut rivals: Vec<(f64, f64)> = rival_peaks(&c, best, RIVAL_FRACTION)
        .into_iter()
        .map(|k| (at(k), c[k]))
        .collect();
    rivals.sort_by(|a, b| b.1.total_cmp(&a.1));
    Ok(SyncResult {
        offset: at(best),
        alpha,
        peak,
        period: repeat_period(at(best), &rivals),
        rivals,
        correlation: c,
    })
}

/// Linear interpolation of samples `(times, values)` (times increasing) at `at`;
/// None outside the sampled span.
pub fn interpolate(times: &[f64], values: &[f64], at: f64) -> Option<f64> {
    let i = times.partition_point(|&t| t <= at);
    if i == 0 {
        return (times.first() == Some(&at)).then(|| values[0]);
    }
    if i == times.len() {
        return (times.last() == Some(&at)).then(|| values[i - 1]);
    }
    let (t0, t1) = (times[i - 1], times[i]);
    let u = (at - t0) / (t1 - t0);
    Some(values[i - 1] + u * (values[i] - values[i - 1]))
}

/// Cubic Hermite interpolation of samples `(times, values)` (times increasing) at
/// `at`, the slopes from the neighbours on either side (Catmull–Rom, for any
/// spacing); linear in the first and the last interval; None outside the span. A
/// sampled vibration read between its samples: at 12 samples per period linear
/// interpolation is off by up to 3.4 % of the amplitude, this by about 0.3 %.
pub fn interpolate_cubic(times: &[f64], values: &[f64], at: f64) -> Option<f64> {
    let i = times.partition_point(|&t| t <= at);
    if i < 2 || i + 1 >= times.len() {
        return interpolate(times, values, at);
    }
    let (t0, t1) = (times[i - 1], times[i]);
    let (v0, v1) = (values[i - 1], values[i]);
    let slope = |k: usize| (values[k + 1] - values[k - 1]) / (times[k + 1] - times[k - 1]);
    let (m0, m1) = (slope(i - 1), slope(i));
    let h = t1 - t0;
    let u = (at - t0) / h;
    let (u2, u3) = (u * u, u * u * u);
    Some(
        (2.0 * u3 - 3.0 * u2 + 1.0) * v0
            + (u3 - 2.0 * u2 + u) * h * m0
            + (-2.0 * u3 + 3.0 * u2) * v1
            + (u3 - u2) * h * m1,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_distr::{Distribution, Normal};

    #[test]
    fn an_offset_of_a_fraction_of_a_sample_is_recovered_from_correlated_noise() {
        // A smooth random signal (AR(1), α 0.9) seen by both with its own noise; B
        // sees it 3.3 samples later.
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(130);
        let n = 6000;
        let mut s = vec![0.0f64; n + 20];
        let normal = Normal::new(0.0, 1.0).unwrap();
        for k in 1..s.len() {
            s[k] = 0.9 * s[k - 1] + normal.sample(&mut rng);
        }
        let at = |t: f64| {
            let i = t.floor() as usize;
            let u = t - t.floor();
            s[i] * (1.0 - u) + s[i + 1] * u
        };
        let a: Vec<f64> = (0..n)
            .map(|k| at(k as f64 + 10.0) + 0.3 * rng.random::<f64>())
            .collect();
        let b: Vec<f64> = (0..n)
            .map(|k| at(k as f64 + 10.0 - 3.3) + 0.3 * rng.random::<f64>())
            .collect();
        for fit in [PeakFit::Parabola, PeakFit::Triangle] {
            let r = offset(&a, &b, 100.0, 50, fit, None).unwrap();
            assert!((r.offset - 330.0).abs() < 20.0, "{fit:?} {r:?}");
            assert!((r.alpha - 0.9).abs() < 0.1 && r.peak > 0.5, "{r:?}");
            assert!(r.rivals.is_empty() && r.period.is_none(), "{r:?}");
        }
        assert!(matches!(
            offset(&a[..40], &b[..40], 1.0, 50, PeakFit::default(), None),
            Err(SyncError::TooShort { .. })
        ));
    }

    #[test]
    fn a_steady_vibration_repeats_its_correlation_and_the_lag_is_known_up_to_its_period() {
        // A sine of period 40 samples with noise; B sees it 7.25 samples later. Every
        // peak 40 samples apart is as high: the period is found and the lag nearest
        // zero is the true one.
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(237);
        let wave = |t: f64| (std::f64::consts::TAU * t / 40.0).sin();
        let a: Vec<f64> = (0..2000)
            .map(|k| wave(k as f64) + 0.1 * rng.random::<f64>())
            .collect();
        let b: Vec<f64> = (0..2000)
            .map(|k| wave(k as f64 - 7.25) + 0.1 * rng.random::<f64>())
            .collect();
        let r = offset(&a, &b, 10.0, 150, PeakFit::Parabola, Some(0.0)).unwrap();
        assert!(r.rivals.len() >= 4, "{r:?}");
        let period = r.period.expect("a period");
        assert!((period - 400.0).abs() < 4.0, "{period}");
        let lag = nearest_zero(r.offset, r.period);
        assert!((lag - 72.5).abs() < 5.0, "{lag} from {}", r.offset);
        // Rivals that do not repeat evenly have no period.
        assert_eq!(repeat_period(0.0, &[(100.0, 0.9), (250.0, 0.9)]), None);
        assert_eq!(repeat_period(0.0, &[]), None);
        assert_eq!(nearest_zero(-1973.0, Some(2103.9)), -1973.0 + 2103.9);
    }

    #[test]
    fn the_triangle_fit_is_exact_on_a_triangular_peak_where_the_parabola_is_biased() {
        // A peak of height 1 at +0.3 sample, one sample wide on each side.
        let tri = |k: f64| (1.0 - (k - 0.3f64).abs()).max(0.0);
        let (l, m, r) = (tri(-1.0), tri(0.0), tri(1.0));
        assert!((PeakFit::Triangle.refine(l, m, r) - 0.3).abs() < 1e-12);
        let p = PeakFit::Parabola.refine(l, m, r);
        assert!((p - 0.3).abs() > 0.1, "parabola {p}");
        // A smooth (parabolic) peak: the parabola is exact.
        let par = |k: f64| 1.0 - 0.2 * (k + 0.2f64).powi(2);
        assert!((PeakFit::Parabola.refine(par(-1.0), par(0.0), par(1.0)) + 0.2).abs() < 1e-12);
        // A broad peak with noise on every sample: the least-squares parabola over its
        // top finds the vertex where three samples cannot.
        let curve: Vec<f64> = (0..201)
            .map(|k| {
                let x = (k as f64 - 100.3) / 40.0;
                1.0 - x * x + 0.002 * ((k * 7919) % 13) as f64 / 13.0
            })
            .collect();
        let best = (0..201)
            .max_by(|&a, &b| curve[a].total_cmp(&curve[b]))
            .unwrap();
        let at = best as f64 + PeakFit::Broad.locate(&curve, best);
        assert!((at - 100.3).abs() < 0.3, "broad fit at {at}");
    }

    #[test]
    fn interpolation_is_linear_inside_and_none_outside() {
        let t = [0.0, 1.0, 3.0];
        let v = [0.0, 10.0, 30.0];
        assert_eq!(interpolate(&t, &v, 2.0), Some(20.0));
        // A cubic's samples shifted by 0.4 frame come back exactly.
        let cubic = |x: f64| 0.2 * x * x * x - x * x + 3.0 * x + 7.0;
        let mut tracks = crate::tracks::Tracks2d::default();
        for f in 0..10 {
            tracks.set_time(f, f as f64 * 0.001);
            tracks.observations.push(crate::tracks::MarkerObservation {
                frame: f as u32,
                camera: 1,
                marker: 0,
                pixel: nalgebra::Vector2::new(cubic(f as f64 + 0.4), 0.0),
            });
        }
        let aligned = align_tracks(&tracks, &[0.0, 0.0004]).unwrap();
        for o in &aligned.observations {
            let want = cubic(o.frame as f64);
            assert!(
                (o.pixel.x - want).abs() < 1e-9,
                "frame {}: {} vs {want}",
                o.frame,
                o.pixel.x
            );
        }
        // Frame 0 lies 0.4 frame before the camera's first frame: extrapolated.
        assert_eq!(aligned.observations.len(), 10);
        // Two frames beyond the record: missing, not made up.
        let far = align_tracks(&tracks, &[0.0, 0.0021]).unwrap();
        assert_eq!(far.observations.len(), 8);
        assert_eq!(interpolate(&t, &v, 0.0), Some(0.0));
        assert_eq!(interpolate(&t, &v, 3.0), Some(30.0));
        assert_eq!(interpolate(&t, &v, 3.5), None);
        assert_eq!(interpolate(&t, &v, -0.1), None);
        // A 5 Hz sine sampled at 60 samples/s, read 4.2 ms after each sample.
        let times: Vec<f64> = (0..120).map(|k| k as f64 / 60.0).collect();
        let sine = |t: f64| (std::f64::consts::TAU * 5.0 * t).sin();
        let values: Vec<f64> = times.iter().map(|&t| sine(t)).collect();
        let worst = |f: &dyn Fn(f64) -> Option<f64>| {
            (2..110)
                .map(|k| {
                    let at = times[k] + 0.0042;
                    (f(at).unwrap() - sine(at)).abs()
                })
                .fold(0.0, f64::max)
        };
        let linear = worst(&|at| interpolate(&times, &values, at));
        let cubic = worst(&|at| interpolate_cubic(&times, &values, at));
        assert!(
            linear > 0.025 && cubic < 0.004,
            "linear {linear}, cubic {cubic}"
        );
        assert_eq!(interpolate_cubic(&times, &values, 5.0), None);
    }
}
