use nalgebra::{SVector, Vector2, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use super::models::{BalModel, PoseModel, block_pose, pose_block};
use super::*;
use crate::camera::{Camera, Intrinsics, Pose};
use crate::geometry::rotation_angle_between;
use crate::progress::Silent;

const FD_STEP: f64 = 1e-6;
const MAX_JAC_REL_ERR: f64 = 1e-5;
const NOISE_PX: f64 = 0.1;

fn cameras() -> Vec<Camera> {
    let target = Vector3::new(90.0, 10.0, 0.0);
    [
        (-45.0_f64, 1200.0),
        (-15.0, 1260.0),
        (15.0, 1320.0),
        (45.0, 1380.0),
    ]
    .iter()
    .map(|&(deg, f)| {
        let a = deg.to_radians();
        let centre = target + Vector3::new(500.0 * a.sin(), 15.0, 500.0 * a.cos());
        Camera {
            intrinsics: Intrinsics {
                fx: f,
                fy: f,
                cx: 330.0,
                cy: 236.0,
                skew: 0.0,
                dist: [-0.25, 0.05, 0.0, 0.0, 0.0],
            },
            pose: Pose::look_at(centre, target, Vector3::new(0.0, -1.0, 0.0)),
        }
    })
    .collect()
}

fn points(frames: usize) -> Vec<Vector3<f64>> {
    (0..frames)
        .flat_map(|f| {
            (0..30).map(move |j| {
                let (r, c) = ((j / 3) as f64, (j % 3) as f64);
                Vector3::new(
                    r * 20.0,
                    c * 10.0,
                    3.0 * (r / 9.0).powi(2) * (0.3 * f as f64).sin(),
                )
            })
        })
        .collect()
}

fn observe(cams: &[Camera], pts: &[Vector3<f64>], seed: u64) -> Vec<Observation> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let noise = Normal::new(0.0, NOISE_PX).unwrap();
    let mut obs = Vec::new();
    for (j, p) in pts.iter().enumerate() {
        for (k, c) in cams.iter().enumerate() {
            let px = c.project(p).unwrap()
                + Vector2::new(noise.sample(&mut rng), noise.sample(&mut rng));
            obs.push(Observation {
                camera: k as u32,
                point: j as u32,
                pixel: px,
            });
        }
    }
    obs
}

/// Checks a model's analytic Jacobians against central differences, the camera part
/// through the model's own retraction.
fn assert_jacobians_match<const C: usize, M: BundleModel<C>>(
    model: &M,
    block: &SVector<f64, C>,
    point: &Vector3<f64>,
) {
    let pixel = |block: &SVector<f64, C>, point: &Vector3<f64>| {
        model
            .project(&model.prepare(0, block), point, false)
            .unwrap()
            .pixel
    };
    let p = model
        .project(&model.prepare(0, block), point, true)
        .unwrap();
    let check = |found: f64, expected: f64, what: String| {
        assert!(
            (found - expected).abs() <= MAX_JAC_REL_ERR * expected.abs().max(1.0),
            "{what}: {found} vs {expected}"
        );
    };
    for k in 0..C {
        let mut d = SVector::<f64, C>::zeros();
        d[k] = FD_STEP;
        let plus = pixel(&model.retract(block, &d), point);
        d[k] = -FD_STEP;
        let fd = (plus - pixel(&model.retract(block, &d), point)) / (2.0 * FD_STEP);
        for row in 0..2 {
            check(
                p.d_camera[(row, k)],
                fd[row],
                format!("d_camera[{row},{k}]"),
            );
        }
    }
    for k in 0..3 {
        let mut d = Vector3::zeros();
        d[k] = FD_STEP;
        let fd = (pixel(block, &(point + d)) - pixel(block, &(point - d))) / (2.0 * FD_STEP);
        for row in 0..2 {
            check(p.d_point[(row, k)], fd[row], format!("d_point[{row},{k}]"));
        }
    }
}

