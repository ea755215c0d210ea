//! Natural-texture tracking as digital image correlation (DIC): each point is the
//! centre of a square (or rectangular) subset of the first frame, fitted in every
//! frame by inverse-compositional Gauss–Newton with a translation, first-order or
//! second-order shape function and the ZNCC criterion (`icgn`, `shape`), the frame
//! interpolated by cubic B-splines whose coefficients are computed once per frame
//! ([`crate::imgproc::bspline`]).
//!
//! Starts, so that large motion is followed: a point first tries its own deformation
//! of the previous frame (all points in parallel); the points that fail then take the
//! deformation of their best converged neighbour, wave after wave
//! (reliability-guided propagation, RG-DIC: a neighbour is within one subset size,
//! the start is its field expanded about the point); what no neighbour reaches gets a
//! coarse-pyramid search over shifts and rotations (`seed`), the most textured
//! points first. A handful of keypoints picked far apart have no neighbours and are
//! each their own seed.
//!
//! Every point is accounted for in every frame: converged with its ZNCC and
//! iterations, or why it was lost ([`SubsetStatus`]). A lost point starts the next
//! frame from its last good deformation. The reference is the first frame for the
//! whole record (no drift). An optional forward–backward check fits each kept
//! point's subset back into the reference (`max_fb_error_px`).
//!
//! Positions are pixels in the convention of [`crate::imgproc`].

pub mod icgn;
mod seed;
pub mod shape;

use nalgebra::Vector2;
use rayon::prelude::*;

use crate::imgproc::ImageView;
use crate::imgproc::bspline::BSplineImage;
use crate::imgproc::filter::pyramid;
use icgn::{Fit, Limits, RefLevel, Solver, Template};
pub use seed::SeedSearch;
pub use shape::{Shape, Warp};

/// Why a point has (or has not) a position in a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SubsetStatus {
    /// Converged with a ZNCC at or above the threshold.
    Ok,
    /// Converged, but its ZNCC is below the threshold.
    Zncc,
    /// Did not converge within the iterations, or ran away from its start.
    Diverged,
    /// The subset (in the reference, or warped into the frame) leaves the image.
    LeftFrame,
    /// The reference subset has too little texture to fix its parameters.
    NoTexture,
    /// The forward–backward check failed.
    FbError,
    /// No start reached it: no converged neighbour, and its seed search found
    /// nothing or was not tried (the frame's seed budget spent).
    NotReached,
    /// Found in a second camera off the epipolar curve of the first camera's point
    /// (a false match, or a rig whose poses do not fit these views).
    Epipolar,
}

impl SubsetStatus {
    /// The name written to files: `ok`, `zncc`, `diverged`, `left_frame`,
    /// `no_texture`, `fb_error`, `not_reached`, `epipolar`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Ok => "ok",
            Self::Zncc => "zncc",
            Self::Diverged => "diverged",
            Self::LeftFrame => "left_frame",
            Self::NoTexture => "no_texture",
            Self::FbError => "fb_error",
            Self::NotReached => "not_reached",
            Self::Epipolar => "epipolar",
        }
    }

    /// The status named `text` ([`Self::name`]).
    pub fn parse(text: &str) -> Option<Self> {
        [
            Self::Ok,
            Self::Zncc,
            Self::Diverged,
            Self::LeftFrame,
            Self::NoTexture,
            Self::FbError,
            Self::NotReached,
            Self::Epipolar,
        ]
        .into_iter()
        .find(|s| s.name() == text)
    }
}

/// What a subset's fit minimises.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Criterion {
    /// The zero-normalised sum of squared differences (equivalent to ZNCC): blind to
    /// an offset and a gain of the grey levels, as lighting changes them. The default.
    Zncc,
    /// The plain sum of squared differences, as Lucas–Kanade trackers (OpenCV's)
    /// minimise: a change of lighting moves the fit.
    Ssd,
}

impl Criterion {
    /// Parses `zncc` or `ssd`.
    pub fn parse(text: &str) -> Option<Self> {
        match text {
            "zncc" => Some(Self::Zncc),
            "ssd" => Some(Self::Ssd),
            _ => None,
        }
    }
}

