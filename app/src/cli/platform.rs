//! `oscilens platform`: a moving platform with two stereo pairs — the ROI pair's
//! trajectories carried into the global frame that the REF pair's stationary
//! reference points fix, frame by frame, with the platform's own motion and the
//! structure's motion in a band (`core::pipeline::session::platform`, the same
//! functions a platform session runs); or a platform session file, from its frames.

use std::path::PathBuf;

use anyhow::{Context, bail};
use oscilens_core::dynamics::analysis::BandPass;
use oscilens_core::dynamics::platform::{PairTransform, calibration_frames, pair_transform};
use oscilens_core::pipeline::files::read_targets;
use oscilens_core::pipeline::session::platform::{
    PlatformOutcome, platform_outcome, read_pair, write_platform_results,
};
use oscilens_core::pipeline::session::run::process;
use oscilens_core::pipeline::session::{Session, SessionInput};
use oscilens_core::tracks::Trajectories;

#[derive(Debug, clap::Args)]
pub(crate) struct PlatformArgs {
    /// A platform session (session.json with "kind": "platform"): each pair's frames
    /// and keypoints, tracked and triangulated, then compensated; its dynamics'
    /// band-pass is the band. Instead of the trajectory files.
    #[arg(long, conflicts_with_all = ["roi", "reference", "pair", "target"])]
    session: Option<PathBuf>,
    /// trajectories.csv of the structure's points in the ROI pair's frame (mm).
    #[arg(long, required_unless_present = "session")]
    roi: Option<PathBuf>,
    /// trajectories.csv of the stationary reference points in the REF pair's frame (mm).
    #[arg(long, required_unless_present = "session")]
    reference: Option<PathBuf>,
    /// pair.json: the ROI → REF transform, from an earlier run's calibration.
    #[arg(long, conflicts_with = "target")]
    pair: Option<PathBuf>,
    /// The pair-to-pair calibration's target: target.csv (marker,x_mm,y_mm,z_mm), the
    /// points of a 3-D target both pairs see parts of (two perpendicular boards).
    #[arg(long, requires_all = ["calibration_reference", "calibration_roi"])]
    target: Option<PathBuf>,
    /// trajectories.csv of the target's points as the REF pair measured them (markers
    /// as in target.csv), one frame per pose of the platform.
    #[arg(long)]
    calibration_reference: Option<PathBuf>,
    /// The same for the ROI pair.
    #[arg(long)]
    calibration_roi: Option<PathBuf>,
    /// The two groups of reference points whose centroids give the global origin C and
    /// the direction u, as A/B, e.g. 0,1,2/2,3,4 (by default the first and the last
    /// half, sharing the middle point of an odd count: the paper's 1–3 and 3–5).
    #[arg(long)]
    groups: Option<String>,
    /// The zero-phase Butterworth band-pass LO:HI (Hz) of the structure's motion (the
    /// paper's 0.1–10 Hz by default); its figures leave out the frames where it settles.
    #[arg(long, default_value = "0.1:10", conflicts_with = "no_bandpass")]
    bandpass: String,
    /// Order of the band-pass (the paper's third by default).
    #[arg(long, default_value_t = 3)]
    order: usize,
    /// The structure's figures from the compensated motion as it is (the mean taken off).
    #[arg(long)]
    no_bandpass: bool,
    /// The folder to write: trajectories.csv (compensated), trajectories_banded.csv
    /// (through the band-pass), psd.csv (each point's PSD along its direction of
    /// largest motion, mm²/Hz), platform_sixdof.csv, summary.json, and pair.json when
    /// calibrated here (with --session: also each pair's triangulation and the
    /// results layer's report).
    #[arg(long)]
    out: PathBuf,
}

/// The groups from "A/B".
fn parse_groups(text: &str) -> anyhow::Result<(Vec<usize>, Vec<usize>)> {
    let (a, b) = text
        .split_once('/')
        .with_context(|| format!("--groups {text}: expected two lists A/B, e.g. 0,1,2/2,3,4"))?;
    Ok((
        super::rigid::parse_markers(a)?,
        super::rigid::parse_markers(b)?,
    ))
}

