//! The binocular paper's (000) experiment: a low-cost stereo camera (two 1280 × 720
//! views side by side in one MJPEG frame, 18 mm apart, 3.4 mm lenses on 3.75 µm
//! pixels: f ≈ 907 px) with its left camera 381 mm in front of an 8 mm black marker on
//! a white plate at the tip of a cantilever, vibrating at 5 Hz along X, 60 frames/s;
//! a laser displacement sensor on its own clock measures X at 60 samples/s.
//!
//! Frame: the left camera's (X right, Y down, Z along its optical axis; mm), the
//! paper's "left optical centre as origin". The right camera sits 18 mm along +X,
//! turned 0.15° about Y and 0.05° about X, with its own principal point and slight
//! barrel distortion, as a factory-calibrated pair is.
//!
//! The over-exposed variants open the exposure 1.35× (the white plate reads 250 of 255
//! and clips with the noise), light the plate with a lamp whose spot — 2.2× the light
//! at its centre, fixed in the image: the plate moves under it — saturates one side
//! of the marker's surroundings, and let the automatic exposure wander by 3 % from
//! frame to frame: `Over`, a broad spot (σ 12 mm, 14 mm beside and 5 mm above the
//! marker); `HotSpot`, a tight one (σ 4 mm, 8 mm beside and 3 mm above) that clips
//! the marker's rim on that side.

use std::path::{Path, PathBuf};

use nalgebra::{Rotation3, Vector2, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use rayon::prelude::*;

use crate::camera::Pose;
use crate::imgproc::{BitDepth, GrayImage};
use crate::pipeline::PipelineError;
use crate::progress::Progress;
use crate::rig::{Grid, Rig, RigCamera};
use crate::synth::render::{FrameRenderer, RenderOptions};
use crate::tracks::Trajectories;
use crate::video::avi_writer::{AviCodec, AviWriter};

/// Frames per second (the camera's 2560 × 720 mode).
pub const FPS: f64 = 60.0;
/// The shaker's frequency (Hz).
pub const FREQ_HZ: f64 = 5.0;
/// The distance from the left optical centre to the marker (mm).
pub const DISTANCE_MM: f64 = 381.0;
/// The stereo baseline (mm).
pub const BASELINE_MM: f64 = 18.0;
/// The focal length: 3.4 mm on 3.75 µm pixels (px).
pub const FOCAL_PX: f64 = 3.4 / 3.75e-3;
/// One view's size (px).
pub const VIEW: (usize, usize) = (1280, 720);
/// The marker's diameter (mm).
pub const MARKER_MM: f64 = 8.0;
/// Where the marker rests (left camera frame, mm): nearly on the optical axis.
pub const MARKER_REST: [f64; 3] = [1.5, -2.0, DISTANCE_MM];
/// The laser's noise (mm, σ per sample).
pub const LASER_NOISE_MM: f64 = 0.002;
/// The laser's clock minus the camera's (s).
pub const LASER_OFFSET_S: f64 = 0.0042;

/// How the scene is exposed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Exposure {
    /// Nothing clips.
    Normal,
    /// Over-exposed, a broad lamp's spot beside the marker.
    Over,
    /// Over-exposed, a tight lamp's spot clipping the marker's rim.
    HotSpot,
}

/// What to record.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BinocularScene {
    /// The vibration's amplitude along X (mm).
    pub amplitude_mm: f64,
    /// The record's length (s).
    pub seconds: f64,
    /// The exposure.
    pub exposure: Exposure,
    /// The MJPEG quality (1–100).
    pub jpeg_quality: u8,
    /// Seed of the noise.
    pub seed: u64,
}

impl Default for BinocularScene {
    /// 0.2 mm, the paper's 10 s, well exposed, quality 90.
    fn default() -> Self {
        Self {
            amplitude_mm: 0.2,
            seconds: 10.0,
            exposure: Exposure::Normal,
            jpeg_quality: 90,
            seed: 7,
        }
    }
}

