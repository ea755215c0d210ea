//! The dynamics' files, headers with units (`<unit>` is mm, or px for image tracks):
//!
//! - `spectra.csv`: `marker,axis,freq_hz,amp_<unit>` — single-sided amplitude spectra;
//! - `psd.csv`: `marker,axis,freq_hz,psd_<unit>2_per_hz` — Welch PSDs;
//! - `shapes.csv`: `marker,x_<unit>,y_<unit>,axis,freq_hz,amp_<unit>,phase_deg,
//!   amp_std_<unit>,signed_amp_<unit>,amp_std_noise_<unit>,amp_std_datum_<unit>,
//!   amp_std_calibration_<unit>` — amp half the peak-to-peak, phase of a cosine, x and
//!   y the marker's mean position, amp_std the three σ's root sum of squares;
//! - `modes.csv`: `axis,freq_hz,mode,scale_<unit>,mac,residual_<unit>` (none fitted: a
//!   `# no mode fitted: …` line under the header says why);
//! - `comparison.csv` (with a reference): `t_s,camera_<unit>,reference_<unit>,
//!   error_<unit>` on the camera's times, means off, the reference aligned;
//! - `amplitude_comparison.csv` (with a reference table): `marker,axis,camera_amp_<unit>,
//!   camera_amp_std_<unit>,reference_amp_<unit>,difference_<unit>`;
//! - `filtered.csv`: the histories after the filter, as `trajectories.csv`;
//! - `summary.json` gains `dynamics`: the frequency, the largest amplitudes, the mode
//!   fits, the comparison's figures, every setting, the inputs' SHA-256 and the
//!   software version (the file is created when there is none).

use std::io::{Read, Write};
use std::path::Path;

use serde_json::{Value, json};

use super::ReportError;
use super::analysis::DynamicsResult;
use super::spectrum::Spectrum;
use crate::report::{AtomicFile, write_atomic};

fn io_error(path: &Path, source: std::io::Error) -> ReportError {
    ReportError::Io {
        path: path.display().to_string(),
        source,
    }
}

/// Writes `rows` under `header` into `path` atomically.
fn write_csv(
    path: &Path,
    header: &str,
    rows: impl FnOnce(&mut AtomicFile) -> std::io::Result<()>,
) -> Result<(), ReportError> {
    let io = |e| io_error(path, e);
    let mut file = AtomicFile::create(path).map_err(io)?;
    writeln!(file, "{header}").map_err(io)?;
    rows(&mut file).map_err(io)?;
    file.commit().map_err(io)
}

/// The SHA-256 of a file, in hex.
pub fn sha256_file(path: &Path) -> Result<String, ReportError> {
    use sha2::Digest;
    let mut file = std::fs::File::open(path).map_err(|e| io_error(path, e))?;
    let mut hasher = sha2::Sha256::new();
    let mut buffer = vec![0u8; 1 << 16];
    loop {
        let n = file.read(&mut buffer).map_err(|e| io_error(path, e))?;
        if n == 0 {
            break;
        }
        hasher.update(&buffer[..n]);
    }
    Ok(hasher
        .finalize()
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect())
}

