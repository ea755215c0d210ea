//! Universal File Format export for modal software (`report.uff`, ASCII): dataset 15
//! (each marker a node, label = marker + 1, at its mean position) and dataset 58 per
//! marker and axis (direction 1, 2, 3 = +X, +Y, +Z): the displacement time history
//! (function type 1, abscissa time in s) and its single-sided amplitude spectrum
//! (function type 12, abscissa frequency in Hz), ordinates real double precision on an
//! even abscissa, in the histories' unit (mm or px, named in the units labels).
//!
//! Written from the dataset descriptions of the SDRL UFF reference (records 1–12 of
//! dataset 58, 4I10,1P3E13.5 of dataset 15); `scripts/uff_pyuff.py` reads the file
//! back with pyuff. The format limits two things: node coordinates and the abscissa's
//! start and step have six significant digits (E13.5), so a rate such as 999.7 Hz
//! drifts by up to 5e-6 of a sample per sample (0.05 sample over 10,000); the CSV files
//! keep every digit.

use std::fmt::Write as _;
use std::path::Path;

use super::ReportError;
use super::analysis::DynamicsResult;

/// A number in Fortran's `Ew.d` form, e.g. `1.23450E+02` right-aligned in `width`.
fn fortran_e(v: f64, width: usize, decimals: usize) -> String {
    let mut out = String::new();
    push_fortran_e(&mut out, v, width, decimals);
    out
}

/// Appends `v` in Fortran's `Ew.d` form to `out`, right-aligned in `width`: Rust's
/// `1.5e2` written once into `out`, then its exponent rewritten as `E+02` in place.
fn push_fortran_e(out: &mut String, v: f64, width: usize, decimals: usize) {
    let start = out.len();
    let v = if v.is_finite() { v } else { 0.0 };
    let _ = write!(out, "{:.*e}", decimals, v);
    let e_at = start + out[start..].find('e').expect("exponent form");
    let exponent: i32 = out[e_at + 1..].parse().expect("integer exponent");
    out.truncate(e_at);
    let sign = if exponent < 0 { '-' } else { '+' };
    let _ = write!(out, "E{sign}{:02}", exponent.abs());
    let len = out.len() - start;
    if len < width {
        out.insert_str(start, &" ".repeat(width - len));
    }
}

/// One dataset 58: `abscissa` is (spec data type, start, step, label, units).
struct Function<'a> {
    id: String,
    func_type: u32,
    node: usize,
    direction: usize,
    abscissa: (u32, f64, f64, &'a str, &'a str),
    unit: &'a str,
    values: &'a [f64],
}

fn write_58(out: &mut String, f: &Function) {
    let (spec, start, step, label, units) = f.abscissa;
    let _ = writeln!(out, "    -1\n    58");
    for line in [f.id.as_str(), "Oscilens", "NONE", "NONE", "NONE"] {
        let _ = writeln!(out, "{:.80}", line);
    }
    let _ = writeln!(
        out,
        "{:>5}{:>10}{:>5}{:>10} {:<10}{:>10}{:>4} {:<10}{:>10}{:>4}",
        f.func_type, f.node, 1, 0, "marker", f.node, f.direction, "NONE", 0, 0
    );
    let _ = writeln!(
        out,
        "{:>10}{:>10}{:>10}{}{}{}",
        4,
        f.values.len(),
        1,
        fortran_e(start, 13, 5),
        fortran_e(step, 13, 5),
        fortran_e(0.0, 13, 5)
    );
    let _ = writeln!(
        out,
        "{:>10}{:>5}{:>5}{:>5} {:<20} {:<20}",
        spec, 0, 0, 0, label, units
    );
    let length_exponent = if f.unit == "mm" { 1 } else { 0 };
    let _ = writeln!(
        out,
        "{:>10}{:>5}{:>5}{:>5} {:<20} {:<20}",
        8, length_exponent, 0, 0, "displacement", f.unit
    );
    for _ in 0..2 {
        let _ = writeln!(
            out,
            "{:>10}{:>5}{:>5}{:>5} {:<20} {:<20}",
            0, 0, 0, 0, "NONE", "NONE"
        );
    }
    for chunk in f.values.chunks(4) {
        for v in chunk {
            push_fortran_e(out, *v, 20, 12);
        }
        out.push('\n');
    }
    let _ = writeln!(out, "    -1");
}

/// The UFF text of a result.
pub fn uff_text(result: &DynamicsResult) -> String {
    let mut out = String::new();
    let _ = writeln!(out, "    -1\n    15");
    for (j, rest) in result.rest.iter().enumerate() {
        if let Some(p) = rest {
            let _ = writeln!(
                out,
                "{:>10}{:>10}{:>10}{:>10}{}{}{}",
                j + 1,
                0,
                0,
                11,
                fortran_e(p.x, 13, 5),
                fortran_e(p.y, 13, 5),
                fortran_e(p.z, 13, 5)
            );
        }
    }
    let _ = writeln!(out, "    -1");
    let traj = &result.filtered;
    let dt = 1.0 / result.fs_hz;
    // Each marker and axis's two datasets are made in parallel, then joined in order.
    use rayon::prelude::*;
    let blocks: Vec<String> = result
        .spectra
        .par_iter()
        .map(|(j, a, spectrum)| {
            let mut block = String::new();
            let name = result.axis_names[*a];
            // The history about its mean; the spectra hold only complete series, so every
            // frame is there (gaps bridged the way the spectrum bridged them).
            let values: Vec<f64> = (0..traj.frames())
                .map(|f| traj.get(f, *j).map_or(f64::NAN, |p| p[*a]))
                .collect();
            let values = super::signal::bridge_gaps(&values);
            let mean = values.iter().sum::<f64>() / values.len() as f64;
            let centred: Vec<f64> = values.iter().map(|v| v - mean).collect();
            write_58(
                &mut block,
                &Function {
                    id: format!("marker {j} {name} displacement"),
                    func_type: 1,
                    node: j + 1,
                    direction: a + 1,
                    abscissa: (17, traj.t_s[0], dt, "time", "s"),
                    unit: result.unit,
                    values: &centred,
                },
            );
            let step = spectrum.freq_hz.get(1).copied().unwrap_or(0.0);
            write_58(
                &mut block,
                &Function {
                    id: format!("marker {j} {name} amplitude spectrum"),
                    func_type: 12,
                    node: j + 1,
                    direction: a + 1,
                    abscissa: (18, 0.0, step, "frequency", "Hz"),
                    unit: result.unit,
                    values: &spectrum.values,
                },
            );
            block
        })
        .collect();
    blocks.iter().for_each(|b| out.push_str(b));
    out
}

/// Writes `report.uff` into `dir`.
pub fn write_uff(result: &DynamicsResult, dir: &Path) -> Result<(), ReportError> {
    let path = dir.join("report.uff");
    crate::report::write_atomic(&path, uff_text(result).as_bytes()).map_err(|source| {
        ReportError::Io {
            path: path.display().to_string(),
            source,
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_are_written_the_fortran_way() {
        assert_eq!(fortran_e(123.45, 13, 5), "  1.23450E+02");
        assert_eq!(fortran_e(-0.00012345, 13, 5), " -1.23450E-04");
        assert_eq!(fortran_e(0.0, 13, 5), "  0.00000E+00");
        assert_eq!(fortran_e(-1.0, 20, 12).len(), 20);
        assert_eq!(
            super::super::signal::bridge_gaps(&[f64::NAN, 1.0, f64::NAN, 3.0, f64::NAN]),
            vec![1.0, 1.0, 2.0, 3.0, 3.0]
        );
    }
}