#[test]
fn bal_jacobians_match_finite_differences() {
    let cam = SVector::<f64, 9>::from_column_slice(&[
        0.1, -0.2, 0.3, 1.0, -2.0, -30.0, 500.0, -0.1, 0.02,
    ]);
    assert_jacobians_match(&BalModel, &cam, &Vector3::new(0.5, -1.5, 2.0));
}

#[test]
fn partial_adjustment_recovers_poses_from_ground_control() {
    let cams = cameras();
    let pts = points(1);
    let model = PoseModel {
        intrinsics: cams.iter().map(|c| c.intrinsics).collect(),
    };
    let mut problem = BundleProblem {
        cameras: cams
            .iter()
            .map(|c| pose_block(&c.pose.perturbed(&[0.01, -0.02, 0.015, 5.0, -4.0, 8.0])))
            .collect(),
        points: pts.clone(),
        observations: observe(&cams, &pts, 1),
        priors: vec![],
        fixed_cameras: vec![],
    };
    let report = solve(
        &model,
        &mut problem,
        &BundleOptions {
            mode: BundleMode::Partial,
            ..Default::default()
        },
        &Silent,
    )
    .unwrap();
    assert!(report.final_cost < report.initial_cost);
    // RMS of ‖r‖ at the optimum: σ·√2·√((m − n)/m), m = 60 residuals and n = 6 per camera.
    let expected = NOISE_PX * (2.0 * 54.0 / 60.0_f64).sqrt();
    assert!(
        (report.rms_px / expected - 1.0).abs() < 0.15,
        "rms {} vs expected {expected}",
        report.rms_px
    );
    assert_eq!(
        problem.points, pts,
        "partial adjustment must not move the points"
    );
    for (k, c) in cams.iter().enumerate() {
        // A flat target leaves tilt and sideways shift weakly separated: bounds match 0.1 px noise.
        let pose = block_pose(&problem.cameras[k]);
        let centre_err = (pose.centre() - c.pose.centre()).norm();
        let rot_err = rotation_angle_between(&pose.rotation, &c.pose.rotation);
        assert!(
            centre_err < 4.0 && rot_err < 0.008,
            "camera {k}: centre off by {centre_err} mm, rotation by {rot_err} rad"
        );
    }
}

#[test]
fn full_adjustment_with_gauge_priors_recovers_points_and_covariance_is_honest() {
    let cams = cameras();
    let frames = 40;
    let pts = points(frames);
    let model = PoseModel {
        intrinsics: cams.iter().map(|c| c.intrinsics).collect(),
    };
    let observations = observe(&cams, &pts, 2);
    // Gauge: frame 0's points held tightly at their true positions, so that the absolute
    // errors of the other points can be checked against their covariances.
    let priors = (0..30)
        .map(|j| PointPrior {
            point: j,
            position: pts[j as usize],
            sigma_mm: 1e-4,
        })
        .collect();
    let start_points: Vec<Vector3<f64>> = pts.iter().map(|p| Vector3::new(p.x, p.y, 0.0)).collect();
    let mut problem = BundleProblem {
        cameras: cams
            .iter()
            .map(|c| pose_block(&c.pose.perturbed(&[0.003, -0.002, 0.004, 1.0, -2.0, 1.5])))
            .collect(),
        points: start_points,
        observations,
        priors,
        fixed_cameras: vec![],
    };
    let options = BundleOptions {
        covariance: true,
        ..Default::default()
    };
    let report = solve(&model, &mut problem, &options, &Silent).unwrap();
    // Expected RMS of ‖r‖: σ·√2·√((m − n)/m) with m = 8 per point, n ≈ 3.
    let expected = NOISE_PX * (2.0 * 5.0 / 8.0_f64).sqrt();
    assert!(
        (report.rms_px / expected - 1.0).abs() < 0.1,
        "rms {} vs expected {expected}",
        report.rms_px
    );
    for (k, c) in cams.iter().enumerate() {
        let pose = block_pose(&problem.cameras[k]);
        let rot_err = rotation_angle_between(&pose.rotation, &c.pose.rotation);
        // Near-planar scenes separate a camera's tilt from its sideways shift weakly.
        assert!(rot_err < 0.008, "camera {k}: rotation off by {rot_err} rad");
    }
    // Normalised errors e/σ should have unit variance if the covariance is honest.
    let covs = report.point_covariances.unwrap();
    let mut z2 = 0.0;
    // The priors sit at the true positions, so absolute errors are meaningful here.
    for (j, (p, cov)) in problem.points.iter().zip(&covs).enumerate() {
        let e = p - pts[j];
        z2 += e.dot(&(cov.unwrap().full.try_inverse().unwrap() * e)) / 3.0;
    }
    let mean_z2 = z2 / pts.len() as f64;
    assert!(
        (0.6..1.4).contains(&mean_z2),
        "normalised squared error {mean_z2}"
    );
}

