//! The subset tracker on speckle frames rendered through known fields (not resampled
//! from the reference): translations of 50–100 px, rotations to 20° and strains to
//! 20 %, as one jump from the reference and as a record of several frames. At least
//! 99 % of the points must be kept and their positions must be within 0.02 px RMS of
//! the field's.

use nalgebra::{Matrix2, Vector2};
use oscilens_core::synth::speckle::speckle_image;
use oscilens_core::track::subset::{Shape, SubsetOptions, SubsetStatus, SubsetTracker};

const SIZE: usize = 400;
const SPECKLE_PX: f64 = 2.5;
const SEED: u64 = 27;

/// A homogeneous field about the image's centre: x' = c + t + R(θ)·(I + E)·(x − c).
#[derive(Clone, Copy)]
struct Field {
    t: Vector2<f64>,
    angle_deg: f64,
    exx: f64,
    eyy: f64,
    exy: f64,
}

impl Field {
    fn scaled(self, s: f64) -> Self {
        Self {
            t: self.t * s,
            angle_deg: self.angle_deg * s,
            exx: self.exx * s,
            eyy: self.eyy * s,
            exy: self.exy * s,
        }
    }
    fn matrix(&self) -> Matrix2<f64> {
        let (s, c) = self.angle_deg.to_radians().sin_cos();
        Matrix2::new(c, -s, s, c) * Matrix2::new(1.0 + self.exx, self.exy, self.exy, 1.0 + self.eyy)
    }
    fn apply(&self, p: Vector2<f64>) -> Vector2<f64> {
        let c = Vector2::repeat(SIZE as f64 / 2.0);
        c + self.t + self.matrix() * (p - c)
    }
    fn inverse(&self, q: Vector2<f64>) -> Vector2<f64> {
        let c = Vector2::repeat(SIZE as f64 / 2.0);
        c + self.matrix().try_inverse().unwrap() * (q - c - self.t)
    }
}

fn frame(field: Option<Field>) -> oscilens_core::imgproc::GrayImage {
    speckle_image(SIZE, SIZE, SPECKLE_PX, SEED, |q| match field {
        Some(f) => f.inverse(q),
        None => q,
    })
}

/// Points on a grid in the middle of the reference, where the deformed subsets stay
/// in view.
fn points() -> Vec<Vector2<f64>> {
    (0..12)
        .flat_map(|j| {
            (0..12).map(move |i| Vector2::new(150.0 + 9.0 * i as f64, 150.0 + 9.0 * j as f64))
        })
        .collect()
}

/// Kept fraction and RMS error (px) of the last frame of `fields`.
fn run(fields: &[Field], shape: Shape) -> (f64, f64) {
    let pts = points();
    let options = SubsetOptions {
        shape,
        ..SubsetOptions::default()
    };
    let reference = frame(None);
    let mut tracker = SubsetTracker::new(&reference.view(), &pts, options).unwrap();
    let mut last = Vec::new();
    for f in fields {
        last = tracker.track(&frame(Some(*f)).view());
    }
    let field = fields.last().unwrap();
    let (mut kept, mut sq) = (0, 0.0);
    for (p, r) in pts.iter().zip(&last) {
        if r.status == SubsetStatus::Ok {
            kept += 1;
            sq += (r.pixel.unwrap() - field.apply(*p)).norm_squared();
        }
    }
    (
        kept as f64 / pts.len() as f64,
        (sq / kept.max(1) as f64).sqrt(),
    )
}

#[test]
fn large_motion_rotation_and_strain_in_one_jump_and_in_steps() {
    let cases = [
        (
            "translation 80 px",
            Field {
                t: Vector2::new(62.37, -49.81),
                angle_deg: 0.0,
                exx: 0.0,
                eyy: 0.0,
                exy: 0.0,
            },
        ),
        (
            "rotation 20° + 60 px",
            Field {
                t: Vector2::new(-40.6, 45.2),
                angle_deg: 20.0,
                exx: 0.0,
                eyy: 0.0,
                exy: 0.0,
            },
        ),
        (
            "strain 20 % + 55 px",
            Field {
                t: Vector2::new(55.45, 0.3),
                angle_deg: 0.0,
                exx: 0.2,
                eyy: -0.06,
                exy: 0.03,
            },
        ),
        (
            "all at once, 100 px",
            Field {
                t: Vector2::new(-70.15, -71.7),
                angle_deg: -15.0,
                exx: 0.12,
                eyy: 0.1,
                exy: -0.05,
            },
        ),
    ];
    for (name, field) in cases {
        let (kept, rms) = run(&[field], Shape::Affine);
        println!(
            "{name}, one jump: kept {:.1} %, RMS {rms:.4} px",
            100.0 * kept
        );
        assert!(
            kept >= 0.99 && rms <= 0.02,
            "{name}, one jump: kept {kept}, RMS {rms} px"
        );
        let steps: Vec<Field> = (1..=4).map(|k| field.scaled(k as f64 / 4.0)).collect();
        let (kept, rms) = run(&steps, Shape::Affine);
        println!(
            "{name}, four frames: kept {:.1} %, RMS {rms:.4} px",
            100.0 * kept
        );
        assert!(
            kept >= 0.99 && rms <= 0.02,
            "{name}, four frames: kept {kept}, RMS {rms} px"
        );
    }
}

/// The forward–backward check passes every good fit of a large jump (each subset fitted
/// back into the reference lands where it started) and, at a limit no fit meets, loses
/// them all as `fb_error`.
#[test]
fn the_forward_backward_check_keeps_good_fits_and_can_fail() {
    let pts = points();
    let field = Field {
        t: Vector2::new(-40.6, 45.2),
        angle_deg: 12.0,
        exx: 0.08,
        eyy: 0.0,
        exy: 0.02,
    };
    let deformed = frame(Some(field));
    let reference = frame(None);
    for (limit, kept_at_least) in [(0.01, pts.len() * 99 / 100), (0.0, 0)] {
        let options = SubsetOptions {
            max_fb_error_px: Some(limit),
            ..SubsetOptions::default()
        };
        let mut tracker = SubsetTracker::new(&reference.view(), &pts, options).unwrap();
        let tracks = tracker.track(&deformed.view());
        let kept = tracks
            .iter()
            .filter(|t| t.status == SubsetStatus::Ok)
            .count();
        let fb = tracks
            .iter()
            .filter(|t| t.status == SubsetStatus::FbError)
            .count();
        println!(
            "limit {limit} px: {kept} kept, {fb} fb_error of {}",
            pts.len()
        );
        assert!(kept >= kept_at_least, "limit {limit} px: {kept} kept");
        if limit == 0.0 {
            assert!(fb * 100 >= 99 * pts.len(), "limit 0: {fb} fb_error");
        }
    }
}
