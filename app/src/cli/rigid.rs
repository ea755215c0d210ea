//! `oscilens rigid`: the 6-DOF motion of a rigid body from its markers' 3-D
//! trajectories (`core::dynamics::rigid`); `oscilens resect`: the same from one camera's
//! tracks of targets with known positions on the body (`core::dynamics::resected`).

use std::path::PathBuf;

use anyhow::{Context, bail};
use oscilens_core::dynamics::resected::{FramePixels, resected_motion};
use oscilens_core::dynamics::rigid::{
    RigidMotion, RigidOptions, RigidReference, rigid_motion, write_sixdof,
};
use oscilens_core::pipeline::files::{read_covariances, read_targets};
use oscilens_core::rig::Rig;
use oscilens_core::tracks::{Tracks2d, Trajectories};

#[derive(Debug, clap::Args)]
pub(crate) struct RigidArgs {
    /// trajectories.csv of the body's markers (mm).
    #[arg(long)]
    trajectories: PathBuf,
    /// The body's markers: a list and ranges, e.g. 0,1,4-15 (at least three).
    #[arg(long)]
    markers: String,
    /// The pose the motion is measured from: first, frame:N or mean.
    #[arg(long, default_value = "first")]
    reference: String,
    /// covariance.csv of the trajectories, for the weights and σ; by default the one
    /// beside them when there is one (without: σ from the fit's residuals).
    #[arg(long)]
    covariance: Option<PathBuf>,
    /// Leave out a marker whose residual exceeds this many robust σ of its frame's
    /// (0: keep every marker).
    #[arg(long, default_value_t = 5.0)]
    reject_sigmas: f64,
    /// sixdof.csv to write.
    #[arg(long)]
    out: PathBuf,
}

#[derive(Debug, clap::Args)]
pub(crate) struct ResectArgs {
    /// rig.json with the camera (its pose places the motion in the world; without one
    /// the camera's frame is the world).
    #[arg(long)]
    rig: PathBuf,
    /// The camera.
    #[arg(long)]
    camera: String,
    /// tracks2d.csv with the camera's tracks of the targets.
    #[arg(long)]
    tracks: PathBuf,
    /// targets.csv: marker,x_mm,y_mm,z_mm — the targets on the body, in its own frame
    /// (six or more, not all in one plane).
    #[arg(long)]
    targets: PathBuf,
    /// The frame the motion is measured from: first or frame:N.
    #[arg(long, default_value = "first")]
    reference: String,
    /// sixdof.csv to write.
    #[arg(long)]
    out: PathBuf,
}

pub(crate) fn run_resect(a: ResectArgs) -> anyhow::Result<()> {
    let rig = Rig::read(&a.rig)?;
    let k = super::camera_in(&rig, &a.rig, &a.camera)?;
    let reference: RigidReference = a
        .reference
        .parse()
        .map_err(|e| anyhow::anyhow!("--reference {e}"))?;
    let targets = read_targets(&a.targets)?;
    let tracks = Tracks2d::read(&a.tracks, &rig)?;
    let mut pixels: Vec<FramePixels> = vec![vec![None; targets.len()]; tracks.frames()];
    for o in tracks
        .observations
        .iter()
        .filter(|o| o.camera as usize == k)
    {
        if let Some(i) = targets.iter().position(|(m, _)| *m == o.marker as usize) {
            pixels[o.frame as usize][i] = Some(o.pixel);
        }
    }
    let camera = &rig.cameras[k];
    let pose = camera.pose.as_ref().map(oscilens_core::camera::Pose::from);
    let body: Vec<_> = targets.iter().map(|(_, p)| *p).collect();
    let mut motion = resected_motion(
        &camera.intrinsics(),
        pose.as_ref(),
        &body,
        (&pixels, &tracks.t_s),
        reference,
    )
    .with_context(|| format!("{} with {}", a.tracks.display(), a.targets.display()))?;
    motion.markers = targets.iter().map(|(m, _)| *m).collect();
    write_sixdof(&a.out, &motion).with_context(|| a.out.display().to_string())?;
    let poses: Vec<_> = motion.poses.iter().flatten().collect();
    let median = |i: usize| motion.median_of(|p| p.sigma[i]);
    println!(
        "{} of {} frames resected from {} targets ({}; reference frame {}); median σ tx {:.4} ty {:.4} tz {:.4} mm, ω {:.5} φ {:.5} κ {:.5}°; wrote {}",
        poses.len(),
        tracks.frames(),
        targets.len(),
        if pose.is_some() {
            "world frame from the rig's pose"
        } else {
            "in the camera's frame: the rig gives it no pose"
        },
        motion.reference_frame.unwrap_or(0),
        median(0),
        median(1),
        median(2),
        median(3),
        median(4),
        median(5),
        a.out.display()
    );
    warn_odd_fits(
        &motion,
        "reproject",
        "a target tracked wrongly there, or the body not rigid",
    );
    warn_missing(&motion, tracks.frames(), "six of the targets");
    Ok(())
}

