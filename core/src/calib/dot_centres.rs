//! Perspective-correct dot centres. The image of a circle under perspective (and lens
//! distortion) is close to an ellipse, but the image of the circle's centre is not that
//! ellipse's centre: the two differ by an offset that grows with the square of the
//! dot's size in pixels and with the board's tilt (on a 2448 × 2048 view tilted 60°,
//! dots a third of the pitch across are off by up to 0.4 px). The detectors measure
//! the grey-level centroid of the imaged dot, so the offset is the centroid of the
//! imaged disc minus the image of its centre.
//!
//! Given a calibration (intrinsics, distortion and each view's board pose) and the
//! dots' radius, each dot's offset is computed — the circle traced by 64 points
//! through the full camera model, the area centroid of that outline by the shoelace
//! formula — and subtracted; calibrating again from the corrected centres removes the
//! bias (the iterative refinement of Datta, Kim and Kanade, 2009, with the offset of
//! Heikkilä, 2000). The radius comes from the dots' areas: each dot's area over that of
//! the image of a circle of 1 mm radius at its place is the radius squared; the median
//! over every dot is taken, so that no dot size need be typed in.

use nalgebra::{Vector2, Vector3};

use super::calibrate::{BoardView, Calibration, DotCorrection};
use crate::camera::{Camera, Intrinsics, Pose};

/// Points tracing a circle's image.
const OUTLINE_POINTS: usize = 64;

/// The image of the circle of `radius_mm` about board point `centre_mm` (on the board's
/// Z = 0 plane) seen by `intrinsics` at `pose`: the area centroid of its outline (px)
/// and its area (px²); None when part of it is behind the camera.
pub fn imaged_circle(
    intrinsics: &Intrinsics,
    pose: &Pose,
    centre_mm: Vector2<f64>,
    radius_mm: f64,
) -> Option<(Vector2<f64>, f64)> {
    let camera = Camera {
        intrinsics: *intrinsics,
        pose: *pose,
    };
    let outline: Vec<Vector2<f64>> = (0..OUTLINE_POINTS)
        .map(|k| {
            let a = std::f64::consts::TAU * k as f64 / OUTLINE_POINTS as f64;
            let p = centre_mm + radius_mm * Vector2::new(a.cos(), a.sin());
            camera.project(&Vector3::new(p.x, p.y, 0.0)).ok()
        })
        .collect::<Option<_>>()?;
    let (mut area2, mut cx, mut cy) = (0.0, 0.0, 0.0);
    for (i, p) in outline.iter().enumerate() {
        let q = outline[(i + 1) % outline.len()];
        let cross = p.x * q.y - q.x * p.y;
        area2 += cross;
        cx += (p.x + q.x) * cross;
        cy += (p.y + q.y) * cross;
    }
    if area2.abs() < 1e-12 {
        return None;
    }
    Some((Vector2::new(cx, cy) / (3.0 * area2), area2.abs() / 2.0))
}

/// The dots' radius (mm) from their measured areas: `samples` are (area seen, px²;
/// area of the image of a 1 mm radius circle at the same place, px²), the median of
/// their ratio's square root; None without a sample.
pub fn dot_radius_mm(samples: &[(f64, f64)]) -> Option<f64> {
    let mut radii: Vec<f64> = samples
        .iter()
        .filter(|(_, unit)| *unit > 0.0)
        .map(|(seen, unit)| (seen / unit).sqrt())
        .filter(|r| r.is_finite())
        .collect();
    if radii.is_empty() {
        return None;
    }
    radii.sort_by(f64::total_cmp);
    Some(radii[radii.len() / 2])
}

/// For each board point `points_mm` of one view, the image of its centre minus the
/// centroid of its dot's image (px): what to add to a measured centroid. None when a
/// dot's image cannot be traced.
pub fn centre_shifts(
    intrinsics: &Intrinsics,
    pose: &Pose,
    points_mm: &[Vector2<f64>],
    radius_mm: f64,
) -> Option<Vec<Vector2<f64>>> {
    let camera = Camera {
        intrinsics: *intrinsics,
        pose: *pose,
    };
    points_mm
        .iter()
        .map(|p| {
            let centre = camera.project(&Vector3::new(p.x, p.y, 0.0)).ok()?;
            let (centroid, _) = imaged_circle(intrinsics, pose, *p, radius_mm)?;
            Some(centre - centroid)
        })
        .collect()
}

