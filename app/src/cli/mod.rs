//! Subcommands: `synth tracks`, `synth frames`, `synth speckle`, `track grid`, `track points`, `track events`, `reconstruct`,
//! `demo`, `bal`, `calibrate`, `calibrate-stereo`, `events info`, `events convert`, `video info`, `video export`, `rig`, `triangulate`, `dynamics`, `process`, `gui`.

mod audio;
mod calibrate;
mod dynamics;
mod events;
mod magnify;
mod numbers;
mod platform;
mod points;
mod progress;
mod rig;
mod rigid;
mod target;
mod video;

pub(crate) use progress::StderrProgress;

use std::path::PathBuf;

use nalgebra::Vector2;

use anyhow::{Context, bail};
use clap::{Parser, Subcommand};
use oscilens_core::bundle::models::BalModel;
use oscilens_core::bundle::{self, BundleOptions};
use oscilens_core::frames::FrameSource;
use oscilens_core::imgproc::BitDepth;
use oscilens_core::pipeline::files::{write_reconstruction, write_synthetic};
use oscilens_core::pipeline::frames::write_synthetic_frames;
use oscilens_core::pipeline::session::Session;
use oscilens_core::pipeline::session::run::process;
use oscilens_core::pipeline::tracking::{merge_camera_tracks, track_grid};
use oscilens_core::pipeline::{ReconstructOptions, Reference, RobustLoss, demo, reconstruct};
use oscilens_core::rig::Rig;
use oscilens_core::synth::render::{Occlusion, RenderOptions};
use oscilens_core::synth::{Preset, SynthOptions, synthesize};
use oscilens_core::track::grid::{GridTrackerOptions, Refinement};
use oscilens_core::tracks::Tracks2d;

/// Oscilens: non-contact vibration measurement with cameras.
#[derive(Debug, Parser)]
#[command(name = "oscilens", version, about)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Synthetic recordings with ground truth.
    Synth {
        #[command(subcommand)]
        what: SynthCommand,
    },
    /// Frames → 2-D tracks.
    Track {
        #[command(subcommand)]
        what: TrackCommand,
    },
    /// 2-D tracks → 3-D trajectories: resection, partial BA, full BA.
    Reconstruct(ReconstructArgs),
    /// The embedded default: synthesise the 4-camera mode-1 rig, reconstruct it and
    /// report the errors against the truth.
    Demo {
        /// Output folder.
        #[arg(long, default_value = "demo-out")]
        out: PathBuf,
    },
    /// Solve a "Bundle Adjustment in the Large" problem and print its costs.
    Bal(BalArgs),
    /// Frame recordings: information and export to PNG.
    #[command(long_about = format!("Frame recordings: information and export to PNG. Read: {}.", oscilens_core::frames::readable_recordings()))]
    Video {
        #[command(subcommand)]
        what: video::VideoCommand,
    },
    /// Event-camera recordings.
    Events {
        #[command(subcommand)]
        what: events::EventsCommand,
    },
    /// Calibrate one camera from images of a chessboard: intrinsics, distortion and
    /// their standard deviations, per-view RMS; writes a camera file.
    Calibrate(calibrate::CalibrateArgs),
    /// Calibrate a camera pair from simultaneous chessboard images: each camera, then
    /// their relative pose (baseline, rotation) and the rectification.
    CalibrateStereo(calibrate::CalibrateStereoArgs),
    /// Build rig.json from camera and stereo files (ours or OpenCV's) and a marker grid
    /// (or none, for keypoints); a stereo file's relative pose gives the cameras' poses.
    Rig(rig::RigArgs),
    /// 2-D tracks (tracks2d.csv, or each camera's points.csv) of cameras with known
    /// poses → 3-D trajectories, covariances and summary, by N-view triangulation.
    Triangulate(rig::TriangulateArgs),
    /// The 6-DOF motion of a rigid body from its markers' trajectories: translation
    /// (mm) and ω, φ, κ (degrees, R = Rz(κ)·Ry(φ)·Rx(ω)) from a reference pose, the
    /// fit's residual per frame and σ of the six → sixdof.csv.
    Rigid(rigid::RigidArgs),
    /// The 6-DOF motion of a rigid body from one camera: per frame a space resection
    /// against targets with known positions on the body → sixdof.csv.
    Resect(rigid::ResectArgs),
    /// A moving platform with two stereo pairs: the ROI pair's trajectories in the
    /// global frame fixed by the REF pair's reference points, frame by frame, with the
    /// platform's own 6-DOF; the pair-to-pair calibration from a shared target.
    Platform(platform::PlatformArgs),
    /// The cameras' clock offsets from hand claps in their sound (MP4/MOV with AAC, or
    /// WAV), to a fraction of a millisecond, ready for --clock-offset or a session.
    AudioSync(audio::AudioSyncArgs),
    /// A region of a recording with its motion magnified (phase-based or linear
    /// Eulerian), as PNG frames or an MJPEG AVI, alone or beside the original.
    Magnify(magnify::MagnifyArgs),
    /// The vibration report of 3-D trajectories (or 2-D points): spectra, PSDs, the
    /// excitation frequency, amplitudes and phases with error bars, deflection shapes,
    /// mode fits, the comparison with a reference sensor, figures and UFF.
    Dynamics(dynamics::DynamicsArgs),
    /// Run a session saved by the workbench: the same inputs and settings, results
    /// written to --out (or the session's results folder).
    Process(ProcessArgs),
    /// Open the workbench with a session file (without one: with the demo, as when
    /// `oscilens` runs with no arguments).
    Gui {
        /// The session file (JSON).
        session: Option<PathBuf>,
    },
}

