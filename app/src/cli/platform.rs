//! `oscilens platform`: a moving platform with two stereo pairs — the ROI pair's
//! trajectories carried into the global frame that the REF pair's stationary
//! reference points fix, frame by frame, with the platform's own motion
//! (`core::dynamics::platform`).

use std::path::PathBuf;

use anyhow::{Context, bail};
use nalgebra::Vector3;
use oscilens_core::dynamics::band_motion::{BandAnalysis, band_motion};
use oscilens_core::dynamics::platform::{
    PairTransform, calibration_frames, compensate, pair_transform, write_platform,
};
use oscilens_core::pipeline::files::read_targets;
use oscilens_core::tracks::Trajectories;

#[derive(Debug, clap::Args)]
pub(crate) struct PlatformArgs {
    /// trajectories.csv of the structure's points in the ROI pair's frame (mm).
    #[arg(long)]
    roi: PathBuf,
    /// trajectories.csv of the stationary reference points in the REF pair's frame (mm).
    #[arg(long)]
    reference: PathBuf,
    /// pair.json: the ROI → REF transform, from an earlier run's calibration.
    #[arg(long, required_unless_present = "target", conflicts_with = "target")]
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
    /// calibrated here.
    #[arg(long)]
    out: PathBuf,
}

/// The groups from "A/B", or the default halves of `n` reference points.
fn groups(text: Option<&str>, n: usize) -> anyhow::Result<(Vec<usize>, Vec<usize>)> {
    let Some(text) = text else {
        return Ok(((0..n.div_ceil(2)).collect(), (n / 2..n).collect()));
    };
    let (a, b) = text
        .split_once('/')
        .with_context(|| format!("--groups {text}: expected two lists A/B, e.g. 0,1,2/2,3,4"))?;
    let (a, b) = (
        super::rigid::parse_markers(a)?,
        super::rigid::parse_markers(b)?,
    );
    if let Some(k) = a.iter().chain(&b).find(|&&k| k >= n) {
        bail!(
            "--groups {text}: reference point {k} is not among the {n} of the reference trajectories"
        );
    }
    if a.is_empty() || b.is_empty() {
        bail!("--groups {text}: each group needs at least one reference point");
    }
    Ok((a, b))
}

/// Writes psd.csv: `freq_hz` and each point's PSD along its direction of largest
/// motion (`marker<j>_mm2_per_hz`).
fn write_psd(path: &std::path::Path, banded: &BandAnalysis) -> anyhow::Result<()> {
    use std::fmt::Write as _;
    let mut text = String::from("freq_hz");
    for m in &banded.motions {
        let _ = write!(text, ",marker{}_mm2_per_hz", m.marker);
    }
    text.push('\n');
    if let Some(first) = banded.motions.first() {
        for (k, f) in first.psd.freq_hz.iter().enumerate() {
            let _ = write!(text, "{f:.6}");
            for m in &banded.motions {
                let _ = write!(
                    text,
                    ",{:.6e}",
                    m.psd.values.get(k).copied().unwrap_or(f64::NAN)
                );
            }
            text.push('\n');
        }
    }
    oscilens_core::report::write_atomic(path, text.as_bytes())
        .with_context(|| path.display().to_string())
}

/// RMS about the mean per axis of marker `j` (mm).
fn spread(t: &Trajectories, j: usize) -> [f64; 3] {
    let seen: Vec<Vector3<f64>> = (0..t.frames()).filter_map(|f| t.get(f, j)).collect();
    let n = seen.len().max(1) as f64;
    let mean = seen.iter().sum::<Vector3<f64>>() / n;
    [0, 1, 2].map(|a| (seen.iter().map(|p| (p[a] - mean[a]).powi(2)).sum::<f64>() / n).sqrt())
}

