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
/// where the positions can be ([`Trajectories::read_in`]).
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
    let datum = match beside("summary.json") {
        Some(p) => read_datum(&p)?,
        None => None,
    };
    Ok(Histories {
        traj,
        unit: "mm",
        axes: 3,
        variances,
        datum,
    })
}

/// The 2-D tracks (px) of a points file (`track points`), as histories.
pub fn histories_of_points(path: &Path) -> Result<Histories, PipelineError> {
    Ok(Histories {
        traj: read_points(path)?,
        unit: "px",
        axes: 2,
        variances: None,
        datum: None,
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
    }
}
