//! Replica (a) of the dual-stereo paper's validation (004): a platform carrying two
//! stereo pairs with 800 mm baselines (each turned in to meet at its scene) moves by
//! ±50 mm and ±15° while its REF pair watches five reference points on the ground
//! 1.2 m below and its ROI pair stationary points on a wall 1.5 m away. After the pair-to-pair calibration (a target of ground and wall
//! points, 20 frames of the platform moved by hand) and the compensation, the
//! stationary points must stay put.
//!
//! Pixels: projections of the true points with Gaussian noise (seeded) — the
//! trackers' noise on rendered targets is 0.02–0.05 px.

use nalgebra::{Matrix3, Rotation3, Vector2, Vector3};
use oscilens_core::camera::{Camera, Intrinsics, Pose};
use oscilens_core::dynamics::platform::{Groups, PairCalibrationFrame, compensate, pair_transform};
use oscilens_core::dynamics::rigid::rotation_from_euler;
use oscilens_core::geometry::{View, triangulate};
use oscilens_core::tracks::Trajectories;
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};

const FPS: f64 = 60.0;
const BASELINE_MM: f64 = 800.0;
const TILT_DEG: f64 = 5.0;

/// A camera's mount on the platform: its centre (mm, platform frame) and the rotation
/// camera ← platform.
struct Mount {
    centre: Vector3<f64>,
    rotation: Rotation3<f64>,
}

/// Camera axes looking from `centre` at `target` with the image down along `down`
/// (platform frame).
fn looking(centre: Vector3<f64>, target: Vector3<f64>, down: Vector3<f64>) -> Mount {
    let z = (target - centre).normalize();
    let y = (down - z * down.dot(&z)).normalize();
    let x = y.cross(&z);
    Mount {
        centre,
        rotation: Rotation3::from_matrix_unchecked(Matrix3::from_rows(&[
            x.transpose(),
            y.transpose(),
            z.transpose(),
        ])),
    }
}

/// One stereo pair: its left and right mounts, `BASELINE_MM` apart, turned in to
/// meet at a point ahead.
struct Pair {
    left: Mount,
    right: Mount,
}

impl Pair {
    /// A pair centred at `middle` looking along `ahead` with the image down along
    /// `down`, its baseline along down × ahead, the cameras meeting `meet_mm` ahead.
    fn new(middle: Vector3<f64>, ahead: Vector3<f64>, down: Vector3<f64>, meet_mm: f64) -> Self {
        let x = down.cross(&ahead).normalize();
        let target = middle + meet_mm * ahead;
        Self {
            left: looking(middle - 0.5 * BASELINE_MM * x, target, down),
            right: looking(middle + 0.5 * BASELINE_MM * x, target, down),
        }
    }

    /// The pair's cameras in its own (left camera's) frame.
    fn in_pair_frame(&self, intrinsics: Intrinsics) -> [Camera; 2] {
        let (l, r) = (&self.left, &self.right);
        [
            Camera {
                intrinsics,
                pose: Pose::default(),
            },
            Camera {
                intrinsics,
                pose: Pose {
                    rotation: r.rotation * l.rotation.inverse(),
                    translation: r.rotation * (l.centre - r.centre),
                },
            },
        ]
    }

    /// Both cameras in the world with the platform at (`rotation`, `position`).
    fn in_world(
        &self,
        intrinsics: Intrinsics,
        platform: &(Rotation3<f64>, Vector3<f64>),
    ) -> [Camera; 2] {
        [&self.left, &self.right].map(|m| {
            // X_cam = R_m·(R_pᵀ·(X_w − c_p) − m).
            let rotation = m.rotation * platform.0.inverse();
            Camera {
                intrinsics,
                pose: Pose {
                    rotation,
                    translation: -(rotation * platform.1) - m.rotation * m.centre,
                },
            }
        })
    }

    /// Each world point seen by both cameras with noise, triangulated in the pair's
    /// frame; None where a camera does not see it.
    fn measure(
        &self,
        intrinsics: Intrinsics,
        platform: &(Rotation3<f64>, Vector3<f64>),
        points: &[Vector3<f64>],
        noise: &mut dyn FnMut() -> f64,
    ) -> Vec<Option<Vector3<f64>>> {
        let world = self.in_world(intrinsics, platform);
        let pair = self.in_pair_frame(intrinsics);
        points
            .iter()
            .map(|p| {
                let views: Option<Vec<View>> = world
                    .iter()
                    .zip(&pair)
                    .map(|(w, c)| {
                        let pixel = w.project(p).ok()?;
                        let inside = pixel.x >= 0.0
                            && pixel.x <= 1919.0
                            && pixel.y >= 0.0
                            && pixel.y <= 1079.0;
                        inside.then(|| View {
                            camera: *c,
                            pixel: pixel + Vector2::new(noise(), noise()),
                        })
                    })
                    .collect();
                triangulate(&views?).ok().map(|t| t.point)
            })
            .collect()
    }
}

