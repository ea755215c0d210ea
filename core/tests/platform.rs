//! Replicas of the dual-stereo paper's validation (004). (a): a platform carrying two
//! stereo pairs with 800 mm baselines (each turned in to meet at its scene) moves by
//! ±50 mm and ±15° while its REF pair watches reference points on the ground 1.2 m
//! below and its ROI pair stationary points on a wall 1.5 m away; after the
//! pair-to-pair calibration (a target of ground and wall points, 20 frames of the
//! platform moved by hand) and the compensation, the stationary points must stay put.
//! (b): a structure 5 m away moving at two frequencies while the platform drifts.
//!
//! Pixels: projections of the true points with Gaussian noise (seeded) — the
//! trackers' noise on rendered targets is 0.02–0.05 px.

use nalgebra::{Matrix3, Rotation3, Vector2, Vector3};
use oscilens_core::audio::{Audio, clap_offset, read_audio};
use oscilens_core::camera::{Camera, Intrinsics, Pose};
use oscilens_core::dynamics::band_motion::{BandAnalysis, PAPER_BAND, band_motion};
use oscilens_core::dynamics::butterworth::{Band, butter};
use oscilens_core::dynamics::platform::{
    Groups, PairCalibrationFrame, PairTransform, compensate, pair_transform,
};
use oscilens_core::dynamics::rigid::rotation_from_euler;
use oscilens_core::dynamics::signal::{Detrend, Window};
use oscilens_core::dynamics::spectrum::{amplitude_spectrum, peak};
use oscilens_core::geometry::{View, triangulate};
use oscilens_core::sync::align_tracks;
use oscilens_core::synth::claps::{Microphone, clap_audio, write_wav};
use oscilens_core::tracks::{MarkerObservation, Tracks2d, Trajectories};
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
/// each axis, ±15° of yaw, ±5° of pitch and roll.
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

/// A pair, its cameras' intrinsics and the calibration target's points it sees.
type Seeing<'a> = (&'a Pair, Intrinsics, &'a [Vector3<f64>]);

/// The pair-to-pair calibration from 20 frames of the platform moved by hand: each
/// pair measures its part of the target (world coordinates = the target's). In frame
/// 7 the ROI pair's first target point is tracked 40 mm off (a neighbour taken for
/// it): that frame's transform disagrees and is left out.
fn calibrate(reference: Seeing, roi: Seeing, noise: &mut dyn FnMut() -> f64) -> PairTransform {
    let mut frames: Vec<PairCalibrationFrame> = (0..20)
        .map(|f| {
            let pose = platform_at(3.7 * f as f64);
            let mut seen = |(pair, intrinsics, points): Seeing| {
                pair.measure(intrinsics, &pose, points, noise)
                    .into_iter()
                    .zip(points)
                    .filter_map(|(m, p)| m.map(|m| (*p, m)))
                    .collect::<Vec<_>>()
            };
            PairCalibrationFrame {
                frame: f,
                reference: seen(reference),
                roi: seen(roi),
            }
        })
        .collect();
    frames[7].roi[0].1.x += 40.0;
    let pair = pair_transform(&frames).unwrap();
    assert_eq!(pair.left_out, vec![7], "the frame with the wrong point");
    assert_eq!(pair.frames, 19);
    // The truth: X_REF = R_ref·(R_roiᵀ·X_ROI + m_roi − m_ref).
    let (r, o) = (reference.0, roi.0);
    let true_rotation = r.left.rotation * o.left.rotation.inverse();
    let true_translation = r.left.rotation * (o.left.centre - r.left.centre);
    let rotation_error =
        oscilens_core::geometry::rotation_angle_between(&pair.rotation, &true_rotation)
            .to_degrees();
    let translation_error = pair.translation - true_translation;
    println!(
        "pair-to-pair: rotation off by {rotation_error:.5}° (σ {:.5}°), translation off by {:.3?} mm (σ {:.3?}), fit residual {:.3} mm over {} frames",
        pair.sigma_rotation_deg,
        translation_error.as_slice(),
        pair.sigma_translation_mm.as_slice(),
        pair.residual_mm,
        pair.frames
    );
    assert!(
        rotation_error <= 3.0 * pair.sigma_rotation_deg.max(1e-4),
        "{rotation_error}°"
    );
    pair
}

/// The platform's rotation and position in the world (mm).
type PlatformPose = (Rotation3<f64>, Vector3<f64>);