/// The files written and the truth.
#[derive(Debug, Clone)]
pub struct BinocularFiles {
    /// The side-by-side recording (`stereo.avi`, MJPEG).
    pub recording: PathBuf,
    /// The stereo file (`stereo.json`, the true pair).
    pub stereo: PathBuf,
    /// The laser's record (`laser.csv`: `t_s,x_mm`, its own clock).
    pub laser: PathBuf,
    /// The marker's true position per frame (left camera frame, mm).
    pub truth: Trajectories,
    /// The marker's true centre in each view's first frame (px): where a user clicks.
    pub first_px: [Vector2<f64>; 2],
}

impl BinocularFiles {
    /// The session measuring the scene: its two views clicked at the marker's true
    /// centre (rounded to a tenth of a pixel, as a zoomed click is), `settings`, the
    /// dynamics compared with the laser (marker 0 along X).
    pub fn session(
        &self,
        settings: crate::pipeline::binocular::TargetSettings,
    ) -> crate::pipeline::session::Session {
        use crate::pipeline::session::target::{TargetInput, TargetView};
        use crate::pipeline::session::{Session, SessionInput};
        let view = |name: &str, k: usize| {
            let mut path = self.recording.clone().into_os_string();
            path.push(format!("#{name}"));
            TargetView {
                recording: path.into(),
                at_px: [0, 1].map(|i| (self.first_px[k][i] * 10.0).round() / 10.0),
            }
        };
        Session {
            input: SessionInput::Target(TargetInput {
                stereo: self.stereo.clone(),
                left: view("left", 0),
                right: view("right", 1),
                fps: None,
                settings,
            }),
            dynamics: crate::dynamics::analysis::DynamicsSettings {
                reference: Some(crate::dynamics::analysis::ReferenceSensor {
                    file: self.laser.clone(),
                    marker: 0,
                    axis: "x".into(),
                    max_offset_s: Some(0.05),
                }),
                ..Default::default()
            },
            ..Session::default()
        }
    }
}

/// The marker's centre at `t` (s) for an X amplitude of `amplitude_mm`: the
/// cantilever's tip moves along X, 3 % of it along Y, none along Z.
pub fn marker_at(t: f64, amplitude_mm: f64) -> Vector3<f64> {
    let w = std::f64::consts::TAU * FREQ_HZ * t;
    let [x, y, z] = MARKER_REST;
    Vector3::new(
        x + amplitude_mm * w.sin(),
        y + 0.03 * amplitude_mm * (w + 0.4).sin(),
        z,
    )
}

/// The stereo camera: the left camera at the origin, the right one 18 mm to its
/// right; no grid.
pub fn stereo_rig() -> Rig {
    let camera = |name: &str, c: (f64, f64), dist: [f64; 5], pose: Pose| RigCamera {
        name: name.into(),
        width: VIEW.0 as u32,
        height: VIEW.1 as u32,
        fx: FOCAL_PX,
        fy: FOCAL_PX,
        cx: c.0,
        cy: c.1,
        skew: 0.0,
        dist,
        pose: Some((&pose).into()),
    };
    let rotation = Rotation3::from_euler_angles(0.05f64.to_radians(), 0.15f64.to_radians(), 0.0);
    let right = Pose {
        rotation,
        translation: -(rotation * Vector3::new(BASELINE_MM, 0.0, 0.0)),
    };
    Rig {
        fps: FPS,
        cameras: vec![
            camera(
                "left",
                (641.3, 358.2),
                [-0.045, 0.012, 0.0, 0.0, 0.0],
                Pose::default(),
            ),
            camera(
                "right",
                (638.6, 361.1),
                [-0.041, 0.010, 0.0, 0.0, 0.0],
                right,
            ),
        ],
        grid: Grid {
            dark_markers: true,
            ..Grid::none()
        },
        calibration: None,
    }
}

