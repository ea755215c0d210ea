//! The dynamics of a whole measurement, as the CLI, the session runner and the Results
//! tabs run them: the histories (3-D trajectories in mm or 2-D image tracks in px)
//! filtered if asked, every marker and axis's amplitude spectrum and PSD, the
//! excitation frequency (given, or the strongest common peak), every marker's harmonic
//! there with its error bars (the fit's residual or the per-frame covariance, whichever
//! is larger, and the datum's rotation and scale), the deflection shapes signed by
//! phase, the clamped-free mode fits where the beam is known, and the comparison with
//! a reference sensor.
//!
//! A series (marker and axis) with missing frames keeps them missing in its harmonic;
//! its spectrum fills gaps of up to [`MAX_GAP_FRACTION`] of the record by straight
//! lines, and one with more is left out by name — of the spectra, the harmonics, the
//! largest amplitude, the phase reference, the shapes and every file made from them.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::DynamicsError;
use super::butterworth::{Band, butter};
use super::compare::{CompareError, Comparison, compare};
use super::harmonic::{AmplitudeMethod, Harmonic, estimate};
use super::reference::{
    ReferenceError, ReferenceHistory, read_reference, read_reference_amplitudes,
};
use super::shapes::{ModeFit, excitation_frequency, fit_cantilever_mode, signed_shape};
use super::signal::{Detrend, Window};
use super::spectrum::{Spectrum, amplitude_spectrum, welch};
use super::uncertainty::{calibration_std, datum_std, propagated_std};
use crate::bundle::datum::DatumUncertainty;
use crate::rig::BeamSpan;
use crate::rig::uncertainty::DisplacementSensitivity;
use crate::tracks::Trajectories;

use super::signal::{MAX_GAP_FRACTION, bridge_gaps};

/// Displacement histories to analyse.
#[derive(Debug, Clone)]
pub struct Histories {
    /// Positions per frame and marker: world X, Y, Z (mm), or u, v (px) with z = 0.
    pub traj: Trajectories,
    /// "mm" or "px".
    pub unit: &'static str,
    /// 3 (x, y, z) or 2 (u, v).
    pub axes: usize,
    /// Per position (frame·markers + marker), the variance of each axis from the pixel
    /// noise (the reconstruction's covariance given the cameras, unit²), where known.
    pub variances: Option<Vec<Option<[f64; 3]>>>,
    /// The datum's uncertainty, where the reconstruction gave it.
    pub datum: Option<DatumUncertainty>,
    /// Per marker, how the calibration's uncertainty moves its displacements, where
    /// the rig carries the calibration's covariance.
    pub calibration: Option<Vec<Option<DisplacementSensitivity>>>,
}

impl Histories {
    /// 3-D trajectories (mm), without error bars beyond the fits' own.
    pub fn trajectories(traj: Trajectories) -> Self {
        Self {
            traj,
            unit: "mm",
            axes: 3,
            variances: None,
            datum: None,
            calibration: None,
        }
    }

    /// The name of axis `a` in file columns ("x", "y", "z" or "u", "v").
    pub fn axis_name(&self, a: usize) -> &'static str {
        if self.axes == 2 {
            ["u", "v", "w"][a]
        } else {
            ["x", "y", "z"][a]
        }
    }

    /// The axis named `name`.
    pub fn axis_index(&self, name: &str) -> Option<usize> {
        (0..self.axes).find(|&a| self.axis_name(a) == name)
    }
}

/// A band-pass (or low- or high-pass) Butterworth filter applied forward and backward.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BandPass {
    /// Lower edge (Hz); 0 for a low-pass.
    pub lo_hz: f64,
    /// Upper edge (Hz); at or past the Nyquist frequency for a high-pass.
    pub hi_hz: f64,
    /// Filter order.
    pub order: usize,
}

/// The reference sensor to compare with.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReferenceSensor {
    /// Its CSV file (`t_s,<name>_<unit>`).
    pub file: std::path::PathBuf,
    /// The marker it measured.
    pub marker: usize,
    /// The axis it measured ("x", "y", "z"; "u", "v" for image tracks).
    pub axis: String,
    /// The largest clock offset looked for (s); default 0.4 of the vibration's period.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_offset_s: Option<f64>,
}