/// The ROI → REF transform: pair.json, or calibrated from the target's trajectories
/// (and written to `out/pair.json`).
fn pair_of(a: &PlatformArgs) -> anyhow::Result<PairTransform> {
    if let Some(p) = &a.pair {
        return Ok(read_pair(p)?);
    }
    let Some(t) = &a.target else {
        bail!("--pair pair.json or --target with the calibration's trajectories");
    };
    let target = read_targets(t)?;
    let (r, o) = (
        a.calibration_reference
            .as_ref()
            .context("--calibration-reference")?,
        a.calibration_roi.as_ref().context("--calibration-roi")?,
    );
    let frames = calibration_frames(
        &target,
        &Trajectories::read_all(r)?,
        &Trajectories::read_all(o)?,
    );
    let pair = pair_transform(&frames).with_context(|| {
        format!(
            "pair-to-pair calibration from {} and {} ({} frames where each pair sees three or more target points)",
            r.display(),
            o.display(),
            frames.len()
        )
    })?;
    if !pair.left_out.is_empty() {
        eprintln!(
            "warning: calibration frames {:?} left out: their ROI → REF transform disagrees with the others' by over {} robust σ (a target point tracked wrongly, or the target moved)",
            pair.left_out,
            oscilens_core::dynamics::platform::DISAGREEING_SIGMAS
        );
    }
    let path = a.out.join("pair.json");
    std::fs::write(&path, serde_json::to_string_pretty(&pair)?)
        .with_context(|| path.display().to_string())?;
    Ok(pair)
}

/// What the command prints of an outcome.
fn report(
    o: &PlatformOutcome,
    reference_points: usize,
    band: Option<BandPass>,
    out: &std::path::Path,
) {
    let c = &o.compensated;
    let posed = c.platform.iter().flatten().count();
    println!(
        "{} of {} frames compensated (global frame from {} reference points, groups {:?} / {:?}); pair-to-pair residual {:.4} mm, σ rotation {:.5}°; wrote {}",
        posed,
        c.platform.len(),
        reference_points,
        o.groups.0,
        o.groups.1,
        o.pair.residual_mm,
        o.pair.sigma_rotation_deg,
        out.display()
    );
    match &o.band {
        Ok(banded) => {
            for m in &banded.motions {
                let peaks: Vec<String> = m
                    .peaks
                    .iter()
                    .map(|p| format!("{:.4} Hz ({:.3} mm)", p.freq_hz, p.value))
                    .collect();
                println!(
                    "point {}: {:.3} mm RMS along ({:.3}, {:.3}, {:.3}){}; peaks {}",
                    m.marker,
                    m.along_rms_mm,
                    m.direction.x,
                    m.direction.y,
                    m.direction.z,
                    band.map_or(String::new(), |b| format!(" in {}–{} Hz", b.lo_hz, b.hi_hz)),
                    if peaks.is_empty() {
                        "none above the noise".into()
                    } else {
                        peaks.join(", ")
                    }
                );
            }
            for l in &banded.left_out {
                eprintln!("warning: {l}");
            }
        }
        Err(e) => eprintln!("warning: {e}"),
    }
    if posed < c.platform.len() {
        eprintln!(
            "warning: {} frames lack a reference point (or the points give no frame) and are left out",
            c.platform.len() - posed
        );
    }
}

pub(crate) fn run(a: PlatformArgs) -> anyhow::Result<()> {
    if let Some(path) = &a.session {
        let session = Session::read(path)?;
        let SessionInput::Platform(input) = &session.input else {
            bail!(
                "{}: not a platform session (\"kind\": \"platform\")",
                path.display()
            );
        };
        let processed = process(
            &session,
            Some(&a.out),
            &super::progress::StderrProgress::new(),
        )
        .with_context(|| path.display().to_string())?;
        let outcome = processed.platform.as_ref().context("no platform outcome")?;
        let n = input
            .reference
            .cameras
            .first()
            .map_or(0, |c| c.points_px.len());
        report(outcome, n, session.dynamics.bandpass, &a.out);
        return Ok(());
    }
    let (Some(roi_path), Some(reference_path)) = (&a.roi, &a.reference) else {
        bail!("--roi and --reference (or --session)");
    };
    let roi = Trajectories::read_all(roi_path)?;
    let reference = Trajectories::read_all(reference_path)?;
    oscilens_core::pipeline::files::ensure_dir(&a.out)?;
    let pair = pair_of(&a)?;
    let band = if a.no_bandpass {
        None
    } else {
        Some(super::dynamics::parse_bandpass(&a.bandpass, a.order)?)
    };
    let groups = a.groups.as_deref().map(parse_groups).transpose()?;
    let outcome = platform_outcome(&roi, &reference, pair, groups.as_ref(), band)
        .with_context(|| format!("{} and {}", roi_path.display(), reference_path.display()))?;
    if let Err(e) = &outcome.band {
        bail!("{e} (or --no-bandpass)");
    }
    write_platform_results(&outcome, band, &a.out)?;
    report(&outcome, reference.markers, band, &a.out);
    Ok(())
}
