//! The matching point in a second camera, once the rig is calibrated: the ray of a
//! point picked in the first camera is walked over a range of depths, its image in
//! the second camera traces the epipolar curve (a line bent by the lens distortion),
//! and the patch around each place on it is compared with the picked point's patch
//! by normalised cross-correlation. The best place, refined by a parabola through the
//! scores of its neighbours along the curve, is the proposal.
//!
//! Frames: pixels in the convention of [`crate::imgproc`] (distorted, as recorded);
//! depths along the first camera's optical axis (mm).

use nalgebra::{Vector2, Vector3};

use crate::camera::Camera;
use crate::imgproc::{ImageView, sample::bilinear};

/// Settings of the epipolar search.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpipolarOptions {
    /// Nearest and farthest depth searched (mm, along the first camera's axis).
    pub depth_mm: (f64, f64),
    /// Half-size of the compared patches (px): (2·h + 1)² pixels.
    pub half_patch_px: usize,
    /// Spacing of the places compared along the curve (px of the second image).
    pub step_px: f64,
    /// Smallest NCC of a proposal.
    pub min_ncc: f64,
}

impl Default for EpipolarOptions {
    fn default() -> Self {
        Self {
            depth_mm: (100.0, 5000.0),
            half_patch_px: 7,
            step_px: 0.5,
            min_ncc: 0.7,
        }
    }
}

/// A proposed match.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpipolarMatch {
    /// Position in the second image (px).
    pub pixel: Vector2<f64>,
    /// NCC of the two patches there.
    pub ncc: f64,
    /// Depth of the point along the first camera's axis (mm).
    pub depth_mm: f64,
}

/// Proposes where `picked` (px in `first`, seen by `cam_first`) is in `second` (seen
/// by `cam_second`); None when no place on the epipolar curve reaches the NCC
/// threshold, or the picked patch is flat or leaves the image.
pub fn match_along_epipolar(
    first: &ImageView,
    cam_first: &Camera,
    picked: Vector2<f64>,
    second: &ImageView,
    cam_second: &Camera,
    options: EpipolarOptions,
) -> Option<EpipolarMatch> {
    let h = options.half_patch_px as f64;
    let reference = patch(first, picked, h)?;
    let n = cam_first.intrinsics.normalised_from_pixel(picked).ok()?;
    let to_world = cam_first.pose.inverse();
    let point_at = |depth: f64| to_world.transform(&(Vector3::new(n.x, n.y, 1.0) * depth));
    let image_at = |depth: f64| cam_second.project(&point_at(depth)).ok();
    let (near, far) = options.depth_mm;
    if !(near > 0.0 && far > near && options.step_px > 0.0) {
        return None;
    }
    // Uniform steps in inverse depth are nearly uniform steps along the curve.
    let (a, b) = (image_at(near)?, image_at(far)?);
    let samples = (((a - b).norm() / options.step_px).ceil() as usize).clamp(2, 100_000);
    let depth = |i: usize| {
        let t = i as f64 / samples as f64;
        1.0 / (1.0 / near + t * (1.0 / far - 1.0 / near))
    };
    let scores: Vec<(f64, Option<Vector2<f64>>)> = (0..=samples)
        .map(|i| {
            let Some(q) = image_at(depth(i)) else {
                return (f64::NEG_INFINITY, None);
            };
            let score = patch(second, q, h).map_or(f64::NEG_INFINITY, |p| ncc(&reference, &p));
            (score, Some(q))
        })
        .collect();
    let (best, (score, _)) = scores
        .iter()
        .enumerate()
        .max_by(|x, y| x.1.0.total_cmp(&y.1.0))?;
    if !(*score >= options.min_ncc) {
        return None;
    }
    let shift = if best > 0 && best < samples {
        let (m, c, p) = (scores[best - 1].0, *score, scores[best + 1].0);
        let den = m - 2.0 * c + p;
        if den < 0.0 {
            (0.5 * (m - p) / den).clamp(-0.5, 0.5)
        } else {
            0.0
        }
    } else {
        0.0
    };
    let t = (best as f64 + shift) / samples as f64;
    let depth_mm = 1.0 / (1.0 / near + t * (1.0 / far - 1.0 / near));
    Some(EpipolarMatch {
        pixel: image_at(depth_mm)?,
        ncc: *score,
        depth_mm,
    })
}

/// The (2h + 1)² grey levels around `c`, bilinear; None where it leaves the image.
fn patch(img: &ImageView, c: Vector2<f64>, h: f64) -> Option<Vec<f32>> {
    let k = h as i64;
    let mut out = Vec::with_capacity(((2 * k + 1) * (2 * k + 1)) as usize);
    for dy in -k..=k {
        for dx in -k..=k {
            out.push(bilinear(img, c.x + dx as f64, c.y + dy as f64)?);
        }
    }
    Some(out)
}

/// Normalised cross-correlation of two patches of the same size (−1 when either is
/// flat).
fn ncc(a: &[f32], b: &[f32]) -> f64 {
    let n = a.len() as f64;
    let (ma, mb) = (
        a.iter().map(|v| *v as f64).sum::<f64>() / n,
        b.iter().map(|v| *v as f64).sum::<f64>() / n,
    );
    let (mut ab, mut aa, mut bb) = (0.0, 0.0, 0.0);
    for (x, y) in a.iter().zip(b) {
        let (x, y) = (*x as f64 - ma, *y as f64 - mb);
        ab += x * y;
        aa += x * x;
        bb += y * y;
    }
    if aa <= 1e-12 || bb <= 1e-12 {
        -1.0
    } else {
        ab / (aa * bb).sqrt()
    }
}

/// How far `found` (px in the second image) lies from the epipolar curve of `picked`
/// (px in the first): the distance to the curve's tangent at the depth the two
/// triangulate to (px), and that depth (mm along the first camera's axis); None when
/// they do not triangulate in front of the first camera.
pub fn epipolar_distance_px(
    cam_first: &Camera,
    picked: Vector2<f64>,
    cam_second: &Camera,
    found: Vector2<f64>,
) -> Option<(f64, f64)> {
    use crate::geometry::{View, triangulate};
    let views = [
        View {
            camera: *cam_first,
            pixel: picked,
        },
        View {
            camera: *cam_second,
            pixel: found,
        },
    ];
    let depth = cam_first.pose.transform(&triangulate(&views).ok()?.point).z;
    if !(depth > 0.0) {
        return None;
    }
    let n = cam_first.intrinsics.normalised_from_pixel(picked).ok()?;
    let to_world = cam_first.pose.inverse();
    let on_curve = |z: f64| {
        cam_second
            .project(&to_world.transform(&(Vector3::new(n.x, n.y, 1.0) * z)))
            .ok()
    };
    let (c, a, b) = (
        on_curve(depth)?,
        on_curve(depth * 0.999)?,
        on_curve(depth * 1.001)?,
    );
    let tangent = (b - a).try_normalize(1e-12)?;
    let off = found - c;
    Some(((off.x * tangent.y - off.y * tangent.x).abs(), depth))
}
