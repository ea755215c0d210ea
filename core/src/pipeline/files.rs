//! Reading the inputs and writing the results of the pipeline steps, so that the CLI
//! and the GUI produce the same files.
//!
//! - synthetic recording: `rig.json`, `tracks2d.csv`, `truth.csv` (+ `truth_rig.json`
//!   with the true camera poses);
//! - reconstruction: `trajectories.csv`, `summary.json` and `covariance.csv` with, per
//!   reconstructed position, the full covariance (`sxx_mm2 … syz_mm2`, absolute
//!   position: cameras and datum included) and the covariance given the cameras
//!   (`dxx_mm2 … dyz_mm2`, the pixel-noise part of a displacement between frames).

use std::io::Write;
use std::path::Path;

use super::{PipelineError, Reconstruction};
use crate::report::{AtomicFile, write_atomic};
use crate::synth::SyntheticRecording;

/// Header of `covariance.csv`.
pub const COVARIANCE_HEADER: &str = "frame,marker,sxx_mm2,syy_mm2,szz_mm2,sxy_mm2,sxz_mm2,syz_mm2,\
dxx_mm2,dyy_mm2,dzz_mm2,dxy_mm2,dxz_mm2,dyz_mm2";

fn io_error(path: &Path, source: std::io::Error) -> PipelineError {
    PipelineError::Io {
        path: path.display().to_string(),
        source,
    }
}

/// Creates `dir` (and parents) if needed.
pub fn ensure_dir(dir: &Path) -> Result<(), PipelineError> {
    std::fs::create_dir_all(dir).map_err(|e| io_error(dir, e))
}

/// Reads the variances given the cameras (`dxx_mm2, dyy_mm2, dzz_mm2`) of
/// `covariance.csv`, per position (frame·markers + marker), for `frames` × `markers`.
pub fn read_variances(
    path: &Path,
    frames: usize,
    markers: usize,
) -> Result<Vec<Option<[f64; 3]>>, PipelineError> {
    Ok(read_covariances(path, frames, markers)?
        .into_iter()
        .map(|c| {
            c.map(|c| {
                let d = c.given_cameras;
                [d[(0, 0)], d[(1, 1)], d[(2, 2)]]
            })
        })
        .collect())
}

/// Reads `covariance.csv`: per position (frame·markers + marker), for `frames` ×
/// `markers`, the full covariance and the one given the cameras (mm²).
pub fn read_covariances(
    path: &Path,
    frames: usize,
    markers: usize,
) -> Result<Vec<Option<crate::bundle::PointCovariance>>, PipelineError> {
    let name = path.display().to_string();
    let invalid = |what: String| PipelineError::Invalid {
        path: name.clone(),
        what,
    };
    let text = crate::text::read_text(path).map_err(|e| io_error(path, e))?;
    let mut lines = text.lines().enumerate();
    match lines.next() {
        Some((_, h)) if h.trim() == COVARIANCE_HEADER => {}
        other => {
            return Err(invalid(format!(
                "the header is {:?}, expected {COVARIANCE_HEADER:?}",
                other.map_or("", |l| l.1)
            )));
        }
    }
    let mut out = vec![None; frames * markers];
    let mut first_line = vec![0usize; frames * markers];
    for (i, line) in lines.filter(|(_, l)| !l.trim().is_empty()) {
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        let bad = || {
            invalid(format!(
                "line {}: expected 14 numbers, found {line:?}",
                i + 1
            ))
        };
        if fields.len() != 14 {
            return Err(bad());
        }
        let (Ok(f), Ok(j)) = (fields[0].parse::<usize>(), fields[1].parse::<usize>()) else {
            return Err(bad());
        };
        if f >= frames || j >= markers {
            return Err(invalid(format!(
                "line {}: frame {f}, marker {j} is beyond the trajectories' {frames} frames × {markers} markers",
                i + 1
            )));
        }
        let mut v = [0.0; 12];
        for (a, field) in fields[2..].iter().enumerate() {
            v[a] = field
                .parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(bad)?;
        }
        // xx, yy, zz, xy, xz, yz.
        let matrix = |m: &[f64]| {
            nalgebra::Matrix3::new(m[0], m[3], m[4], m[3], m[1], m[5], m[4], m[5], m[2])
        };
        if v[..3].iter().chain(&v[6..9]).any(|x| *x < 0.0) {
            return Err(invalid(format!(
                "line {}: a negative variance in {line:?}",
                i + 1
            )));
        }
        if let Some(x) = v.iter().find(|x| !(x.abs() <= MAX_VARIANCE_MM2)) {
            return Err(invalid(format!(
                "line {}: {} mm² is beyond the {MAX_VARIANCE_MM2:e} mm² (σ 10 km) of any position",
                i + 1,
                crate::text::shown(*x)
            )));
        }
        for (m, which) in [(&v[..6], "s"), (&v[6..], "d")] {
            if let Some((a, b)) = not_positive_semidefinite(m) {
                return Err(invalid(format!(
                    "line {}: {which}{a}{b}_mm2 is larger than √({which}{a}{a}·{which}{b}{b}): no covariance is",
                    i + 1
                )));
            }
        }
        let k = f * markers + j;
        if first_line[k] != 0 {
            return Err(invalid(format!(
                "line {}: frame {f}, marker {j} is given twice: on line {} and here",
                i + 1,
                first_line[k]
            )));
        }
        first_line[k] = i + 1;
        out[k] = Some(crate::bundle::PointCovariance {
            full: matrix(&v[..6]),
            given_cameras: matrix(&v[6..]),
        });
    }
    Ok(out)
}

