//! The dynamics step, for a session and for `oscilens dynamics` alike: the histories —
//! a reconstruction's trajectories, their covariances and the datum's uncertainty, or
//! the same read back from its files, or 2-D points — through `dynamics::analysis`, and
//! the whole report (CSV, figures, UFF, summary) written beside them.

use std::path::Path;

use super::files::{read_datum, read_variances};
use super::{PipelineError, Reconstruction};
use crate::dynamics::analysis::{DynamicsResult, DynamicsSettings, Histories, analyse};
use crate::dynamics::figures::{Figure, draw_figures};
use crate::dynamics::files::write_report;
use crate::rig::uncertainty::DisplacementSensitivity;
use crate::rig::{BeamSpan, Rig};
use crate::tracks::{Trajectories, read_points};

/// The dynamics of a measurement and the figures of its report.
#[derive(Debug, Clone)]
pub struct DynamicsOutcome {
    /// What the dynamics found.
    pub result: DynamicsResult,
    /// The report's figures (the PNGs written, or drawn in memory).
    pub figures: Vec<Figure>,
}

/// Runs the dynamics of `recon` with `settings` (the beam from `rig` unless the
/// settings name one); with `out`, writes the report there, recording the SHA-256 of
/// `inputs`.
pub fn run_dynamics(
    recon: &Reconstruction,
    rig: &Rig,
    settings: &DynamicsSettings,
    out: Option<&Path>,
    inputs: &[(&str, &Path)],
) -> Result<DynamicsOutcome, PipelineError> {
    analyse_and_report(&histories(recon), settings, rig.grid.beam, out, inputs)
}

/// Runs the dynamics of `histories` with `settings` (the `beam` unless the settings
/// name one); with `out`, writes the report there, recording the SHA-256 of `inputs`.
pub fn analyse_and_report(
    histories: &Histories,
    settings: &DynamicsSettings,
    beam: Option<BeamSpan>,
    out: Option<&Path>,
    inputs: &[(&str, &Path)],
) -> Result<DynamicsOutcome, PipelineError> {
    let result = analyse(histories, settings, beam)?;
    let figures = match out {
        Some(dir) => write_report(&result, inputs, dir)?,
        None => draw_figures(&result)?,
    };
    Ok(DynamicsOutcome { result, figures })
}

/// The 3-D trajectories (mm) of a `trajectories.csv` with the error bars its
/// reconstruction wrote beside it, where they are: `covariance.csv`'s variances and
/// `summary.json`'s datum. `rig`, when given, says how many markers there are and
/// where the positions can be ([`Trajectories::read_in`]), and, when `summary.json`
/// says they were triangulated with its calibration covariance, how the calibration
/// moves them.
pub fn histories_from_files(path: &Path, rig: Option<&Rig>) -> Result<Histories, PipelineError> {
    let traj = match rig {
        Some(rig) => Trajectories::read_in(path, rig)?,
        None => Trajectories::read_all(path)?,
    };
    let beside = |name: &str| -> Option<std::path::PathBuf> {
        let p = path.parent().unwrap_or(Path::new(".")).join(name);
        p.is_file().then_some(p)
    };
    let variances = match beside("covariance.csv") {
        Some(p) => Some(read_variances(&p, traj.frames(), traj.markers)?),
        None => None,
    };
    let summary = beside("summary.json");
    let datum = match &summary {
        Some(p) => read_datum(p)?,
        None => None,
    };
    // Only positions triangulated with the rig's calibration are moved by it the way
    // the rig says (a grid reconstruction's world is the grid's, its poses its own).
    // A grid reconstruction writes its markers' sensitivities beside them.
    let calibration = match (
        rig,
        &summary,
        beside(super::files::CALIBRATION_SENSITIVITY_FILE),
    ) {
        (_, _, Some(p)) => Some(super::files::read_calibration_sensitivity(&p)?),
        (Some(rig), Some(p), None) if triangulated_with_calibration(p) => {
            calibration_sensitivity(rig, &traj)
        }
        _ => None,
    };
    Ok(Histories {
        traj,
        unit: "mm",
        axes: 3,
        variances,
        datum,
        calibration,
    })
}

/// Whether the `summary.json` at `path` is a triangulation's that included the rig's
/// calibration covariance.
fn triangulated_with_calibration(path: &Path) -> bool {
    let Ok(text) = crate::text::read_text(path) else {
        return false;
    };
    serde_json::from_str::<serde_json::Value>(&text).is_ok_and(|v| {
        v.get("calibration_uncertainty")
            .and_then(|c| c.as_str())
            .is_some_and(|c| c.starts_with("included"))
    })
}

/// Per marker, how the calibration of `rig` (its `calibration`, over its posed cameras)
/// moves displacements at the marker's mean position in `traj` (mm, the rig's world
/// frame, as a triangulation with these cameras gives it); None without one.
pub fn calibration_sensitivity(
    rig: &Rig,
    traj: &Trajectories,
) -> Option<Vec<Option<DisplacementSensitivity>>> {
    let model = rig.calibration_model()?;
    Some(
        (0..traj.markers)
            .map(|j| {
                let seen: Vec<_> = (0..traj.frames()).filter_map(|f| traj.get(f, j)).collect();
                let mean = seen.iter().sum::<nalgebra::Vector3<f64>>() / seen.len().max(1) as f64;
                (!seen.is_empty())
                    .then(|| model.displacement_sensitivity(&mean))
                    .flatten()
            })
            .collect(),
    )
}

/// The 2-D tracks (px) of a points file (`track points`), as histories.
pub fn histories_of_points(path: &Path) -> Result<Histories, PipelineError> {
    Ok(Histories {
        traj: read_points(path)?,
        unit: "px",
        axes: 2,
        variances: None,
        datum: None,
        calibration: None,
    })
}

/// A reconstruction's trajectories (mm) with their per-frame covariances (given the
/// cameras) and the datum's uncertainty: what `dynamics::analysis` takes in.
pub fn histories(recon: &Reconstruction) -> Histories {
    Histories {
        traj: recon.trajectories.clone(),
        unit: "mm",
        axes: 3,
        variances: Some(
            recon
                .covariances
                .iter()
                .map(|c| c.map(|c| [0, 1, 2].map(|a| c.given_cameras[(a, a)])))
                .collect(),
        ),
        datum: recon.summary.datum,
        calibration: recon
            .calibration
            .as_ref()
            .and_then(|f| f.sensitivities().ok()),
    }
}
