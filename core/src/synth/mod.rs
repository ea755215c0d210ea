//! Synthetic cantilever-beam rig with ground truth, like the event-camera papers' set-up.
//!
//! World frame = the nominal grid's frame (mm): X along the beam from the first marker
//! row towards the tip, Y across the beam, Z out of the marker face towards the
//! cameras. The beam is clamped at beam coordinate x = 0; grid row r sits at
//! x = x₀ + r·pitch, with x₀ chosen so that row 8 lies on the node of mode 2.
//! Euler–Bernoulli modes: φn(x) = cosh(kn x) − cos(kn x) − σn (sinh(kn x) − sin(kn x)),
//! σn = (sinh knL − sin knL)/(cosh knL + cos knL), ωn = (knL)²·√(EI/(ρA L⁴)).
//! (The foundation issue writes `sinh + sin`; with `+` the slope at the clamp is
//! −2kσ ≠ 0, so the clamped-free shape needs `−`, which also puts mode 2's node at
//! 0.7834 L.)
//! A marker on the face (z = +h/2) moves by w(x,t) along Z and by −(h/2)·∂w/∂x along X.
//! Every random draw comes from a seeded ChaCha stream per purpose, so adding
//! outliers does not change the noise or the dropped observations.

pub mod boards;
pub mod claps;
pub mod events;
pub mod render;
pub mod speckle;
pub mod speckle_scene;

use nalgebra::{Vector2, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use crate::camera::{Camera, Intrinsics, Pose};
use crate::rig::{Grid, PoseJson, Rig, RigCamera};
use crate::tracks::{MarkerObservation, Tracks2d, Trajectories};

/// Dimensionless eigenvalues knL of the clamped-free beam (the dynamics' table).
pub use crate::dynamics::shapes::CANTILEVER_KL;
/// Node of mode 2 as a fraction of the length.
pub const MODE2_NODE_FRACTION: f64 = 0.783_4;
/// Marker pitch along the beam (mm).
pub const ROW_PITCH_MM: f64 = 20.0;
/// Marker pitch across the beam (mm).
pub const COL_PITCH_MM: f64 = 10.0;
/// Row that sits on the node of mode 2.
pub const NODAL_ROW: usize = 8;
/// Standard deviation of each in-plane marker placement error (mm).
pub const PLACEMENT_SIGMA_MM: f64 = 0.15;
/// Peak out-of-plane deviation of the beam face from a plane (mm).
pub const FACE_BOW_MM: f64 = 0.12;
/// Twist of the beam face: height difference across the width at the free end (mm).
/// The nominal grid is the datum, so a twisted face tilts the reconstructed frame about
/// the beam axis (≈ twist / width / 2) and couples the Z motion into Y; 0.01 mm keeps
/// that coupling below 0.3 µm per mm of motion.
pub const FACE_TWIST_MM: f64 = 0.01;
/// Camera distance from the grid centre (mm).
pub const ARC_RADIUS_MM: f64 = 500.0;
/// Angle spanned by the cameras on their arc (degrees): the vergence of the outer pair.
pub const ARC_SPAN_DEG: f64 = 90.0;

/// Errors of the synthesiser.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SynthError {
    /// An option is out of range.
    #[error("invalid option {option}: {what}")]
    Option {
        /// Which option.
        option: &'static str,
        /// Why.
        what: String,
    },
}

/// A steel cantilever (SI inputs, mm for lengths as everywhere).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Beam {
    /// Free length L (mm).
    pub length_mm: f64,
    /// Width b (mm).
    pub width_mm: f64,
    /// Thickness h (mm).
    pub thickness_mm: f64,
    /// Young's modulus E (Pa).
    pub youngs_modulus_pa: f64,
    /// Density ρ (kg/m³).
    pub density_kg_m3: f64,
}

impl Default for Beam {
    fn default() -> Self {
        Self {
            length_mm: 210.0,
            width_mm: 30.0,
            thickness_mm: 2.0,
            youngs_modulus_pa: 210e9,
            density_kg_m3: 7850.0,
        }
    }
}

