//! `oscilens dynamics`: the vibration report of a trajectories (or points) file.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use oscilens_core::dynamics::analysis::{
    BandPass, DynamicsResult, DynamicsSettings, ReferenceSensor,
};
use oscilens_core::pipeline::dynamics::{
    analyse_and_report, histories_from_files, histories_of_points,
};
use oscilens_core::rig::{BeamSpan, Rig};

use super::numbers::{BandText, band_hz, numbers};

#[derive(Debug, clap::Args)]
pub(crate) struct DynamicsArgs {
    /// 3-D trajectories (frame,t_s,marker,x_mm,y_mm,z_mm); covariance.csv and
    /// summary.json beside it give the error bars when they are there.
    #[arg(long, required_unless_present = "points", conflicts_with = "points")]
    trajectories: Option<PathBuf>,
    /// 2-D keypoint tracks of `track points` (px) instead.
    #[arg(long)]
    points: Option<PathBuf>,
    /// Output folder.
    #[arg(long)]
    out: PathBuf,
    /// The rig: the marker count, the beam of its grid, and (for positions
    /// triangulated with it) its calibration's covariance, for the amplitudes' σ.
    #[arg(long)]
    rig: Option<PathBuf>,
    /// The excitation frequency (Hz); found from the spectra when absent.
    #[arg(long)]
    freq_hz: Option<f64>,
    /// Window of the amplitude spectra: flattop, hann or rect.
    #[arg(long, default_value = "flattop")]
    window: String,
    /// Trend taken off before the spectra: mean, linear or none.
    #[arg(long, default_value = "mean")]
    detrend: String,
    /// Zero-phase Butterworth band-pass LO:HI (Hz) applied first; 0:HI is a low-pass.
    #[arg(long)]
    bandpass: Option<String>,
    /// Order of the band-pass.
    #[arg(long, default_value_t = 4)]
    order: usize,
    /// How the amplitudes are estimated: sine-fit, whole-cycles or peak-to-peak.
    #[arg(long, default_value = "sine-fit")]
    amplitude: String,
    /// Clamped-free modes tried in the mode fit (1–5).
    #[arg(long, default_value_t = 3)]
    modes: usize,
    /// The marker whose phase signs the shapes (default: the largest moving).
    #[arg(long)]
    phase_marker: Option<usize>,
    /// The beam: CLAMP_X:LENGTH along the first axis, in the histories' unit (default:
    /// the rig grid's beam).
    #[arg(long)]
    beam: Option<String>,
    /// A reference sensor's history (CSV t_s,<name>_<unit>, unit m, mm, um, nm or px).
    #[arg(long, requires_all = ["reference_marker", "reference_axis"])]
    reference: Option<PathBuf>,
    /// The marker the reference measured.
    #[arg(long)]
    reference_marker: Option<usize>,
    /// The axis the reference measured: x, y, z (u, v for points).
    #[arg(long)]
    reference_axis: Option<String>,
    /// The largest clock offset looked for (ms); default 0.4 of the vibration's period.
    #[arg(long)]
    max_offset_ms: Option<f64>,
    /// A table of reference amplitudes per marker (CSV marker,axis,amp_<unit>), e.g. a
    /// scanning vibrometer's.
    #[arg(long)]
    reference_amplitudes: Option<PathBuf>,
}

/// The band-pass of `--bandpass LO:HI` (Hz) and its order.
pub(crate) fn parse_bandpass(text: &str, order: usize) -> anyhow::Result<BandPass> {
    let (lo_hz, hi_hz) = match band_hz(text) {
        Ok(band) => band,
        Err(BandText::NotTwoNumbers) => {
            bail!("--bandpass: expected two numbers A:B, found {text:?}")
        }
        Err(BandText::Order) => bail!("--bandpass {text}: needs 0 ≤ LO < HI (Hz)"),
    };
    Ok(BandPass {
        lo_hz,
        hi_hz,
        order,
    })
}

