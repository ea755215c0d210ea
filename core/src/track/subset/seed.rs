//! A start for a subset that nothing near it can give: an exhaustive ZNCC search over
//! integer shifts and a few rotations on a coarse pyramid level (where a large motion
//! is a few pixels and a 21 × 21 template covers a wide patch of texture), then
//! affine IC-GN down the pyramid to full resolution. This is the coarse pyramid
//! search of the seeds of reliability-guided DIC; it also starts an isolated
//! keypoint.

use nalgebra::{Matrix2, Vector2};

use super::SubsetStatus;
use super::icgn::{self, Limits, RefLevel, Template};
use super::shape::Warp;
use crate::imgproc::bspline::BSplineImage;
use crate::imgproc::filter::down;

/// Side of the search template at every level (level px).
const TEMPLATE: usize = 21;
/// A coarse match this good without rotation ends the search (ZNCC).
const GOOD_MATCH: f64 = 0.9;
/// Smallest fraction of the template inside the frame for a shift to be scored.
const MIN_OVERLAP: f64 = 0.6;
/// Coarse shifts searched each way at the search level (level px); twice as many at
/// most where a small image allows no coarser level (the search is then narrower than
/// asked).
const COARSE_RADIUS: f64 = 12.0;

/// How widely a seed is searched for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SeedSearch {
    /// Largest displacement searched from the predicted one (full-resolution px).
    pub radius_px: f64,
    /// Largest rotation searched (degrees, both ways).
    pub max_rotation_deg: f64,
    /// Rotation step (degrees).
    pub rotation_step_deg: f64,
}

/// The level whose shifts cover `radius_px` within [`COARSE_RADIUS`], at most `top`,
/// and no coarser than one where the template spans half the image's smaller side
/// `side_px` (a template the size of the view cannot move in it).
fn search_level(radius_px: f64, top: usize, side_px: usize) -> usize {
    let mut l = 0;
    while l < top
        && radius_px / (1u32 << l) as f64 > COARSE_RADIUS
        && TEMPLATE * (1usize << (l + 1)) <= side_px / 2
    {
        l += 1;
    }
    l
}

/// The warp (level-0, affine) of the point `centre` (level-0 px) into the frame whose
/// pyramid is `targets`, searched around the displacement `predicted`; None when no
/// level's fit converges with a ZNCC of at least `min_zncc`.
pub(super) fn seed(
    refs: &[RefLevel],
    targets: &[BSplineImage],
    centre: Vector2<f64>,
    predicted: Vector2<f64>,
    search: SeedSearch,
    min_std: f64,
    min_zncc: f64,
) -> Option<Warp> {
    let top = refs.len().min(targets.len()) - 1;
    let side = refs[0].values.width().min(refs[0].values.height());
    let mut level = search_level(search.radius_px, top, side);
    // A template that does not fit on the coarse level: go finer.
    let template = loop {
        match Template::new(
            &refs[level],
            down(centre, level),
            (TEMPLATE, TEMPLATE),
            min_std,
        ) {
            Ok(t) => break t,
            Err(_) if level > 0 => level -= 1,
            Err(_) => return None,
        }
    };
    let scale = (1u32 << level) as f64;
    let radius = (search.radius_px / scale).ceil().min(2.0 * COARSE_RADIUS) as i64;
    let start = coarse_search(
        &refs[level],
        &targets[level],
        &template,
        predicted / scale,
        radius,
        search,
    )?;
    let limits = Limits {
        criterion: super::Criterion::Zncc,
        max_iterations: 40,
        tolerance_px: 1e-3,
        max_travel_px: 3.0,
    };
    let mut warp = start;
    for l in (0..=level).rev() {
        if l < level {
            warp.p[0] *= 2.0;
            warp.p[6] *= 2.0;
        }
        let Ok(t) = Template::new(&refs[l], down(centre, l), (TEMPLATE, TEMPLATE), min_std) else {
            continue;
        };
        let solver = icgn::Solver::<6>::new(&refs[l], &t)?;
        let fit = icgn::solve::<6>(&refs[l], &t, &solver, &targets[l], warp, limits);
        match fit.status {
            SubsetStatus::Ok if fit.zncc >= min_zncc => warp = fit.warp,
            // Near the frame's edge a coarse template may not fit: the next level tries.
            SubsetStatus::LeftFrame => {}
            _ => return None,
        }
    }
    Some(warp)
}

/// The best (rotation, integer shift) by ZNCC of the template in `target` within
/// `radius` level px of `predicted`, as a warp.
fn coarse_search(
    reference: &RefLevel,
    target: &BSplineImage,
    t: &Template,
    predicted: Vector2<f64>,
    radius: i64,
    search: SeedSearch,
) -> Option<Warp> {
    let n = (t.w * t.h) as f64;
    let values: Vec<f64> = (0..t.h)
        .flat_map(|j| {
            reference.values.view().row(t.y0 + j)[t.x0..t.x0 + t.w]
                .iter()
                .map(|v| *v as f64 - t.mean)
                .collect::<Vec<_>>()
        })
        .collect();
    let steps = if search.rotation_step_deg > 0.0 {
        (search.max_rotation_deg / search.rotation_step_deg).floor() as i64
    } else {
        0
    };
    let mut best: Option<(f64, Warp)> = None;
    let mut rotated = vec![Vector2::zeros(); t.w * t.h];
    // No rotation first: where it matches well the rotations are not searched.
    let angles = std::iter::once(0).chain((1..=steps).flat_map(|k| [k, -k]));
    for k in angles {
        if k != 0 && best.is_some_and(|(z, _)| z >= GOOD_MATCH) {
            break;
        }
        let angle = (k as f64 * search.rotation_step_deg).to_radians();
        let (s, c) = angle.sin_cos();
        let r = Matrix2::new(c, -s, s, c);
        for j in 0..t.h {
            for i in 0..t.w {
                let d = Vector2::new(t.dx0 + i as f64, t.dy0 + j as f64);
                rotated[j * t.w + i] = t.centre + predicted + r * d;
            }
        }
        for sy in -radius..=radius {
            for sx in -radius..=radius {
                let shift = Vector2::new(sx as f64, sy as f64);
                // Over the template's pixels that land in the frame (at least 60 %).
                let (mut m, mut sf, mut sff) = (0usize, 0.0, 0.0);
                let (mut sg, mut sgg, mut sfg) = (0.0, 0.0, 0.0);
                for (p, f) in rotated.iter().zip(&values) {
                    let q = p + shift;
                    let Some(g) = target.sample(q.x, q.y) else {
                        continue;
                    };
                    let g = g as f64;
                    m += 1;
                    sf += f;
                    sff += f * f;
                    sg += g;
                    sgg += g * g;
                    sfg += f * g;
                }
                if (m as f64) < MIN_OVERLAP * n {
                    continue;
                }
                let mf = m as f64;
                let (vf, vg) = (sff - sf * sf / mf, sgg - sg * sg / mf);
                if vf <= 0.0 || vg <= 0.0 {
                    continue;
                }
                let zncc = (sfg - sf * sg / mf) / (vf * vg).sqrt();
                if best.is_none_or(|(b, _)| zncc > b) {
                    best = Some((zncc, Warp::rotation(angle, predicted + shift)));
                }
            }
        }
    }
    best.map(|(_, w)| w)
}