impl Beam {
    /// Natural frequency of mode n (1-based) in Hz.
    pub fn natural_frequency_hz(&self, mode: usize) -> f64 {
        let (l, b, h) = (
            self.length_mm * 1e-3,
            self.width_mm * 1e-3,
            self.thickness_mm * 1e-3,
        );
        let ei = self.youngs_modulus_pa * b * h.powi(3) / 12.0;
        let rho_a = self.density_kg_m3 * b * h;
        let kl = CANTILEVER_KL[mode - 1];
        kl * kl * (ei / (rho_a * l.powi(4))).sqrt() / (2.0 * std::f64::consts::PI)
    }

    /// Mode shape φn(x) and its slope dφn/dx (1/mm) at beam coordinate x (mm).
    pub fn mode_shape(&self, mode: usize, x_mm: f64) -> (f64, f64) {
        crate::dynamics::shapes::cantilever_mode(mode, x_mm, self.length_mm)
    }
}

/// Named rig set-ups.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Preset {
    /// Mode 1 at resonance, 5 mm tip amplitude, 1000 fps.
    BeamMode1,
    /// Mode 2 at resonance, 0.6 mm tip amplitude, 1600 fps (the nodal row included).
    BeamMode2,
}

impl Preset {
    /// All presets, for listings.
    pub const ALL: [Preset; 2] = [Preset::BeamMode1, Preset::BeamMode2];

    /// Name used on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Preset::BeamMode1 => "beam-mode1",
            Preset::BeamMode2 => "beam-mode2",
        }
    }

    /// Looks a preset up by name.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|p| p.name() == name)
    }

    /// (mode, tip amplitude mm, frame rate fps).
    pub fn excitation(self) -> (usize, f64, f64) {
        match self {
            Preset::BeamMode1 => (1, 5.0, 1000.0),
            Preset::BeamMode2 => (2, 0.6, 1600.0),
        }
    }
}

/// What to synthesise.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SynthOptions {
    /// The set-up.
    pub preset: Preset,
    /// Number of frames.
    pub frames: usize,
    /// Number of cameras (≥ 2).
    pub cameras: usize,
    /// Marker rows along the beam (≤ 10).
    pub rows: usize,
    /// Gaussian pixel noise per coordinate (px).
    pub noise_px: f64,
    /// Fraction of observations dropped.
    pub drop_fraction: f64,
    /// Fraction of observations replaced by gross outliers.
    pub outlier_fraction: f64,
    /// Size of a gross outlier (px).
    pub outlier_px: f64,
    /// Seed of every random draw.
    pub seed: u64,
    /// One camera whose frames are exposed later than the others': (camera index,
    /// delay in s). Its frame f shows the markers at t_f + delay.
    pub late_camera: Option<(usize, f64)>,
}

impl Default for SynthOptions {
    fn default() -> Self {
        Self {
            preset: Preset::BeamMode1,
            frames: 1000,
            cameras: 4,
            rows: 10,
            noise_px: 0.05,
            drop_fraction: 0.03,
            outlier_fraction: 0.0,
            outlier_px: 50.0,
            seed: 1,
            late_camera: None,
        }
    }
}

/// A synthetic recording with its ground truth.
#[derive(Debug, Clone)]
pub struct SyntheticRecording {
    /// The rig as a user would describe it: intrinsics and nominal grid, no poses.
    pub rig: Rig,
    /// The same rig with the true camera poses.
    pub true_rig: Rig,
    /// True marker positions per frame (mm).
    pub truth: Trajectories,
    /// Noisy 2-D tracks, with drops and outliers.
    pub tracks: Tracks2d,
    /// For each observation in `tracks`, whether it is a gross outlier.
    pub is_outlier: Vec<bool>,
    /// Excitation frequency (Hz).
    pub frequency_hz: f64,
    /// The markers' motion at any time (the truth samples it at the frame times).
    pub motion: BeamMotion,
}

/// The true motion of the markers: each vibrates in the excited bending mode about
/// its rest position, p(t) = rest + s(t)·(−½·h·φ′(x), 0, φ(x)) with
/// s(t) = (tip / φ(L))·sin(ωt) (world frame, mm, t in s).
#[derive(Debug, Clone)]
pub struct BeamMotion {
    beam: Beam,
    mode: usize,
    /// Rest positions (mm).
    rest: Vec<Vector3<f64>>,
    /// The beam coordinate of grid X = 0 (mm).
    x0: f64,
    /// Modal amplitude tip / φ(L) (mm).
    scale_mm: f64,
    omega: f64,
}