/// Settings of the subset tracker.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SubsetOptions {
    /// Subset width and height (px, odd, ≥ 5).
    pub subset: (usize, usize),
    /// Shape function.
    pub shape: Shape,
    /// What the fit minimises (the ZNCC threshold applies to either).
    pub criterion: Criterion,
    /// Most IC-GN iterations per fit.
    pub max_iterations: usize,
    /// Convergence: the update at the subset's edge below this (px).
    pub tolerance_px: f64,
    /// Smallest ZNCC of a kept point.
    pub min_zncc: f64,
    /// Smallest standard deviation of a reference subset (grey levels).
    pub min_std: f64,
    /// The seeds' search.
    pub search: SeedSearch,
    /// Seeds searched per frame at most for points that have neighbours (isolated
    /// points are always searched).
    pub max_seeds: usize,
    /// The forward–backward check: each kept point's subset in the frame is fitted back
    /// into the reference, and a point that lands further than this from where it
    /// started (px) is lost (`fb_error`). None (the default): off — it doubles the
    /// work, and a fit's ZNCC and σ already say how good it is.
    pub max_fb_error_px: Option<f64>,
}

impl Default for SubsetOptions {
    /// A 33 × 33 px affine subset (DIC's usual radius 16), ZNCC ≥ 0.8 kept (an impact
    /// blurs the frame; the signal is in it), 1 grey level of texture; seeds searched
    /// ±128 px and ±20° in steps of 10°.
    fn default() -> Self {
        Self {
            subset: (33, 33),
            shape: Shape::Affine,
            criterion: Criterion::Zncc,
            max_iterations: 40,
            tolerance_px: 1e-3,
            min_zncc: 0.8,
            min_std: 1.0,
            search: SeedSearch {
                radius_px: 128.0,
                max_rotation_deg: 20.0,
                rotation_step_deg: 10.0,
            },
            max_seeds: 32,
            max_fb_error_px: None,
        }
    }
}

/// Bad settings or points.
#[derive(Debug, thiserror::Error)]
pub enum SubsetError {
    /// The settings cannot work.
    #[error("subset tracker: {what}")]
    Options {
        /// What is wrong.
        what: String,
    },
}

/// One point in one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SubsetTrack {
    /// Position (px), None when the point is lost in this frame.
    pub pixel: Option<Vector2<f64>>,
    /// The deformation of the subset from the reference.
    pub warp: Warp,
    /// ZNCC of the fit (0 where none was made).
    pub zncc: f64,
    /// IC-GN iterations of the last fit.
    pub iterations: u32,
    /// 1σ uncertainty of the position along its least certain direction (px), from
    /// the fit's residual (NaN where no fit was made).
    pub sigma_px: f64,
    /// Kept or why not.
    pub status: SubsetStatus,
}

impl SubsetTrack {
    /// A point without a fit, lost for `status`.
    pub fn lost(status: SubsetStatus) -> Self {
        Self {
            pixel: None,
            warp: Warp::default(),
            zncc: 0.0,
            iterations: 0,
            sigma_px: f64::NAN,
            status,
        }
    }

    /// The outcome of fit `f`, at `pixel` when kept.
    fn of_fit(f: &Fit, pixel: Option<Vector2<f64>>, status: SubsetStatus) -> Self {
        Self {
            pixel,
            warp: f.warp,
            zncc: f.zncc,
            iterations: f.iterations,
            sigma_px: f.sigma_px,
            status,
        }
    }
}

/// Pyramid levels kept for the seeds' search.
const LEVELS: usize = 6;
/// Seeds that may fail in a frame, once some point is tracked, before the rest of the
/// unreached points (beside a hole, off the specimen) are left lost.
const MAX_FAILED_SEEDS: usize = 8;
/// Points probed from their last deformation before every point is.
const PROBES: usize = 16;
/// Iterations within which a probe must converge for the others to start likewise.
const QUICK_ITERATIONS: u32 = 5;

/// Tracks points through frames against the first frame by subset correlation.
pub struct SubsetTracker {
    options: SubsetOptions,
    centres: Vec<Vector2<f64>>,
    /// Each point's reference subset, or why it has none.
    templates: Vec<Result<Template, SubsetStatus>>,
    /// Each point's IC-GN solver ([`icgn::Solver::store`]; zeros for points without a
    /// subset).
    solvers: Vec<f64>,
    /// Neighbours within one subset size (compressed rows).
    neighbour_start: Vec<usize>,
    neighbours: Vec<u32>,
    /// Points in the order seeds are tried (most texture first).
    seed_order: Vec<u32>,
    /// The reference pyramid (level 0 first).
    levels: Vec<RefLevel>,
    /// The last good deformation of each point.
    previous: Vec<Option<Warp>>,
    /// The reference interpolated, for the forward–backward check.
    reference_spline: Option<BSplineImage>,
}