/// Largest variance read from `covariance.csv` (mm²): that of a σ of 10 km.
const MAX_VARIANCE_MM2: f64 = crate::rig::MAX_COORDINATE_MM * crate::rig::MAX_COORDINATE_MM;

/// The first pair of axes (names x, y, z) whose covariance (xx, yy, zz, xy, xz, yz)
/// is beyond the Cauchy–Schwarz bound √(σ²_a σ²_b), with a part in 10⁶ for rounding
/// (the file writes 7 digits).
fn not_positive_semidefinite(m: &[f64]) -> Option<(char, char)> {
    [
        (3, 0, 1, ('x', 'y')),
        (4, 0, 2, ('x', 'z')),
        (5, 1, 2, ('y', 'z')),
    ]
    .into_iter()
    .find(|&(c, a, b, _)| m[c].abs() > (m[a] * m[b]).sqrt() * (1.0 + 1e-6))
    .map(|(.., names)| names)
}

/// Header of `targets.csv`: targets' positions on a rigid body, in its own frame.
pub const TARGETS_HEADER: &str = "marker,x_mm,y_mm,z_mm";

/// Reads `targets.csv` (`marker,x_mm,y_mm,z_mm`): each target's marker number and its
/// position on the body (mm), in the file's order; a marker twice is an error.
pub fn read_targets(path: &Path) -> Result<Vec<(usize, nalgebra::Vector3<f64>)>, PipelineError> {
    let invalid = |what: String| PipelineError::Invalid {
        path: path.display().to_string(),
        what,
    };
    let text = crate::text::read_text(path).map_err(|e| io_error(path, e))?;
    let mut lines = text.lines().enumerate();
    match lines.next() {
        Some((_, h)) if h.trim() == TARGETS_HEADER => {}
        other => {
            return Err(invalid(format!(
                "the header is {:?}, expected {TARGETS_HEADER:?}",
                other.map_or("", |l| l.1)
            )));
        }
    }
    let mut out: Vec<(usize, nalgebra::Vector3<f64>, usize)> = Vec::new();
    for (i, line) in lines.filter(|(_, l)| !l.trim().is_empty()) {
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        let bad = || {
            invalid(format!(
                "line {}: expected a marker number and three coordinates in mm, found {line:?}",
                i + 1
            ))
        };
        if fields.len() != 4 {
            return Err(bad());
        }
        let marker = fields[0].parse::<usize>().map_err(|_| bad())?;
        let mut v = [0.0; 3];
        for (a, f) in fields[1..].iter().enumerate() {
            v[a] = f
                .parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(bad)?;
        }
        if let Some(x) = v
            .iter()
            .find(|x| !(x.abs() <= crate::rig::MAX_COORDINATE_MM))
        {
            return Err(invalid(format!(
                "line {}: {} mm is beyond ±{:e} mm (10 km): no target is that far",
                i + 1,
                crate::text::shown(*x),
                crate::rig::MAX_COORDINATE_MM
            )));
        }
        if let Some((_, _, first)) = out.iter().find(|(m, ..)| *m == marker) {
            return Err(invalid(format!(
                "line {}: marker {marker} is given twice: on line {first} and here",
                i + 1
            )));
        }
        out.push((marker, nalgebra::Vector3::from(v), i + 1));
    }
    Ok(out.into_iter().map(|(m, p, _)| (m, p)).collect())
}

