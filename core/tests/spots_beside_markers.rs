//! The grid tracker on frames from a renderer of this test's own (not
//! `synth::render`): discs drawn through a plane → image homography with 8 × 8
//! subsamples per pixel, a blur (σ 0.5 px and 1 px) and noise, and
//! bright spots of 1–4 px radius
//! placed 0, 1, 2, 4 and 8 px from a marker's rim at eight angles. Every position the
//! tracker reports must be within 0.05 px of the truth; a marker a spot spoils is
//! reported missing instead.

use nalgebra::{Matrix3, Vector2, Vector3};
use oscilens_core::imgproc::GrayImage;
use oscilens_core::rig::Grid;
use oscilens_core::track::grid::{GridTracker, GridTrackerOptions, Rejection, corner_markers};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

const ROWS: usize = 4;
const COLS: usize = 6;
const SPACING_MM: f64 = 8.0;
const DIAMETER_MM: f64 = 3.0;
const SIZE: (usize, usize) = (300, 220);
const BACKGROUND: f64 = 30.0;
const MARKER: f64 = 200.0;
const NOISE: f64 = 1.5;
/// Distances from a marker's rim to a spot's edge (px), radii (px), angles.
const DISTANCES_PX: [f64; 5] = [0.0, 1.0, 2.0, 4.0, 8.0];
const RADII_PX: [f64; 4] = [1.0, 2.0, 3.0, 4.0];
const ANGLES: usize = 8;
const MAX_ERROR_PX: f64 = 0.05;

/// Plane (mm) → image (px): about 4 px/mm (markers ≈ 6 px in radius), a slight
/// perspective.
fn homography() -> Matrix3<f64> {
    Matrix3::new(4.1, 0.25, 40.0, -0.15, 3.9, 45.0, 2e-4, -3e-4, 1.0)
}

fn grid() -> Grid {
    Grid {
        rows: ROWS,
        cols: COLS,
        nominal_mm: (0..ROWS * COLS)
            .map(|j| {
                [
                    (j % COLS) as f64 * SPACING_MM,
                    (j / COLS) as f64 * SPACING_MM,
                    0.0,
                ]
            })
            .collect(),
        marker_diameter_mm: Some(DIAMETER_MM),
        beam: None,
        dark_markers: false,
    }
}

fn apply(h: &Matrix3<f64>, p: Vector2<f64>) -> Vector2<f64> {
    let q = h * Vector3::new(p.x, p.y, 1.0);
    Vector2::new(q.x / q.z, q.y / q.z)
}

/// A spot in the image: centre and radius (px), grey level.
#[derive(Clone, Copy)]
struct Spot {
    centre: Vector2<f64>,
    radius: f64,
    level: f64,
}

/// One frame: the markers at plane positions `centres` (mm), the spots, blur, noise.
fn render(centres: &[Vector2<f64>], spots: &[Spot], blur_px: f64, seed: u64) -> GrayImage {
    let h = homography();
    let hi = h.try_inverse().unwrap();
    let (w, ht) = SIZE;
    let r2 = (DIAMETER_MM / 2.0).powi(2);
    let mut value = vec![BACKGROUND; w * ht];
    // A shape of grey level `level` over the pixels of a box, as the brighter of it
    // and what is there.
    let mut paint =
        |centre: Vector2<f64>, reach: f64, level: f64, inside: &dyn Fn(Vector2<f64>) -> bool| {
            let (x0, x1) = (
                (centre.x - reach).floor() as usize,
                (centre.x + reach).ceil() as usize,
            );
            let (y0, y1) = (
                (centre.y - reach).floor() as usize,
                (centre.y + reach).ceil() as usize,
            );
            for y in y0..=y1.min(ht - 1) {
                for x in x0..=x1.min(w - 1) {
                    let v = BACKGROUND + (level - BACKGROUND) * coverage(x, y, inside);
                    value[y * w + x] = value[y * w + x].max(v);
                }
            }
        };
    for c in centres {
        paint(apply(&h, *c), 10.0, MARKER, &|q| {
            (apply(&hi, q) - c).norm_squared() <= r2
        });
    }
    for s in spots {
        paint(s.centre, s.radius + 1.0, s.level, &|q| {
            (q - s.centre).norm() <= s.radius
        });
    }
    // Separable Gaussian blur, then noise.
    let radius = (3.0 * blur_px).ceil() as i64;
    let kernel: Vec<f64> = (-radius..=radius)
        .map(|k| (-(k * k) as f64 / (2.0 * blur_px * blur_px)).exp())
        .collect();
    let total: f64 = kernel.iter().sum();
    let blur = |src: &[f64], horizontal: bool| -> Vec<f64> {
        let mut out = vec![0.0; w * ht];
        for y in 0..ht as i64 {
            for x in 0..w as i64 {
                let mut acc = 0.0;
                for (i, k) in kernel.iter().enumerate() {
                    let d = i as i64 - radius;
                    let (sx, sy) = if horizontal {
                        ((x + d).clamp(0, w as i64 - 1), y)
                    } else {
                        (x, (y + d).clamp(0, ht as i64 - 1))
                    };
                    acc += k * src[(sy * w as i64 + sx) as usize];
                }
                out[(y * w as i64 + x) as usize] = acc / total;
            }
        }
        out
    };
    let blurred = blur(&blur(&value, true), false);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let noise = Normal::new(0.0, NOISE).unwrap();
    GrayImage::from_fn(w, ht, |x, y| {
        (blurred[y * w + x] + noise.sample(&mut rng))
            .clamp(0.0, 255.0)
            .round() as f32
    })
}