#[derive(Debug, clap::Args)]
struct ProcessArgs {
    /// The session file (JSON).
    session: PathBuf,
    /// Output folder; defaults to the session's `results`.
    #[arg(long)]
    out: Option<PathBuf>,
}

#[derive(Debug, Subcommand)]
enum SynthCommand {
    /// Writes rig.json, tracks2d.csv and truth.csv of a synthetic beam rig.
    Tracks(SynthTracksArgs),
    /// Renders the frames every camera of the synthetic rig records: rig.json,
    /// truth.csv, corners.json and <camera>/frame_NNNNNN.png.
    Frames(SynthFramesArgs),
    /// Renders views of a board (chessboard, circle grid, ChArUco, dot plate) at random
    /// poses seen by a known camera: view_NN.png and truth.json (camera, poses, true
    /// points).
    Boards(calibrate::SynthBoardsArgs),
    /// Simulates every camera of the synthetic rig as an event camera (640×480):
    /// <camera>.aedat4, rig.json, truth.csv and corners.json.
    Events(events::SynthEventsArgs),
    /// Renders a speckled plane or cylinder seen by a stereo pair 20° apart, moved by
    /// 50–90 px and stretched: left/ and right/ frames, rig.json with the poses,
    /// picks.csv (points in the left camera's first frame) and truth.csv.
    Speckle(points::SynthSpeckleArgs),
}

#[derive(Debug, Subcommand)]
enum TrackCommand {
    /// Tracks the marker grid of one camera from its four clicked corner markers and
    /// writes (or merges) that camera's rows of tracks2d.csv.
    Grid(TrackGridArgs),
    /// Tracks natural-texture points of the first frame (picked, listed or a region's
    /// grid) by subset correlation (IC-GN, affine by default) and writes points.csv
    /// (a row per point and frame: frame,t_s,point,u_px,v_px,zncc,iterations,sigma_px,status).
    Points(points::TrackPointsArgs),
    /// Tracks the marker grid of every event camera straight from its events (the
    /// moment tracker, for motion under a few pixels) and writes tracks2d.csv.
    Events(events::TrackEventsArgs),
    /// Tracks one marker per view (the single-target tracker; the views of a
    /// side-by-side stereo recording with --split) and writes tracks2d.csv (marker 0).
    Target(target::TrackTargetArgs),
}

/// A help text that lists every kind of recording `frames::open` reads.
pub(crate) fn recording_help(what: &str) -> String {
    format!("{what}: {}.", oscilens_core::frames::readable_recordings())
}

