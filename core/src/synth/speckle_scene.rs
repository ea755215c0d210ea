//! A speckled surface — a plane or a cylinder — seen by posed cameras, moved rigidly
//! and stretched along itself: the frames a stereo DIC rig records, rendered through
//! each pixel's ray (no resampling of another view), with the truth for every material
//! point in every state.
//!
//! Frames: the surface's body frame has the plane z = 0, or the cylinder of radius R
//! about the axis x = 0, z = R (bulging towards −z, where the cameras are); a material
//! point is its surface coordinates (s, t) in mm in the unstrained state — for the
//! cylinder s is the arc length from x = 0 and t is y. A state stretches them by
//! (1 + εs, 1 + εt), then moves the body by `world = rotation · body + translation`
//! (mm). Pixels in the convention of [`crate::imgproc`].

use nalgebra::{Rotation3, Vector2, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use crate::camera::Camera;
use crate::imgproc::GrayImage;

/// The surface's shape.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Surface {
    /// The body plane z = 0.
    Plane,
    /// A cylinder of this radius (mm) about the body's y axis, shifted to z = R.
    Cylinder {
        /// Radius (mm).
        radius_mm: f64,
    },
}

/// Where the surface is and how it is stretched in one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurfaceState {
    /// Body → world rotation.
    pub rotation: Rotation3<f64>,
    /// Body origin in the world (mm).
    pub translation: Vector3<f64>,
    /// Strains along s and t (dimensionless).
    pub strain: (f64, f64),
}

impl SurfaceState {
    /// The body at `translation` (mm), turned by `rotation`, unstrained.
    pub fn at(rotation: Rotation3<f64>, translation: Vector3<f64>) -> Self {
        Self {
            rotation,
            translation,
            strain: (0.0, 0.0),
        }
    }
}

/// A speckled surface and the texture on it.
#[derive(Debug, Clone)]
pub struct SpeckleScene {
    /// Its shape.
    pub surface: Surface,
    /// Texture pixels per mm of material (sets the speckle's size on the surface).
    pub texture_px_per_mm: f64,
    /// Speckle radius in texture pixels.
    pub speckle_px: f64,
    /// Seed of the speckles' draw.
    pub seed: u64,
}

impl SpeckleScene {
    /// The world position (mm) of material point `m` (mm) in `state`.
    pub fn world_point(&self, state: &SurfaceState, m: Vector2<f64>) -> Vector3<f64> {
        let (s, t) = (m.x * (1.0 + state.strain.0), m.y * (1.0 + state.strain.1));
        let body = match self.surface {
            Surface::Plane => Vector3::new(s, t, 0.0),
            Surface::Cylinder { radius_mm: r } => {
                let a = s / r;
                Vector3::new(r * a.sin(), t, r * (1.0 - a.cos()))
            }
        };
        state.rotation * body + state.translation
    }

    /// The material point (mm) seen at `pixel` by `camera` in `state`; None where the
    /// ray misses the surface's near side.
    pub fn material_at(
        &self,
        camera: &Camera,
        state: &SurfaceState,
        pixel: Vector2<f64>,
    ) -> Option<Vector2<f64>> {
        let n = camera.intrinsics.normalised_from_pixel(pixel).ok()?;
        let to_world = camera.pose.inverse();
        let origin = to_world.translation;
        let direction = to_world.rotation * Vector3::new(n.x, n.y, 1.0);
        let inv = state.rotation.inverse();
        let (o, d) = (inv * (origin - state.translation), inv * direction);
        let (s, t) = match self.surface {
            Surface::Plane => {
                let lambda = -o.z / d.z;
                if !(lambda > 0.0 && lambda.is_finite()) {
                    return None;
                }
                let p = o + d * lambda;
                (p.x, p.y)
            }
            Surface::Cylinder { radius_mm: r } => {
                // |(x, z − R)|² = R² along o + λd, the nearer root.
                let (ox, oz) = (o.x, o.z - r);
                let a = d.x * d.x + d.z * d.z;
                let b = 2.0 * (ox * d.x + oz * d.z);
                let c = ox * ox + oz * oz - r * r;
                let disc = b * b - 4.0 * a * c;
                if !(disc >= 0.0 && a > 0.0) {
                    return None;
                }
                let lambda = (-b - disc.sqrt()) / (2.0 * a);
                let p = o + d * lambda;
                if !(lambda > 0.0 && p.z < r) {
                    return None;
                }
                (r * p.x.atan2(r - p.z), p.y)
            }
        };
        Some(Vector2::new(
            s / (1.0 + state.strain.0),
            t / (1.0 + state.strain.1),
        ))
    }

    /// The frame `camera` (`width` × `height` px) records in `state`, with Gaussian
    /// noise of σ `noise` grey levels (8-bit scale) from `noise_seed`.
    pub fn render(
        &self,
        camera: &Camera,
        (width, height): (usize, usize),
        state: &SurfaceState,
        noise: f64,
        noise_seed: u64,
    ) -> GrayImage {
        let k = self.texture_px_per_mm;
        let centre = Vector2::new(width as f64 / 2.0, height as f64 / 2.0);
        let mut img =
            super::speckle::speckle_image(width, height, self.speckle_px, self.seed, |p| {
                self.material_at(camera, state, p)
                    .map_or(Vector2::new(-1e9, -1e9), |m| centre + m * k)
            });
        if noise > 0.0 {
            let mut rng = ChaCha8Rng::seed_from_u64(noise_seed);
            let normal = Normal::new(0.0, noise).expect("finite σ");
            for v in img.data_mut() {
                *v = (*v + normal.sample(&mut rng) as f32).clamp(0.0, 255.0);
            }
        }
        img
    }
}