/// Warns of the frames without a pose.
fn warn_missing(motion: &RigidMotion, frames: usize, what: &str) {
    let missing = frames - motion.poses.iter().flatten().count();
    if missing > 0 {
        eprintln!("warning: {missing} frames have fewer than {what} and no pose");
    }
}

/// Warns of the frames whose fit residual stands out (5× the median): what they `do`
/// badly and what it `means`.
fn warn_odd_fits(motion: &RigidMotion, what: &str, means: &str) {
    let mut fits: Vec<f64> = motion
        .poses
        .iter()
        .flatten()
        .map(|p| p.fit_rms_mm)
        .collect();
    fits.sort_by(f64::total_cmp);
    let Some(&median) = fits.get(fits.len() / 2) else {
        return;
    };
    let odd: Vec<usize> = motion
        .poses
        .iter()
        .flatten()
        .filter(|p| p.fit_rms_mm > 5.0 * median)
        .map(|p| p.frame)
        .collect();
    if !odd.is_empty() {
        eprintln!(
            "warning: {} frames {what} more than 5× worse than the median ({median:.4} mm), first {:?}: {means}",
            odd.len(),
            &odd[..odd.len().min(10)]
        );
    }
}

/// Markers from "0,1,4-15".
pub(crate) fn parse_markers(text: &str) -> anyhow::Result<Vec<usize>> {
    let mut out = Vec::new();
    for part in text.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        let number = |s: &str| {
            s.trim()
                .parse::<usize>()
                .with_context(|| format!("--markers {text}: {s:?} is not a marker number"))
        };
        match part.split_once('-') {
            Some((a, b)) => {
                let (a, b) = (number(a)?, number(b)?);
                if b < a {
                    bail!("--markers {text}: the range {part} runs backwards");
                }
                out.extend(a..=b);
            }
            None => out.push(number(part)?),
        }
    }
    Ok(out)
}

pub(crate) fn run(a: RigidArgs) -> anyhow::Result<()> {
    let markers = parse_markers(&a.markers)?;
    let reference: RigidReference = a
        .reference
        .parse()
        .map_err(|e| anyhow::anyhow!("--reference {e}"))?;
    if !(a.reject_sigmas.is_finite() && a.reject_sigmas >= 0.0) {
        bail!(
            "--reject-sigmas must be 0 or positive, found {}",
            a.reject_sigmas
        );
    }
    let trajectories = Trajectories::read_all(&a.trajectories)?;
    let beside = a.trajectories.with_file_name("covariance.csv");
    let covariance_path = a
        .covariance
        .clone()
        .or_else(|| beside.exists().then_some(beside));
    let covariances = match &covariance_path {
        Some(p) => Some(
            read_covariances(p, trajectories.frames(), trajectories.markers)?
                .into_iter()
                .map(|c| c.map(|c| c.full))
                .collect::<Vec<_>>(),
        ),
        None => None,
    };
    let options = RigidOptions {
        reference,
        reject_sigmas: (a.reject_sigmas > 0.0).then_some(a.reject_sigmas),
    };
    let motion = rigid_motion(&trajectories, covariances.as_deref(), &markers, options)
        .with_context(|| a.trajectories.display().to_string())?;
    write_sixdof(&a.out, &motion).with_context(|| a.out.display().to_string())?;
    let poses: Vec<_> = motion.poses.iter().flatten().collect();
    let mut fits: Vec<f64> = poses.iter().map(|p| p.fit_rms_mm).collect();
    fits.sort_by(f64::total_cmp);
    let median = fits.get(fits.len() / 2).copied().unwrap_or(f64::NAN);
    let rejected: usize = poses.iter().map(|p| p.rejected.len()).sum();
    println!(
        "{} of {} frames posed from {} markers (reference: {}); fit RMS median {median:.4} mm; {rejected} marker-frames left out; σ {}; wrote {}",
        poses.len(),
        trajectories.frames(),
        markers.len(),
        motion
            .reference_frame
            .map_or("the mean pose".into(), |f| format!("frame {f}")),
        if covariances.is_some() {
            "from the points' covariances"
        } else {
            "from the fits' residuals (no covariance.csv)"
        },
        a.out.display()
    );
    warn_odd_fits(
        &motion,
        "fit the rigid body",
        "motion that is not rigid, or a marker tracked wrongly",
    );
    warn_missing(
        &motion,
        trajectories.frames(),
        "three of the body's markers",
    );
    Ok(())
}
