//! A stereo DIC set-up: a speckled plane or cylinder seen by two cameras 20° apart
//! (400 mm away, 640 × 480 px, the right one with barrel distortion), moved by 50–90 px
//! in the images and stretched, frame by frame. Written as a lab's would be:
//! `left/` and `right/` PNG frames, `rig.json` with both poses, `picks.csv` (a grid of
//! points in the left camera's first frame, for `track points --points-file`) and
//! `truth.csv` (those material points' world positions in every frame, mm).

use std::path::Path;

use nalgebra::{Rotation3, Vector2, Vector3};

use crate::camera::{Camera, Intrinsics, Pose};
use crate::imgproc::{BitDepth, GrayImage};
use crate::pipeline::PipelineError;
use crate::progress::Progress;
use crate::rig::{Grid, PoseJson, Rig, RigCamera};
use crate::synth::speckle_scene::{SpeckleScene, Surface, SurfaceState};
use crate::tracks::Trajectories;

/// Image size of both cameras (px).
pub const SIZE: (usize, usize) = (640, 480);
/// The cameras' names.
pub const NAMES: [&str; 2] = ["left", "right"];

/// What the set-up records.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpeckleStereoOptions {
    /// The surface.
    pub surface: Surface,
    /// Frames (≥ 2): the surface goes from its start to the full motion in equal steps.
    pub frames: usize,
    /// Turn of the surface about the world y axis in every frame (degrees; the plane
    /// is then seen at different angles by the two cameras).
    pub tilt_deg: f64,
    /// Translation at the last frame (mm, world).
    pub motion_mm: Vector3<f64>,
    /// Turn about the world z axis at the last frame (degrees).
    pub turn_deg: f64,
    /// Strains along the surface at the last frame.
    pub strain: (f64, f64),
    /// Gaussian noise σ (grey levels, 8-bit).
    pub noise: f64,
    /// Seed of the speckles and the noise.
    pub seed: u64,
}

impl Default for SpeckleStereoOptions {
    /// The plane turned 15° (seen at 25° and 5°), moved (26, 9, 15) mm, turned 2° and
    /// stretched 3 % / −2 % over 3 frames, noise σ 2 grey levels.
    fn default() -> Self {
        Self {
            surface: Surface::Plane,
            frames: 3,
            tilt_deg: 15.0,
            motion_mm: Vector3::new(26.0, 9.0, 15.0),
            turn_deg: 2.0,
            strain: (0.03, -0.02),
            noise: 2.0,
            seed: 7,
        }
    }
}

impl SpeckleStereoOptions {
    /// A cylinder of radius 150 mm, moved (−23, 13, 10) mm, turned −2° and stretched
    /// 3 % along and across over 3 frames.
    pub fn cylinder() -> Self {
        Self {
            surface: Surface::Cylinder { radius_mm: 150.0 },
            tilt_deg: 0.0,
            motion_mm: Vector3::new(-23.0, 13.0, 10.0),
            turn_deg: -2.0,
            strain: (0.03, 0.03),
            seed: 8,
            ..Self::default()
        }
    }
}

/// The set-up with its truth.
#[derive(Debug, Clone)]
pub struct SpeckleStereo {
    /// Options it was made with.
    pub options: SpeckleStereoOptions,
    /// The two cameras (true, as in the rig).
    pub cameras: [Camera; 2],
    /// The rig (poses, no grid).
    pub rig: Rig,
    /// The textured surface.
    pub scene: SpeckleScene,
    /// Its state in every frame.
    pub states: Vec<SurfaceState>,
    /// Points picked in the left camera's first frame (px): a 15 × 12 grid, 20 px apart.
    pub picks: Vec<Vector2<f64>>,
}

