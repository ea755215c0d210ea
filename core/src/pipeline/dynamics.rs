//! The dynamics step of a session: a reconstruction's trajectories, their covariances
//! and the datum's uncertainty through `dynamics::analysis`, and the whole report
//! (CSV, figures, UFF, summary) written beside the reconstruction's files.

use std::path::Path;

use super::{PipelineError, Reconstruction};
use crate::dynamics::analysis::{DynamicsResult, DynamicsSettings, Histories, analyse};
use crate::dynamics::figures::{Figure, draw_figures};
use crate::dynamics::files::write_report;
use crate::rig::Rig;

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
    let result = analyse(&histories(recon), settings, rig.grid.beam)?;
    let figures = match out {
        Some(dir) => write_report(&result, inputs, dir)?,
        None => draw_figures(&result)?,
    };
    Ok(DynamicsOutcome { result, figures })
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