#[derive(Debug, clap::Args)]
struct TrackGridArgs {
    /// The rig (intrinsics and nominal grid).
    #[arg(long)]
    rig: PathBuf,
    /// The camera's name in the rig.
    #[arg(long)]
    camera: String,
    /// The recording of the camera's frames.
    #[arg(long, long_help = recording_help("The recording of the camera's frames"))]
    frames: PathBuf,
    /// Pixel positions of markers 0, cols−1, rows·cols−1 and (rows−1)·cols in the
    /// first frame: "u,v;u,v;u,v;u,v".
    #[arg(long)]
    corners: String,
    /// tracks2d.csv to write; rows of other cameras already in it are kept.
    #[arg(long)]
    out: PathBuf,
    /// Sub-pixel refinement: centroid (default) or parabola (the papers').
    #[arg(long, default_value = "centroid")]
    refinement: String,
    /// Keep the first frame's homography.
    #[arg(long)]
    fixed_homography: bool,
}

#[derive(Debug, clap::Args)]
struct SynthFramesArgs {
    /// Preset: beam-mode1 or beam-mode2.
    #[arg(long, default_value = "beam-mode1")]
    preset: String,
    /// Output folder.
    #[arg(long)]
    out: PathBuf,
    /// Number of frames.
    #[arg(long, default_value_t = 100)]
    frames: usize,
    /// Number of cameras.
    #[arg(long, default_value_t = SynthOptions::default().cameras)]
    cameras: usize,
    /// Marker rows along the beam (1–10).
    #[arg(long, default_value_t = SynthOptions::default().rows)]
    rows: usize,
    /// Marker diameter (mm); default the rig's (3.8 mm, ≈ 9 px across).
    #[arg(long)]
    marker_diameter_mm: Option<f64>,
    /// Gaussian noise σ (grey levels of the output depth).
    #[arg(long, default_value_t = RenderOptions::default().noise)]
    noise: f64,
    /// Shot noise: grey levels per photo-electron (0 = none).
    #[arg(long, default_value_t = 0.0)]
    shot_gain: f64,
    /// Gaussian blur σ (px).
    #[arg(long, default_value_t = 0.0)]
    blur_px: f64,
    /// Illumination change from the left to the right edge (fraction).
    #[arg(long, default_value_t = 0.0)]
    gradient: f64,
    /// Spurious bright spots per frame.
    #[arg(long, default_value_t = 0)]
    clutter: usize,
    /// Occlude a marker: MARKER:FIRST_FRAME:FRAMES[:FRACTION of its diameter, 1 = all].
    #[arg(long)]
    occlude: Option<String>,
    /// Bits per sample: 8 or 16.
    #[arg(long, default_value_t = 8)]
    bits: u32,
    /// Seed of every random draw.
    #[arg(long, default_value_t = SynthOptions::default().seed)]
    seed: u64,
}

#[derive(Debug, clap::Args)]
struct SynthTracksArgs {
    /// Preset: beam-mode1 or beam-mode2.
    #[arg(long, default_value = "beam-mode1")]
    preset: String,
    /// Output folder.
    #[arg(long)]
    out: PathBuf,
    /// Number of frames.
    #[arg(long, default_value_t = SynthOptions::default().frames)]
    frames: usize,
    /// Gaussian pixel noise per coordinate (px).
    #[arg(long, default_value_t = SynthOptions::default().noise_px)]
    noise_px: f64,
    /// Fraction of observations dropped.
    #[arg(long, default_value_t = SynthOptions::default().drop_fraction)]
    drop: f64,
    /// Fraction of observations replaced by gross outliers.
    #[arg(long, default_value_t = 0.0)]
    outliers: f64,
    /// Size of the gross outliers (px).
    #[arg(long, default_value_t = SynthOptions::default().outlier_px)]
    outlier_px: f64,
    /// Number of cameras.
    #[arg(long, default_value_t = SynthOptions::default().cameras)]
    cameras: usize,
    /// Marker rows along the beam (1–10).
    #[arg(long, default_value_t = SynthOptions::default().rows)]
    rows: usize,
    /// Seed of every random draw.
    #[arg(long, default_value_t = SynthOptions::default().seed)]
    seed: u64,
    /// One camera exposed late, CAM:US (e.g. cam2:400): its frame f shows the
    /// markers US µs after t_f (what `reconstruct --clock-offset` corrects).
    #[arg(long)]
    late_camera: Option<String>,
}

