//! The 6-DOF motion of a rigid body seen by one camera, as the close-range
//! photogrammetry paper (002) finds it: per frame a space resection of the camera
//! against the body's targets (known positions on the body, mm; DLT start, then least
//! squares on the collinearity equations: [`crate::geometry::exterior_orientation`]),
//! inverted into the body's pose, then taken relative to the reference frame's pose.
//!
//! With the camera's pose X_c = R_c·X_w + t_c known, the body's pose in the world is
//! X_w = A·B + a with A = R_cᵀ·R_f, a = R_cᵀ·(t_f − t_c) for the resected X_c = R_f·B +
//! t_f; without it the camera frame is the world. The motion is then that of
//! [`super::rigid`]: X(t) = R·(X_ref − c_ref) + c_ref + T, R = A_t·A_rᵀ, c_ref the centroid
//! of the targets at the reference pose. σ of the six: each resection's covariance
//! σ̂²·(JᵀJ)⁻¹ (σ̂ from its reprojection residuals, Jacobians of the collinearity
//! equations) carried through to T and ω, φ, κ, the reference frame's own included. The
//! depth along the line of sight is the weak direction: its σ says so.
//!
//! Units: mm, px; angles in degrees in the poses.

use nalgebra::{Matrix6, Rotation3, SMatrix, Vector2, Vector3};

use super::rigid::{RigidError, RigidMotion, RigidPose, RigidReference, euler_angles};
use crate::camera::{Camera, Intrinsics, Pose};
use crate::geometry::exterior_orientation;

/// One frame's resection: the camera-from-body pose, its covariance (left rotation
/// perturbation, then translation) and its reprojection RMS.
struct BodyPose {
    /// Of the camera-from-body pose's (δω, δt).
    covariance: Matrix6<f64>,
    /// The camera-from-body pose.
    camera_from_body: Pose,
    rms_px: f64,
    /// Mean depth of the targets from the camera (mm).
    depth_mm: f64,
}

/// One frame's pixel of each target (px; None where not seen).
pub type FramePixels = Vec<Option<Vector2<f64>>>;

/// Fewest targets a frame's resection takes (the DLT of non-coplanar points).
pub const MIN_TARGETS: usize = 6;

/// The motion of the body whose targets sit at `body_mm` (marker j at `body_mm[j]`, in
/// the body's own frame) from their pixels `pixels[f][j]` in one camera (None where
/// not seen), `times_s` per frame; `camera_pose` places the camera in the world.
pub fn resected_motion(
    intrinsics: &Intrinsics,
    camera_pose: Option<&Pose>,
    body_mm: &[Vector3<f64>],
    (pixels, times_s): (&[FramePixels], &[f64]),
    reference: RigidReference,
) -> Result<RigidMotion, RigidError> {
    let markers: Vec<usize> = (0..body_mm.len()).collect();
    if body_mm.len() < MIN_TARGETS {
        return Err(RigidError::TooFewTargets {
            found: body_mm.len(),
            needed: MIN_TARGETS,
        });
    }
    let world = camera_pose.map_or_else(Pose::default, |p| *p);
    let poses: Vec<Option<BodyPose>> = pixels
        .iter()
        .map(|seen| resect(intrinsics, body_mm, seen))
        .collect();
    let r = match reference {
        RigidReference::First => poses.iter().position(Option::is_some).ok_or_else(|| {
            RigidError::Reference(format!(
                "no frame shows {MIN_TARGETS} or more of the targets for a resection"
            ))
        })?,
        RigidReference::Frame(n) if poses.get(n).is_some_and(Option::is_some) => n,
        RigidReference::Frame(n) => {
            return Err(RigidError::Reference(format!(
                "frame {n} shows fewer than {MIN_TARGETS} targets (or is beyond the {} frames)",
                poses.len()
            )));
        }
        RigidReference::Mean => {
            return Err(RigidError::Reference(
                "one camera's motion is measured from a frame (first or frame:N), not the mean"
                    .into(),
            ));
        }
    };
    let reference_pose = poses[r].as_ref().expect("found above");
    let place = |rot: &Rotation3<f64>, t: &Vector3<f64>| -> Vec<Vector3<f64>> {
        body_mm.iter().map(|b| rot * b + t).collect()
    };
    let (a_r, v_r) = body_in_world(&world, &reference_pose.camera_from_body);
    let reference_mm = place(&a_r, &v_r);
    let centroid = reference_mm.iter().sum::<Vector3<f64>>() / reference_mm.len() as f64;
    let out = poses
        .iter()
        .enumerate()
        .map(|(f, pose)| {
            let pose = pose.as_ref()?;
            let (translation, angles) = relative(
                &world,
                pose.camera_from_body,
                reference_pose.camera_from_body,
                centroid,
            );
            let sigma = relative_sigma(&world, (pose, reference_pose), centroid, f == r);
            Some(RigidPose {
                frame: f,
                t_s: times_s.get(f).copied().unwrap_or(f64::NAN),
                translation_mm: translation,
                angles_deg: angles.map(f64::to_degrees),
                // The reprojection residual carried back to the body (px × depth / f).
                fit_rms_mm: pose.rms_px * pose.depth_mm / intrinsics.fx,
                used: pixels[f].iter().flatten().count(),
                rejected: Vec::new(),
                sigma,
            })
        })
        .collect();
    Ok(RigidMotion {
        markers,
        reference_mm,
        centroid_mm: centroid,
        reference_frame: Some(r),
        poses: out,
    })
}