#[test]
fn cauchy_loss_ignores_gross_outliers() {
    let cams = cameras();
    let pts = points(10);
    let model = PoseModel {
        intrinsics: cams.iter().map(|c| c.intrinsics).collect(),
    };
    let clean = observe(&cams, &pts, 3);
    let mut corrupted = clean.clone();
    for o in corrupted.iter_mut().step_by(53) {
        o.pixel += Vector2::new(50.0, -30.0);
    }
    // The reference solution simply leaves the corrupted observations out.
    let clean: Vec<Observation> = clean
        .into_iter()
        .enumerate()
        .filter(|(i, _)| i % 53 != 0)
        .map(|(_, o)| o)
        .collect();
    let priors: Vec<PointPrior> = (0..30)
        .map(|j| PointPrior {
            point: j,
            position: pts[j as usize],
            sigma_mm: 1.0,
        })
        .collect();
    let run = |observations: Vec<Observation>, loss: Loss| {
        let mut problem = BundleProblem {
            cameras: cams.iter().map(|c| pose_block(&c.pose)).collect(),
            points: pts.clone(),
            observations,
            priors: priors.clone(),
            fixed_cameras: vec![],
        };
        solve(
            &model,
            &mut problem,
            &BundleOptions {
                loss,
                ..Default::default()
            },
            &Silent,
        )
        .unwrap();
        problem.points
    };
    let reference = run(clean, Loss::Squared);
    let robust = run(corrupted.clone(), Loss::Cauchy { scale_px: 0.3 });
    let plain = run(corrupted, Loss::Squared);
    let worst = |found: &[Vector3<f64>]| {
        found
            .iter()
            .zip(&reference)
            .map(|(a, b)| (a - b).norm())
            .fold(0.0, f64::max)
    };
    // Cauchy down-weights the inliers a little too, so it departs from the clean solution
    // by less than one observation's noise (0.1 px ≈ 0.04 mm), not by zero.
    assert!(
        worst(&robust) < 0.03,
        "Cauchy: worst departure from the clean solution {} mm",
        worst(&robust)
    );
    assert!(
        worst(&plain) > 1.0,
        "least squares should be pulled by 50 px outliers, worst {} mm",
        worst(&plain)
    );
}

#[test]
fn bad_indices_and_empty_problems_are_errors() {
    let model = PoseModel {
        intrinsics: vec![cameras()[0].intrinsics],
    };
    let mut problem = BundleProblem::<6> {
        cameras: vec![pose_block(&cameras()[0].pose)],
        points: vec![Vector3::zeros()],
        observations: vec![],
        priors: vec![],
        fixed_cameras: vec![],
    };
    assert_eq!(
        solve(&model, &mut problem, &BundleOptions::default(), &Silent).unwrap_err(),
        BundleError::Empty
    );
    problem.observations.push(Observation {
        camera: 3,
        point: 0,
        pixel: Vector2::zeros(),
    });
    assert!(matches!(
        solve(&model, &mut problem, &BundleOptions::default(), &Silent),
        Err(BundleError::BadIndex { .. })
    ));
}