#[derive(Debug, clap::Args)]
struct ReconstructArgs {
    /// The rig (intrinsics and nominal grid).
    #[arg(long)]
    rig: PathBuf,
    /// The 2-D tracks (tracks2d.csv).
    #[arg(long)]
    tracks: PathBuf,
    /// Output folder.
    #[arg(long)]
    out: PathBuf,
    /// Reference geometry: rest:N (frame N at rest) or mean.
    #[arg(long, default_value = "rest:0")]
    reference: String,
    /// Robust loss of the full adjustment: cauchy, huber or none.
    #[arg(long, default_value = "cauchy")]
    loss: String,
    /// Uncertainty of the nominal grid coordinates (mm), used as the gauge prior.
    #[arg(long, default_value_t = ReconstructOptions::default().prior_sigma_mm)]
    prior_sigma_mm: f64,
    /// A frame camera's clock offset, NAME:US (its frame f was exposed US µs after
    /// t_f on the reference clock): its tracks are interpolated onto the reference
    /// times first. Repeat per camera.
    #[arg(long = "clock-offset")]
    clock_offsets: Vec<String>,
}

#[derive(Debug, clap::Args)]
struct BalArgs {
    /// The BAL problem file.
    file: PathBuf,
    /// Stop when the relative cost reduction falls below this.
    #[arg(long, default_value_t = 1e-10)]
    ftol: f64,
    /// Iteration limit.
    #[arg(long, default_value_t = 200)]
    max_iterations: usize,
    /// Print one JSON object instead of text.
    #[arg(long)]
    json: bool,
}

/// Runs a parsed command line.
pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Synth {
            what: SynthCommand::Tracks(a),
        } => synth_tracks(a),
        Command::Synth {
            what: SynthCommand::Frames(a),
        } => synth_frames(a),
        Command::Synth {
            what: SynthCommand::Boards(a),
        } => calibrate::run_synth_boards(a),
        Command::Synth {
            what: SynthCommand::Events(a),
        } => events::run_synth_events(a),
        Command::Synth {
            what: SynthCommand::Speckle(a),
        } => points::synth_speckle(a),
        Command::Track {
            what: TrackCommand::Grid(a),
        } => track_grid_cmd(a),
        Command::Track {
            what: TrackCommand::Points(a),
        } => points::track_points_cmd(a),
        Command::Track {
            what: TrackCommand::Events(a),
        } => events::track_events(a),
        Command::Track {
            what: TrackCommand::Target(a),
        } => target::run(a),
        Command::Reconstruct(a) => run_reconstruct(a),
        Command::Demo { out } => run_demo(out),
        Command::Bal(a) => run_bal(a),
        Command::Calibrate(a) => calibrate::run(a),
        Command::Events { what } => events::run(what),
        Command::Video { what } => video::run(what),
        Command::CalibrateStereo(a) => calibrate::run_stereo(a),
        Command::Process(a) => run_process(a),
        Command::Dynamics(a) => dynamics::run(a),
        Command::Rig(a) => rig::run_rig(a),
        Command::Triangulate(a) => rig::run_triangulate(a),
        Command::Rigid(a) => rigid::run(a),
        Command::Resect(a) => rigid::run_resect(a),
        Command::Platform(a) => platform::run(a),
        Command::AudioSync(a) => audio::run(a),
        Command::Magnify(a) => magnify::run(a),
        Command::Gui { session } => {
            if let Some(path) = &session
                && !path.is_file()
            {
                bail!("session file {} not found", path.display());
            }
            crate::gui::run(session).context("the workbench could not start")
        }
    }
}

pub(crate) fn preset(name: &str) -> anyhow::Result<Preset> {
    Preset::from_name(name).ok_or_else(|| {
        let names: Vec<&str> = Preset::ALL.iter().map(|p| p.name()).collect();
        anyhow::anyhow!(
            "unknown preset {name:?}; the presets are {}",
            names.join(", ")
        )
    })
}