impl SubsetTracker {
    /// The subsets of `points` (px) in the reference frame. A point whose subset leaves
    /// the frame or has no texture is kept and reported lost in every frame.
    pub fn new(
        reference: &ImageView,
        points: &[Vector2<f64>],
        options: SubsetOptions,
    ) -> Result<Self, SubsetError> {
        let (w, h) = options.subset;
        let bad = |what: String| Err(SubsetError::Options { what });
        if w < 5 || h < 5 || w % 2 == 0 || h % 2 == 0 {
            return bad(format!("subset {w}×{h} px must be odd and ≥ 5"));
        }
        if !(options.min_zncc > -1.0 && options.min_zncc < 1.0) {
            return bad(format!(
                "ZNCC threshold {} must lie in (−1, 1)",
                options.min_zncc
            ));
        }
        if !(options.tolerance_px > 0.0 && options.max_iterations > 0) {
            return bad("tolerance must be positive and iterations ≥ 1".into());
        }
        if let Some(fb) = options.max_fb_error_px
            && !(fb >= 0.0 && fb.is_finite())
        {
            return bad(format!("forward–backward limit {fb} px"));
        }
        if !(options.search.radius_px >= 0.0 && options.search.radius_px.is_finite()) {
            return bad(format!("search radius {} px", options.search.radius_px));
        }
        if let Some(p) = points
            .iter()
            .find(|p| !(p.x.is_finite() && p.y.is_finite()))
        {
            return bad(format!("point ({}, {}) px is not finite", p.x, p.y));
        }
        let levels: Vec<RefLevel> = pyramid(reference, LEVELS)
            .into_iter()
            .map(RefLevel::new)
            .collect();
        let stored = stored_len(options.shape);
        let mut solvers = vec![0.0; points.len() * stored];
        let templates: Vec<Result<Template, SubsetStatus>> = points
            .par_iter()
            .zip(solvers.par_chunks_mut(stored))
            .map(|(p, out)| {
                let t = Template::new(&levels[0], *p, options.subset, options.min_std)?;
                let ok = match options.shape {
                    Shape::Translation => store::<2>(&levels[0], &t, out),
                    Shape::Affine => store::<6>(&levels[0], &t, out),
                    Shape::Quadratic => store::<12>(&levels[0], &t, out),
                };
                if ok {
                    Ok(t)
                } else {
                    Err(SubsetStatus::NoTexture)
                }
            })
            .collect();
        let (neighbour_start, neighbours) = neighbour_graph(points, w.max(h) as f64);
        let mut seed_order: Vec<u32> = (0..points.len() as u32)
            .filter(|&k| templates[k as usize].is_ok())
            .collect();
        let texture = |k: u32| {
            templates[k as usize]
                .as_ref()
                .map_or(0.0, |t| t.norm / ((t.w * t.h) as f64).sqrt())
        };
        seed_order.sort_unstable_by(|a, b| texture(*b).total_cmp(&texture(*a)).then(a.cmp(b)));
        Ok(Self {
            options,
            centres: points.to_vec(),
            templates,
            solvers,
            neighbour_start,
            neighbours,
            seed_order,
            reference_spline: options
                .max_fb_error_px
                .map(|_| BSplineImage::new(&levels[0].values.view())),
            levels,
            previous: vec![None; points.len()],
        })
    }

    /// Fits every point in `frame`.
    pub fn track(&mut self, frame: &ImageView) -> Vec<SubsetTrack> {
        let n = self.centres.len();
        let target = BSplineImage::new(frame);
        let min = self.options.min_zncc;
        let good = |f: &Fit| f.status == SubsetStatus::Ok && f.zncc >= min;

        // 1. Every point from its own last deformation, when that is a good start: the
        // most textured points are probed first; if they converge in a few iterations
        // (a video's small motion between frames) every point starts from its own, in
        // parallel; if not (a jump), the probes that converged seed the propagation.
        let probes: Vec<(usize, Warp)> = self
            .seed_order
            .iter()
            .map(|&k| k as usize)
            .filter_map(|k| Some((k, self.previous[k]?)))
            .take(PROBES)
            .collect();
        let probed = self.fit_all(&target, &probes);
        let quick = probed
            .iter()
            .filter(|(_, f)| good(f) && f.iterations <= QUICK_ITERATIONS)
            .count();
        let warm: Vec<(usize, Warp)> = if !probes.is_empty() && 2 * quick >= probes.len() {
            let mut probed_point = vec![false; n];
            probes.iter().for_each(|(k, _)| probed_point[*k] = true);
            (0..n)
                .filter(|&k| !probed_point[k])
                .filter_map(|k| Some((k, self.previous[k]?)))
                .collect()
        } else {
            Vec::new()
        };
        let first: Vec<(usize, Fit)> = probed
            .into_iter()
            .chain(self.fit_all(&target, &warm))
            .collect();
        self.propagate_and_seed(frame, &target, first)
    }