/// Every setting of the dynamics (the session file stores them).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct DynamicsSettings {
    /// The excitation frequency (Hz); found from the spectra when absent.
    pub freq_hz: Option<f64>,
    /// Where the excitation frequency is looked for (Hz); default 1 Hz to 0.45 of the
    /// frame rate.
    pub search_hz: Option<[f64; 2]>,
    /// Window of the amplitude spectra.
    pub window: Window,
    /// Trend taken off before the spectra.
    pub detrend: Detrend,
    /// A zero-phase Butterworth filter applied to the histories first.
    pub bandpass: Option<BandPass>,
    /// How the harmonics are estimated.
    pub amplitude: AmplitudeMethod,
    /// Clamped-free modes tried in the mode fit (1–5).
    pub modes: usize,
    /// The marker whose phase signs the shapes; default the largest moving one.
    pub phase_marker: Option<usize>,
    /// The beam the markers sit on, in the histories' unit along their first axis;
    /// default the rig's.
    pub beam: Option<BeamSpan>,
    /// The reference sensor to compare with.
    pub reference: Option<ReferenceSensor>,
    /// A table of reference amplitudes per marker (`marker,axis,amp_<unit>`).
    pub reference_amplitudes: Option<std::path::PathBuf>,
}

impl Default for DynamicsSettings {
    fn default() -> Self {
        Self {
            freq_hz: None,
            search_hz: None,
            window: Window::FlatTop,
            detrend: Detrend::Mean,
            bandpass: None,
            amplitude: AmplitudeMethod::SineFit,
            modes: 3,
            phase_marker: None,
            beam: None,
            reference: None,
            reference_amplitudes: None,
        }
    }
}

/// One marker's harmonic along one axis with its error bars (the histories' unit).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SeriesHarmonic {
    /// Marker index.
    pub marker: usize,
    /// Axis index.
    pub axis: usize,
    /// The harmonic (amplitude, phase, the fit's own σ).
    pub harmonic: Harmonic,
    /// σ of the amplitude from the noise: the larger of the fit residual's and the
    /// per-frame covariance's.
    pub amp_std_noise: f64,
    /// σ of the amplitude from the datum's rotation and scale.
    pub amp_std_datum: f64,
    /// σ of the amplitude from the calibration's parameters.
    pub amp_std_calibration: f64,
    /// The deflection shape's value: the amplitude signed by the phase against the
    /// phase marker's on the same axis.
    pub signed_amp: f64,
}

impl SeriesHarmonic {
    /// The amplitude's total σ.
    pub fn amp_std(&self) -> f64 {
        self.amp_std_noise
            .hypot(self.amp_std_datum)
            .hypot(self.amp_std_calibration)
    }
}

/// A mode fitted to one axis's shape.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisMode {
    /// Axis index.
    pub axis: usize,
    /// The fit.
    pub fit: ModeFit,
}

/// The comparison with the reference sensor.
#[derive(Debug, Clone)]
pub struct ReferenceResult {
    /// The settings it was made with.
    pub sensor: ReferenceSensor,
    /// Axis index.
    pub axis: usize,
    /// The figures.
    pub comparison: Comparison,
    /// The camera's samples compared: times (s), camera and aligned reference, means
    /// off (the histories' unit).
    pub overlay: Vec<[f64; 3]>,
}

/// One marker and axis of a reference amplitude table against the camera's.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AmplitudeRow {
    /// Marker index.
    pub marker: usize,
    /// Axis index.
    pub axis: usize,
    /// The camera's amplitude and its σ (the unit).
    pub camera: (f64, f64),
    /// The reference's amplitude (the unit).
    pub reference: f64,
}

/// The camera's amplitudes against a reference table.
#[derive(Debug, Clone, PartialEq)]
pub struct AmplitudeComparison {
    /// The table's file.
    pub file: std::path::PathBuf,
    /// Every row the camera has a harmonic for.
    pub rows: Vec<AmplitudeRow>,
    /// RMS of camera − reference over the rows (the paper's E_RMS; the unit).
    pub rms_difference: f64,
    /// Largest |camera − reference| (the unit).
    pub max_difference: f64,
}