/// `MARKER:FIRST_FRAME:FRAMES[:FRACTION]`.
fn parse_occlusion(text: &str) -> anyhow::Result<Occlusion> {
    let parts: Vec<&str> = text.split(':').collect();
    let bad =
        || anyhow::anyhow!("--occlude {text:?}: expected MARKER:FIRST_FRAME:FRAMES[:FRACTION]");
    if !(3..=4).contains(&parts.len()) {
        return Err(bad());
    }
    let int = |s: &str| s.trim().parse::<usize>().map_err(|_| bad());
    let fraction = match parts.get(3) {
        Some(f) => f.trim().parse::<f64>().map_err(|_| bad())?,
        None => 1.0,
    };
    if !(fraction > 0.0 && fraction <= 1.0) {
        bail!("--occlude {text:?}: the fraction must be in (0, 1]");
    }
    Ok(Occlusion {
        marker: int(parts[0])?,
        first_frame: int(parts[1])?,
        frames: int(parts[2])?,
        fraction,
    })
}

fn synth_frames(a: SynthFramesArgs) -> anyhow::Result<()> {
    let rec = synthesize(&SynthOptions {
        preset: preset(&a.preset)?,
        frames: a.frames,
        cameras: a.cameras,
        rows: a.rows,
        ..SynthOptions::default()
    })?;
    let depth = match a.bits {
        8 => BitDepth::Eight,
        16 => BitDepth::Sixteen,
        b => bail!("--bits {b}: must be 8 or 16"),
    };
    let occlusion = a.occlude.as_deref().map(parse_occlusion).transpose()?;
    if let Some(o) = occlusion
        && o.marker >= rec.rig.grid.markers()
    {
        bail!(
            "--occlude: marker {} of {}",
            o.marker,
            rec.rig.grid.markers()
        );
    }
    let options = RenderOptions {
        marker_diameter_mm: a.marker_diameter_mm,
        noise: a.noise,
        shot_gain: a.shot_gain,
        blur_px: a.blur_px,
        gradient: a.gradient,
        clutter: a.clutter,
        occlusion,
        depth,
        seed: a.seed,
        ..RenderOptions::default()
    };
    write_synthetic_frames(&rec, &options, &a.out, &StderrProgress::new())?;
    println!(
        "wrote {} frames of {} markers by {} cameras to {}",
        a.frames,
        rec.rig.grid.markers(),
        a.cameras,
        a.out.display()
    );
    Ok(())
}

/// "u,v;u,v;…" → pixel positions; `flag` and `expected` name them in the message.
fn parse_pixels(text: &str, flag: &str, expected: &str) -> anyhow::Result<Vec<Vector2<f64>>> {
    let bad = || anyhow::anyhow!("{flag} {text:?}: expected {expected}");
    text.split(';')
        .map(|p| {
            let uv: Vec<f64> = p
                .split(',')
                .map(|c| c.trim().parse::<f64>())
                .collect::<Result<_, _>>()
                .map_err(|_| bad())?;
            match uv[..] {
                [u, v] if u.is_finite() && v.is_finite() => Ok(Vector2::new(u, v)),
                _ => Err(bad()),
            }
        })
        .collect()
}

/// "u,v;u,v;u,v;u,v" → four pixel positions.
fn parse_corners(text: &str) -> anyhow::Result<[Vector2<f64>; 4]> {
    let expected = "four pixel positions \"u,v;u,v;u,v;u,v\"";
    let points = parse_pixels(text, "--corners", expected)?;
    points
        .try_into()
        .map_err(|_| anyhow::anyhow!("--corners {text:?}: expected {expected}"))
}

/// The index of `--camera NAME` in the rig read from `rig_path`; an error listing the
/// rig's cameras otherwise.
pub(crate) fn camera_in(
    rig: &Rig,
    rig_path: &std::path::Path,
    name: &str,
) -> anyhow::Result<usize> {
    rig.camera_index(name).ok_or_else(|| {
        let names: Vec<&str> = rig.cameras.iter().map(|c| c.name.as_str()).collect();
        anyhow::anyhow!(
            "--camera {name:?} is not in {} ({})",
            rig_path.display(),
            names.join(", ")
        )
    })
}