#[test]
fn intrinsics_jacobians_match_finite_differences() {
    use super::models::{PoseIntrinsicsModel, pose_intrinsics_block};
    let mut c = cameras()[1];
    c.intrinsics.skew = 0.4;
    c.intrinsics.dist = [-0.25, 0.05, 0.001, -0.002, 0.01];
    let model = PoseIntrinsicsModel { skew: vec![0.4] };
    assert_jacobians_match(
        &model,
        &pose_intrinsics_block(&c),
        &Vector3::new(150.0, 5.0, 2.0),
    );
}

#[test]
fn partial_adjustment_with_intrinsics_recovers_a_perturbed_camera_from_3d_control() {
    use super::models::{PoseIntrinsicsModel, block_camera, pose_intrinsics_block};
    // A control volume that fills the images: 400 points in a 240 × 160 × 160 mm box.
    let cams = cameras();
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let mut volume = |n: usize| -> Vec<Vector3<f64>> {
        (0..n)
            .map(|_| {
                let u: [f64; 3] = [rng.random(), rng.random(), rng.random()];
                Vector3::new(
                    -30.0 + 240.0 * u[0],
                    -70.0 + 160.0 * u[1],
                    -80.0 + 160.0 * u[2],
                )
            })
            .collect()
    };
    let pts = volume(400);
    let test_points = volume(300);
    let visible = |c: &Camera, p: &Vector3<f64>| {
        c.project(p)
            .is_ok_and(|q| (0.0..640.0).contains(&q.x) && (0.0..480.0).contains(&q.y))
    };
    let observations: Vec<Observation> = observe(&cams, &pts, 9)
        .into_iter()
        .filter(|o| visible(&cams[o.camera as usize], &pts[o.point as usize]))
        .collect();
    let start: Vec<SVector<f64, 15>> = cams
        .iter()
        .map(|c| {
            let mut wrong = *c;
            wrong.intrinsics.fx *= 1.02;
            wrong.intrinsics.fy *= 0.985;
            wrong.intrinsics.cx += 6.0;
            wrong.intrinsics.cy -= 4.0;
            wrong.intrinsics.dist[0] += 0.03;
            wrong.pose = wrong
                .pose
                .perturbed(&[0.004, -0.003, 0.002, 2.0, -1.5, 3.0]);
            pose_intrinsics_block(&wrong)
        })
        .collect();
    let model = PoseIntrinsicsModel {
        skew: vec![0.0; cams.len()],
    };
    let mut problem = BundleProblem {
        cameras: start,
        points: pts,
        observations,
        priors: vec![],
        fixed_cameras: vec![],
    };
    let options = BundleOptions {
        mode: BundleMode::Partial,
        ..Default::default()
    };
    let report = solve(&model, &mut problem, &options, &Silent).unwrap();
    assert!(report.rms_px < 1.5 * NOISE_PX, "rms {}", report.rms_px);
    // The distortion coefficients correlate with each other, so judge the camera by
    // what it does: project fresh points of the volume like the true camera.
    for (k, c) in cams.iter().enumerate() {
        let found = block_camera(&problem.cameras[k], 0.0);
        let df = (found.intrinsics.fx / c.intrinsics.fx - 1.0).abs();
        let dc = (found.intrinsics.cx - c.intrinsics.cx)
            .abs()
            .max((found.intrinsics.cy - c.intrinsics.cy).abs());
        let worst_px = test_points
            .iter()
            .filter(|p| visible(c, p))
            .map(|p| (found.project(p).unwrap() - c.project(p).unwrap()).norm())
            .fold(0.0, f64::max);
        assert!(
            df < 0.005 && dc < 3.0 && worst_px < 0.2,
            "camera {k}: Δf {df}, Δc {dc} px, worst projection {worst_px} px"
        );
    }
}

#[test]
fn pose_model_jacobians_match_its_retraction() {
    let cam = cameras()[3];
    let model = PoseModel {
        intrinsics: vec![cam.intrinsics],
    };
    assert_jacobians_match(
        &model,
        &pose_block(&cam.pose),
        &Vector3::new(40.0, 12.0, -3.0),
    );
}