    /// Fits every point in `frame` from the given starts (a point without one, or
    /// whose start fails, is reached by propagation or a seed search as in
    /// [`Self::track`]): a second camera's view from matches along the epipolar curve.
    pub fn track_from(&mut self, frame: &ImageView, starts: &[Option<Warp>]) -> Vec<SubsetTrack> {
        let target = BSplineImage::new(frame);
        let given: Vec<(usize, Warp)> = starts
            .iter()
            .enumerate()
            .take(self.centres.len())
            .filter_map(|(k, w)| Some((k, (*w)?)))
            .collect();
        let first = self.fit_all(&target, &given);
        self.propagate_and_seed(frame, &target, first)
    }

    /// Whether point `k` has a neighbour within one subset size to take a start from.
    pub fn has_neighbours(&self, k: usize) -> bool {
        k < self.centres.len() && !self.isolated(k)
    }

    /// From the first fits, propagation to the neighbours and seed searches for what
    /// it misses; every point's outcome.
    fn propagate_and_seed(
        &mut self,
        frame: &ImageView,
        target: &BSplineImage,
        first: Vec<(usize, Fit)>,
    ) -> Vec<SubsetTrack> {
        let n = self.centres.len();
        let min = self.options.min_zncc;
        let good = |f: &Fit| f.status == SubsetStatus::Ok && f.zncc >= min;
        let mut fits: Vec<Option<Fit>> = vec![None; n];
        let mut accepted = vec![false; n];
        let mut tries = vec![0u8; n];
        for (k, fit) in first {
            accepted[k] = good(&fit);
            fits[k] = Some(fit);
        }

        // 2 and 3. Propagation from the accepted points; seeds for what it misses.
        let mut frontier: Vec<usize> = (0..n).filter(|&k| accepted[k]).collect();
        let mut seeds_left = self.options.max_seeds;
        let mut failed_seeds = 0usize;
        let mut pyramid_cache: Option<Vec<BSplineImage>> = None;
        let mut order = self.seed_order.iter().map(|&k| k as usize);
        loop {
            while !frontier.is_empty() {
                let starts = self.neighbour_starts(&frontier, &accepted, &fits, &mut tries);
                frontier.clear();
                for (k, fit) in self.fit_all(target, &starts) {
                    if good(&fit) {
                        accepted[k] = true;
                        frontier.push(k);
                    }
                    fits[k] = Some(fit);
                }
            }
            // The next seed: the most textured point that no neighbour reached (a
            // point tried from a neighbour and failed is beside a discontinuity).
            let Some(k) = order.find(|&k| !accepted[k] && (tries[k] == 0 || self.isolated(k)))
            else {
                break;
            };
            if !self.isolated(k) {
                if seeds_left == 0
                    || (failed_seeds >= MAX_FAILED_SEEDS && accepted.iter().any(|a| *a))
                {
                    continue;
                }
                seeds_left -= 1;
            }
            let targets = pyramid_cache.get_or_insert_with(|| {
                pyramid(frame, LEVELS)
                    .iter()
                    .map(|l| BSplineImage::new(&l.view()))
                    .collect()
            });
            let predicted = self.predicted(k, &accepted, &fits);
            let Some(start) = seed::seed(
                &self.levels,
                targets,
                self.centres[k],
                predicted,
                self.options.search,
                self.options.min_std,
                min,
            ) else {
                failed_seeds += 1;
                continue;
            };
            let fit = self.fit_one(k, target, start);
            if good(&fit) {
                accepted[k] = true;
                frontier.push(k);
            } else {
                failed_seeds += 1;
            }
            fits[k] = Some(fit);
        }

        let fb_failed: Vec<bool> = match (self.options.max_fb_error_px, &self.reference_spline) {
            (Some(limit), Some(back)) => {
                let level = RefLevel::new(frame.to_image());
                (0..n)
                    .into_par_iter()
                    .map(|k| {
                        accepted[k]
                            && fits[k].is_some_and(|f| {
                                !(self.fb_error_px(k, f.warp, &level, back) <= limit)
                            })
                    })
                    .collect()
            }
            _ => vec![false; n],
        };
        (0..n)
            .map(|k| match (&self.templates[k], fits[k]) {
                (Err(s), _) => SubsetTrack::lost(*s),
                (Ok(_), None) => SubsetTrack::lost(SubsetStatus::NotReached),
                (Ok(_), Some(f)) if fb_failed[k] => {
                    SubsetTrack::of_fit(&f, None, SubsetStatus::FbError)
                }
                (Ok(_), Some(f)) if accepted[k] => {
                    self.previous[k] = Some(f.warp);
                    let pixel = self.centres[k] + f.warp.displacement();
                    SubsetTrack::of_fit(&f, Some(pixel), SubsetStatus::Ok)
                }
                (Ok(_), Some(f)) => {
                    let below = f.status == SubsetStatus::Ok && f.zncc < min;
                    let status = if below { SubsetStatus::Zncc } else { f.status };
                    SubsetTrack::of_fit(&f, None, status)
                }
            })
            .collect()
    }