/// Everything the dynamics found.
#[derive(Debug, Clone)]
pub struct DynamicsResult {
    /// The settings used (the frequency filled in when it was found).
    pub settings: DynamicsSettings,
    /// "mm" or "px".
    pub unit: &'static str,
    /// Axes analysed.
    pub axes: usize,
    /// Axis names.
    pub axis_names: Vec<&'static str>,
    /// Frame rate (Hz).
    pub fs_hz: f64,
    /// Excitation frequency (Hz).
    pub freq_hz: f64,
    /// Whether it was found from the spectra (else given).
    pub freq_estimated: bool,
    /// Marker, axis and amplitude spectrum (the unit) of every series with one.
    pub spectra: Vec<(usize, usize, Spectrum)>,
    /// Marker, axis and Welch PSD (unit²/Hz), same series.
    pub psd: Vec<(usize, usize, Spectrum)>,
    /// Harmonics of every series that has one.
    pub harmonics: Vec<SeriesHarmonic>,
    /// Each marker's mean position (the unit); None for one never seen.
    pub rest: Vec<Option<Vector3<f64>>>,
    /// The marker the shapes are signed against.
    pub phase_marker: usize,
    /// The beam used for the mode fits, if any.
    pub beam: Option<BeamSpan>,
    /// Mode fits per axis.
    pub modes: Vec<AxisMode>,
    /// The comparison with the reference sensor.
    pub reference: Option<ReferenceResult>,
    /// The comparison with a reference amplitude table.
    pub amplitude_reference: Option<AmplitudeComparison>,
    /// The histories after the filter (the input when there is none).
    pub filtered: Trajectories,
    /// What was left out, and why.
    pub left_out: Vec<String>,
}

/// What a deflection shape is plotted along.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ShapeAbscissa {
    /// The distance from the clamp where the beam is known, else the rest positions'
    /// longer horizontal axis (x or y).
    #[default]
    Structure,
    /// A world axis of the rest positions (0 x, 1 y, 2 z).
    Axis(usize),
}

impl DynamicsResult {
    /// Where each marker lies for a shape plotted along `abscissa` (in the histories'
    /// unit; None where a marker has no rest position), and the axis's label with unit.
    pub fn shape_abscissa(&self, abscissa: ShapeAbscissa) -> (Vec<Option<f64>>, String) {
        let u = self.unit;
        let coordinate =
            |a: usize| -> Vec<Option<f64>> { self.rest.iter().map(|r| r.map(|p| p[a])).collect() };
        match (abscissa, self.beam) {
            (ShapeAbscissa::Structure, Some(b)) => (
                self.rest
                    .iter()
                    .map(|r| r.map(|p| b.along_mm(&p)))
                    .collect(),
                format!("distance from the clamp along {} ({u})", b.axis_name()),
            ),
            (ShapeAbscissa::Structure, None) => {
                let spread = |a: usize| crate::stats::spread(coordinate(a).into_iter().flatten());
                let a = if spread(1) > spread(0) { 1 } else { 0 };
                (coordinate(a), format!("{} ({u})", ["x", "y"][a]))
            }
            (ShapeAbscissa::Axis(a), _) => {
                let a = a.min(2);
                (coordinate(a), format!("{} ({u})", ["x", "y", "z"][a]))
            }
        }
    }

    /// The axis whose shape moves most (by the summed squared amplitudes).
    pub fn main_axis(&self) -> usize {
        let energy = |a: usize| {
            self.harmonics
                .iter()
                .filter(|h| h.axis == a)
                .map(|h| h.harmonic.amplitude.powi(2))
                .sum::<f64>()
        };
        (0..self.axes)
            .max_by(|a, b| energy(*a).total_cmp(&energy(*b)))
            .unwrap_or(0)
    }

    /// The harmonic of a marker and axis.
    pub fn harmonic(&self, marker: usize, axis: usize) -> Option<&SeriesHarmonic> {
        self.harmonics
            .iter()
            .find(|h| h.marker == marker && h.axis == axis)
    }
}