impl BeamMotion {
    /// Number of markers.
    pub fn markers(&self) -> usize {
        self.rest.len()
    }

    /// Marker `j`'s distance from the clamp along the beam at rest (mm).
    pub fn beam_x_mm(&self, j: usize) -> f64 {
        self.x0 + self.rest[j].x
    }

    /// The mode shape φ and its slope at marker `j` (the true shape's value there).
    pub fn mode_shape_at(&self, j: usize) -> (f64, f64) {
        self.beam.mode_shape(self.mode, self.beam_x_mm(j))
    }

    /// The beam's length (mm).
    pub fn beam_length_mm(&self) -> f64 {
        self.beam.length_mm
    }

    /// Marker `j`'s position at `t_s` (world, mm).
    pub fn position(&self, j: usize, t_s: f64) -> Vector3<f64> {
        let p = self.rest[j];
        let s = self.scale_mm * (self.omega * t_s).sin();
        let (phi, dphi) = self.beam.mode_shape(self.mode, self.x0 + p.x);
        p + Vector3::new(-0.5 * self.beam.thickness_mm * dphi * s, 0.0, phi * s)
    }
}

/// Per-camera parameters of the synthetic rig, cycled when there are more than four.
const CAMERA_TABLE: [(f64, f64, f64, f64, [f64; 5]); 4] = [
    // (focal px, Δcx px, Δcy px, height mm, distortion)
    (
        1180.0,
        11.0,
        -7.0,
        -25.0,
        [-0.21, 0.06, 0.0004, -0.0003, 0.0],
    ),
    (
        1260.0,
        -8.0,
        10.0,
        15.0,
        [-0.25, 0.09, -0.0002, 0.0005, 0.0],
    ),
    (1330.0, 6.0, 4.0, -10.0, [-0.28, 0.11, 0.0003, 0.0002, 0.0]),
    (
        1390.0,
        -13.0,
        -9.0,
        30.0,
        [-0.30, 0.14, -0.0005, -0.0004, 0.0],
    ),
];