    /// How far point `k`, found in the frame (`level`) by `warp`, lands from where it
    /// started when its subset there is fitted back into the reference (`back`; px,
    /// infinite when that fit fails).
    fn fb_error_px(&self, k: usize, warp: Warp, level: &RefLevel, back: &BSplineImage) -> f64 {
        let o = &self.options;
        let centre = self.centres[k] + warp.displacement();
        // About the frame's subset centre the way back has the inverse gradients and
        // the opposite displacement.
        let (Ok(t), Some(mut start)) = (
            Template::new(level, centre, o.subset, o.min_std),
            Warp::default().compose_inverse(&warp),
        ) else {
            return f64::INFINITY;
        };
        let d = warp.displacement();
        (start.p[0], start.p[6]) = (-d.x, -d.y);
        let limits = Limits {
            criterion: o.criterion,
            max_iterations: o.max_iterations,
            tolerance_px: o.tolerance_px,
            max_travel_px: 0.5 * o.subset.0.max(o.subset.1) as f64,
        };
        let fit = match o.shape {
            Shape::Translation => Solver::<2>::new(level, &t)
                .map(|s| icgn::solve::<2>(level, &t, &s, back, start, limits)),
            Shape::Affine => Solver::<6>::new(level, &t)
                .map(|s| icgn::solve::<6>(level, &t, &s, back, start, limits)),
            Shape::Quadratic => Solver::<12>::new(level, &t)
                .map(|s| icgn::solve::<12>(level, &t, &s, back, start, limits)),
        };
        match fit {
            Some(f) if f.status == SubsetStatus::Ok => {
                (centre + f.warp.displacement() - self.centres[k]).norm()
            }
            _ => f64::INFINITY,
        }
    }

    /// Whether point `k` has no neighbour to take a start from.
    fn isolated(&self, k: usize) -> bool {
        self.neighbour_start[k] == self.neighbour_start[k + 1]
    }

    fn neighbours_of(&self, k: usize) -> &[u32] {
        &self.neighbours[self.neighbour_start[k]..self.neighbour_start[k + 1]]
    }

    /// Starts for the neighbours of the frontier not yet accepted: each from its
    /// accepted neighbour of highest ZNCC; a point is tried from neighbours twice at most.
    fn neighbour_starts(
        &self,
        frontier: &[usize],
        accepted: &[bool],
        fits: &[Option<Fit>],
        tries: &mut [u8],
    ) -> Vec<(usize, Warp)> {
        let mut candidates: Vec<usize> = frontier
            .iter()
            .flat_map(|&q| self.neighbours_of(q).iter().map(|&r| r as usize))
            .filter(|&r| !accepted[r] && tries[r] < 2 && self.templates[r].is_ok())
            .collect();
        candidates.sort_unstable();
        candidates.dedup();
        candidates
            .into_iter()
            .filter_map(|r| {
                let best = self
                    .neighbours_of(r)
                    .iter()
                    .map(|&q| q as usize)
                    .filter(|&q| accepted[q])
                    .max_by(|a, b| {
                        let z = |q: usize| fits[q].map_or(0.0, |f| f.zncc);
                        z(*a).total_cmp(&z(*b))
                    })?;
                tries[r] += 1;
                let warp = fits[best]?.warp;
                Some((r, warp.moved_by(self.centres[r] - self.centres[best])))
            })
            .collect()
    }