/// Why the dynamics cannot run.
#[derive(Debug, thiserror::Error)]
pub enum AnalysisError {
    /// A signal step failed.
    #[error(transparent)]
    Signal(#[from] DynamicsError),
    /// The frame times are not a constant rate.
    #[error(
        "frame {frame} is at {t_s} s, {off_ms:.3} ms off a constant rate of {fs_hz:.4} frames/s; spectra need evenly spaced frames"
    )]
    UnevenTimes {
        /// Where.
        frame: usize,
        /// Its time (s).
        t_s: f64,
        /// How far off (ms).
        off_ms: f64,
        /// The mean rate (frames/s).
        fs_hz: f64,
    },
    /// A setting is out of range.
    #[error("{0}")]
    Setting(String),
    /// No series could be analysed: an empty result is no result.
    #[error(
        "no series of the {series} ({markers} markers × {axes} axes) could be analysed: each has more than {max_gap_percent:.0} % of its frames missing"
    )]
    NothingAnalysed {
        /// Series looked at.
        series: usize,
        /// Markers.
        markers: usize,
        /// Axes per marker.
        axes: usize,
        /// The gap limit (%).
        max_gap_percent: f64,
    },
    /// The reference file.
    #[error(transparent)]
    Reference(#[from] ReferenceError),
    /// The comparison.
    #[error("comparing with {file}: {source}")]
    Compare {
        /// The reference file.
        file: String,
        /// Cause.
        source: CompareError,
    },
}