/// Builds the rig, the truth and the noisy tracks.
pub fn synthesize(opts: &SynthOptions) -> Result<SyntheticRecording, SynthError> {
    let bad = |option: &'static str, what: String| Err(SynthError::Option { option, what });
    if opts.frames == 0 {
        return bad("frames", "must be at least 1".into());
    }
    if opts.cameras < 2 {
        return bad(
            "cameras",
            format!("need at least 2, found {}", opts.cameras),
        );
    }
    if !(1..=10).contains(&opts.rows) {
        return bad("rows", format!("must be 1..=10, found {}", opts.rows));
    }
    if let Some((k, delay)) = opts.late_camera
        && (k >= opts.cameras || !delay.is_finite())
    {
        return bad(
            "late_camera",
            format!("camera {k} of {} cameras, delay {delay} s", opts.cameras),
        );
    }
    for (name, v) in [
        ("drop_fraction", opts.drop_fraction),
        ("outlier_fraction", opts.outlier_fraction),
    ] {
        if !(0.0..1.0).contains(&v) {
            return bad(name, format!("must be in [0, 1), found {v}"));
        }
    }
    if !(opts.noise_px >= 0.0 && opts.noise_px.is_finite()) {
        return bad("noise_px", format!("must be ≥ 0, found {}", opts.noise_px));
    }
    let beam = Beam::default();
    let (mode, tip_mm, fps) = opts.preset.excitation();
    let frequency_hz = beam.natural_frequency_hz(mode);
    let (cols, rows) = (3usize, opts.rows);
    let x0 = MODE2_NODE_FRACTION * beam.length_mm - NODAL_ROW as f64 * ROW_PITCH_MM;
    let stream = |k: u64| {
        ChaCha8Rng::seed_from_u64(
            opts.seed
                .wrapping_mul(0x9E37_79B9_7F4A_7C15)
                .wrapping_add(k),
        )
    };

    // Nominal grid and the true rest positions (placement error, bowed face).
    let mut placement = stream(0);
    let placement_noise = Normal::new(0.0, PLACEMENT_SIGMA_MM).expect("finite sigma");
    let mut nominal = Vec::new();
    let mut rest = Vec::new();
    for r in 0..rows {
        for c in 0..cols {
            let n = Vector3::new(r as f64 * ROW_PITCH_MM, c as f64 * COL_PITCH_MM, 0.0);
            let x = n.x + placement_noise.sample(&mut placement);
            let y = n.y + placement_noise.sample(&mut placement);
            let xb = (x0 + x) / beam.length_mm;
            let yb = (y - COL_PITCH_MM) / COL_PITCH_MM;
            let z = FACE_BOW_MM * xb * xb + 0.5 * FACE_TWIST_MM * xb * yb;
            nominal.push([n.x, n.y, n.z]);
            rest.push(Vector3::new(x, y, z));
        }
    }
    let grid = Grid {
        rows,
        cols,
        nominal_mm: nominal,
        // ≈ 9 px across in the 640 × 480 px cameras, as in the papers' setups.
        marker_diameter_mm: Some(3.8),
        beam: Some(crate::rig::BeamSpan::along_x(-x0, beam.length_mm)),
        dark_markers: false,
    };

    // Cameras on an arc in the X–Z plane around the grid centre.
    let target = Vector3::new(
        (rows - 1) as f64 * ROW_PITCH_MM / 2.0,
        (cols - 1) as f64 * COL_PITCH_MM / 2.0,
        0.0,
    );
    let mut cameras = Vec::new();
    for k in 0..opts.cameras {
        let (f, dcx, dcy, height, dist) = CAMERA_TABLE[k % CAMERA_TABLE.len()];
        let az = (-ARC_SPAN_DEG / 2.0 + ARC_SPAN_DEG * k as f64 / (opts.cameras - 1) as f64)
            .to_radians();
        let centre =
            target + Vector3::new(ARC_RADIUS_MM * az.sin(), height, ARC_RADIUS_MM * az.cos());
        let pose = Pose::look_at(centre, target, Vector3::new(0.0, 1.0, 0.0));
        cameras.push(RigCamera {
            name: format!("cam{}", k + 1),
            width: 640,
            height: 480,
            fx: f,
            fy: f * 1.0005,
            cx: 320.0 + dcx,
            cy: 240.0 + dcy,
            skew: 0.0,
            dist,
            pose: Some(PoseJson::from(&pose)),
        });
    }
    let true_rig = Rig {
        fps,
        cameras,
        grid,
        calibration: None,
    };
    let mut rig = true_rig.clone();
    rig.cameras.iter_mut().for_each(|c| c.pose = None);

    // Truth.
    let t_s: Vec<f64> = (0..opts.frames).map(|f| f as f64 / fps).collect();
    let mut truth = Trajectories::new(t_s.clone(), rest.len());
    let (phi_tip, _) = beam.mode_shape(mode, beam.length_mm);
    let motion = BeamMotion {
        beam,
        mode,
        rest: rest.clone(),
        x0,
        scale_mm: tip_mm / phi_tip,
        omega: 2.0 * std::f64::consts::PI * frequency_hz,
    };
    for (f, &t) in t_s.iter().enumerate() {
        for j in 0..rest.len() {
            truth.set(f, j, motion.position(j, t));
        }
    }

    // Observations.
    let cams: Vec<Camera> = true_rig
        .cameras
        .iter()
        .map(|c| c.camera().expect("true rig has poses"))
        .collect();
    let (mut noise_rng, mut drop_rng, mut outlier_rng) = (stream(1), stream(2), stream(3));
    let noise = Normal::new(0.0, opts.noise_px).expect("finite noise");
    let mut tracks = Tracks2d {
        t_s,
        observations: Vec::new(),
    };
    let mut is_outlier = Vec::new();
    let t_f = |f: usize| f as f64 / fps;
    for f in 0..opts.frames {
        for (k, (cam, rc)) in cams.iter().zip(&true_rig.cameras).enumerate() {
            for j in 0..rest.len() {
                let dn = Vector2::new(noise.sample(&mut noise_rng), noise.sample(&mut noise_rng));
                let dropped = drop_rng.random::<f64>() < opts.drop_fraction;
                let outlier = outlier_rng.random::<f64>() < opts.outlier_fraction;
                let angle = outlier_rng.random::<f64>() * std::f64::consts::TAU;
                let p = match opts.late_camera {
                    Some((late, delay_s)) if late == k => motion.position(j, t_f(f) + delay_s),
                    _ => match truth.get(f, j) {
                        Some(p) => p,
                        None => continue,
                    },
                };
                let Ok(px) = cam.project(&p) else { continue };
                let inside = px.x >= 0.0
                    && px.y >= 0.0
                    && px.x <= (rc.width - 1) as f64
                    && px.y <= (rc.height - 1) as f64;
                if dropped || !inside {
                    continue;
                }
                let mut pixel = px + dn;
                if outlier {
                    pixel += Vector2::new(angle.cos(), angle.sin()) * opts.outlier_px;
                }
                tracks.observations.push(MarkerObservation {
                    frame: f as u32,
                    camera: k as u16,
                    marker: j as u32,
                    pixel,
                });
                is_outlier.push(outlier);
            }
        }
    }
    Ok(SyntheticRecording {
        rig,
        true_rig,
        truth,
        tracks,
        is_outlier,
        frequency_hz,
        motion,
    })
}