/// Grey levels in linear light before the exposure (8-bit scale): background,
/// plate, marker.
const LEVELS: [f32; 3] = [55.0, 185.0, 28.0];
/// The over-exposed variant's exposure factor.
const OVEREXPOSURE: f64 = 1.35;
/// The automatic exposure's wander (σ of the factor from frame to frame).
const EXPOSURE_WANDER: f64 = 0.03;
/// The lamp's spot: its centre on the plate (mm from the marker's rest), σ (mm) and
/// the extra light at its centre (× the ambient); broad and tight.
const LAMP: ([f64; 2], f64, f64) = ([14.0, -5.0], 12.0, 1.2);
const HOT_SPOT: ([f64; 2], f64, f64) = ([8.0, -3.0], 4.0, 1.2);
/// The sensor's read noise (grey levels, σ) and shot noise (grey levels per
/// photo-electron).
const READ_NOISE: f64 = 1.2;
const SHOT_GAIN: f64 = 0.03;

/// The sensor: linear light (8-bit scale) × the lamp's spot × exposure, noise,
/// rounded and clipped to 0–255.
fn expose(
    linear: &GrayImage,
    exposure: f64,
    lamp: Option<(Vector2<f64>, f64, f64)>,
    rng: &mut ChaCha8Rng,
) -> GrayImage {
    let gauss = Normal::new(0.0, 1.0).expect("unit normal");
    let mut out = linear.clone();
    let w = out.width();
    for (i, v) in out.data_mut().iter_mut().enumerate() {
        let mut level = *v as f64;
        if let Some((c, sigma, gain)) = lamp {
            let d2 = (Vector2::new((i % w) as f64, (i / w) as f64) - c).norm_squared();
            if d2 < 25.0 * sigma * sigma {
                level *= 1.0 + gain * (-d2 / (2.0 * sigma * sigma)).exp();
            }
        }
        level *= exposure;
        let sigma = (READ_NOISE * READ_NOISE + level.max(0.0) * SHOT_GAIN).sqrt();
        *v = ((level + sigma * gauss.sample(rng)).round() as f32).clamp(0.0, 255.0);
    }
    out
}

