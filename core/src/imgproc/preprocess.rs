//! Extracting one marker from an over-exposed or cluttered scene, as the binocular
//! paper (000) preprocesses its frames before tracking: a region of interest,
//! Gaussian smoothing, an intensity threshold (fixed, or Otsu's where none is given),
//! morphological opening (specks away) and closing (holes filled), connected
//! components (8-connected), the marker's component (the one nearest the expected
//! position among those of plausible size) and its sub-pixel centroid: the component
//! grown past its smoothed rim, each pixel weighted by its level beyond the
//! background's (the median outside every component), so that the rim's partially
//! covered pixels count — a thresholded mask alone biases the centroid by ~0.02 px.
//!
//! Every step's result is kept ([`Preprocessed`]) so that the workbench can show it.
//! Written here rather than taken from a crate: the steps are small, and the
//! centroid's convention must be Oscilens's (pixel centres at integers, the ROI's
//! offset added back).

use super::GrayImage;
use super::filter::gaussian_blur;

/// A region of interest (px): its top-left pixel and size.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Roi {
    /// First column.
    pub x: usize,
    /// First row.
    pub y: usize,
    /// Width.
    pub width: usize,
    /// Height.
    pub height: usize,
}

/// How the marker is extracted.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct PreprocessOptions {
    /// Where to look (None: the whole frame).
    pub roi: Option<Roi>,
    /// σ of the Gaussian smoothing (px; 0 = none).
    pub smoothing_px: f64,
    /// The grey level above which a pixel is the marker's (None: Otsu's threshold of
    /// the smoothed region).
    pub threshold: Option<f32>,
    /// A dark marker on a bright (or saturated) background: below the threshold.
    pub dark: bool,
    /// Radius of the opening and closing's square structuring element (px; 0 = none).
    pub morphology_px: usize,
    /// Smallest and largest component taken for the marker (pixels).
    pub area_px: (usize, usize),
}

impl Default for PreprocessOptions {
    /// The whole frame, 1 px smoothing, Otsu, bright marker, 1 px opening and closing,
    /// 4 to 100,000 pixels.
    fn default() -> Self {
        Self {
            roi: None,
            smoothing_px: 1.0,
            threshold: None,
            dark: false,
            morphology_px: 1,
            area_px: (4, 100_000),
        }
    }
}

/// Every step of one frame's preprocessing (the region of interest's pixels).
#[derive(Debug, Clone)]
pub struct Preprocessed {
    /// The region of interest within the frame.
    pub roi: Roi,
    /// The region smoothed.
    pub smoothed: GrayImage,
    /// The threshold used.
    pub threshold: f32,
    /// The thresholded mask before the morphology (1 = marker side).
    pub thresholded: Vec<bool>,
    /// After opening and closing.
    pub cleaned: Vec<bool>,
    /// Each pixel's component (0 = none), and the components' areas (index − 1).
    pub labels: Vec<u32>,
    /// The components' areas (px), by label − 1.
    pub areas: Vec<usize>,
    /// The marker's label, when one was found.
    pub marker: Option<u32>,
    /// The marker's centroid in frame pixels.
    pub centroid_px: Option<nalgebra::Vector2<f64>>,
}

/// Why no marker came out.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PreprocessError {
    /// The region of interest leaves the frame or is empty.
    #[error(
        "the region of interest {x},{y} {width}×{height} px does not fit the {frame_w}×{frame_h} px frame"
    )]
    Roi {
        /// First column.
        x: usize,
        /// First row.
        y: usize,
        /// Width.
        width: usize,
        /// Height.
        height: usize,
        /// Frame width.
        frame_w: usize,
        /// Frame height.
        frame_h: usize,
    },
}