/// Runs the dynamics of `histories` with `settings`; `rig_beam` is the rig's beam
/// (used when the settings name none).
pub fn analyse(
    histories: &Histories,
    settings: &DynamicsSettings,
    rig_beam: Option<BeamSpan>,
) -> Result<DynamicsResult, AnalysisError> {
    let traj = &histories.traj;
    let n = traj.frames();
    if n < 16 {
        return Err(DynamicsError::TooShort {
            needed: 16,
            found: n,
        }
        .into());
    }
    let fs = frame_rate(&traj.t_s)?;
    let mut left_out = Vec::new();
    let (filtered, edge) = match settings.bandpass {
        Some(bp) => filter(traj, bp, fs, histories.axes, &mut left_out)?,
        None => (traj.clone(), 0),
    };
    // The harmonics leave out the filter's start-up at both ends.
    let kept = edge..n - edge;
    let nyquist_search = 0.45 * fs;
    let [lo, hi] = settings
        .search_hz
        .or(settings
            .bandpass
            .map(|b| [b.lo_hz.max(1e-3), b.hi_hz.min(nyquist_search)]))
        .unwrap_or([1.0f64.min(0.1 * fs), nyquist_search]);
    let (freq_hz, freq_estimated) = match settings.freq_hz {
        Some(f) => {
            if !(f > 0.0 && f < 0.5 * fs) {
                return Err(AnalysisError::Setting(format!(
                    "the excitation frequency {f} Hz is not between 0 and the Nyquist frequency {:.3} Hz",
                    0.5 * fs
                )));
            }
            (f, false)
        }
        None => (excitation_frequency(&filtered, lo, hi)?, true),
    };

    // Spectra and PSDs of every series that is (nearly) complete, series in parallel
    // (collected in marker and axis order).
    use rayon::prelude::*;
    let segment = super::spectrum::default_segment(n);
    let series: Vec<(usize, usize)> = (0..traj.markers)
        .flat_map(|j| (0..histories.axes).map(move |a| (j, a)))
        .collect();
    type SeriesSpectra = Option<(Spectrum, Spectrum)>;
    let computed: Vec<Result<SeriesSpectra, DynamicsError>> = series
        .par_iter()
        .map(|&(j, a)| {
            let Some(x) = filled_series(&filtered, j, a) else {
                return Ok(None);
            };
            Ok(Some((
                amplitude_spectrum(&x, fs, settings.window, settings.detrend)?,
                welch(&x, fs, Some(segment))?,
            )))
        })
        .collect();
    let mut spectra = Vec::new();
    let mut psd = Vec::new();
    let mut no_spectrum = std::collections::HashSet::new();
    for (&(j, a), c) in series.iter().zip(computed) {
        match c? {
            Some((s, p)) => {
                spectra.push((j, a, s));
                psd.push((j, a, p));
            }
            None => {
                no_spectrum.insert((j, a));
                left_out.push(format!(
                    "marker {j} {}: more than {:.0} % of the frames missing, left out",
                    histories.axis_name(a),
                    100.0 * MAX_GAP_FRACTION
                ));
            }
        }
    }

    if spectra.is_empty() {
        return Err(AnalysisError::NothingAnalysed {
            series: series.len(),
            markers: traj.markers,
            axes: histories.axes,
            max_gap_percent: 100.0 * MAX_GAP_FRACTION,
        });
    }

    // Harmonics with their error bars.
    let rest: Vec<Option<Vector3<f64>>> = (0..traj.markers)
        .map(|j| {
            // From the histories as measured: a band-pass takes the mean position off.
            let seen: Vec<Vector3<f64>> = (0..n).filter_map(|f| traj.get(f, j)).collect();
            (!seen.is_empty()).then(|| seen.iter().sum::<Vector3<f64>>() / seen.len() as f64)
        })
        .collect();
    let fitted: Vec<[Option<(Harmonic, f64)>; 3]> = (0..traj.markers)
        .into_par_iter()
        .map(|j| {
            std::array::from_fn(|a| {
                if a >= histories.axes || no_spectrum.contains(&(j, a)) {
                    return None;
                }
                let (t, x, var): (Vec<f64>, Vec<f64>, Vec<f64>) = kept
                    .clone()
                    .filter_map(|f| {
                        let p = filtered.get(f, j)?;
                        let v = histories
                            .variances
                            .as_ref()
                            .and_then(|v| v[f * traj.markers + j])
                            .map_or(f64::NAN, |v| v[a]);
                        Some((traj.t_s[f], p[a], v))
                    })
                    .fold((vec![], vec![], vec![]), |mut acc, (t, x, v)| {
                        acc.0.push(t);
                        acc.1.push(x);
                        acc.2.push(v);
                        acc
                    });
                let h = estimate(&t, &x, freq_hz, settings.amplitude).ok()?;
                let from_covariance = if var.iter().all(|v| v.is_finite()) {
                    propagated_std(&t, &var, &h).map_or(0.0, |s| s.0)
                } else {
                    0.0
                };
                Some((h, h.amplitude_std.max(from_covariance)))
            })
        })
        .collect();
    let mut harmonics = Vec::new();
    for (j, per_axis) in fitted.iter().enumerate() {
        let datum = histories
            .datum
            .filter(|_| histories.unit == "mm")
            .map(|d| datum_std(&per_axis.map(|p| p.map(|p| p.0)), &d))
            .unwrap_or([0.0; 3]);
        let calibration = histories
            .calibration
            .as_ref()
            .filter(|_| histories.unit == "mm")
            .and_then(|c| c.get(j)?.as_ref())
            .map(|s| calibration_std(&per_axis.map(|p| p.map(|p| p.0)), s))
            .unwrap_or([0.0; 3]);
        for (a, p) in per_axis.iter().enumerate() {
            if let Some((h, noise)) = p {
                harmonics.push(SeriesHarmonic {
                    marker: j,
                    axis: a,
                    harmonic: *h,
                    amp_std_noise: *noise,
                    amp_std_datum: datum[a],
                    amp_std_calibration: calibration[a],
                    signed_amp: h.amplitude,
                });
            } else if a < histories.axes && !no_spectrum.contains(&(j, a)) {
                left_out.push(format!(
                    "marker {j} {}: too few frames for a harmonic at {freq_hz:.4} Hz",
                    histories.axis_name(a)
                ));
            }
        }
    }
    if harmonics.is_empty() {
        return Err(AnalysisError::Setting(
            "no marker has enough frames for a harmonic".into(),
        ));
    }

    // Shapes signed by phase against the phase marker, axis by axis.
    let phase_marker = match settings.phase_marker {
        Some(m) if m < traj.markers => m,
        Some(m) => {
            return Err(AnalysisError::Setting(format!(
                "phase marker {m} is beyond the {} markers",
                traj.markers
            )));
        }
        None => harmonics
            .iter()
            .max_by(|a, b| a.harmonic.amplitude.total_cmp(&b.harmonic.amplitude))
            .map_or(0, |h| h.marker),
    };
    let by_marker: Vec<[Option<Harmonic>; 3]> = fitted
        .iter()
        .map(|axes| axes.map(|p| p.map(|(h, _)| h)))
        .collect();
    let shapes: Vec<Vec<Option<f64>>> = (0..3)
        .map(|a| signed_shape(&by_marker, a, phase_marker))
        .collect();
    for h in &mut harmonics {
        h.signed_amp = shapes[h.axis][h.marker].unwrap_or(h.harmonic.amplitude);
    }
    for a in (0..histories.axes).filter(|&a| by_marker[phase_marker][a].is_none()) {
        left_out.push(format!(
            "shape {}: the phase marker {phase_marker} has no harmonic on this axis, so its shape is not signed (amplitudes only)",
            histories.axis_name(a)
        ));
    }

    // Mode fits where the beam is known.
    // The rig's beam is in mm: it places markers of 3-D histories only.
    let beam = settings
        .beam
        .or(rig_beam.filter(|_| histories.unit == "mm"));
    let mut modes = Vec::new();
    match beam {
        Some(b) => {
            for a in 0..histories.axes {
                let (x, s): (Vec<f64>, Vec<f64>) = harmonics
                    .iter()
                    .filter(|h| h.axis == a)
                    .filter_map(|h| Some((b.along_mm(&rest[h.marker]?), h.signed_amp)))
                    .unzip();
                if let Some(fit) = fit_cantilever_mode(&x, &s, b.length_mm, settings.modes) {
                    modes.push(AxisMode { axis: a, fit });
                }
            }
        }
        None => left_out.push(
            "mode fits: the beam is not known (give the rig's grid a beam, or --beam CLAMP_X:LENGTH)"
                .into(),
        ),
    }

    let reference = match &settings.reference {
        Some(sensor) => Some(compare_reference(
            histories,
            (&filtered, edge),
            settings.bandpass,
            sensor,
            freq_hz,
        )?),
        None => None,
    };
    let amplitude_reference = match &settings.reference_amplitudes {
        Some(file) => Some(compare_amplitudes(histories, &harmonics, file)?),
        None => None,
    };
    let mut settings = settings.clone();
    settings.freq_hz = Some(freq_hz);
    Ok(DynamicsResult {
        settings,
        unit: histories.unit,
        axes: histories.axes,
        axis_names: (0..histories.axes)
            .map(|a| histories.axis_name(a))
            .collect(),
        fs_hz: fs,
        freq_hz,
        freq_estimated,
        spectra,
        psd,
        harmonics,
        rest,
        phase_marker,
        beam,
        modes,
        reference,
        amplitude_reference,
        filtered,
        left_out,
    })
}