/// The datum's uncertainty that `summary.json` records (`datum`); None when it has
/// none.
pub fn read_datum(path: &Path) -> Result<Option<super::DatumUncertainty>, PipelineError> {
    let text = crate::text::read_text(path).map_err(|e| io_error(path, e))?;
    let invalid = |what: String| PipelineError::Invalid {
        path: path.display().to_string(),
        what,
    };
    let root: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| invalid(format!("not JSON: {e}")))?;
    match root.get("datum") {
        None | Some(serde_json::Value::Null) => Ok(None),
        Some(d) => serde_json::from_value(d.clone())
            .map(Some)
            .map_err(|e| invalid(format!("datum: {e}"))),
    }
}

/// Writes a synthetic recording into `dir`.
pub fn write_synthetic(rec: &SyntheticRecording, dir: &Path) -> Result<(), PipelineError> {
    ensure_dir(dir)?;
    rec.rig.write(&dir.join("rig.json"))?;
    rec.true_rig.write(&dir.join("truth_rig.json"))?;
    rec.tracks.write(&dir.join("tracks2d.csv"), &rec.rig)?;
    rec.truth.write(&dir.join("truth.csv"))?;
    Ok(())
}

/// Writes `covariance.csv`: a row per position with a covariance, indexed frame·markers +
/// marker.
pub fn write_covariances(
    path: &Path,
    covariances: &[Option<crate::bundle::PointCovariance>],
    markers: usize,
) -> Result<(), PipelineError> {
    let io = |e| io_error(path, e);
    let mut file = AtomicFile::create(path).map_err(io)?;
    writeln!(file, "{COVARIANCE_HEADER}").map_err(io)?;
    for (i, c) in covariances.iter().enumerate() {
        if let Some(c) = c {
            write!(file, "{},{}", i / markers, i % markers).map_err(io)?;
            for m in [&c.full, &c.given_cameras] {
                for (r, k) in [(0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)] {
                    write!(file, ",{:.6e}", m[(r, k)]).map_err(io)?;
                }
            }
            writeln!(file).map_err(io)?;
        }
    }
    file.commit().map_err(io)
}

/// Writes a reconstruction into `dir`.
pub fn write_reconstruction(recon: &Reconstruction, dir: &Path) -> Result<(), PipelineError> {
    ensure_dir(dir)?;
    recon.trajectories.write(&dir.join("trajectories.csv"))?;
    write_covariances(
        &dir.join("covariance.csv"),
        &recon.covariances,
        recon.trajectories.markers,
    )?;
    if let Some(sensitivity) = &recon.calibration {
        let path = dir.join(CALIBRATION_SENSITIVITY_FILE);
        let text = serde_json::to_string_pretty(sensitivity).expect("sensitivities serialise");
        write_atomic(&path, text.as_bytes()).map_err(|e| io_error(&path, e))?;
    }
    let summary_path = dir.join("summary.json");
    let text = serde_json::to_string_pretty(&recon.summary).expect("summary serialises");
    write_atomic(&summary_path, text.as_bytes()).map_err(|e| io_error(&summary_path, e))
}