/// The body's world pose from one camera-from-body pose.
fn body_in_world(world: &Pose, camera_from_body: &Pose) -> (Rotation3<f64>, Vector3<f64>) {
    let rc = world.rotation;
    (
        rc.inverse() * camera_from_body.rotation,
        rc.inverse() * (camera_from_body.translation - world.translation),
    )
}

/// T and ω, φ, κ (rad) of frame `t` relative to the reference `r` about `centroid`.
fn relative(world: &Pose, t: Pose, r: Pose, centroid: Vector3<f64>) -> (Vector3<f64>, [f64; 3]) {
    let (at, vt) = body_in_world(world, &t);
    let (ar, vr) = body_in_world(world, &r);
    let rotation = at * ar.inverse();
    let translation = rotation * centroid + (vt - rotation * vr) - centroid;
    (translation, euler_angles(&rotation))
}

/// `pose` moved by the left perturbation (δω, δt).
fn perturbed(pose: &Pose, d: &[f64; 6]) -> Pose {
    Pose {
        rotation: Rotation3::new(Vector3::new(d[0], d[1], d[2])) * pose.rotation,
        translation: pose.translation + Vector3::new(d[3], d[4], d[5]),
    }
}

/// σ of (tx, ty, tz) mm and (ω, φ, κ) degrees of the relative motion: both poses'
/// covariances through central differences (the reference frame: zero).
fn relative_sigma(
    world: &Pose,
    (pose, reference): (&BodyPose, &BodyPose),
    centroid: Vector3<f64>,
    is_reference: bool,
) -> [f64; 6] {
    if is_reference {
        return [0.0; 6];
    }
    let output = |t: Pose, r: Pose| {
        let (tr, a) = relative(world, t, r, centroid);
        [tr.x, tr.y, tr.z, a[0], a[1], a[2]]
    };
    let jacobian = |of_reference: bool| {
        let mut j = Matrix6::zeros();
        let h = 1e-7;
        for k in 0..6 {
            let mut d = [0.0; 6];
            d[k] = h;
            let minus_d = d.map(|v| -v);
            let (plus, minus) = if of_reference {
                (
                    output(
                        pose.camera_from_body,
                        perturbed(&reference.camera_from_body, &d),
                    ),
                    output(
                        pose.camera_from_body,
                        perturbed(&reference.camera_from_body, &minus_d),
                    ),
                )
            } else {
                (
                    output(
                        perturbed(&pose.camera_from_body, &d),
                        reference.camera_from_body,
                    ),
                    output(
                        perturbed(&pose.camera_from_body, &minus_d),
                        reference.camera_from_body,
                    ),
                )
            };
            for i in 0..6 {
                j[(i, k)] = (plus[i] - minus[i]) / (2.0 * h);
            }
        }
        j
    };
    let (jt, jr) = (jacobian(false), jacobian(true));
    let c = jt * pose.covariance * jt.transpose() + jr * reference.covariance * jr.transpose();
    let s = |i: usize| c[(i, i)].max(0.0).sqrt();
    [
        s(0),
        s(1),
        s(2),
        s(3).to_degrees(),
        s(4).to_degrees(),
        s(5).to_degrees(),
    ]
}