impl DynamicsArgs {
    fn settings(&self) -> anyhow::Result<DynamicsSettings> {
        let bandpass = match &self.bandpass {
            Some(text) => Some(parse_bandpass(text, self.order)?),
            None => None,
        };
        let beam = match &self.beam {
            Some(text) => {
                let [clamp_x_mm, length_mm] = numbers::<2>(text, ':')
                    .with_context(|| format!("--beam: expected two numbers A:B, found {text:?}"))?;
                if length_mm <= 0.0 {
                    bail!("--beam {text}: the length must be positive");
                }
                Some(BeamSpan::along_x(clamp_x_mm, length_mm))
            }
            None => None,
        };
        if let Some(f) = self.freq_hz
            && !(f > 0.0 && f.is_finite())
        {
            bail!("--freq-hz must be a positive number of hertz, found {f}");
        }
        if !(1..=5).contains(&self.modes) {
            bail!("--modes must be 1 to 5, found {}", self.modes);
        }
        let reference = match &self.reference {
            Some(file) => Some(ReferenceSensor {
                file: file.clone(),
                marker: self.reference_marker.context("--reference-marker")?,
                axis: self.reference_axis.clone().context("--reference-axis")?,
                max_offset_s: self.max_offset_ms.map(|ms| ms * 1e-3),
            }),
            None => None,
        };
        Ok(DynamicsSettings {
            freq_hz: self.freq_hz,
            search_hz: None,
            window: self
                .window
                .parse()
                .map_err(anyhow::Error::msg)
                .context("--window")?,
            detrend: self
                .detrend
                .parse()
                .map_err(anyhow::Error::msg)
                .context("--detrend")?,
            bandpass,
            amplitude: self
                .amplitude
                .parse()
                .map_err(anyhow::Error::msg)
                .context("--amplitude")?,
            modes: self.modes,
            phase_marker: self.phase_marker,
            beam,
            reference,
            reference_amplitudes: self.reference_amplitudes.clone(),
        })
    }
}

pub(crate) fn run(a: DynamicsArgs) -> anyhow::Result<()> {
    let settings = a.settings()?;
    let rig = a.rig.as_deref().map(Rig::read).transpose()?;
    let (histories, input) = match (&a.points, &a.trajectories) {
        (Some(points), _) => (histories_of_points(points)?, points.as_path()),
        (None, Some(path)) => (histories_from_files(path, rig.as_ref())?, path.as_path()),
        (None, None) => unreachable!("clap requires one of the two"),
    };
    let mut inputs: Vec<(&str, &Path)> = vec![("histories", input)];
    if let Some(rig) = &a.rig {
        inputs.push(("rig", rig.as_path()));
    }
    if let Some(r) = &a.reference {
        inputs.push(("reference", r.as_path()));
    }
    if let Some(r) = &a.reference_amplitudes {
        inputs.push(("reference_amplitudes", r.as_path()));
    }
    let beam = rig.as_ref().and_then(|r| r.grid.beam);
    let outcome = analyse_and_report(&histories, &settings, beam, Some(&a.out), &inputs)?;
    let result = outcome.result;
    print!("{}", report_text(&result));
    println!("report in {}", a.out.display());
    Ok(())
}

/// The lines the CLI prints about a result.
pub(crate) fn report_text(result: &DynamicsResult) -> String {
    let u = result.unit;
    let mut out = format!(
        "excitation frequency {:.4} Hz ({}), {} series at {:.3} frames/s\n",
        result.freq_hz,
        if result.freq_estimated {
            "found"
        } else {
            "given"
        },
        result.harmonics.len(),
        result.fs_hz
    );
    if let Some(h) = result
        .harmonics
        .iter()
        .max_by(|a, b| a.harmonic.amplitude.total_cmp(&b.harmonic.amplitude))
    {
        out += &format!(
            "largest amplitude: marker {} {} {:.5} ± {:.5} {u} (1σ)\n",
            h.marker,
            result.axis_names[h.axis],
            h.harmonic.amplitude,
            h.amp_std()
        );
    }
    let main = result.main_axis();
    if let Some(m) = result.modes.iter().find(|m| m.axis == main) {
        out += &format!(
            "shape {}: mode {} fitted, MAC {:.6}, residual {:.5} {u}\n",
            result.axis_names[main], m.fit.mode, m.fit.mac, m.fit.residual_rms
        );
    }
    if let Some(r) = &result.reference {
        let c = &r.comparison;
        out += &format!(
            "against {}: offset {:.4} ms, RMSE {:.5} {u}, NRMSE {:.3} %, largest error {:.5} {u}\n",
            r.sensor.file.display(),
            1e3 * c.offset_s,
            c.rmse,
            100.0 * c.nrmse,
            c.max_error
        );
    }
    if let Some(t) = &result.amplitude_reference {
        out += &format!(
            "against the amplitudes of {}: {} markers, RMS difference {:.5} {u}, largest {:.5} {u}\n",
            t.file.display(),
            t.rows.len(),
            t.rms_difference,
            t.max_difference
        );
    }
    if !result.left_out.is_empty() {
        out += &format!("left out ({}):\n", result.left_out.len());
        for why in result.left_out.iter().take(10) {
            out += &format!("  {why}\n");
        }
    }
    out
}