/// The correction of `views` (their centres measured, `areas_px` their dots' areas in
/// the same order) by `calibration` from them: the radius from the areas, then each
/// dot's shift at its view's pose. None when a dot cannot be traced.
pub fn dot_correction(
    board_mm: &[Vector2<f64>],
    views: &[BoardView],
    areas_px: &[Vec<f64>],
    calibration: &Calibration,
) -> Option<DotCorrection> {
    let k = &calibration.intrinsics;
    let mut samples = Vec::new();
    for ((view, areas), pose) in views.iter().zip(areas_px).zip(&calibration.poses) {
        for (p, &seen) in view.shown(board_mm).iter().zip(areas) {
            samples.push((seen, imaged_circle(k, pose, *p, 1.0)?.1));
        }
    }
    let radius_mm = dot_radius_mm(&samples)?;
    let shifts_px = views
        .iter()
        .zip(&calibration.poses)
        .map(|(view, pose)| centre_shifts(k, pose, &view.shown(board_mm), radius_mm))
        .collect::<Option<_>>()?;
    Some(DotCorrection {
        radius_mm,
        shifts_px,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Rotation3;

    fn camera() -> Intrinsics {
        Intrinsics {
            fx: 1000.0,
            fy: 1000.0,
            cx: 640.0,
            cy: 480.0,
            skew: 0.0,
            dist: [0.0; 5],
        }
    }

    #[test]
    fn a_circle_facing_the_camera_images_about_its_centre_and_a_tilted_one_does_not() {
        let k = camera();
        let facing = Pose {
            rotation: Rotation3::identity(),
            translation: Vector3::new(-20.0, 10.0, 500.0),
        };
        let (c, area) = imaged_circle(&k, &facing, Vector2::new(5.0, 5.0), 2.0).unwrap();
        // Radius 2 mm at 500 mm: 4 px; the 64-gon's area within 0.2 % of the circle's.
        assert!(
            (area / (std::f64::consts::PI * 16.0) - 1.0).abs() < 2e-3,
            "{area}"
        );
        assert!((c - Vector2::new(640.0 - 15.0 * 2.0, 480.0 + 15.0 * 2.0)).norm() < 1e-9);
        let shifts = centre_shifts(&k, &facing, &[Vector2::new(5.0, 5.0)], 2.0).unwrap();
        assert!(shifts[0].norm() < 1e-9);
        // Tilted 60° about x: the shift is along the image's y, and grows with r².
        let tilted = Pose {
            rotation: Rotation3::from_euler_angles(60f64.to_radians(), 0.0, 0.0),
            translation: Vector3::new(0.0, 0.0, 300.0),
        };
        let small = centre_shifts(&k, &tilted, &[Vector2::new(0.0, 40.0)], 2.0).unwrap()[0];
        let large = centre_shifts(&k, &tilted, &[Vector2::new(0.0, 40.0)], 4.0).unwrap()[0];
        assert!(small.x.abs() < 1e-9 && small.y.abs() > 1e-3, "{small:?}");
        assert!(
            (large.y / small.y - 4.0).abs() < 0.05,
            "{} vs {}",
            large.y,
            small.y
        );
        // The radius back from the areas of its images.
        let samples: Vec<(f64, f64)> = [0.0, 20.0, 40.0]
            .iter()
            .map(|&y| {
                let p = Vector2::new(0.0, y);
                let seen = imaged_circle(&k, &tilted, p, 2.5).unwrap().1;
                (seen, imaged_circle(&k, &tilted, p, 1.0).unwrap().1)
            })
            .collect();
        assert!((dot_radius_mm(&samples).unwrap() - 2.5).abs() < 1e-3);
    }
}