    /// The displacement a seed search for point `k` is centred on: its last good one,
    /// else the median of this frame's accepted points, else none.
    fn predicted(&self, k: usize, accepted: &[bool], fits: &[Option<Fit>]) -> Vector2<f64> {
        if let Some(w) = self.previous[k] {
            return w.displacement();
        }
        let mut d: Vec<Vector2<f64>> = (0..accepted.len())
            .filter(|&q| accepted[q])
            .filter_map(|q| Some(fits[q]?.warp.displacement()))
            .collect();
        if d.is_empty() {
            return Vector2::zeros();
        }
        let mid = d.len() / 2;
        let x = *d.select_nth_unstable_by(mid, |a, b| a.x.total_cmp(&b.x)).1;
        let y = *d.select_nth_unstable_by(mid, |a, b| a.y.total_cmp(&b.y)).1;
        Vector2::new(x.x, y.y)
    }

    /// Fits the given points from their starts, in parallel.
    fn fit_all(&self, target: &BSplineImage, starts: &[(usize, Warp)]) -> Vec<(usize, Fit)> {
        starts
            .par_iter()
            .map(|&(k, start)| (k, self.fit_one(k, target, start)))
            .collect()
    }

    /// One point's IC-GN fit from `start`.
    fn fit_one(&self, k: usize, target: &BSplineImage, start: Warp) -> Fit {
        let Ok(t) = &self.templates[k] else {
            return Fit::none(start, SubsetStatus::NoTexture);
        };
        let o = &self.options;
        let limits = Limits {
            criterion: o.criterion,
            max_iterations: o.max_iterations,
            tolerance_px: o.tolerance_px,
            max_travel_px: 0.5 * o.subset.0.max(o.subset.1) as f64,
        };
        let stored = stored_len(o.shape);
        let h = &self.solvers[k * stored..(k + 1) * stored];
        let level = &self.levels[0];
        match o.shape {
            Shape::Translation => {
                icgn::solve::<2>(level, t, &Solver::load(h), target, start, limits)
            }
            Shape::Affine => icgn::solve::<6>(level, t, &Solver::load(h), target, start, limits),
            Shape::Quadratic => {
                icgn::solve::<12>(level, t, &Solver::load(h), target, start, limits)
            }
        }
    }
}

/// Values stored per point for `shape`'s solver.
fn stored_len(shape: Shape) -> usize {
    match shape {
        Shape::Translation => Solver::<2>::STORED,
        Shape::Affine => Solver::<6>::STORED,
        Shape::Quadratic => Solver::<12>::STORED,
    }
}

/// Stores the solver of `t` in `out`; false when its Hessian is singular.
fn store<const N: usize>(level: &RefLevel, t: &Template, out: &mut [f64]) -> bool {
    match Solver::<N>::new(level, t) {
        Some(solver) => {
            solver.store(out);
            true
        }
        None => false,
    }
}

/// For every point, the others within `radius` px (at most 8, nearest first), as
/// compressed rows; a grid hash keeps it linear in the points.
fn neighbour_graph(points: &[Vector2<f64>], radius: f64) -> (Vec<usize>, Vec<u32>) {
    use std::collections::HashMap;
    let cell = |p: &Vector2<f64>| ((p.x / radius).floor() as i64, (p.y / radius).floor() as i64);
    let mut grid: HashMap<(i64, i64), Vec<u32>> = HashMap::new();
    for (k, p) in points.iter().enumerate() {
        grid.entry(cell(p)).or_default().push(k as u32);
    }
    let mut start = Vec::with_capacity(points.len() + 1);
    let mut out = Vec::new();
    let mut near: Vec<(f64, u32)> = Vec::new();
    for (k, p) in points.iter().enumerate() {
        start.push(out.len());
        let (cx, cy) = cell(p);
        near.clear();
        for gy in cy - 1..=cy + 1 {
            for gx in cx - 1..=cx + 1 {
                for &q in grid.get(&(gx, gy)).map_or(&[][..], |v| v.as_slice()) {
                    let d = (points[q as usize] - p).norm();
                    if q as usize != k && d <= radius {
                        near.push((d, q));
                    }
                }
            }
        }
        let by_distance = |a: &(f64, u32), b: &(f64, u32)| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1));
        if near.len() > 8 {
            near.select_nth_unstable_by(8, by_distance);
            near.truncate(8);
        }
        near.sort_unstable_by(by_distance);
        out.extend(near.iter().map(|(_, q)| *q));
    }
    start.push(out.len());
    (start, out)
}
