//! `oscilens rigid`: the 6-DOF motion of a rigid body from its markers' 3-D
//! trajectories (`core::dynamics::rigid`).

use std::path::PathBuf;

use anyhow::{Context, bail};
use oscilens_core::dynamics::rigid::{RigidOptions, RigidReference, rigid_motion, write_sixdof};
use oscilens_core::pipeline::files::read_covariances;
use oscilens_core::tracks::Trajectories;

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

/// Markers from "0,1,4-15".
fn parse_markers(text: &str) -> anyhow::Result<Vec<usize>> {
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
    // A body that is not rigid, or a bad point, stands out in its frame's fit.
    let odd: Vec<usize> = poses
        .iter()
        .filter(|p| p.fit_rms_mm > 5.0 * median)
        .map(|p| p.frame)
        .collect();
    if !odd.is_empty() {
        eprintln!(
            "warning: {} frames fit the rigid body more than 5× worse than the median ({median:.4} mm), first {:?}: motion that is not rigid, or a marker tracked wrongly",
            odd.len(),
            &odd[..odd.len().min(10)]
        );
    }
    let missing = trajectories.frames() - poses.len();
    if missing > 0 {
        eprintln!(
            "warning: {missing} frames have fewer than three of the body's markers and no pose"
        );
    }
    Ok(())
}
