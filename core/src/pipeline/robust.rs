//! Robust estimators of the reconstruction: the resection of each camera from the
//! reference markers (least median of squares over seeded random samples) and the
//! triangulation of each marker from the views that agree (consensus over view pairs),
//! with ties between equally supported answers settled by the marker's neighbouring
//! frames.
//!
//! Why the neighbours: an outlier that happens to lie on the epipolar line of another
//! view forms a pair as consistent as the true one (seen in the synthetic tests: 0.010 px
//! against 0.016 px); a single frame cannot tell them apart, but the true position is
//! within a frame's motion of the marker's positions before and after.

use nalgebra::{Vector2, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::PipelineError;
use crate::camera::{Camera, Pose};
use crate::geometry::{self, View};
use crate::rig::Rig;

/// Reprojection error above which a reference-frame observation is dropped from the
/// resection, as a multiple of the robust σ of the resection residuals.
const RESECTION_REJECT_SIGMAS: f64 = 5.0;
/// Lower bound of that threshold (px): the nominal grid's own errors reach ~1 px.
const RESECTION_REJECT_MIN_PX: f64 = 3.0;
/// Random minimal samples tried by the robust resection.
const RESECTION_SAMPLES: usize = 300;
/// Points per sample: enough for the planar and the general (DLT) method.
const RESECTION_SAMPLE_SIZE: usize = 6;
/// Seed of the resection's sampling (plus the camera index).
const RESECTION_SEED: u64 = 0x05C1_1E25;

pub(super) struct ResectionFit {
    pub pose: Pose,
    pub inliers: Vec<(usize, Vector2<f64>)>,
    pub linear_sq_sum: f64,
}

/// Linear resection made robust by least median of squares: poses fitted to seeded
/// random minimal samples are scored by their median residual; the best one decides
/// the inliers (within [`RESECTION_REJECT_SIGMAS`] robust σ, at least
/// [`RESECTION_REJECT_MIN_PX`]), and the final linear pose is fitted to those.
pub(super) fn robust_resection(
    rig: &Rig,
    k: usize,
    seen: &[(usize, Vector2<f64>)],
) -> Result<ResectionFit, PipelineError> {
    let cam = &rig.cameras[k];
    let intr = cam.intrinsics();
    let fit = |set: &[(usize, Vector2<f64>)]| {
        let world: Vec<Vector3<f64>> = set.iter().map(|(j, _)| rig.grid.nominal(*j)).collect();
        let image: Vec<Vector2<f64>> = set.iter().map(|(_, p)| *p).collect();
        geometry::linear_exterior_orientation(&intr, &world, &image)
            .map(|(pose, _)| Camera {
                intrinsics: intr,
                pose,
            })
            .map_err(|source| PipelineError::Resection {
                camera: cam.name.clone(),
                observed: set.len(),
                source,
            })
    };
    let residuals = |camera: &Camera| -> Vec<f64> {
        seen.iter()
            .map(|(j, p)| {
                camera
                    .project(&rig.grid.nominal(*j))
                    .map_or(f64::INFINITY, |q| (q - p).norm())
            })
            .collect()
    };
    let median = |r: &[f64]| {
        let mut s = r.to_vec();
        s.sort_by(f64::total_cmp);
        s[s.len() / 2]
    };
    let mut best = fit(seen)?;
    let mut best_median = median(&residuals(&best));
    if seen.len() > RESECTION_SAMPLE_SIZE {
        let mut rng = ChaCha8Rng::seed_from_u64(RESECTION_SEED + k as u64);
        for _ in 0..RESECTION_SAMPLES {
            let sample: Vec<(usize, Vector2<f64>)> =
                rand::seq::index::sample(&mut rng, seen.len(), RESECTION_SAMPLE_SIZE)
                    .iter()
                    .map(|i| seen[i])
                    .collect();
            let Ok(candidate) = fit(&sample) else {
                continue;
            };
            let m = median(&residuals(&candidate));
            if m < best_median {
                best = candidate;
                best_median = m;
            }
        }
    }
    // Median of ‖r‖ → σ per coordinate (the Rayleigh median is 1.1774 σ).
    let threshold = (RESECTION_REJECT_SIGMAS * best_median / 1.1774).max(RESECTION_REJECT_MIN_PX);
    let inliers: Vec<(usize, Vector2<f64>)> = seen
        .iter()
        .zip(residuals(&best))
        .filter(|(_, r)| *r <= threshold)
        .map(|(o, _)| *o)
        .collect();
    let camera = fit(&inliers)?;
    let linear_sq_sum = inliers
        .iter()
        .map(|(j, p)| {
            camera
                .project(&rig.grid.nominal(*j))
                .map_or(f64::INFINITY, |q| (q - p).norm_squared())
        })
        .sum();
    Ok(ResectionFit {
        pose: camera.pose,
        inliers,
        linear_sq_sum,
    })
}

/// What the views of one marker in one frame support.
#[derive(Debug, Clone, PartialEq)]
pub(super) enum Consensus {
    /// Every view agrees, or one subset has the most support.
    Unique(Vector3<f64>),
    /// Several different subsets have the same, largest support.
    Ambiguous(Vec<Vector3<f64>>),
    /// Fewer than two views agree.
    None,
}

/// Triangulates from the views that agree within `outlier_px`: when one does not, every
/// pair of views is triangulated and the pairs with the most agreeing views propose
/// the inlier sets (a greedy removal of the worst view fails when two of four views are
/// outliers). `views` are (camera index, pixel).
pub(super) fn consensus_triangulate(
    views: &[(u16, Vector2<f64>)],
    cams: &[Camera],
    outlier_px: f64,
) -> Consensus {
    let views: Vec<View> = views
        .iter()
        .map(|(k, p)| View {
            camera: cams[*k as usize],
            pixel: *p,
        })
        .collect();
    let residuals = |p: &Vector3<f64>| -> Vec<f64> {
        views
            .iter()
            .map(|v| {
                v.camera
                    .project(p)
                    .map_or(f64::INFINITY, |q| (q - v.pixel).norm())
            })
            .collect()
    };
    if views.len() < 2 {
        return Consensus::None;
    }
    // The linear solution is enough to judge the views; the adjustment refines it.
    if let Ok(p) = geometry::triangulate_linear(&views) {
        if views.len() == 2 || residuals(&p).iter().all(|&r| r <= outlier_px) {
            return Consensus::Unique(p);
        }
    } else if views.len() == 2 {
        return Consensus::None;
    }
    let mut best_count = 2;
    let mut sets: Vec<Vec<bool>> = Vec::new();
    for a in 0..views.len() {
        for b in a + 1..views.len() {
            let Ok(t) = geometry::triangulate(&[views[a], views[b]]) else {
                continue;
            };
            let inlier: Vec<bool> = residuals(&t.point)
                .iter()
                .map(|&r| r <= outlier_px)
                .collect();
            let count = inlier.iter().filter(|&&i| i).count();
            if count > best_count {
                best_count = count;
                sets.clear();
            }
            if count == best_count && !sets.contains(&inlier) {
                sets.push(inlier);
            }
        }
    }
    let points: Vec<Vector3<f64>> = sets
        .iter()
        .filter_map(|set| {
            let chosen: Vec<View> = views
                .iter()
                .zip(set)
                .filter(|(_, i)| **i)
                .map(|(v, _)| *v)
                .collect();
            geometry::triangulate(&chosen).ok().map(|t| t.point)
        })
        .collect();
    match points.len() {
        0 => Consensus::None,
        1 => Consensus::Unique(points[0]),
        _ => Consensus::Ambiguous(points),
    }
}

/// Settles a triangulation with the marker's positions one frame before and after:
/// an ambiguous one takes the candidate nearest their mean (either alone where the
/// other is missing); without a neighbour the marker stays missing in that frame.
pub(super) fn settle(
    consensus: Consensus,
    before: Option<Vector3<f64>>,
    after: Option<Vector3<f64>>,
) -> Option<Vector3<f64>> {
    match consensus {
        Consensus::Unique(p) => Some(p),
        Consensus::None => None,
        Consensus::Ambiguous(candidates) => {
            let predicted = match (before, after) {
                (Some(a), Some(b)) => (a + b) / 2.0,
                (Some(a), None) | (None, Some(a)) => a,
                (None, None) => return None,
            };
            candidates
                .into_iter()
                .min_by(|a, b| (a - predicted).norm().total_cmp(&(b - predicted).norm()))
        }
    }
}

/// [`settle`] over a whole frame-major slot array (slot = frame·markers + marker), the
/// neighbours taken from the slots that were unique.
pub(super) fn settle_all(consensus: Vec<Consensus>, markers: usize) -> Vec<Option<Vector3<f64>>> {
    let unique: Vec<Option<Vector3<f64>>> = consensus
        .iter()
        .map(|c| {
            if let Consensus::Unique(p) = c {
                Some(*p)
            } else {
                None
            }
        })
        .collect();
    consensus
        .into_iter()
        .enumerate()
        .map(|(slot, c)| {
            let before = slot.checked_sub(markers).and_then(|s| unique[s]);
            let after = unique.get(slot + markers).copied().flatten();
            settle(c, before, after)
        })
        .collect()
}

/// Per (frame, marker) slot, the (camera, pixel) views of the tracks.
pub(super) fn views_by_slot(
    observations: impl Iterator<Item = (usize, u16, Vector2<f64>)>,
    slots: usize,
) -> Vec<Vec<(u16, Vector2<f64>)>> {
    let mut views = vec![Vec::new(); slots];
    for (slot, camera, pixel) in observations {
        if let Some(v) = views.get_mut(slot) {
            v.push((camera, pixel));
        }
    }
    views
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ties_take_the_candidate_nearest_the_neighbouring_frames() {
        let near = Vector3::new(1.0, 0.0, 0.0);
        let far = Vector3::new(20.0, 0.0, 0.0);
        let tie = || Consensus::Ambiguous(vec![far, near]);
        assert_eq!(
            settle(
                tie(),
                Some(Vector3::zeros()),
                Some(Vector3::new(2.0, 0.0, 0.0))
            ),
            Some(near)
        );
        assert_eq!(settle(tie(), None, Some(Vector3::zeros())), Some(near));
        assert_eq!(
            settle(tie(), None, None),
            None,
            "no neighbour: the marker stays missing"
        );
        // Frame-major slots with one marker: frames 0 and 2 unique, frame 1 tied.
        let slots = vec![
            Consensus::Unique(Vector3::zeros()),
            tie(),
            Consensus::Unique(Vector3::new(2.0, 0.0, 0.0)),
        ];
        assert_eq!(settle_all(slots, 1)[1], Some(near));
    }
}