/// The mean frame rate (Hz), checking that every frame is within a tenth of a frame
/// of the constant-rate grid.
pub fn frame_rate(t_s: &[f64]) -> Result<f64, AnalysisError> {
    let n = t_s.len();
    let dt = (t_s[n - 1] - t_s[0]) / (n - 1) as f64;
    let fs = 1.0 / dt;
    super::check_positive("the frame rate (Hz)", fs)?;
    for (f, &t) in t_s.iter().enumerate() {
        let off = t - (t_s[0] + f as f64 * dt);
        if !(off.abs() <= 0.1 * dt) {
            return Err(AnalysisError::UnevenTimes {
                frame: f,
                t_s: t,
                off_ms: 1e3 * off,
                fs_hz: fs,
            });
        }
    }
    Ok(fs)
}

/// Marker `j`'s axis `a` over every frame, gaps bridged by straight lines (ends held);
/// None when more than [`MAX_GAP_FRACTION`] of the frames are missing.
fn filled_series(traj: &Trajectories, j: usize, a: usize) -> Option<Vec<f64>> {
    let n = traj.frames();
    let values: Vec<f64> = (0..n)
        .map(|f| traj.get(f, j).map_or(f64::NAN, |p| p[a]))
        .collect();
    let missing = values.iter().filter(|v| v.is_nan()).count();
    if n - missing < 2 || missing as f64 > MAX_GAP_FRACTION * n as f64 {
        return None;
    }
    Some(bridge_gaps(&values))
}