fn track_grid_cmd(a: TrackGridArgs) -> anyhow::Result<()> {
    let rig = Rig::read(&a.rig)?;
    let camera = camera_in(&rig, &a.rig, &a.camera)?;
    let corners = parse_corners(&a.corners)?;
    let refinement = match a.refinement.as_str() {
        "centroid" => Refinement::Centroid,
        "parabola" => Refinement::Parabola,
        other => bail!("--refinement {other:?}: centroid or parabola"),
    };
    let options = GridTrackerOptions {
        refinement,
        fixed_homography: a.fixed_homography,
        ..GridTrackerOptions::default()
    };
    let mut source = oscilens_core::frames::open(&a.frames)?;
    let frames = source.frames();
    let tracked = track_grid(
        &rig,
        camera,
        &mut source,
        corners,
        options,
        &StderrProgress::new(),
    )?;
    let found = tracked.observations.len();
    merge_camera_tracks(&a.out, &rig, camera, tracked.observations, frames)?;
    let markers = rig.grid.markers();
    let q = &tracked.quality;
    println!(
        "{}: {found} of {} marker positions found ({:.1} %) in {frames} frames, mean NCC {:.3}, \
         {} loss events, {} left out for a spot beside the marker; wrote {}",
        a.camera,
        markers * frames,
        100.0 * q.overall_found_fraction(),
        q.overall_mean_ncc(),
        q.losses(),
        q.spotted(),
        a.out.display()
    );
    for (j, m) in q.markers.iter().enumerate().filter(|(_, m)| m.losses > 0) {
        println!(
            "  marker {j}: found in {:.1} % of frames, {} loss events",
            100.0 * q.found_fraction(j),
            m.losses
        );
    }
    Ok(())
}

fn synth_tracks(a: SynthTracksArgs) -> anyhow::Result<()> {
    let preset = preset(&a.preset)?;
    let opts = SynthOptions {
        preset,
        frames: a.frames,
        cameras: a.cameras,
        rows: a.rows,
        noise_px: a.noise_px,
        drop_fraction: a.drop,
        outlier_fraction: a.outliers,
        outlier_px: a.outlier_px,
        seed: a.seed,
        late_camera: match &a.late_camera {
            Some(text) => {
                let parsed = text.split_once(':').and_then(|(cam, us)| {
                    let k: usize = cam.strip_prefix("cam")?.parse().ok()?;
                    Some((k.checked_sub(1)?, us.trim().parse::<f64>().ok()? * 1e-6))
                });
                Some(parsed.with_context(|| {
                    format!("--late-camera {text}: expected camK:MICROSECONDS, e.g. cam2:400")
                })?)
            }
            None => None,
        },
    };
    let rec = synthesize(&opts)?;
    write_synthetic(&rec, &a.out)?;
    println!(
        "wrote {} observations of {} markers × {} frames by {} cameras to {}",
        rec.tracks.observations.len(),
        rec.rig.grid.markers(),
        opts.frames,
        opts.cameras,
        a.out.display()
    );
    Ok(())
}