/// Writes the dynamics' files into `dir`; `inputs` are (role, file) pairs whose
/// SHA-256 the summary records.
pub fn write_dynamics(
    result: &DynamicsResult,
    inputs: &[(&str, &Path)],
    dir: &Path,
) -> Result<(), ReportError> {
    std::fs::create_dir_all(dir).map_err(|e| io_error(dir, e))?;
    let u = result.unit;
    let axis = |a: usize| result.axis_names[a];
    let spectra = |name: &str, column: String, list: &[(usize, usize, Spectrum)]| {
        write_csv(
            &dir.join(name),
            &format!("marker,axis,freq_hz,{column}"),
            |f| {
                for (j, a, s) in list {
                    for (fr, v) in s.freq_hz.iter().zip(&s.values) {
                        writeln!(f, "{j},{},{fr:.6},{v:.6e}", axis(*a))?;
                    }
                }
                Ok(())
            },
        )
    };
    spectra("spectra.csv", format!("amp_{u}"), &result.spectra)?;
    spectra("psd.csv", format!("psd_{u}2_per_hz"), &result.psd)?;
    write_csv(
        &dir.join("shapes.csv"),
        &format!(
            "marker,x_{u},y_{u},axis,freq_hz,amp_{u},phase_deg,amp_std_{u},signed_amp_{u},amp_std_noise_{u},amp_std_datum_{u},amp_std_calibration_{u}"
        ),
        |f| {
            for h in &result.harmonics {
                let rest = result.rest[h.marker].unwrap_or_default();
                writeln!(
                    f,
                    "{},{:.6},{:.6},{},{:.6},{:.6e},{:.4},{:.3e},{:.6e},{:.3e},{:.3e},{:.3e}",
                    h.marker,
                    rest.x,
                    rest.y,
                    axis(h.axis),
                    h.harmonic.freq_hz,
                    h.harmonic.amplitude,
                    h.harmonic.phase_rad.to_degrees(),
                    h.amp_std(),
                    h.signed_amp,
                    h.amp_std_noise,
                    h.amp_std_datum,
                    h.amp_std_calibration
                )?;
            }
            Ok(())
        },
    )?;
    write_csv(
        &dir.join("modes.csv"),
        &format!("axis,freq_hz,mode,scale_{u},mac,residual_{u}"),
        |f| {
            if result.modes.is_empty() {
                // An empty table says why, on a comment line under its header.
                let why = result
                    .left_out
                    .iter()
                    .find(|l| l.starts_with("mode fits"))
                    .map_or("no axis's shape fits a mode", String::as_str);
                writeln!(f, "# no mode fitted: {why}")?;
            }
            for m in &result.modes {
                writeln!(
                    f,
                    "{},{:.6},{},{:.6e},{:.6},{:.3e}",
                    axis(m.axis),
                    result.freq_hz,
                    m.fit.mode,
                    m.fit.scale,
                    m.fit.mac,
                    m.fit.residual_rms
                )?;
            }
            Ok(())
        },
    )?;
    if let Some(r) = &result.reference {
        write_csv(
            &dir.join("comparison.csv"),
            &format!("t_s,camera_{u},reference_{u},error_{u}"),
            |f| {
                for [t, c, x] in &r.overlay {
                    writeln!(f, "{t:.6},{c:.6e},{x:.6e},{:.6e}", c - x)?;
                }
                Ok(())
            },
        )?;
    }
    if let Some(t) = &result.amplitude_reference {
        write_csv(
            &dir.join("amplitude_comparison.csv"),
            &format!(
                "marker,axis,camera_amp_{u},camera_amp_std_{u},reference_amp_{u},difference_{u}"
            ),
            |f| {
                for r in &t.rows {
                    writeln!(
                        f,
                        "{},{},{:.6e},{:.3e},{:.6e},{:.6e}",
                        r.marker,
                        axis(r.axis),
                        r.camera.0,
                        r.camera.1,
                        r.reference,
                        r.camera.0 - r.reference
                    )?;
                }
                Ok(())
            },
        )?;
    }
    result.filtered.write(&dir.join("filtered.csv"))?;
    let mut hashes = serde_json::Map::new();
    for (role, path) in inputs {
        hashes.insert(
            (*role).to_string(),
            json!({"file": path.display().to_string(), "sha256": sha256_file(path)?}),
        );
    }
    merge_summary(
        &dir.join("summary.json"),
        summary(result, Value::Object(hashes)),
    )
}