/// The file beside a reconstruction's trajectories with each marker's sensitivity to
/// the calibration ([`crate::rig::uncertainty::SensitivityFile`]).
pub const CALIBRATION_SENSITIVITY_FILE: &str = "calibration_sensitivity.json";

/// The sensitivities of a `calibration_sensitivity.json`; an error naming the file
/// when it is not one.
pub fn read_calibration_sensitivity(
    path: &Path,
) -> Result<Vec<Option<crate::rig::uncertainty::DisplacementSensitivity>>, PipelineError> {
    let text = crate::text::read_text(path).map_err(|e| io_error(path, e))?;
    let bad = |what: String| PipelineError::Session {
        what: format!(
            "{}: not a calibration sensitivity file: {what}",
            path.display()
        ),
    };
    let file: crate::rig::uncertainty::SensitivityFile =
        serde_json::from_str(&text).map_err(|e| bad(e.to_string()))?;
    file.sensitivities().map_err(bad)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn file(name: &str, text: &str) -> std::path::PathBuf {
        let p = std::env::temp_dir().join(format!("oscilens-files-{name}-{}", std::process::id()));
        std::fs::write(&p, text).unwrap();
        p
    }

    fn covariance_row(frame: usize, sxy: f64) -> String {
        format!("{frame},0,1e-4,1e-4,4e-4,{sxy},0,0,1e-4,1e-4,4e-4,0,0,0\n")
    }

    #[test]
    fn covariances_given_twice_impossible_or_absurd_are_refused_with_their_line() {
        let header = format!("{COVARIANCE_HEADER}\n");
        let ok = file("cov-ok", &format!("{header}{}", covariance_row(0, 5e-5)));
        assert!(read_covariances(&ok, 1, 1).unwrap()[0].is_some());
        let twice = format!(
            "{header}{}{}",
            covariance_row(0, 0.0),
            covariance_row(0, 1e-5)
        );
        let e = read_covariances(&file("cov-twice", &twice), 1, 1)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("line 3: frame 0, marker 0 is given twice: on line 2"),
            "{e}"
        );
        // |sxy| above √(sxx·syy) = 1e-4: no covariance matrix has it.
        let e = read_covariances(
            &file("cov-psd", &format!("{header}{}", covariance_row(0, 2e-4))),
            1,
            1,
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("line 2: sxy_mm2 is larger than √(sxx·syy)"),
            "{e}"
        );
        let huge = format!("{header}0,0,1e300,1e-4,4e-4,0,0,0,1e-4,1e-4,4e-4,0,0,0\n");
        let e = read_covariances(&file("cov-huge", &huge), 1, 1)
            .unwrap_err()
            .to_string();
        assert!(e.contains("line 2: 1e300 mm² is beyond"), "{e}");
    }

    #[test]
    fn targets_given_twice_or_beyond_reach_are_refused_with_both_lines() {
        let header = format!("{TARGETS_HEADER}\n");
        let e = read_targets(&file(
            "targets-twice",
            &format!("{header}3,0,0,0\n4,10,0,0\n3,0,10,0\n"),
        ))
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("line 4: marker 3 is given twice: on line 2 and here"),
            "{e}"
        );
        let e = read_targets(&file("targets-far", &format!("{header}3,0,0,1e308\n")))
            .unwrap_err()
            .to_string();
        assert!(e.contains("line 2: 1e308 mm is beyond"), "{e}");
        let read =
            read_targets(&file("targets-bom", &format!("\u{feff}{header}3,1,2,3\n"))).unwrap();
        assert_eq!(read, vec![(3, nalgebra::Vector3::new(1.0, 2.0, 3.0))]);
    }
}