/// The true cameras of a rig whose poses are known.
pub fn true_cameras(rig: &Rig) -> Option<Vec<Camera>> {
    rig.cameras.iter().map(|c| c.camera()).collect()
}

/// Intrinsics of every camera of a rig.
pub fn rig_intrinsics(rig: &Rig) -> Vec<Intrinsics> {
    rig.cameras.iter().map(|c| c.intrinsics()).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn natural_frequencies_follow_from_the_beam() {
        let beam = Beam::default();
        let f1 = beam.natural_frequency_hz(1);
        let f2 = beam.natural_frequency_hz(2);
        // Hand computation: √(EI/ρA)/L² = 67.71 1/s → f1 = 37.89 Hz, f2 = 237.5 Hz.
        assert!((f1 - 37.89).abs() < 0.05, "f1 = {f1}");
        assert!((f2 / f1 - (CANTILEVER_KL[1] / CANTILEVER_KL[0]).powi(2)).abs() < 1e-12);
    }

    #[test]
    fn mode_shapes_are_clamped_and_mode2_has_its_node() {
        let beam = Beam::default();
        let (phi0, dphi0) = beam.mode_shape(1, 0.0);
        assert!(phi0.abs() < 1e-12 && dphi0.abs() < 1e-12);
        let (node, _) = beam.mode_shape(2, MODE2_NODE_FRACTION * beam.length_mm);
        let (tip, _) = beam.mode_shape(2, beam.length_mm);
        assert!(
            (node / tip).abs() < 1e-3,
            "mode 2 at the node: {node}, tip {tip}"
        );
    }

    #[test]
    fn same_seed_same_tracks_and_outliers_leave_noise_alone() {
        let opts = SynthOptions {
            frames: 20,
            ..Default::default()
        };
        let a = synthesize(&opts).unwrap();
        let b = synthesize(&opts).unwrap();
        assert_eq!(a.tracks, b.tracks);
        let c = synthesize(&SynthOptions {
            outlier_fraction: 0.01,
            ..opts
        })
        .unwrap();
        assert_eq!(a.tracks.observations.len(), c.tracks.observations.len());
        let differing = a
            .tracks
            .observations
            .iter()
            .zip(&c.tracks.observations)
            .filter(|(x, y)| x != y)
            .count();
        assert_eq!(differing, c.is_outlier.iter().filter(|&&o| o).count());
    }

    #[test]
    fn every_marker_is_seen_by_every_camera_at_rest() {
        let rec = synthesize(&SynthOptions {
            frames: 1,
            drop_fraction: 0.0,
            ..Default::default()
        })
        .unwrap();
        assert_eq!(rec.tracks.observations.len(), 4 * 30);
    }
}