pub(crate) fn run(a: PlatformArgs) -> anyhow::Result<()> {
    let roi = Trajectories::read_all(&a.roi)?;
    let reference = Trajectories::read_all(&a.reference)?;
    if reference.markers < 3 {
        bail!(
            "{}: {} reference points; the global frame needs three or more",
            a.reference.display(),
            reference.markers
        );
    }
    oscilens_core::pipeline::files::ensure_dir(&a.out)?;
    let pair: PairTransform = match (&a.pair, &a.target) {
        (Some(p), _) => {
            let text = std::fs::read_to_string(p).with_context(|| p.display().to_string())?;
            serde_json::from_str(&text).with_context(|| format!("{}: a pair.json", p.display()))?
        }
        (None, Some(t)) => {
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
            let path = a.out.join("pair.json");
            std::fs::write(&path, serde_json::to_string_pretty(&pair)?)
                .with_context(|| path.display().to_string())?;
            pair
        }
        (None, None) => bail!("--pair pair.json or --target with the calibration's trajectories"),
    };
    let (first, second) = groups(a.groups.as_deref(), reference.markers)?;
    let compensated = compensate(&roi, &reference, &pair, (&first, &second))?;
    compensated
        .trajectories
        .write(&a.out.join("trajectories.csv"))?;
    write_platform(&a.out.join("platform_sixdof.csv"), &compensated)
        .with_context(|| a.out.join("platform_sixdof.csv").display().to_string())?;
    let mut in_reference = roi.clone();
    for p in in_reference.positions.iter_mut().flatten() {
        *p = pair.rotation * *p + pair.translation;
    }
    let band = if a.no_bandpass {
        None
    } else {
        Some(super::dynamics::parse_bandpass(&a.bandpass, a.order)?)
    };
    let banded = band_motion(&compensated.trajectories, band).with_context(|| {
        format!(
            "the structure's motion in the band {} (or --no-bandpass)",
            band.map_or("none".into(), |b| format!("{}–{} Hz", b.lo_hz, b.hi_hz))
        )
    })?;
    banded
        .filtered
        .write(&a.out.join("trajectories_banded.csv"))?;
    write_psd(&a.out.join("psd.csv"), &banded)?;
    let markers: Vec<serde_json::Value> = (0..roi.markers)
        .map(|j| {
            let motion = banded.motions.iter().find(|m| m.marker == j);
            serde_json::json!({
                "marker": j,
                "rms_about_mean_mm": spread(&compensated.trajectories, j),
                "uncompensated_rms_about_mean_mm": spread(&in_reference, j),
                "band_rms_mm": motion.map(|m| m.rms_mm),
                "dominant_direction": motion.map(|m| [m.direction.x, m.direction.y, m.direction.z]),
                "along_rms_mm": motion.map(|m| m.along_rms_mm),
                "peaks": motion.map(|m| m.peaks.iter().map(|p| serde_json::json!({
                    "freq_hz": p.freq_hz,
                    "amplitude_mm": p.value,
                })).collect::<Vec<_>>()),
            })
        })
        .collect();
    let posed = compensated.platform.iter().flatten().count();
    let summary = serde_json::json!({
        "frames": compensated.platform.len(),
        "frames_with_a_global_frame": posed,
        "groups": [first, second],
        "bandpass": band.map(|b| serde_json::json!({"lo_hz": b.lo_hz, "hi_hz": b.hi_hz, "order": b.order})),
        "settling_frames": banded.settling_frames,
        "left_out": banded.left_out,
        "pair": pair,
        "markers": markers,
    });
    let path = a.out.join("summary.json");
    std::fs::write(&path, serde_json::to_string_pretty(&summary)?)
        .with_context(|| path.display().to_string())?;
    println!(
        "{} of {} frames compensated (global frame from {} reference points, groups {first:?} / {second:?}); pair-to-pair residual {:.4} mm, σ rotation {:.5}°; wrote {}",
        posed,
        compensated.platform.len(),
        reference.markers,
        pair.residual_mm,
        pair.sigma_rotation_deg,
        a.out.display()
    );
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
    if posed < compensated.platform.len() {
        eprintln!(
            "warning: {} frames lack a reference point (or the points give no frame) and are left out",
            compensated.platform.len() - posed
        );
    }
    Ok(())
}