/// Otsu's threshold of `values` (256 bins over their range).
pub fn otsu(values: &[f32]) -> f32 {
    let (lo, hi) = values
        .iter()
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
    if !(hi > lo) {
        return lo;
    }
    let bins = 256usize;
    let scale = (bins - 1) as f32 / (hi - lo);
    let mut histogram = vec![0.0f64; bins];
    for &v in values {
        histogram[((v - lo) * scale) as usize] += 1.0;
    }
    let total: f64 = histogram.iter().sum();
    let sum: f64 = histogram
        .iter()
        .enumerate()
        .map(|(i, h)| i as f64 * h)
        .sum();
    let (mut weight, mut sum_below, mut best, mut best_k) = (0.0, 0.0, -1.0, 0);
    for (k, h) in histogram.iter().enumerate() {
        weight += h;
        sum_below += k as f64 * h;
        let above = total - weight;
        if weight == 0.0 || above == 0.0 {
            continue;
        }
        let m0 = sum_below / weight;
        let m1 = (sum - sum_below) / above;
        let between = weight * above * (m0 - m1).powi(2);
        if between > best {
            best = between;
            best_k = k;
        }
    }
    lo + (best_k as f32 + 0.5) / scale
}

/// The median of `v` (reordered); None when empty.
fn median(v: &mut [f32]) -> Option<f32> {
    if v.is_empty() {
        return None;
    }
    let k = v.len() / 2;
    v.select_nth_unstable_by(k, f32::total_cmp);
    Some(v[k])
}

/// `mask` eroded (`grow` false) or dilated (true) by a (2r + 1)² square.
fn morph(mask: &[bool], (w, h): (usize, usize), r: usize, grow: bool) -> Vec<bool> {
    let at = |x: i64, y: i64| -> bool {
        if x < 0 || y < 0 || x >= w as i64 || y >= h as i64 {
            // Outside the region: background for a dilation, marker for an erosion
            // (so that a marker touching the edge is not eaten from it).
            return !grow;
        }
        mask[y as usize * w + x as usize]
    };
    let r = r as i64;
    (0..w * h)
        .map(|i| {
            let (x, y) = ((i % w) as i64, (i / w) as i64);
            let mut any = false;
            let mut all = true;
            for dy in -r..=r {
                for dx in -r..=r {
                    let v = at(x + dx, y + dy);
                    any |= v;
                    all &= v;
                }
            }
            if grow { any } else { all }
        })
        .collect()
}

/// 8-connected components of `mask`: each pixel's label (0 = background) and the
/// areas by label − 1.
pub fn components(mask: &[bool], (w, h): (usize, usize)) -> (Vec<u32>, Vec<usize>) {
    let mut labels = vec![0u32; w * h];
    let mut areas = Vec::new();
    let mut stack = Vec::new();
    for start in 0..w * h {
        if !mask[start] || labels[start] != 0 {
            continue;
        }
        let label = areas.len() as u32 + 1;
        let mut area = 0;
        labels[start] = label;
        stack.push(start);
        while let Some(i) = stack.pop() {
            area += 1;
            let (x, y) = ((i % w) as i64, (i / w) as i64);
            for dy in -1..=1 {
                for dx in -1..=1 {
                    let (nx, ny) = (x + dx, y + dy);
                    if nx < 0 || ny < 0 || nx >= w as i64 || ny >= h as i64 {
                        continue;
                    }
                    let j = ny as usize * w + nx as usize;
                    if mask[j] && labels[j] == 0 {
                        labels[j] = label;
                        stack.push(j);
                    }
                }
            }
        }
        areas.push(area);
    }
    (labels, areas)
}

