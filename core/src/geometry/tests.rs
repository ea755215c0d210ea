use super::*;
use crate::camera::{Camera, Intrinsics, Pose};
use nalgebra::Rotation3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const EXACT_MM: f64 = 1e-7;
const EXACT_PX: f64 = 1e-7;

fn camera() -> Camera {
    let intrinsics = Intrinsics {
        fx: 1300.0,
        fy: 1298.0,
        cx: 335.0,
        cy: 231.0,
        skew: 0.0,
        dist: [-0.25, 0.08, 0.001, -0.0005, 0.0],
    };
    let pose = Pose::look_at(
        Vector3::new(250.0, 60.0, 430.0),
        Vector3::new(90.0, 10.0, 0.0),
        Vector3::new(0.0, -1.0, 0.0),
    );
    Camera { intrinsics, pose }
}

fn grid() -> Vec<Vector3<f64>> {
    (0..10)
        .flat_map(|r| (0..3).map(move |c| Vector3::new(r as f64 * 20.0, c as f64 * 10.0, 0.0)))
        .collect()
}

fn assert_pose_close(found: &Pose, expected: &Pose) {
    let rot_err = rotation_angle_between(&found.rotation, &expected.rotation);
    let t_err = (found.translation - expected.translation).norm();
    assert!(
        rot_err < 1e-9 && t_err < EXACT_MM,
        "rotation error {rot_err} rad, translation error {t_err} mm"
    );
}

#[test]
fn homography_recovers_a_known_map() {
    let h = Matrix3::new(1.2, 0.1, 5.0, -0.05, 0.9, -3.0, 1e-4, 2e-4, 1.0);
    let src: Vec<Vector2<f64>> = grid().iter().map(|p| p.xy()).collect();
    let dst: Vec<Vector2<f64>> = src.iter().map(|p| apply_h(&h, p)).collect();
    let found = homography(&src, &dst).unwrap();
    assert!((found - h).norm() < 1e-9, "{found}");
}

#[test]
fn collinear_points_are_degenerate() {
    let src: Vec<Vector2<f64>> = (0..6)
        .map(|i| Vector2::new(i as f64, 2.0 * i as f64))
        .collect();
    assert!(matches!(
        homography(&src, &src),
        Err(GeometryError::Degenerate { .. })
    ));
    let world: Vec<Vector3<f64>> = (0..6).map(|i| Vector3::new(i as f64, 0.0, 0.0)).collect();
    assert!(matches!(
        fit_plane(&world),
        Err(GeometryError::Degenerate { .. })
    ));
    let cam = camera();
    let pixels: Vec<Vector2<f64>> = world.iter().map(|p| cam.project(p).unwrap()).collect();
    assert!(exterior_orientation(&cam.intrinsics, &world, &pixels).is_err());
}

#[test]
fn too_few_points_are_typed_errors() {
    let cam = camera();
    assert!(matches!(
        exterior_orientation(&cam.intrinsics, &[], &[]),
        Err(GeometryError::TooFewPoints {
            needed: 4,
            found: 0,
            ..
        })
    ));
    let one = [View {
        camera: cam,
        pixel: Vector2::new(100.0, 100.0),
    }];
    assert!(matches!(
        triangulate(&one),
        Err(GeometryError::TooFewPoints {
            needed: 2,
            found: 1,
            ..
        })
    ));
}

#[test]
fn planar_resection_is_exact_on_clean_points() {
    let cam = camera();
    let world = grid();
    let pixels: Vec<Vector2<f64>> = world.iter().map(|p| cam.project(p).unwrap()).collect();
    let eo = exterior_orientation(&cam.intrinsics, &world, &pixels).unwrap();
    assert_eq!(eo.method, ResectionMethod::PlanarHomography);
    assert_pose_close(&eo.linear_pose, &cam.pose);
    assert_pose_close(&eo.pose, &cam.pose);
    assert!(eo.rms_px < EXACT_PX);
}

#[test]
fn dlt_resection_is_exact_on_general_points() {
    let cam = camera();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let world: Vec<Vector3<f64>> = (0..12)
        .map(|_| {
            Vector3::new(
                rng.random_range(0.0..180.0),
                rng.random_range(0.0..30.0),
                rng.random_range(-20.0..20.0),
            )
        })
        .collect();
    let pixels: Vec<Vector2<f64>> = world.iter().map(|p| cam.project(p).unwrap()).collect();
    let eo = exterior_orientation(&cam.intrinsics, &world, &pixels).unwrap();
    assert_eq!(eo.method, ResectionMethod::Dlt);
    assert_pose_close(&eo.linear_pose, &cam.pose);
    assert_pose_close(&eo.pose, &cam.pose);
}