/// The platform's pose at `t` (s) about its rest at (0, 0, 1200) mm: ±50 mm along
/// each axis, ±15° of yaw, ±8° of pitch and roll.
fn platform_at(t: f64) -> (Rotation3<f64>, Vector3<f64>) {
    let s = |amp: f64, hz: f64, phase: f64| amp * (std::f64::consts::TAU * hz * t + phase).sin();
    let angles = [
        s(TILT_DEG.to_radians(), 0.23, 0.4),
        s(TILT_DEG.to_radians(), 0.31, 1.1),
        s(15f64.to_radians(), 0.17, 2.0),
    ];
    (
        rotation_from_euler(angles),
        Vector3::new(
            s(50.0, 0.21, 0.0),
            s(50.0, 0.27, 0.7),
            1200.0 + s(50.0, 0.35, 1.9),
        ),
    )
}

/// How the reference points lie on the ground.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Layout {
    /// Five points, groups Q1–Q3 and Q3–Q5, as in the paper's figure 2.6: 900 mm along
    /// the baseline, 240 mm across it.
    Paper,
    /// A 3 × 3 grid, 900 × 500 mm; groups: the first and the last column.
    Grid,
}

/// Replica (a) with pixel noise `noise_px` (σ per coordinate) and the reference points
/// laid out as `layout`: the worst stationary point's RMS about its mean per axis after
/// compensation (mm).
fn replica_a(noise_px: f64, layout: Layout) -> [f64; 3] {
    let intrinsics = Intrinsics {
        fx: 1100.0,
        fy: 1100.0,
        cx: 959.5,
        cy: 539.5,
        skew: 0.0,
        dist: [0.0; 5],
    };
    // World: Z up, the ground at z = 0, a wall at y = 1600 mm. The REF pair looks down
    // at the ground 1.2 m below, the ROI pair ahead at the wall 1.5 m away.
    let reference_pair = Pair::new(
        Vector3::new(0.0, 0.0, -50.0),
        -Vector3::z(),
        -Vector3::y(),
        1150.0,
    );
    let roi_pair = Pair::new(
        Vector3::new(0.0, 100.0, 0.0),
        Vector3::y(),
        -Vector3::z(),
        1500.0,
    );
    // Reference points on the ground.
    let (reference, groups): (Vec<Vector3<f64>>, Groups) = if layout == Layout::Grid {
        (
            (0..9)
                .map(|k| {
                    Vector3::new(
                        -450.0 + 450.0 * (k % 3) as f64,
                        -250.0 + 250.0 * (k / 3) as f64,
                        0.0,
                    )
                })
                .collect(),
            (&[0, 3, 6], &[2, 5, 8]),
        )
    } else {
        (
            [
                (-450.0, -100.0),
                (-300.0, 120.0),
                (0.0, 0.0),
                (300.0, -120.0),
                (450.0, 100.0),
            ]
            .iter()
            .map(|&(x, y)| Vector3::new(x, y, 0.0))
            .collect(),
            (&[0, 1, 2], &[2, 3, 4]),
        )
    };
    // The stationary points on the wall.
    let stationary: Vec<Vector3<f64>> = [(-150.0, 1250.0), (150.0, 1150.0), (0.0, 1200.0)]
        .iter()
        .map(|&(x, z)| Vector3::new(x, 1600.0, z))
        .collect();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
    let normal = Normal::new(0.0, noise_px).unwrap();
    let mut noise = move || normal.sample(&mut rng);

    // Pair-to-pair calibration: a target of ground points (REF) and wall points (ROI),
    // in the world frame, 20 frames with the platform moved by hand.
    let ground: Vec<Vector3<f64>> = (0..12)
        .map(|k| {
            Vector3::new(
                -300.0 + 200.0 * (k % 4) as f64,
                -300.0 + 300.0 * (k / 4) as f64,
                0.0,
            )
        })
        .collect();
    let wall: Vec<Vector3<f64>> = (0..12)
        .map(|k| {
            Vector3::new(
                -300.0 + 200.0 * (k % 4) as f64,
                1600.0,
                1000.0 + 200.0 * (k / 4) as f64,
            )
        })
        .collect();
    let calibration: Vec<PairCalibrationFrame> = (0..20)
        .map(|f| {
            let pose = platform_at(3.7 * f as f64);
            let pairs = |pair: &Pair, points: &[Vector3<f64>], noise: &mut dyn FnMut() -> f64| {
                pair.measure(intrinsics, &pose, points, noise)
                    .into_iter()
                    .zip(points)
                    .filter_map(|(m, p)| m.map(|m| (*p, m)))
                    .collect::<Vec<_>>()
            };
            PairCalibrationFrame {
                reference: pairs(&reference_pair, &ground, &mut noise),
                roi: pairs(&roi_pair, &wall, &mut noise),
            }
        })
        .collect();
    let pair = pair_transform(&calibration).unwrap();
    // The truth: X_REF = R_ref·(R_roiᵀ·X_ROI + m_roi − m_ref).
    let true_rotation = reference_pair.left.rotation * roi_pair.left.rotation.inverse();
    let true_translation =
        reference_pair.left.rotation * (roi_pair.left.centre - reference_pair.left.centre);
    let rotation_error =
        oscilens_core::geometry::rotation_angle_between(&pair.rotation, &true_rotation)
            .to_degrees();
    let translation_error = pair.translation - true_translation;
    println!(
        "pair-to-pair: rotation off by {rotation_error:.5}° (σ {:.5}°), translation off by {:.3?} mm (σ {:.3?}), fit residual {:.3} mm over {} frames",
        pair.sigma_rotation_deg,
        translation_error,
        pair.sigma_translation_mm,
        pair.residual_mm,
        pair.frames
    );
    assert!(
        rotation_error <= 3.0 * pair.sigma_rotation_deg.max(1e-4),
        "{rotation_error}°"
    );

    // The measurement: 10 s at 60 frames/s.
    let frames = 600;
    let times: Vec<f64> = (0..frames).map(|f| f as f64 / FPS).collect();
    let mut roi = Trajectories::new(times.clone(), stationary.len());
    let mut refs = Trajectories::new(times.clone(), reference.len());
    let mut uncompensated = Trajectories::new(times, stationary.len());
    for f in 0..frames {
        let pose = platform_at(f as f64 / FPS);
        let r = reference_pair.measure(intrinsics, &pose, &reference, &mut noise);
        let s = roi_pair.measure(intrinsics, &pose, &stationary, &mut noise);
        for (j, p) in r.into_iter().enumerate() {
            refs.positions[f * reference.len() + j] = p;
        }
        for (j, p) in s.into_iter().enumerate() {
            roi.positions[f * stationary.len() + j] = p;
            uncompensated.positions[f * stationary.len() + j] =
                p.map(|p| pair.rotation * p + pair.translation);
        }
    }
    let compensated = compensate(&roi, &refs, &pair, groups).unwrap();
    // Each stationary point's RMS about its mean, per axis.
    let spread = |t: &Trajectories, j: usize| {
        let seen: Vec<Vector3<f64>> = (0..t.frames()).filter_map(|f| t.get(f, j)).collect();
        let mean = seen.iter().sum::<Vector3<f64>>() / seen.len() as f64;
        let rms = Vector3::from_fn(|a, _| {
            (seen.iter().map(|p| (p[a] - mean[a]).powi(2)).sum::<f64>() / seen.len() as f64).sqrt()
        });
        (rms, seen.len())
    };
    let posed = compensated.platform.iter().flatten().count();
    println!("platform posed in {posed} of {frames} frames");
    assert_eq!(posed, frames);
    let mut worst = [0.0f64; 3];
    for j in 0..stationary.len() {
        let (after, n) = spread(&compensated.trajectories, j);
        let (before, _) = spread(&uncompensated, j);
        println!(
            "{layout:?} layout, {noise_px} px: stationary point {j}: RMS about its mean after compensation {:.4?} mm ({n} frames), without {:.1?} mm",
            after.as_slice(),
            before.as_slice()
        );
        assert_eq!(n, frames, "point {j} seen in every frame");
        for a in 0..3 {
            worst[a] = worst[a].max(after[a]);
        }
    }
    worst
}

/// The paper's layout and a tracker's usual noise (0.05 px): 0.24 / 0.71 / 0.90 mm
/// when written (the paper, on real hardware: 0.61 / 0.89 / 0.63 mm). The error is the
/// reference frame's orientation noise times the 2 m lever arm to the wall: the
/// paper's points spread 240 mm across the baseline, and the normal tilts about that
/// axis four times more than about the other. A 3 × 3 grid of 900 × 500 mm: 0.18 /
/// 0.32 / 0.31 mm. The 0.1 mm per axis is reached by the grid with 0.015 px of
/// noise (0.054 / 0.096 / 0.094 mm when written; 0.02 px gives 0.127 mm).
#[test]
fn stationary_points_stay_put_while_the_platform_moves() {
    let paper = replica_a(0.05, Layout::Paper);
    assert!(paper.iter().all(|&e| e <= 1.0), "{paper:?} mm");
    let grid = replica_a(0.05, Layout::Grid);
    assert!(grid.iter().all(|&e| e <= 0.35), "{grid:?} mm");
    let fine = replica_a(0.015, Layout::Grid);
    assert!(fine.iter().all(|&e| e <= 0.1), "{fine:?} mm");
}