/// Gaussian pixel noise of σ `sigma_px`, seeded.
fn noise_source(seed: u64, sigma_px: f64) -> impl FnMut() -> f64 {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let normal = Normal::new(0.0, sigma_px).unwrap();
    move || normal.sample(&mut rng)
}

/// `cols` × 3 points: column c, row r at `origin` + c·`along` + r·`across` (mm).
fn points_grid(
    cols: usize,
    origin: Vector3<f64>,
    steps: (Vector3<f64>, Vector3<f64>),
) -> Vec<Vector3<f64>> {
    points_lattice((cols, 3), origin, steps)
}

/// `cols` × `rows` points: column c, row r at `origin` + c·`along` + r·`across` (mm).
fn points_lattice(
    (cols, rows): (usize, usize),
    origin: Vector3<f64>,
    (along, across): (Vector3<f64>, Vector3<f64>),
) -> Vec<Vector3<f64>> {
    (0..rows * cols)
        .map(|k| origin + (k % cols) as f64 * along + (k / cols) as f64 * across)
        .collect()
}

/// The calibration target's ground part: 4 × 3 points, 200 mm by 300 mm apart.
fn calibration_ground() -> Vec<Vector3<f64>> {
    points_grid(
        4,
        Vector3::new(-300.0, -300.0, 0.0),
        (Vector3::new(200.0, 0.0, 0.0), Vector3::new(0.0, 300.0, 0.0)),
    )
}

/// Both pairs' measurements over `times` with the platform at `platform(t)`: the REF
/// pair's of `reference`, the ROI pair's of `scene(t)`.
fn record(
    (reference_pair, wide, reference): Seeing,
    (roi_pair, zoom): (&Pair, Intrinsics),
    platform: &dyn Fn(f64) -> PlatformPose,
    scene: &dyn Fn(f64) -> Vec<Vector3<f64>>,
    times: &[f64],
    noise: &mut dyn FnMut() -> f64,
) -> (Trajectories, Trajectories) {
    let points = scene(0.0).len();
    let mut refs = Trajectories::new(times.to_vec(), reference.len());
    let mut roi = Trajectories::new(times.to_vec(), points);
    for (f, &t) in times.iter().enumerate() {
        let pose = platform(t);
        let r = reference_pair.measure(wide, &pose, reference, noise);
        refs.positions[f * reference.len()..(f + 1) * reference.len()].copy_from_slice(&r);
        let s = roi_pair.measure(zoom, &pose, &scene(t), noise);
        roi.positions[f * points..(f + 1) * points].copy_from_slice(&s);
    }
    (refs, roi)
}

/// How the reference points lie on the ground.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Layout {
    /// Five points, groups Q1–Q3 and Q3–Q5, as in the paper's figure 2.6: 900 mm along
    /// the baseline, 240 mm across it.
    Paper,
    /// A 3 × 3 grid, 800 × 500 mm; groups: the first and the last column.
    Grid,
    /// A 5 × 5 grid over the same 800 × 500 mm; groups: the first and the last column.
    Dense,
}