/// The histories (`axes` of them per marker) through the band-pass at `fs` Hz,
/// forward and backward, and the frames at each end its start-up reaches (the impulse
/// response's decay to 1e-3, which forward and backward filtering carries into both
/// ends); a series with gaps is filtered with them bridged and keeps them missing, one
/// with too many is left out (said in `left_out`).
pub fn filter(
    traj: &Trajectories,
    bp: BandPass,
    fs: f64,
    axes: usize,
    left_out: &mut Vec<String>,
) -> Result<(Trajectories, usize), AnalysisError> {
    let nyquist = 0.5 * fs;
    let band = match (bp.lo_hz > 0.0, bp.hi_hz < nyquist) {
        (true, true) => Band::BandPass(bp.lo_hz, bp.hi_hz),
        (true, false) => Band::HighPass(bp.lo_hz),
        (false, true) => Band::LowPass(bp.hi_hz),
        (false, false) => {
            return Err(AnalysisError::Setting(format!(
                "the band {}–{} Hz lets everything through at {fs:.3} frames/s",
                bp.lo_hz, bp.hi_hz
            )));
        }
    };
    let sos = butter(bp.order, band, fs)?;
    let n = traj.frames();
    let edge = sos.settling_samples(FILTER_SETTLED, n);
    if 4 * edge > n {
        return Err(AnalysisError::Setting(format!(
            "the order-{} filter {}–{} Hz takes {edge} frames ({:.3} s) or more to settle at each end of a record of {n}: \
             widen the band or record longer",
            bp.order,
            bp.lo_hz,
            bp.hi_hz,
            edge as f64 / fs
        )));
    }
    if edge > 0 {
        left_out.push(format!(
            "harmonics: the first and last {edge} frames ({:.3} s), where the filter settles",
            edge as f64 / fs
        ));
    }
    let mut out = Trajectories::new(traj.t_s.clone(), traj.markers);
    for j in 0..traj.markers {
        let columns: Vec<Option<Vec<f64>>> = (0..3)
            .map(|a| {
                if a >= axes {
                    return None;
                }
                filled_series(traj, j, a).and_then(|x| sos.filtfilt(&x).ok())
            })
            .collect();
        if columns[..axes].iter().any(Option::is_none) {
            left_out.push(format!(
                "marker {j}: more than {:.0} % of the frames missing, not filtered and left out",
                100.0 * MAX_GAP_FRACTION
            ));
            continue;
        }
        for f in 0..traj.frames() {
            if traj.get(f, j).is_some() {
                let v = |a: usize| columns[a].as_ref().map_or(0.0, |c| c[f]);
                out.set(f, j, Vector3::new(v(0), v(1), v(2)));
            }
        }
    }
    Ok((out, edge))
}

/// The impulse response's share of its peak below which a filter counts as settled.
const FILTER_SETTLED: f64 = 1e-3;

/// The camera's amplitudes against the table in `file`; a row naming a marker or axis
/// the histories do not have is an error, one the camera has no harmonic for is left
/// out of the figures.
fn compare_amplitudes(
    histories: &Histories,
    harmonics: &[SeriesHarmonic],
    file: &std::path::Path,
) -> Result<AmplitudeComparison, AnalysisError> {
    let table = read_reference_amplitudes(file)?;
    let name = file.display().to_string();
    if table.unit != histories.unit {
        return Err(AnalysisError::Setting(format!(
            "{name}: its amplitudes are in {}, the histories in {}",
            table.unit, histories.unit
        )));
    }
    let mut rows = Vec::new();
    for (marker, axis_name, reference) in &table.rows {
        let axis = histories.axis_index(axis_name).ok_or_else(|| {
            AnalysisError::Setting(format!(
                "{name}: axis {axis_name:?} is not one of the histories'"
            ))
        })?;
        if *marker >= histories.traj.markers {
            return Err(AnalysisError::Setting(format!(
                "{name}: marker {marker} is beyond the {} markers",
                histories.traj.markers
            )));
        }
        if let Some(h) = harmonics
            .iter()
            .find(|h| h.marker == *marker && h.axis == axis)
        {
            rows.push(AmplitudeRow {
                marker: *marker,
                axis,
                camera: (h.harmonic.amplitude, h.amp_std()),
                reference: *reference,
            });
        }
    }
    if rows.is_empty() {
        return Err(AnalysisError::Setting(format!(
            "{name}: none of its markers has a harmonic in the histories"
        )));
    }
    let d: Vec<f64> = rows.iter().map(|r| r.camera.0 - r.reference).collect();
    Ok(AmplitudeComparison {
        file: file.to_path_buf(),
        rms_difference: (d.iter().map(|v| v * v).sum::<f64>() / d.len() as f64).sqrt(),
        max_difference: d.iter().fold(0.0, |m, v| m.max(v.abs())),
        rows,
    })
}