/// Writes the scene into `dir`: `stereo.avi` (side by side, MJPEG), `stereo.json`,
/// `laser.csv` and `truth.csv`.
pub fn write_binocular_scene(
    dir: &Path,
    scene: BinocularScene,
    progress: &dyn Progress,
) -> Result<BinocularFiles, PipelineError> {
    super::super::files::ensure_dir(dir)?;
    let frames = (scene.seconds * FPS).round() as usize;
    if frames < 2 || !(scene.amplitude_mm.abs() < 2.0) {
        return Err(PipelineError::Session {
            what: format!(
                "a binocular scene of {frames} frames at {} mm",
                scene.amplitude_mm
            ),
        });
    }
    let rig = stereo_rig();
    let mut render_rig = rig.clone();
    render_rig.grid.nominal_mm = vec![MARKER_REST];
    render_rig.grid.marker_diameter_mm = Some(MARKER_MM);
    let options = RenderOptions {
        face_margin_mm: 26.0,
        levels: LEVELS,
        blur_px: 0.7,
        noise: 0.0,
        depth: BitDepth::Sixteen,
        ..RenderOptions::default()
    };
    // Sixteen bits so that nothing clips before the sensor's own exposure.
    let renderer = FrameRenderer::new(&render_rig, options)?;
    let cameras: Vec<_> = rig
        .cameras
        .iter()
        .map(|c| c.camera().expect("posed"))
        .collect();
    let rest = Vector3::from(MARKER_REST);
    let overexposed = scene.exposure != Exposure::Normal;
    let spot = if scene.exposure == Exposure::HotSpot {
        HOT_SPOT
    } else {
        LAMP
    };
    let lamp_px: Vec<(Vector2<f64>, f64, f64)> = cameras
        .iter()
        .filter_map(|cam| {
            let (at, sigma, gain) = spot;
            let p = rest + Vector3::new(at[0], at[1], 0.0);
            let c = cam.project(&p).ok()?;
            Some((c, sigma * FOCAL_PX / DISTANCE_MM, gain))
        })
        .collect();
    let t_s: Vec<f64> = (0..frames).map(|f| f as f64 / FPS).collect();
    let mut truth = Trajectories::new(t_s.clone(), 1);
    for (f, &t) in t_s.iter().enumerate() {
        truth.set(f, 0, marker_at(t, scene.amplitude_mm));
    }
    let first_px = [0, 1].map(|k| {
        cameras[k]
            .project(&marker_at(0.0, scene.amplitude_mm))
            .expect("the marker is in view")
    });
    let recording = dir.join("stereo.avi");
    let (w, h) = VIEW;
    let mut writer = AviWriter::create_with(
        &recording,
        (2 * w, h),
        FPS,
        AviCodec::Mjpeg {
            quality: scene.jpeg_quality,
        },
    )?;
    let mut wander = ChaCha8Rng::seed_from_u64(scene.seed ^ 0xA5A5);
    let gauss = Normal::new(0.0, 1.0).expect("unit normal");
    // Frames in blocks, each rendered in parallel and written in order.
    for block in (0..frames).collect::<Vec<_>>().chunks(16) {
        if progress.cancelled() {
            return Err(PipelineError::Cancelled);
        }
        let exposures: Vec<f64> = block
            .iter()
            .map(|_| {
                if overexposed {
                    OVEREXPOSURE * (1.0 + EXPOSURE_WANDER * gauss.sample(&mut wander))
                } else {
                    1.0
                }
            })
            .collect();
        let images: Vec<GrayImage> = block
            .par_iter()
            .zip(&exposures)
            .map(|(&f, &exposure)| {
                let marker = [truth.get(f, 0)];
                let mut both = GrayImage::filled(2 * w, h, 0.0);
                for (k, lamp) in lamp_px.iter().enumerate() {
                    let mut rng = ChaCha8Rng::seed_from_u64(
                        scene.seed.wrapping_mul(0x9E37_79B9_7F4A_7C15)
                            ^ ((k as u64) << 40 | f as u64),
                    );
                    let mut linear = renderer.render(k, f, &marker);
                    linear.data_mut().iter_mut().for_each(|v| *v /= 257.0);
                    let lamp = overexposed.then_some(*lamp);
                    let view = expose(&linear, exposure, lamp, &mut rng);
                    for y in 0..h {
                        for x in 0..w {
                            both.set(k * w + x, y, view.get(x, y));
                        }
                    }
                }
                both
            })
            .collect();
        for image in &images {
            writer.write(image)?;
        }
        progress.update(
            "rendering the stereo recording",
            (block[block.len() - 1] + 1) as f64 / frames as f64,
        );
    }
    writer.finish()?;
    let stereo = dir.join("stereo.json");
    super::write_known_stereo(
        &rig,
        &stereo,
        "written by the binocular scene from the true pair, not by a calibration",
    )?;
    let laser = dir.join("laser.csv");
    let mut rng = ChaCha8Rng::seed_from_u64(scene.seed ^ 0x1A5E);
    let noise = Normal::new(0.0, LASER_NOISE_MM).expect("σ > 0");
    let mut text = String::from("t_s,x_mm\n");
    for f in 0..frames {
        // The laser's sample k is taken at camera time k/fps − offset.
        let t_laser = f as f64 / FPS;
        let x = marker_at(t_laser - LASER_OFFSET_S, scene.amplitude_mm).x - MARKER_REST[0];
        text += &format!("{t_laser:.6},{:.6}\n", x + noise.sample(&mut rng));
    }
    crate::report::write_atomic(&laser, text.as_bytes()).map_err(|source| PipelineError::Io {
        path: laser.display().to_string(),
        source,
    })?;
    truth.write(&dir.join("truth.csv"))?;
    Ok(BinocularFiles {
        recording,
        stereo,
        laser,
        truth,
        first_px,
    })
}