fn run_reconstruct(a: ReconstructArgs) -> anyhow::Result<()> {
    let reference: Reference = a
        .reference
        .parse()
        .map_err(anyhow::Error::msg)
        .context("--reference")?;
    let loss: RobustLoss = a
        .loss
        .parse()
        .map_err(anyhow::Error::msg)
        .context("--loss")?;
    if !(a.prior_sigma_mm > 0.0 && a.prior_sigma_mm.is_finite()) {
        bail!(
            "--prior-sigma-mm must be a positive number of millimetres, found {}",
            a.prior_sigma_mm
        );
    }
    let mut offsets_us = std::collections::BTreeMap::new();
    for text in &a.clock_offsets {
        let parsed = text
            .rsplit_once(':')
            .and_then(|(name, us)| Some((name.to_string(), us.trim().parse::<f64>().ok()?)));
        let Some((name, us)) = parsed else {
            bail!("--clock-offset {text}: expected NAME:MICROSECONDS, e.g. cam2:400");
        };
        offsets_us.insert(name, us);
    }
    let rig = Rig::read(&a.rig)?;
    let tracks = Tracks2d::read(&a.tracks, &rig)?;
    let (tracks, applied) =
        oscilens_core::pipeline::apply_clock_offsets(&rig, &tracks, &offsets_us)?;
    let options = ReconstructOptions {
        reference,
        loss,
        prior_sigma_mm: a.prior_sigma_mm,
        ..Default::default()
    };
    let mut recon = reconstruct(&rig, &tracks, &options, &StderrProgress::new())?;
    recon.summary.clock_offsets_s = applied;
    write_reconstruction(&recon, &a.out)?;
    let s = &recon.summary;
    println!(
        "reprojection RMS: resection {:.3} px, partial BA {:.3} px, full BA {:.4} px; {} points, {} observations rejected; results in {}",
        s.reprojection_rms_px.resection,
        s.reprojection_rms_px.partial_ba,
        s.reprojection_rms_px.full_ba,
        s.points,
        s.rejected_observations,
        a.out.display()
    );
    if !s.calibration_uncertainty.is_empty() {
        println!("calibration uncertainty: {}", s.calibration_uncertainty);
    }
    Ok(())
}

fn run_demo(out: PathBuf) -> anyhow::Result<()> {
    let outcome = demo::run_demo(
        Some(&out),
        &ReconstructOptions::default(),
        &Default::default(),
        &StderrProgress::new(),
    )?;
    print!("{}", outcome.text());
    println!("results in {}", out.display());
    Ok(())
}

fn run_process(a: ProcessArgs) -> anyhow::Result<()> {
    let session = Session::read(&a.session)?;
    let Some(out) = a.out.or_else(|| session.results.clone()) else {
        bail!(
            "{}: the session names no results folder; give --out",
            a.session.display()
        );
    };
    let processed = process(&session, Some(&out), &StderrProgress::new())?;
    let s = &processed.reconstruction.summary;
    println!(
        "reprojection RMS: resection {:.3} px, partial BA {:.3} px, full BA {:.4} px; {} points",
        s.reprojection_rms_px.resection,
        s.reprojection_rms_px.partial_ba,
        s.reprojection_rms_px.full_ba,
        s.points,
    );
    match &processed.dynamics {
        Ok(d) => print!("{}", dynamics::report_text(&d.result)),
        Err(e) => eprintln!(
            "warning: no dynamics report: {e} (the reconstruction's files are written; summary.json says why)"
        ),
    }
    println!("results in {}", out.display());
    Ok(())
}

fn run_bal(a: BalArgs) -> anyhow::Result<()> {
    let name = a.file.display().to_string();
    let text =
        oscilens_core::text::read_text(&a.file).with_context(|| format!("{name}: cannot read"))?;
    let mut problem = oscilens_core::bal::parse(&text, &name)?;
    let options = BundleOptions {
        max_iterations: a.max_iterations,
        function_tolerance: a.ftol,
        ..Default::default()
    };
    let report = bundle::solve(&BalModel, &mut problem, &options, &StderrProgress::new())?;
    if a.json {
        let j = serde_json::json!({
            "cameras": problem.cameras.len(),
            "points": problem.points.len(),
            "observations": problem.observations.len(),
            "initial_cost": report.initial_cost,
            "final_cost": report.final_cost,
            "iterations": report.iterations,
            "termination": report.termination,
            "seconds": report.seconds,
        });
        println!("{j}");
    } else {
        println!(
            "{}: {} cameras, {} points, {} observations\ninitial cost {:.6e}\nfinal cost   {:.4} (½Σr², px²)\niterations   {} ({:?})\nseconds      {:.3}",
            name,
            problem.cameras.len(),
            problem.points.len(),
            problem.observations.len(),
            report.initial_cost,
            report.final_cost,
            report.iterations,
            report.termination,
            report.seconds
        );
    }
    Ok(())
}