impl SpeckleStereo {
    /// The set-up of `options`.
    pub fn new(options: SpeckleStereoOptions) -> Result<Self, PipelineError> {
        if options.frames < 2 {
            return Err(PipelineError::Session {
                what: format!(
                    "a speckle record of {} frames: give 2 or more",
                    options.frames
                ),
            });
        }
        let cameras = [(-10.0f64, 0.0), (10.0, -0.08)].map(|(angle, k1)| {
            let a = angle.to_radians();
            let centre = Vector3::new(400.0 * a.sin(), 0.0, -400.0 * a.cos());
            let mut intrinsics = Intrinsics::pinhole(1000.0, 319.5, 239.5);
            intrinsics.dist[0] = k1;
            Camera {
                intrinsics,
                pose: Pose::look_at(centre, Vector3::zeros(), Vector3::new(0.0, -1.0, 0.0)),
            }
        });
        let rig = Rig {
            fps: 100.0,
            cameras: cameras
                .iter()
                .zip(NAMES)
                .map(|(c, name)| RigCamera {
                    name: name.into(),
                    width: SIZE.0 as u32,
                    height: SIZE.1 as u32,
                    fx: c.intrinsics.fx,
                    fy: c.intrinsics.fy,
                    cx: c.intrinsics.cx,
                    cy: c.intrinsics.cy,
                    skew: 0.0,
                    dist: c.intrinsics.dist,
                    pose: Some(PoseJson::from(&c.pose)),
                })
                .collect(),
            grid: Grid::none(),
            calibration: None,
        };
        let tilt = Rotation3::from_axis_angle(&Vector3::y_axis(), options.tilt_deg.to_radians());
        let states = (0..options.frames)
            .map(|f| {
                let s = f as f64 / (options.frames - 1) as f64;
                let turn = (s * options.turn_deg).to_radians();
                SurfaceState {
                    rotation: Rotation3::from_axis_angle(&Vector3::z_axis(), turn) * tilt,
                    translation: options.motion_mm * s,
                    strain: (options.strain.0 * s, options.strain.1 * s),
                }
            })
            .collect();
        let picks = (0..12)
            .flat_map(|j| {
                (0..15).map(move |i| Vector2::new(180.0 + 20.0 * i as f64, 130.0 + 20.0 * j as f64))
            })
            .collect();
        Ok(Self {
            options,
            cameras,
            rig,
            scene: SpeckleScene {
                surface: options.surface,
                texture_px_per_mm: 2.5,
                speckle_px: 2.5,
                seed: options.seed,
            },
            states,
            picks,
        })
    }

    /// Frame `frame` of camera `camera` (0 left, 1 right).
    pub fn render(&self, camera: usize, frame: usize) -> GrayImage {
        let noise_seed = self.options.seed ^ ((camera as u64) << 32 | frame as u64);
        self.scene.render(
            &self.cameras[camera],
            SIZE,
            &self.states[frame],
            self.options.noise,
            noise_seed,
        )
    }

    /// The material point at each pick (mm of the surface); None where a pick misses it.
    pub fn picked_material(&self) -> Vec<Option<Vector2<f64>>> {
        self.picks
            .iter()
            .map(|p| {
                self.scene
                    .material_at(&self.cameras[0], &self.states[0], *p)
            })
            .collect()
    }

    /// The world positions (mm) of the picked material points in every frame, times
    /// from the rig's frame rate.
    pub fn truth(&self) -> Trajectories {
        let t_s = (0..self.states.len())
            .map(|f| f as f64 / self.rig.fps)
            .collect();
        let mut out = Trajectories::new(t_s, self.picks.len());
        for (k, m) in self.picked_material().iter().enumerate() {
            let Some(m) = m else { continue };
            for (f, s) in self.states.iter().enumerate() {
                out.set(f, k, self.scene.world_point(s, *m));
            }
        }
        out
    }

    /// Writes the frames, `rig.json`, `picks.csv` and `truth.csv` into `dir`.
    pub fn write(&self, dir: &Path, progress: &dyn Progress) -> Result<(), PipelineError> {
        let io = |path: &Path, e: std::io::Error| PipelineError::Session {
            what: format!("{}: {e}", path.display()),
        };
        for name in NAMES {
            let sub = dir.join(name);
            std::fs::create_dir_all(&sub).map_err(|e| io(&sub, e))?;
        }
        let frames = self.states.len();
        for f in 0..frames {
            if progress.cancelled() {
                return Err(PipelineError::Cancelled);
            }
            for (c, name) in NAMES.iter().enumerate() {
                let path = dir.join(name).join(format!("frame_{f:06}.png"));
                crate::imgproc::io::write_png(&path, &self.render(c, f), BitDepth::Eight)?;
            }
            progress.update("rendering speckle frames", (f + 1) as f64 / frames as f64);
        }
        self.rig.write(&dir.join("rig.json"))?;
        let mut picks = String::from("point,u_px,v_px\n");
        for (k, p) in self.picks.iter().enumerate() {
            picks.push_str(&format!("{k},{},{}\n", p.x, p.y));
        }
        let path = dir.join("picks.csv");
        crate::report::write_atomic(&path, picks.as_bytes()).map_err(|e| io(&path, e))?;
        self.truth().write(&dir.join("truth.csv"))?;
        Ok(())
    }
}