/// Extracts the marker from `frame` with `options`; `expected_px` (frame pixels) picks
/// the component nearest it, else the largest of plausible size is taken.
pub fn preprocess(
    frame: &GrayImage,
    options: &PreprocessOptions,
    expected_px: Option<nalgebra::Vector2<f64>>,
) -> Result<Preprocessed, PreprocessError> {
    let (fw, fh) = (frame.width(), frame.height());
    let roi = options.roi.unwrap_or(Roi {
        x: 0,
        y: 0,
        width: fw,
        height: fh,
    });
    if roi.width == 0 || roi.height == 0 || roi.x + roi.width > fw || roi.y + roi.height > fh {
        return Err(PreprocessError::Roi {
            x: roi.x,
            y: roi.y,
            width: roi.width,
            height: roi.height,
            frame_w: fw,
            frame_h: fh,
        });
    }
    let (w, h) = (roi.width, roi.height);
    let region = GrayImage::from_fn(w, h, |x, y| frame.get(roi.x + x, roi.y + y));
    let smoothed = if options.smoothing_px > 0.0 {
        gaussian_blur(&region, options.smoothing_px)
    } else {
        region
    };
    let threshold = options.threshold.unwrap_or_else(|| otsu(smoothed.data()));
    let thresholded: Vec<bool> = smoothed
        .data()
        .iter()
        .map(|&v| {
            if options.dark {
                v < threshold
            } else {
                v > threshold
            }
        })
        .collect();
    let r = options.morphology_px;
    let cleaned = if r > 0 {
        let opened = morph(&morph(&thresholded, (w, h), r, false), (w, h), r, true);
        morph(&morph(&opened, (w, h), r, true), (w, h), r, false)
    } else {
        thresholded.clone()
    };
    let (labels, areas) = components(&cleaned, (w, h));
    // Each plausible component's centroid (weighted by the level beyond the threshold).
    let weight = |v: f32| -> f64 {
        let d = if options.dark {
            threshold - v
        } else {
            v - threshold
        };
        d.max(0.0) as f64 + 1e-6
    };
    let mut sums = vec![(0.0f64, 0.0f64, 0.0f64); areas.len()];
    for (i, &l) in labels.iter().enumerate() {
        if l == 0 {
            continue;
        }
        let wgt = weight(smoothed.data()[i]);
        let s = &mut sums[l as usize - 1];
        s.0 += wgt;
        s.1 += wgt * (i % w) as f64;
        s.2 += wgt * (i / w) as f64;
    }
    let (lo, hi) = options.area_px;
    let candidates: Vec<(u32, nalgebra::Vector2<f64>)> = sums
        .iter()
        .enumerate()
        .filter(|(k, _)| (lo..=hi).contains(&areas[*k]))
        .map(|(k, s)| {
            (
                k as u32 + 1,
                nalgebra::Vector2::new(s.1 / s.0 + roi.x as f64, s.2 / s.0 + roi.y as f64),
            )
        })
        .collect();
    let chosen = match expected_px {
        Some(e) => candidates
            .iter()
            .min_by(|a, b| (a.1 - e).norm().total_cmp(&(b.1 - e).norm())),
        None => candidates
            .iter()
            .max_by_key(|(l, _)| areas[*l as usize - 1]),
    };
    // The chosen marker's centroid refined: its mask grown past the smoothed rim
    // (3σ + 1 px), each pixel weighted by its level beyond the background's (the
    // median outside every component), so that the rim's partial pixels count.
    let centroid_px = chosen.map(|&(label, rough)| {
        let own: Vec<bool> = labels.iter().map(|&l| l == label).collect();
        let grow = (3.0 * options.smoothing_px).ceil() as usize + 1;
        let grown = morph(&own, (w, h), grow, true);
        let mut outside: Vec<f32> = cleaned
            .iter()
            .zip(smoothed.data())
            .filter(|(m, _)| !**m)
            .map(|(_, v)| *v)
            .collect();
        let Some(background) = median(&mut outside) else {
            return rough;
        };
        let (mut sw, mut sx, mut sy) = (0.0f64, 0.0f64, 0.0f64);
        for (i, (&g, &v)) in grown.iter().zip(smoothed.data()).enumerate() {
            if !g {
                continue;
            }
            let d = if options.dark {
                background - v
            } else {
                v - background
            };
            let wgt = d.max(0.0) as f64;
            sw += wgt;
            sx += wgt * (i % w) as f64;
            sy += wgt * (i / w) as f64;
        }
        if sw > 0.0 {
            nalgebra::Vector2::new(sx / sw + roi.x as f64, sy / sw + roi.y as f64)
        } else {
            rough
        }
    });
    Ok(Preprocessed {
        roi,
        smoothed,
        threshold,
        thresholded,
        cleaned,
        labels,
        areas,
        marker: chosen.map(|c| c.0),
        centroid_px,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A bright disc of radius `r` at (`cx`, `cy`) on a `background`, anti-aliased by
    /// 8 × 8 subsamples.
    fn disc(w: usize, h: usize, (cx, cy, r): (f64, f64, f64), levels: (f32, f32)) -> GrayImage {
        GrayImage::from_fn(w, h, |x, y| {
            let mut inside = 0;
            for sy in 0..8 {
                for sx in 0..8 {
                    let px = x as f64 - 0.5 + (sx as f64 + 0.5) / 8.0;
                    let py = y as f64 - 0.5 + (sy as f64 + 0.5) / 8.0;
                    inside += usize::from((px - cx).powi(2) + (py - cy).powi(2) <= r * r);
                }
            }
            let f = inside as f32 / 64.0;
            levels.0 * (1.0 - f) + levels.1 * f
        })
    }

    #[test]
    fn the_marker_is_found_to_a_hundredth_of_a_pixel_beside_specks_and_a_glare() {
        let mut frame = disc(80, 60, (40.37, 27.81, 6.0), (40.0, 230.0));
        // Specks (single bright pixels) and a larger glare far from the marker.
        for (x, y) in [(5, 5), (70, 50), (12, 40)] {
            frame.set(x, y, 255.0);
        }
        for y in 45..58 {
            for x in 60..78 {
                frame.set(x, y, 250.0);
            }
        }
        let p = preprocess(
            &frame,
            &PreprocessOptions::default(),
            Some(nalgebra::Vector2::new(40.0, 28.0)),
        )
        .unwrap();
        let c = p.centroid_px.unwrap();
        assert!(
            (c.x - 40.37).abs() < 0.01 && (c.y - 27.81).abs() < 0.01,
            "{c}"
        );
        assert!(
            p.areas.len() >= 2,
            "the glare is a component too: {:?}",
            p.areas
        );
        // Unsmoothed, a speck passes the threshold; the opening takes it away.
        let sharp = preprocess(
            &frame,
            &PreprocessOptions {
                smoothing_px: 0.0,
                ..PreprocessOptions::default()
            },
            Some(nalgebra::Vector2::new(40.0, 28.0)),
        )
        .unwrap();
        assert!(sharp.thresholded[5 * 80 + 5] && !sharp.cleaned[5 * 80 + 5]);
        let c = sharp.centroid_px.unwrap();
        assert!(
            (c.x - 40.37).abs() < 0.01 && (c.y - 27.81).abs() < 0.01,
            "{c}"
        );
        // Without the expected position the largest component is taken: the glare.
        let largest = preprocess(&frame, &PreprocessOptions::default(), None).unwrap();
        assert!(largest.centroid_px.unwrap().x > 60.0);
        // A region of interest around the marker alone, offsets added back.
        let roi = PreprocessOptions {
            roi: Some(Roi {
                x: 25,
                y: 15,
                width: 30,
                height: 26,
            }),
            ..PreprocessOptions::default()
        };
        let c = preprocess(&frame, &roi, None).unwrap().centroid_px.unwrap();
        assert!(
            (c.x - 40.37).abs() < 0.01 && (c.y - 27.81).abs() < 0.01,
            "{c}"
        );
        let bad = PreprocessOptions {
            roi: Some(Roi {
                x: 70,
                y: 0,
                width: 20,
                height: 10,
            }),
            ..PreprocessOptions::default()
        };
        let e = preprocess(&frame, &bad, None).unwrap_err().to_string();
        assert!(e.contains("does not fit the 80×60 px frame"), "{e}");
    }

    #[test]
    fn a_dark_marker_on_a_saturated_background_is_found() {
        // Over-exposed: the background clipped at 255, the marker a dark disc.
        let frame = disc(64, 64, (30.6, 33.2, 5.0), (255.0, 60.0));
        let options = PreprocessOptions {
            dark: true,
            ..PreprocessOptions::default()
        };
        let c = preprocess(&frame, &options, None)
            .unwrap()
            .centroid_px
            .unwrap();
        assert!(
            (c.x - 30.6).abs() < 0.01 && (c.y - 33.2).abs() < 0.01,
            "{c}"
        );
        // Otsu's threshold lies between the two levels.
        let t = otsu(frame.data());
        assert!(t > 60.0 && t < 255.0, "{t}");
    }
}
