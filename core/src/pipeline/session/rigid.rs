//! The 6-DOF motion of a rigid body as part of a session: after the reconstruction,
//! the chosen markers' trajectories (with their covariances) through
//! [`crate::dynamics::rigid::rigid_motion`], written as `sixdof.csv`. The workbench's
//! Motion tab and `oscilens process` show the same motion.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::dynamics::rigid::{
    RigidMotion, RigidOptions, RigidReference, rigid_motion, write_sixdof,
};

/// A session's rigid body.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct RigidSettings {
    /// The markers on the body (three or more); empty: every marker.
    pub markers: Vec<usize>,
    /// The pose the motion is measured from: `first`, `mean` or `frame:N`.
    pub reference: RigidReference,
    /// Leave out a marker whose residual exceeds this many robust σ of its frame's
    /// (0: keep every marker).
    pub reject_sigmas: f64,
}

impl Default for RigidSettings {
    /// Every marker, from the first frame, markers left out above 5 σ.
    fn default() -> Self {
        Self {
            markers: Vec::new(),
            reference: RigidReference::First,
            reject_sigmas: 5.0,
        }
    }
}

/// The body's motion from `reconstruction`, written to `results/sixdof.csv` when
/// given; why it cannot be found is the inner error (the reconstruction stands).
pub fn rigid_into(
    reconstruction: &crate::pipeline::Reconstruction,
    settings: &RigidSettings,
    results: Option<&Path>,
) -> Result<Result<RigidMotion, String>, crate::pipeline::PipelineError> {
    let markers: Vec<usize> = if settings.markers.is_empty() {
        (0..reconstruction.trajectories.markers).collect()
    } else {
        settings.markers.clone()
    };
    let covariances: Vec<_> = reconstruction
        .covariances
        .iter()
        .map(|c| c.map(|c| c.full))
        .collect();
    let options = RigidOptions {
        reference: settings.reference,
        reject_sigmas: (settings.reject_sigmas > 0.0).then_some(settings.reject_sigmas),
    };
    let motion = match rigid_motion(
        &reconstruction.trajectories,
        Some(&covariances),
        &markers,
        options,
    ) {
        Ok(m) => m,
        Err(e) => return Ok(Err(format!("rigid body: {e}"))),
    };
    if let Some(dir) = results {
        let path = dir.join("sixdof.csv");
        write_sixdof(&path, &motion).map_err(|source| crate::pipeline::PipelineError::Io {
            path: path.display().to_string(),
            source,
        })?;
    }
    Ok(Ok(motion))
}