/// The fraction of pixel (x, y) that `inside` covers, by 8 × 8 subsamples.
fn coverage(x: usize, y: usize, inside: &dyn Fn(Vector2<f64>) -> bool) -> f64 {
    let mut count = 0;
    for b in 0..8 {
        for a in 0..8 {
            let q = Vector2::new(
                x as f64 - 0.5 + (a as f64 + 0.5) / 8.0,
                y as f64 - 0.5 + (b as f64 + 0.5) / 8.0,
            );
            count += inside(q) as usize;
        }
    }
    count as f64 / 64.0
}

/// The marker's image radius along the direction `angle` from the image of its centre
/// (px), by bisection on the plane disc.
fn rim_px(centre_mm: Vector2<f64>, angle: f64) -> f64 {
    let h = homography();
    let hi = h.try_inverse().unwrap();
    let p = apply(&h, centre_mm);
    let dir = Vector2::new(angle.cos(), angle.sin());
    let (mut lo, mut hi_r) = (0.0, 20.0);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi_r);
        if (apply(&hi, p + dir * mid) - centre_mm).norm() <= DIAMETER_MM / 2.0 {
            lo = mid;
        } else {
            hi_r = mid;
        }
    }
    lo
}

/// What happened to the positions of markers with a spot at one distance.
#[derive(Default, Clone, Copy)]
struct Tally {
    reported: usize,
    missing: usize,
    worst_px: f64,
}

/// The outcome of tracking every frame.
struct Outcome {
    tallies: [Tally; DISTANCES_PX.len()],
    clean_rms_px: f64,
    clean_found: usize,
    clean_missing: usize,
    spot_rejections: usize,
    /// The largest error of any reported position (px), and where.
    worst: (f64, String),
}