/// The comparison of the filtered camera series (its `edge` settling frames at each
/// end left out, gaps bridged) with the reference, which is put through the same
/// band-pass at its own rate when there is one.
fn compare_reference(
    histories: &Histories,
    (filtered, edge): (&Trajectories, usize),
    bandpass: Option<BandPass>,
    sensor: &ReferenceSensor,
    freq_hz: f64,
) -> Result<ReferenceResult, AnalysisError> {
    let file = sensor.file.display().to_string();
    let axis = histories.axis_index(&sensor.axis).ok_or_else(|| {
        AnalysisError::Setting(format!(
            "reference axis {:?}: the histories' axes are {}",
            sensor.axis,
            (0..histories.axes)
                .map(|a| histories.axis_name(a))
                .collect::<Vec<_>>()
                .join(", ")
        ))
    })?;
    if sensor.marker >= filtered.markers {
        return Err(AnalysisError::Setting(format!(
            "reference marker {} is beyond the {} markers",
            sensor.marker, filtered.markers
        )));
    }
    let ReferenceHistory {
        t_s,
        values,
        unit,
        column,
    } = read_reference(&sensor.file)?;
    if unit != histories.unit {
        return Err(AnalysisError::Setting(format!(
            "{file}: its column {column} is in {unit}, the histories in {}",
            histories.unit
        )));
    }
    // Evenly spaced camera samples, as the alignment needs: gaps bridged.
    let n = filtered.frames();
    let bridged = filled_series(filtered, sensor.marker, axis).ok_or_else(|| {
        AnalysisError::Setting(format!(
            "reference marker {} {}: more than {:.0} % of its frames missing to compare",
            sensor.marker,
            sensor.axis,
            100.0 * MAX_GAP_FRACTION
        ))
    })?;
    let cam_t = filtered.t_s[edge..n - edge].to_vec();
    let cam_x = bridged[edge..n - edge].to_vec();
    let (t_s, values) = match bandpass {
        Some(bp) => {
            let fs = frame_rate(&t_s).map_err(|e| {
                AnalysisError::Setting(format!(
                    "{file}: the reference must be filtered like the camera and needs evenly spaced samples: {e}"
                ))
            })?;
            let mut ignored = Vec::new();
            let mut one = Trajectories::new(t_s.clone(), 1);
            for (f, v) in values.iter().enumerate() {
                one.set(f, 0, Vector3::new(*v, 0.0, 0.0));
            }
            let (out, ref_edge) = filter(&one, bp, fs, 1, &mut ignored)?;
            let m = t_s.len();
            let v: Vec<f64> = (ref_edge..m - ref_edge)
                .map(|f| out.get(f, 0).map_or(f64::NAN, |p| p.x))
                .collect();
            (t_s[ref_edge..m - ref_edge].to_vec(), v)
        }
        None => (t_s, values),
    };
    let max_offset = sensor.max_offset_s.unwrap_or(0.4 / freq_hz);
    let comparison = compare((&cam_t, &cam_x), (&t_s, &values), max_offset, Some(freq_hz))
        .map_err(|source| AnalysisError::Compare {
            file: file.clone(),
            source,
        })?;
    let pairs: Vec<(f64, f64, f64)> = cam_t
        .iter()
        .zip(&cam_x)
        .filter_map(|(&t, &x)| {
            crate::sync::interpolate_cubic(&t_s, &values, t + comparison.offset_s)
                .map(|r| (t, x, r))
        })
        .collect();
    let k = pairs.len().max(1) as f64;
    let (mc, mr) = pairs
        .iter()
        .fold((0.0, 0.0), |acc, p| (acc.0 + p.1 / k, acc.1 + p.2 / k));
    Ok(ReferenceResult {
        sensor: sensor.clone(),
        axis,
        comparison,
        overlay: pairs.iter().map(|p| [p.0, p.1 - mc, p.2 - mr]).collect(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn histories_with_no_series_to_analyse_are_an_error() {
        // Two markers at 1000 frames/s, 37 Hz in z, each missing every 10th frame
        // (10 % > the 5 % a series may miss).
        let t: Vec<f64> = (0..200).map(|f| f as f64 / 1000.0).collect();
        let mut traj = Trajectories::new(t.clone(), 2);
        for (f, &ts) in t.iter().enumerate().filter(|(f, _)| f % 10 != 0) {
            for j in 0..2 {
                let z = (2.0 * std::f64::consts::PI * 37.0 * ts).sin();
                traj.set(f, j, Vector3::new(j as f64 * 10.0, 0.0, z));
            }
        }
        let settings = DynamicsSettings {
            freq_hz: Some(37.0),
            ..DynamicsSettings::default()
        };
        let e = analyse(&Histories::trajectories(traj), &settings, None).unwrap_err();
        assert!(
            matches!(e, AnalysisError::NothingAnalysed { series: 6, .. }),
            "{e}"
        );
        assert_eq!(
            e.to_string(),
            "no series of the 6 (2 markers × 3 axes) could be analysed: each has more than 5 % of its frames missing"
        );
    }
}