/// The `dynamics` object of `summary.json`.
pub fn summary(result: &DynamicsResult, inputs: Value) -> Value {
    let u = result.unit;
    let mut largest: Vec<_> = result.harmonics.iter().collect();
    largest.sort_by(|a, b| b.harmonic.amplitude.total_cmp(&a.harmonic.amplitude));
    largest.truncate(5);
    let largest: Vec<Value> = largest
        .iter()
        .map(|h| {
            json!({
                "marker": h.marker,
                "axis": result.axis_names[h.axis],
                format!("amp_{u}"): h.harmonic.amplitude,
                format!("amp_std_{u}"): h.amp_std(),
                format!("amp_std_noise_{u}"): h.amp_std_noise,
                format!("amp_std_datum_{u}"): h.amp_std_datum,
                format!("amp_std_calibration_{u}"): h.amp_std_calibration,
                "phase_deg": h.harmonic.phase_rad.to_degrees(),
            })
        })
        .collect();
    let modes: Vec<Value> = result
        .modes
        .iter()
        .map(|m| {
            json!({
                "axis": result.axis_names[m.axis],
                "mode": m.fit.mode,
                "mac": m.fit.mac,
                format!("scale_{u}"): m.fit.scale,
            })
        })
        .collect();
    let comparison = result.reference.as_ref().map(|r| {
        let c = &r.comparison;
        json!({
            "file": r.sensor.file.display().to_string(),
            "marker": r.sensor.marker,
            "axis": r.sensor.axis,
            "offset_s": c.offset_s,
            "correlation": c.correlation,
            "samples": c.samples,
            format!("rmse_{u}"): c.rmse,
            "nrmse": c.nrmse,
            format!("max_error_{u}"): c.max_error,
            format!("camera_amp_{u}"): c.harmonics.map(|h| h.0.amplitude),
            format!("reference_amp_{u}"): c.harmonics.map(|h| h.1.amplitude),
            "phase_difference_deg": c.harmonics.map(|h| super::harmonic::wrap(h.0.phase_rad - h.1.phase_rad).to_degrees()),
        })
    });
    let amplitude_comparison = result.amplitude_reference.as_ref().map(|t| {
        json!({
            "file": t.file.display().to_string(),
            "rows": t.rows.len(),
            format!("rms_difference_{u}"): t.rms_difference,
            format!("max_difference_{u}"): t.max_difference,
        })
    });
    json!({
        "unit": u,
        "frame_rate_hz": result.fs_hz,
        "freq_hz": result.freq_hz,
        "freq_estimated": result.freq_estimated,
        "phase_marker": result.phase_marker,
        "largest_amplitudes": largest,
        "modes": modes,
        "beam": result.beam,
        "comparison": comparison,
        "amplitude_comparison": amplitude_comparison,
        "left_out": result.left_out,
        "settings": result.settings,
        "inputs": inputs,
        "software": format!("oscilens {}", env!("CARGO_PKG_VERSION")),
    })
}

/// Records in `dir`'s `summary.json` why the dynamics did not run (`dynamics.not_run`).
pub fn write_not_run(dir: &Path, why: &str) -> Result<(), ReportError> {
    merge_summary(
        &dir.join("summary.json"),
        json!({"not_run": why, "software": format!("oscilens {}", env!("CARGO_PKG_VERSION"))}),
    )
}

/// Sets `summary.json`'s `dynamics` to `dynamics`, keeping what else it holds.
fn merge_summary(path: &Path, dynamics: Value) -> Result<(), ReportError> {
    let mut root = match std::fs::read_to_string(path) {
        Ok(text) => serde_json::from_str::<Value>(&text)
            .ok()
            .filter(Value::is_object)
            .ok_or_else(|| {
                let what =
                    "is not a JSON object; it is left as it is, move it away to write the report";
                io_error(
                    path,
                    std::io::Error::new(std::io::ErrorKind::InvalidData, what),
                )
            })?,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => json!({}),
        Err(e) => return Err(io_error(path, e)),
    };
    root["dynamics"] = dynamics;
    let text = serde_json::to_string_pretty(&root).expect("JSON serialises");
    write_atomic(path, text.as_bytes()).map_err(|e| io_error(path, e))
}

/// Writes the whole dynamics report into `dir`: the CSV files and the summary, the
/// figures (PNG) and `report.uff`; returns the figures drawn.
pub fn write_report(
    result: &DynamicsResult,
    inputs: &[(&str, &Path)],
    dir: &Path,
) -> Result<Vec<super::figures::Figure>, ReportError> {
    std::fs::create_dir_all(dir).map_err(|e| io_error(dir, e))?;
    // The three kinds of file are independent: written side by side.
    let ((files, figures), uff) = rayon::join(
        || {
            rayon::join(
                || write_dynamics(result, inputs, dir),
                || super::figures::write_figures(result, dir),
            )
        },
        || super::uff::write_uff(result, dir),
    );
    files?;
    uff?;
    figures
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_sha256_of_abc_is_the_standards_example() {
        let path = std::env::temp_dir().join(format!("oscilens-sha-{}", std::process::id()));
        std::fs::write(&path, b"abc").unwrap();
        // FIPS 180-2, appendix B.1.
        assert_eq!(
            sha256_file(&path).unwrap(),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
    }
}