fn run(options: GridTrackerOptions, blur_px: f64) -> Outcome {
    let grid = grid();
    let nominal: Vec<Vector2<f64>> = grid
        .nominal_mm
        .iter()
        .map(|p| Vector2::new(p[0], p[1]))
        .collect();
    let h = homography();
    let frames = 1 + DISTANCES_PX.len() * RADII_PX.len() * ANGLES / 4;
    // The grid moves on its plane by up to 0.3 mm (≈ 1.2 px).
    let offset = |f: usize| {
        let t = f as f64;
        Vector2::new(0.3 * (t * 0.7).sin(), 0.2 * (t * 0.45).cos())
    };
    let corners =
        corner_markers(&grid).map(|j| apply(&h, nominal[j] + offset(0)) + Vector2::new(0.3, -0.2));
    let mut tracker = GridTracker::new(&grid, corners, options).unwrap();
    let mut tallies = [Tally::default(); DISTANCES_PX.len()];
    let (mut clean_sq, mut clean_found, mut clean_missing) = (0.0, 0, 0);
    let mut spot_rejections = 0;
    let mut worst = (0.0, String::new());
    let mut case = 0usize;
    for f in 0..frames {
        let centres: Vec<Vector2<f64>> = nominal.iter().map(|q| q + offset(f)).collect();
        // From frame 1 on, every other marker (alternating) has a spot beside it, the
        // cases taken in turn; which distance each marker has is kept.
        let mut distance_of = vec![None; centres.len()];
        let mut spots = Vec::new();
        for j in 0..centres.len() {
            if f == 0 || (j + f) % 2 == 1 {
                continue;
            }
            let k = case;
            case += 1;
            let d = k % DISTANCES_PX.len();
            let radius = RADII_PX[(k / DISTANCES_PX.len()) % RADII_PX.len()];
            let angle = std::f64::consts::TAU
                * (((k / (DISTANCES_PX.len() * RADII_PX.len())) % ANGLES) as f64
                    + 0.13 * (j % 3) as f64)
                / ANGLES as f64;
            let rim = rim_px(centres[j], angle);
            let along = rim + DISTANCES_PX[d] + radius;
            spots.push(Spot {
                centre: apply(&h, centres[j]) + along * Vector2::new(angle.cos(), angle.sin()),
                radius,
                level: 150.0 + 25.0 * (k % 5) as f64,
            });
            distance_of[j] = Some(d);
        }
        let img = render(&centres, &spots, blur_px, 100 + f as u64);
        let result = tracker.track(&img.view());
        for (j, c) in centres.iter().enumerate() {
            let truth = apply(&h, *c);
            let error = result.pixels[j].map(|p| (p - truth).norm());
            spot_rejections += (result.rejected[j] == Some(Rejection::Spot)) as usize;
            // A marker without a spot of its own may still have a neighbour's far spot
            // beside it: it is held to the same bound.
            if let Some(e) = error
                && e > worst.0
            {
                worst = (
                    e,
                    format!(
                        "frame {f}, marker {j}, spot {:?} px from its rim",
                        distance_of[j].map(|d| DISTANCES_PX[d])
                    ),
                );
            }
            match (distance_of[j], error) {
                (Some(d), Some(e)) => {
                    tallies[d].reported += 1;
                    tallies[d].worst_px = tallies[d].worst_px.max(e);
                }
                (Some(d), None) => tallies[d].missing += 1,
                (None, Some(e)) => {
                    clean_sq += e * e;
                    clean_found += 1;
                }
                (None, None) => clean_missing += 1,
            }
        }
    }
    Outcome {
        tallies,
        clean_rms_px: (clean_sq / clean_found.max(1) as f64).sqrt(),
        clean_found,
        clean_missing,
        spot_rejections,
        worst,
    }
}

/// Every check at `blur_px` of blur.
fn spots_never_move_a_reported_position(blur_px: f64) {
    let o = run(GridTrackerOptions::default(), blur_px);
    println!("blur σ {blur_px} px:");
    println!(
        "without a spot of their own: {} found, RMS {:.4} px, {} missing",
        o.clean_found, o.clean_rms_px, o.clean_missing
    );
    for (d, t) in DISTANCES_PX.iter().zip(&o.tallies) {
        println!(
            "spot {d} px from the rim: {} reported (worst {:.4} px), {} missing",
            t.reported, t.worst_px, t.missing
        );
    }
    println!(
        "reported missing for a spot: {}; worst reported {:.4} px ({})",
        o.spot_rejections, o.worst.0, o.worst.1
    );
    assert!(
        o.worst.0 <= MAX_ERROR_PX,
        "{:.4} px off: {}",
        o.worst.0,
        o.worst.1
    );
    assert!(o.clean_rms_px < 0.02, "clean RMS {:.4} px", o.clean_rms_px);
    assert!(
        o.clean_missing * 20 <= o.clean_found,
        "{} clean markers missing of {}",
        o.clean_missing,
        o.clean_found
    );
    // A spot 4 or 8 px out touches nothing the centroid uses: those markers are found.
    for d in [3, 4] {
        let t = o.tallies[d];
        assert!(
            t.missing * 10 <= t.reported,
            "{} px: {} missing, {} found",
            DISTANCES_PX[d],
            t.missing,
            t.reported
        );
    }
    assert!(o.spot_rejections > 0);
    // Without the spot check the same frames give positions far off: the test sees
    // the fault it guards against.
    let unchecked = run(
        GridTrackerOptions {
            max_spot_shift_px: f64::INFINITY,
            ..GridTrackerOptions::default()
        },
        blur_px,
    );
    println!(
        "without the spot check: worst {:.4} px ({})",
        unchecked.worst.0, unchecked.worst.1
    );
    assert!(unchecked.worst.0 > 0.1, "{:.4} px", unchecked.worst.0);
}

#[test]
fn a_spot_beside_a_marker_never_moves_its_reported_position_by_more_than_5_hundredths_px() {
    spots_never_move_a_reported_position(0.5);
}

/// The same under a blur of σ = 1 px, where a spot's tail reaches under the rim.
#[test]
fn under_a_blur_of_one_pixel_too() {
    spots_never_move_a_reported_position(1.0);
}