/// One frame's resection, with its covariance; None with fewer than
/// [`MIN_TARGETS`] targets seen or a resection that fails.
fn resect(
    intrinsics: &Intrinsics,
    body_mm: &[Vector3<f64>],
    seen: &[Option<Vector2<f64>>],
) -> Option<BodyPose> {
    let (points, image): (Vec<Vector3<f64>>, Vec<Vector2<f64>>) = body_mm
        .iter()
        .zip(seen)
        .filter_map(|(b, p)| p.map(|p| (*b, p)))
        .unzip();
    if points.len() < MIN_TARGETS {
        return None;
    }
    let eo = exterior_orientation(intrinsics, &points, &image).ok()?;
    let camera = Camera {
        intrinsics: *intrinsics,
        pose: eo.pose,
    };
    let mut jtj = Matrix6::zeros();
    let mut sq = 0.0;
    for (b, p) in points.iter().zip(&image) {
        let projection = camera.project_with_jacobians(b).ok()?;
        let j: SMatrix<f64, 2, 6> = projection.d_pose;
        jtj += j.transpose() * j;
        sq += (projection.pixel - p).norm_squared();
    }
    // σ̂² per coordinate from the residuals: 2n observations, 6 unknowns.
    let dof = (2 * points.len() - 6).max(1) as f64;
    let covariance = jtj.try_inverse()? * (sq / dof);
    let depth_mm = points.iter().map(|b| eo.pose.transform(b).z).sum::<f64>() / points.len() as f64;
    Some(BodyPose {
        covariance,
        camera_from_body: eo.pose,
        rms_px: eo.rms_px,
        depth_mm,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_body_turned_and_moved_before_one_camera_is_recovered() {
        let intrinsics = Intrinsics {
            fx: 2000.0,
            fy: 2000.0,
            cx: 640.0,
            cy: 480.0,
            skew: 0.0,
            dist: [0.0; 5],
        };
        let body: Vec<Vector3<f64>> = (0..8)
            .map(|k| {
                let k = k as f64;
                Vector3::new(
                    200.0 * (k * 1.1).cos(),
                    150.0 * (k * 0.9).sin(),
                    60.0 * (k % 2.0),
                )
            })
            .collect();
        // The body 2 m in front of the camera, which sits at the world origin.
        let start = Pose {
            rotation: Rotation3::identity(),
            translation: Vector3::new(0.0, 0.0, 2000.0),
        };
        let frames: Vec<Vec<Option<Vector2<f64>>>> = (0..4)
            .map(|f| {
                let f = f as f64;
                let r =
                    super::super::rigid::rotation_from_euler([0.002 * f, 0.001 * f, -0.003 * f]);
                let shift = Vector3::new(2.0 * f, -f, 3.0 * f);
                let centroid = body.iter().sum::<Vector3<f64>>() / body.len() as f64;
                let camera = Camera {
                    intrinsics,
                    pose: Pose::default(),
                };
                body.iter()
                    .map(|b| {
                        let at_start = start.transform(b);
                        let c = start.transform(&centroid);
                        Some(camera.project(&(r * (at_start - c) + c + shift)).unwrap())
                    })
                    .collect()
            })
            .collect();
        let times: Vec<f64> = (0..4).map(|f| f as f64 * 0.1).collect();
        let motion = resected_motion(
            &intrinsics,
            None,
            &body,
            (&frames, &times),
            RigidReference::First,
        )
        .unwrap();
        for f in 0..4 {
            let p = motion.poses[f].as_ref().unwrap();
            let ff = f as f64;
            let expected = Vector3::new(2.0 * ff, -ff, 3.0 * ff);
            assert!((p.translation_mm - expected).norm() < 1e-6, "{f}: {p:?}");
            let angles = [0.002 * ff, 0.001 * ff, -0.003 * ff];
            for (a, b) in angles.iter().zip(p.angles_deg) {
                assert!((a.to_degrees() - b).abs() < 1e-7, "{f}: {p:?}");
            }
        }
        let few = &body[..5];
        assert!(matches!(
            resected_motion(
                &intrinsics,
                None,
                few,
                (&frames, &times),
                RigidReference::First
            ),
            Err(RigidError::TooFewTargets { found: 5, .. })
        ));
        assert!(matches!(
            resected_motion(
                &intrinsics,
                None,
                &body,
                (&frames, &times),
                RigidReference::Mean
            ),
            Err(RigidError::Reference(_))
        ));
    }
}