#[test]
fn refinement_lowers_the_error_on_noisy_points() {
    let cam = camera();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let world = grid();
    let pixels: Vec<Vector2<f64>> = world
        .iter()
        .map(|p| {
            cam.project(p).unwrap()
                + Vector2::new(rng.random_range(-0.5..0.5), rng.random_range(-0.5..0.5))
        })
        .collect();
    let eo = exterior_orientation(&cam.intrinsics, &world, &pixels).unwrap();
    assert!(
        eo.rms_px < eo.linear_rms_px,
        "refined {} ≥ linear {}",
        eo.rms_px,
        eo.linear_rms_px
    );
    assert!(eo.rms_px < 0.5);
}

#[test]
fn triangulation_is_exact_and_parallel_rays_are_rejected() {
    let c1 = camera();
    let c2 = Camera {
        pose: Pose::look_at(
            Vector3::new(-80.0, -30.0, 470.0),
            Vector3::new(90.0, 10.0, 0.0),
            Vector3::new(0.0, -1.0, 0.0),
        ),
        ..c1
    };
    let p = Vector3::new(77.0, 12.0, 4.0);
    let views = [
        View {
            camera: c1,
            pixel: c1.project(&p).unwrap(),
        },
        View {
            camera: c2,
            pixel: c2.project(&p).unwrap(),
        },
    ];
    let t = triangulate(&views).unwrap();
    assert!((t.point - p).norm() < EXACT_MM, "{}", t.point);
    let same = [views[0], views[0]];
    assert!(triangulate(&same).is_err());
}

#[test]
fn horn_recovers_similarity_and_rotation_mean_is_central() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let src: Vec<Vector3<f64>> = (0..20)
        .map(|_| Vector3::new(rng.random(), rng.random(), rng.random()) * 100.0)
        .collect();
    let truth = Similarity {
        scale: 1.7,
        rotation: Rotation3::new(Vector3::new(0.3, -1.1, 2.0)),
        translation: Vector3::new(5.0, -7.0, 9.0),
    };
    let dst: Vec<Vector3<f64>> = src.iter().map(|p| truth.apply(p)).collect();
    let fit = absolute_orientation(&src, &dst, true).unwrap();
    assert!((fit.scale - truth.scale).abs() < 1e-12);
    assert!(rotation_angle_between(&fit.rotation, &truth.rotation) < 1e-12);
    assert!((fit.translation - truth.translation).norm() < 1e-9);
    let rigid = absolute_orientation(
        &src,
        &src.iter().map(|p| truth.rotation * p).collect::<Vec<_>>(),
        false,
    )
    .unwrap();
    assert!(rotation_angle_between(&rigid.rotation, &truth.rotation) < 1e-12 && rigid.scale == 1.0);

    let base = Rotation3::new(Vector3::new(0.2, 0.5, -3.0));
    let offsets = [
        Vector3::new(0.01, 0.0, 0.0),
        Vector3::new(-0.01, 0.0, 0.0),
        Vector3::new(0.0, 0.02, 0.0),
        Vector3::new(0.0, -0.02, 0.0),
    ];
    let rots: Vec<Rotation3<f64>> = offsets.iter().map(|o| Rotation3::new(*o) * base).collect();
    let mean = mean_rotation(&rots, None).unwrap();
    assert!(rotation_angle_between(&mean, &base) < 1e-4);
}

#[test]
fn plane_fit_recovers_tilted_plane() {
    let normal = Vector3::new(0.1, -0.2, 1.0).normalize();
    let a = normal.cross(&Vector3::x()).normalize();
    let b = normal.cross(&a);
    let pts: Vec<Vector3<f64>> = (0..25)
        .map(|i| a * (i % 5) as f64 * 10.0 + b * (i / 5) as f64 * 7.0 + normal * 3.0)
        .collect();
    let plane = fit_plane(&pts).unwrap();
    assert!(plane.normal.dot(&normal).abs() > 1.0 - 1e-12);
    assert!(plane.rms_mm < 1e-9);
    assert!((plane.distance(&Vector3::zeros()).abs() - 3.0).abs() < 1e-9);
}