/// Replica (a) with pixel noise `noise_px` (σ per coordinate) and the reference points
/// laid out as `layout`: the worst stationary point's RMS about its mean per axis after
/// compensation (mm), as it is and through the paper's band-pass.
fn replica_a(noise_px: f64, layout: Layout) -> ([f64; 3], [f64; 3]) {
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
    // With the dense layout the ROI pair has a 2000 px lens (its depth noise at the
    // wall is 0.10 mm per frame at 0.05 px, 0.18 mm with the 1100 px one).
    let roi_intrinsics = if layout == Layout::Dense {
        Intrinsics {
            fx: 2000.0,
            fy: 2000.0,
            ..intrinsics
        }
    } else {
        intrinsics
    };
    // With the dense layout the REF pair's long image side (and its baseline) runs
    // towards the wall, the direction whose tilt the lever arm to the wall carries.
    let reference_pair = Pair::new(
        Vector3::new(0.0, 0.0, -50.0),
        -Vector3::z(),
        if layout == Layout::Dense {
            -Vector3::x()
        } else {
            -Vector3::y()
        },
        1150.0,
    );
    let roi_pair = Pair::new(
        Vector3::new(0.0, 100.0, 0.0),
        Vector3::y(),
        -Vector3::z(),
        1500.0,
    );
    // Reference points on the ground.
    let (reference, groups): (Vec<Vector3<f64>>, Groups) = match layout {
        Layout::Grid => (
            points_grid(
                3,
                Vector3::new(-400.0, -250.0, 0.0),
                (Vector3::new(400.0, 0.0, 0.0), Vector3::new(0.0, 250.0, 0.0)),
            ),
            (&[0, 3, 6], &[2, 5, 8]),
        ),
        Layout::Dense => (
            points_lattice(
                (5, 5),
                Vector3::new(-250.0, -400.0, 0.0),
                (Vector3::new(125.0, 0.0, 0.0), Vector3::new(0.0, 200.0, 0.0)),
            ),
            (&[0, 1, 2, 3, 4], &[20, 21, 22, 23, 24]),
        ),
        Layout::Paper => (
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
        ),
    };
    // The stationary points on the wall.
    let stationary: Vec<Vector3<f64>> = [(-150.0, 1250.0), (150.0, 1150.0), (0.0, 1200.0)]
        .iter()
        .map(|&(x, z)| Vector3::new(x, 1600.0, z))
        .collect();
    let mut noise = noise_source(4, noise_px);
    // Pair-to-pair calibration: a target of ground points (REF) and wall points (ROI),
    // in the world frame, 20 frames with the platform moved by hand.
    let wall = points_grid(
        4,
        Vector3::new(-300.0, 1600.0, 1000.0),
        (Vector3::new(200.0, 0.0, 0.0), Vector3::new(0.0, 0.0, 200.0)),
    );
    let pair = calibrate(
        (&reference_pair, intrinsics, &calibration_ground()),
        (&roi_pair, roi_intrinsics, &wall),
        &mut noise,
    );
    // The measurement: 60 s at 60 frames/s (the band-pass settles over 11 s at each
    // end).
    let frames = 3600;
    let times: Vec<f64> = (0..frames).map(|f| f as f64 / FPS).collect();
    let (refs, roi) = record(
        (&reference_pair, intrinsics, &reference),
        (&roi_pair, roi_intrinsics),
        &platform_at,
        &|_| stationary.clone(),
        &times,
        &mut noise,
    );
    let mut uncompensated = roi.clone();
    for p in uncompensated.positions.iter_mut().flatten() {
        *p = pair.rotation * *p + pair.translation;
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
    let banded = band_motion(&compensated.trajectories, Some(PAPER_BAND)).unwrap();
    let mut worst = [0.0f64; 3];
    let mut worst_banded = [0.0f64; 3];
    for j in 0..stationary.len() {
        let (after, n) = spread(&compensated.trajectories, j);
        let (before, _) = spread(&uncompensated, j);
        let band = banded
            .motions
            .iter()
            .find(|m| m.marker == j)
            .unwrap()
            .rms_mm;
        println!(
            "{layout:?} layout, {noise_px} px: stationary point {j}: RMS about its mean after compensation {:.4?} mm ({n} frames), through the band-pass {band:.4?} mm, without compensation {:.1?} mm",
            after.as_slice(),
            before.as_slice()
        );
        assert_eq!(n, frames, "point {j} seen in every frame");
        for a in 0..3 {
            worst[a] = worst[a].max(after[a]);
            worst_banded[a] = worst_banded[a].max(band[a]);
        }
    }
    (worst, worst_banded)
}

/// Replica (a), 60 s at 60 frames/s, the worst stationary point per axis (u, v, w),
/// when written. The paper's layout and a tracker's usual noise (0.05 px): 0.24 / 0.73
/// / 0.91 mm, 0.13 / 0.41 / 0.51 mm through the paper's band-pass (the paper, on real
/// hardware: 0.61 / 0.89 / 0.63 mm). The error is the reference frame's orientation
/// noise times the 2 m lever arm to the wall: the paper's points spread 240 mm across
/// the baseline, and the normal tilts about that axis four times more than about the
/// other. A 3 × 3 grid of 800 × 500 mm: 0.19 / 0.32 / 0.32 mm, 0.10 / 0.17 / 0.17 mm
/// banded. A 5 × 5 grid with the REF pair's long side and its 800 mm spread towards
/// the wall, and a 2000 px lens on the ROI pair: 0.16 / 0.18 / 0.15 mm, through the
/// band-pass 0.087 / 0.099 / 0.079 mm — the 0.1 mm per axis, with no margin.
/// What is left is the ROI pair's own depth noise at the wall (0.10 mm per frame) and
/// the frame's tilt; per frame, unfiltered, 0.1 mm needs about 0.015 px (the 3 × 3
/// grid: 0.057 / 0.096 / 0.096 mm).
#[test]
fn stationary_points_stay_put_while_the_platform_moves() {
    let (paper, paper_banded) = replica_a(0.05, Layout::Paper);
    assert!(paper.iter().all(|&e| e <= 1.0), "{paper:?} mm");
    assert!(
        paper_banded.iter().all(|&e| e <= 0.6),
        "{paper_banded:?} mm"
    );
    let (grid, _) = replica_a(0.05, Layout::Grid);
    assert!(grid.iter().all(|&e| e <= 0.35), "{grid:?} mm");
    let (dense, dense_banded) = replica_a(0.05, Layout::Dense);
    assert!(dense.iter().all(|&e| e <= 0.2), "{dense:?} mm");
    assert!(
        dense_banded.iter().all(|&e| e <= 0.1),
        "{dense_banded:?} mm"
    );
    let (fine, _) = replica_a(0.015, Layout::Grid);
    assert!(fine.iter().all(|&e| e <= 0.1), "{fine:?} mm");
}

/// The platform's drift for replica (b) at `t` (s) about its rest at (0, 0, 1200) mm:
/// ±250 mm towards and away from the structure (y), ±150 mm across (x), ±100 mm in
/// height, ±5° about each axis, slowly.
fn drifting_at(t: f64) -> (Rotation3<f64>, Vector3<f64>) {
    let s = |amp: f64, hz: f64, phase: f64| amp * (std::f64::consts::TAU * hz * t + phase).sin();
    let five = 5f64.to_radians();
    (
        rotation_from_euler([
            s(five, 0.061, 0.3),
            s(five, 0.047, 1.4),
            s(five, 0.053, 2.2),
        ]),
        Vector3::new(
            s(150.0, 0.07, 0.9),
            s(250.0, 0.05, 0.0),
            1200.0 + s(100.0, 0.043, 2.5),
        ),
    )
}

/// The structure's displacement at `t` (s): 30 mm at 1.3 Hz along x, 10 and 20 mm at
/// 2.7 Hz along y (depth) and z.
fn structure_at(t: f64) -> Vector3<f64> {
    let w = std::f64::consts::TAU;
    Vector3::new(
        30.0 * (w * 1.3 * t).sin(),
        10.0 * (w * 2.7 * t).sin(),
        20.0 * (w * 2.7 * t + 0.5).sin(),
    )
}

/// Replica (b)'s set-up: the pairs, their lenses, the reference points and their
/// groups, the structure's points at rest (world, mm) and the calibrated pair-to-pair
/// transform.
struct ReplicaB {
    reference_pair: Pair,
    roi_pair: Pair,
    wide: Intrinsics,
    zoom: Intrinsics,
    reference: Vec<Vector3<f64>>,
    groups: (Vec<usize>, Vec<usize>),
    structure: Vec<Vector3<f64>>,
    pair: PairTransform,
}

impl ReplicaB {
    /// The set-up, calibrated with pixel noise from `noise`.
    fn new(noise: &mut dyn FnMut() -> f64) -> Self {
        let wide = Intrinsics {
            fx: 1100.0,
            fy: 1100.0,
            cx: 959.5,
            cy: 539.5,
            skew: 0.0,
            dist: [0.0; 5],
        };
        let zoom = Intrinsics {
            fx: 3000.0,
            fy: 3000.0,
            ..wide
        };
        // The REF pair's long image side along y: the reference points spread most
        // towards the structure, where the frame's tilt is carried 5 m.
        let reference_pair = Pair::new(
            Vector3::new(0.0, 0.0, -50.0),
            -Vector3::z(),
            -Vector3::x(),
            1150.0,
        );
        let roi_pair = Pair::new(
            Vector3::new(0.0, 100.0, 0.0),
            Vector3::y(),
            -Vector3::z(),
            5000.0,
        );
        let reference = points_grid(
            3,
            Vector3::new(-200.0, -400.0, 0.0),
            (Vector3::new(200.0, 0.0, 0.0), Vector3::new(0.0, 400.0, 0.0)),
        );
        let groups: Groups = (&[0, 1, 2], &[6, 7, 8]);
        let structure: Vec<Vector3<f64>> = [
            (-300.0, 1300.0),
            (300.0, 1100.0),
            (0.0, 1200.0),
            (150.0, 1400.0),
        ]
        .iter()
        .map(|&(x, z)| Vector3::new(x, 5100.0, z))
        .collect();
        // The calibration target: the ground points and a wall 3 m ahead.
        let wall = points_grid(
            4,
            Vector3::new(-450.0, 3100.0, 900.0),
            (Vector3::new(300.0, 0.0, 0.0), Vector3::new(0.0, 0.0, 300.0)),
        );
        let pair = calibrate(
            (&reference_pair, wide, &calibration_ground()),
            (&roi_pair, zoom, &wall),
            noise,
        );
        Self {
            reference_pair,
            roi_pair,
            wide,
            zoom,
            reference,
            groups: (groups.0.to_vec(), groups.1.to_vec()),
            structure,
            pair,
        }
    }

    /// The structure's points at `t` (world, mm).
    fn scene(&self, t: f64) -> Vec<Vector3<f64>> {
        self.structure.iter().map(|p| p + structure_at(t)).collect()
    }

    /// The global frame's axes in the world: C and D from the groups, w up, v = w × u.
    fn global_axes(&self) -> Matrix3<f64> {
        let centroid = |g: &[usize]| {
            g.iter().map(|&k| self.reference[k]).sum::<Vector3<f64>>() / g.len() as f64
        };
        let u = (centroid(&self.groups.1) - centroid(&self.groups.0)).normalize();
        let w = Vector3::z();
        Matrix3::from_columns(&[u, w.cross(&u), w])
    }

    /// The worst structure point's RMS error per global axis (mm) of `t` against the
    /// truth, each about its mean, over the frames it is in, and the fewest frames a
    /// point is in.
    fn errors(&self, t: &Trajectories) -> ([f64; 3], usize) {
        let axes = self.global_axes();
        let truth_global = |t: f64| axes.transpose() * structure_at(t);
        let mut worst = [0.0f64; 3];
        let mut fewest = t.frames();
        for j in 0..self.structure.len() {
            let seen: Vec<(f64, Vector3<f64>)> = (0..t.frames())
                .filter_map(|f| t.get(f, j).map(|p| (t.t_s[f], p)))
                .collect();
            fewest = fewest.min(seen.len());
            let n = seen.len() as f64;
            let mean = seen.iter().map(|s| s.1).sum::<Vector3<f64>>() / n;
            let mean_truth = seen.iter().map(|s| truth_global(s.0)).sum::<Vector3<f64>>() / n;
            for a in 0..3 {
                let sq: f64 = seen
                    .iter()
                    .map(|(t, p)| {
                        ((p[a] - mean[a]) - (truth_global(*t)[a] - mean_truth[a])).powi(2)
                    })
                    .sum();
                worst[a] = worst[a].max((sq / n).sqrt());
            }
        }
        (worst, fewest)
    }
}

/// Replica (b) of the dual-stereo paper (004): a structure 5 m from the ROI pair
/// (f 3000 px) moving 10–50 mm at 1.3 and 2.7 Hz while the platform drifts ±250 mm and
/// ±5°, 60 s at 60 frames/s, 0.05 px of noise, the reference points a 3 × 3 grid on the
/// ground (400 × 800 mm). The motion in the global frame against the truth (RMS per
/// axis of the displacement about its mean), with the compensation and without it
/// (the first frame's global frame kept for all), then both through the paper's
/// band-pass (third order, 0.1–10 Hz, against the truth through the same filter,
/// the 661 frames at each end where it settles left out), and the two frequencies.
/// When written: 0.80 / 0.41 / 0.65 mm along u (towards the structure: the ROI pair's
/// depth), v, w with, 216 / 299 / 344 mm without; after the band-pass 0.43 / 0.23 /
/// 0.36 mm with, 11.5 / 12.1 / 19.4 mm without (the band takes off most of the slow
/// drift by itself); 1.3004 and 2.6999 Hz (paper: 2.54 / 5.77 / 6.40 mm, 5.86 /
/// 5.67 % off in frequency). Without compensation the band-passed point's peaks are the
/// drift's 0.0707 Hz first, then 1.3003 and 2.7000 Hz: the frequencies survive the
/// platform's motion, the amplitudes do not. With the REF pair's long side across the
/// structure instead (reference points spread 500 mm towards it) w was 1.28 mm: the
/// frame's tilt about the baseline is carried 5 m.
#[test]
fn a_structures_motion_is_recovered_while_the_platform_drifts() {
    let mut noise = noise_source(44, 0.05);
    let rig = ReplicaB::new(&mut noise);
    let ReplicaB {
        reference_pair,
        roi_pair,
        wide,
        zoom,
        reference,
        structure,
        pair,
        ..
    } = &rig;
    let (wide, zoom) = (*wide, *zoom);
    let groups: Groups = (&rig.groups.0, &rig.groups.1);
    let frames = 3600;
    let times: Vec<f64> = (0..frames).map(|f| f as f64 / FPS).collect();
    let scene = |t: f64| rig.scene(t);
    let (refs, roi) = record(
        (reference_pair, wide, reference),
        (roi_pair, zoom),
        &drifting_at,
        &scene,
        &times,
        &mut noise,
    );
    let compensated = compensate(&roi, &refs, pair, groups).unwrap();
    // Without compensation: the first frame's global frame for every frame.
    let mut first_only = refs.clone();
    for f in 1..frames {
        for j in 0..reference.len() {
            first_only.positions[f * reference.len() + j] = refs.get(0, j);
        }
    }
    let uncompensated = compensate(&roi, &first_only, pair, groups).unwrap();
    let axes = rig.global_axes();
    let truth_global = |t: f64| axes.transpose() * structure_at(t);
    let errors = |t: &Trajectories| {
        let (worst, fewest) = rig.errors(t);
        assert_eq!(fewest, frames, "every structure point in every frame");
        worst
    };
    let with = errors(&compensated.trajectories);
    let without = errors(&uncompensated.trajectories);
    println!(
        "structure 5 m away, platform drifting ±250 mm, ±5°: worst point's RMS error per axis (u, v, w) with compensation {with:.3?} mm, without {without:.1?} mm"
    );
    // The paper's band-pass (third order, 0.1–10 Hz), then the frequencies: point 2's
    // largest peak along its dominant direction (the 30 mm at 1.3 Hz) and its
    // filtered displacement's along w (the 20 mm at 2.7 Hz).
    let banded = band_motion(&compensated.trajectories, Some(PAPER_BAND)).unwrap();
    let banded_without = band_motion(&uncompensated.trajectories, Some(PAPER_BAND)).unwrap();
    // The filtered measurement against the truth through the same filter, over the
    // frames where it has settled.
    let sos = butter(3, Band::BandPass(0.1, 10.0), FPS).unwrap();
    let truth_filtered: Vec<Vec<f64>> = (0..3)
        .map(|a| {
            let x: Vec<f64> = times.iter().map(|&t| truth_global(t)[a]).collect();
            sos.filtfilt(&x).unwrap()
        })
        .collect();
    let band_errors = |b: &BandAnalysis| {
        let kept = b.settling_frames..frames - b.settling_frames;
        let mut worst = [0.0f64; 3];
        for j in 0..structure.len() {
            for (a, truth) in truth_filtered.iter().enumerate() {
                let sq: f64 = kept
                    .clone()
                    .map(|f| (b.filtered.get(f, j).unwrap()[a] - truth[f]).powi(2))
                    .sum();
                worst[a] = worst[a].max((sq / kept.len() as f64).sqrt());
            }
        }
        worst
    };
    let (band_with, band_without) = (band_errors(&banded), band_errors(&banded_without));
    println!(
        "after the band-pass: worst point's RMS error per axis with compensation {band_with:.3?} mm, without {band_without:.1?} mm"
    );
    let m = banded.motions.iter().find(|m| m.marker == 2).unwrap();
    let f1 = m.peaks[0].freq_hz;
    let w_axis: Vec<f64> = (banded.settling_frames..frames - banded.settling_frames)
        .map(|f| banded.filtered.get(f, 2).unwrap().z)
        .collect();
    let f2 = peak(
        &amplitude_spectrum(&w_axis, FPS, Window::Hann, Detrend::Linear).unwrap(),
        2.0,
        4.0,
    )
    .unwrap()
    .freq_hz;
    println!(
        "band-pass 0.1–10 Hz: {} frames settle at each end; frequencies {f1:.4} Hz (truth 1.3, {:.2} %) and {f2:.4} Hz (truth 2.7, {:.2} %); dominant direction {:.3?} (truth {:.3?})",
        banded.settling_frames,
        100.0 * (f1 / 1.3 - 1.0),
        100.0 * (f2 / 2.7 - 1.0),
        m.direction.as_slice(),
        (axes.transpose() * Vector3::x()).as_slice()
    );
    // Without compensation, the same point's largest peak along its direction.
    let m_without = banded_without
        .motions
        .iter()
        .find(|m| m.marker == 2)
        .unwrap();
    let f1_without = m_without.peaks[0].freq_hz;
    println!(
        "without compensation, through the band-pass: peaks {:?} Hz (the largest {f1_without:.4} Hz: the platform's drift), {:.1} mm RMS along its direction",
        m_without
            .peaks
            .iter()
            .map(|p| (p.freq_hz * 1e4).round() / 1e4)
            .collect::<Vec<_>>(),
        m_without.along_rms_mm
    );
    assert!(with.iter().all(|&e| e <= 1.0), "{with:?} mm");
    assert!(without.iter().any(|&e| e > 10.0), "{without:?} mm");
    assert!(band_with.iter().all(|&e| e <= 1.0), "{band_with:?} mm");
    assert!((f1 / 1.3 - 1.0).abs() < 0.01 && (f2 / 2.7 - 1.0).abs() < 0.01);
}

/// A pair's two cameras' pixels over `times` (cameras 0 and 1 of the tracks), camera k
/// exposing each frame `late_s[k]` after its time, the platform at `platform(t)` and
/// the points at `scene(t)` then; a point outside an image is not observed.
fn pair_tracks(
    (pair, intrinsics): (&Pair, Intrinsics),
    platform: &dyn Fn(f64) -> PlatformPose,
    scene: &dyn Fn(f64) -> Vec<Vector3<f64>>,
    times: &[f64],
    late_s: [f64; 2],
    noise: &mut dyn FnMut() -> f64,
) -> Tracks2d {
    let mut tracks = Tracks2d {
        t_s: times.to_vec(),
        observations: Vec::new(),
    };
    for (f, &t) in times.iter().enumerate() {
        for (k, late) in late_s.iter().enumerate() {
            let at = t + late;
            let camera = pair.in_world(intrinsics, &platform(at))[k];
            for (j, p) in scene(at).iter().enumerate() {
                let Ok(pixel) = camera.project(p) else {
                    continue;
                };
                if (0.0..=1919.0).contains(&pixel.x) && (0.0..=1079.0).contains(&pixel.y) {
                    tracks.observations.push(MarkerObservation {
                        frame: f as u32,
                        camera: k as u16,
                        marker: j as u32,
                        pixel: pixel + Vector2::new(noise(), noise()),
                    });
                }
            }
        }
    }
    tracks
}

/// The pair's triangulation of `tracks` in its own frame (mm), frame by frame.
fn triangulate_tracks(
    (pair, intrinsics): (&Pair, Intrinsics),
    tracks: &Tracks2d,
    markers: usize,
) -> Trajectories {
    let cameras = pair.in_pair_frame(intrinsics);
    let mut pixels = vec![[None; 2]; tracks.frames() * markers];
    for o in &tracks.observations {
        pixels[o.frame as usize * markers + o.marker as usize][o.camera as usize] = Some(o.pixel);
    }
    let mut out = Trajectories::new(tracks.t_s.clone(), markers);
    for (i, seen) in pixels.iter().enumerate() {
        if let [Some(l), Some(r)] = seen {
            let views = [
                View {
                    camera: cameras[0],
                    pixel: *l,
                },
                View {
                    camera: cameras[1],
                    pixel: *r,
                },
            ];
            out.positions[i] = triangulate(&views).ok().map(|t| t.point);
        }
    }
    out
}

/// Replica (b) with the ROI pair's right camera 7.3 ms late: every camera's sound
/// (48 kHz, three claps, each microphone its own response and noise) gives the
/// offsets; the late camera's tracks are interpolated onto the reference clock
/// (`sync::align_tracks`), and the structure's motion must come out within 1.2× the
/// synchronised case. 20 s of the drift at 60 frames/s, 0.05 px. When written: the
/// offsets within 3.3 µs (7296.8 µs for 7300); worst point's RMS (u, v, w)
/// synchronised 0.778 / 0.422 / 0.674 mm, late and aligned 0.710 / 0.420 / 0.674 mm,
/// late and not aligned 8.8 / 1.2 / 1.2 mm (and 6 % of the points refused by the
/// triangulation).
#[test]
fn a_camera_late_by_7_3_ms_is_found_by_its_claps_and_aligned() {
    let mut noise = noise_source(44, 0.05);
    let rig = ReplicaB::new(&mut noise);
    let groups: Groups = (&rig.groups.0, &rig.groups.1);
    let late = [0.0, 0.0, 0.0, 0.0073];
    // The cameras' sound: each recording started `late` after the reference's.
    let dir = std::env::temp_dir().join(format!("oscilens-platform-claps-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let sound: Vec<Audio> = late
        .iter()
        .enumerate()
        .map(|(k, &start)| {
            let mic = Microphone {
                gain: [0.8, 0.5, 0.3, 0.6][k],
                corner_hz: [6000.0, 3500.0, 9000.0, 4500.0][k],
                noise: 0.003,
                seed: 100 + k as u64,
            };
            let path = dir.join(format!("cam{k}.wav"));
            write_wav(
                &path,
                48000,
                &clap_audio(48000.0, 4.0, start, &[0.8, 1.35, 2.1], 7, mic),
            )
            .unwrap();
            read_audio(&path, 3.0).unwrap()
        })
        .collect();
    std::fs::remove_dir_all(&dir).unwrap();
    // Clock offsets (the camera's frames exposed that much after their stamps).
    let found: Vec<f64> = std::iter::once(0.0)
        .chain(
            sound[1..]
                .iter()
                .map(|s| -clap_offset(&sound[0], s, 0.5).unwrap().offset_s),
        )
        .collect();
    for (k, (&f, &truth)) in found.iter().zip(&late).enumerate() {
        println!(
            "camera {k}: clock offset from the claps {:.2} µs (truth {:.1})",
            1e6 * f,
            1e6 * truth
        );
        assert!(
            (f - truth).abs() < 1e-4,
            "camera {k}: {f} s, truth {truth} s"
        );
    }
    let times: Vec<f64> = (0..1200).map(|f| f as f64 / FPS).collect();
    let run = |late: [f64; 4], offsets: [f64; 4]| {
        let mut noise = noise_source(45, 0.05);
        let reference = rig.reference.clone();
        let pairs = [(&rig.reference_pair, rig.wide), (&rig.roi_pair, rig.zoom)];
        let refs = pair_tracks(
            pairs[0],
            &drifting_at,
            &|_| reference.clone(),
            &times,
            [late[0], late[1]],
            &mut noise,
        );
        let roi = pair_tracks(
            pairs[1],
            &drifting_at,
            &|t| rig.scene(t),
            &times,
            [late[2], late[3]],
            &mut noise,
        );
        let refs = align_tracks(&refs, &offsets[..2]).unwrap();
        let roi = align_tracks(&roi, &offsets[2..]).unwrap();
        let c = compensate(
            &triangulate_tracks(pairs[1], &roi, rig.structure.len()),
            &triangulate_tracks(pairs[0], &refs, reference.len()),
            &rig.pair,
            groups,
        )
        .unwrap();
        rig.errors(&c.trajectories)
    };
    let frames = times.len();
    let (synchronised, seen) = run([0.0; 4], [0.0; 4]);
    assert_eq!(seen, frames);
    let (aligned, seen) = run(late, [found[0], found[1], found[2], found[3]]);
    assert_eq!(seen, frames);
    // Not aligned, the late camera's rays miss the other's and some points are refused.
    let (not_aligned, seen_not_aligned) = run(late, [0.0; 4]);
    println!(
        "worst point's RMS error per axis (u, v, w): synchronised {synchronised:.3?} mm, 7.3 ms late and aligned by the claps {aligned:.3?} mm, late and not aligned {not_aligned:.3?} mm (the worst point in {seen_not_aligned} of {frames} frames)"
    );
    for a in 0..3 {
        assert!(
            aligned[a] <= 1.2 * synchronised[a],
            "axis {a}: {aligned:?} vs {synchronised:?}"
        );
    }
    assert!(
        not_aligned
            .iter()
            .zip(&synchronised)
            .any(|(n, s)| *n > 2.0 * s),
        "{not_aligned:?}"
    );
}
