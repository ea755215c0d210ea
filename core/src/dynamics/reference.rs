//! A reference sensor's time history (a laser vibrometer's displacement, say) from a
//! CSV file: a header `t_s,<name>_<unit>` — the unit one of m, mm, um (or µm), nm, px
//! — then one row per sample, times increasing, at any rate and start. Lengths are
//! converted to mm. The other form is a table of amplitudes per marker, as a scanning
//! vibrometer gives them: `marker,axis,amp_<unit>` (amp half the peak-to-peak).

use std::path::Path;

/// A reference time history.
#[derive(Debug, Clone, PartialEq)]
pub struct ReferenceHistory {
    /// Sample times on the reference's clock (s), increasing.
    pub t_s: Vec<f64>,
    /// Values in `unit`.
    pub values: Vec<f64>,
    /// "mm" for lengths (converted), "px" for pixels.
    pub unit: &'static str,
    /// The value column's name as the file gives it.
    pub column: String,
}

/// What is wrong with a reference file.
#[derive(Debug, thiserror::Error)]
pub enum ReferenceError {
    /// The file cannot be read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// Cause.
        source: std::io::Error,
    },
    /// The header is not `t_s,<name>_<unit>`.
    #[error(
        "{path}: the header is {found:?}; expected t_s,<name>_<unit> with the unit one of m, mm, um, µm, nm, px (e.g. t_s,z_mm)"
    )]
    Header {
        /// The file.
        path: String,
        /// What it holds.
        found: String,
    },
    /// A row cannot be read.
    #[error("{path}: line {line}: {what}")]
    Row {
        /// The file.
        path: String,
        /// 1-based line.
        line: usize,
        /// What is wrong.
        what: String,
    },
}

/// The unit of a column named `<name>_<unit>`: ("mm" or "px", factor to it).
fn column_unit(column: &str) -> Option<(&'static str, f64)> {
    if !column.contains('_') {
        return None;
    }
    match column.rsplit('_').next().unwrap_or("") {
        "m" => Some(("mm", 1e3)),
        "mm" => Some(("mm", 1.0)),
        "um" | "µm" => Some(("mm", 1e-3)),
        "nm" => Some(("mm", 1e-6)),
        "px" => Some(("px", 1.0)),
        _ => None,
    }
}

/// Refuses a value (in `unit`, mm or px) beyond what any sensor reads: 10 km, or
/// 10⁷ px.
fn within_reach(value: f64, unit: &str) -> Result<(), String> {
    let limit = crate::rig::MAX_COORDINATE_MM;
    if value.abs() > limit {
        return Err(format!(
            "{} {unit} is beyond the ±{limit:e} {unit} any sensor reads",
            crate::text::shown(value)
        ));
    }
    Ok(())
}

/// A reference table of amplitudes per marker and axis.
#[derive(Debug, Clone, PartialEq)]
pub struct ReferenceAmplitudes {
    /// (marker, axis name, amplitude in `unit`), in the file's order.
    pub rows: Vec<(usize, String, f64)>,
    /// "mm" for lengths (converted), "px" for pixels.
    pub unit: &'static str,
}

/// The file's name (for messages) and text.
fn read_text(path: &Path) -> Result<(String, String), ReferenceError> {
    let name = path.display().to_string();
    let text = crate::text::read_text(path).map_err(|source| ReferenceError::Io {
        path: name.clone(),
        source,
    })?;
    Ok((name, text))
}

/// The non-blank lines of a file's text with their 0-based line index.
fn numbered_lines(text: &str) -> impl Iterator<Item = (usize, &str)> {
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
}

/// Reads a reference table `marker,axis,amp_<unit>`.
pub fn read_reference_amplitudes(path: &Path) -> Result<ReferenceAmplitudes, ReferenceError> {
    let (name, text) = read_text(path)?;
    let mut lines = numbered_lines(&text);
    let header = lines.next().map(|(_, l)| l.trim()).unwrap_or("");
    let columns: Vec<&str> = header.split(',').map(str::trim).collect();
    let unit = match columns[..] {
        ["marker", "axis", amp] if amp.starts_with("amp_") => column_unit(amp),
        _ => None,
    };
    let Some((unit, scale)) = unit else {
        return Err(ReferenceError::Header {
            path: name,
            found: format!("{header} (a table needs marker,axis,amp_<unit>)"),
        });
    };
    let mut rows: Vec<(usize, String, f64)> = Vec::new();
    // The line of each row, for a row given twice.
    let mut row_lines = Vec::new();
    for (i, line) in lines {
        let row = |what: String| ReferenceError::Row {
            path: name.clone(),
            line: i + 1,
            what,
        };
        let f: Vec<&str> = line.split(',').map(str::trim).collect();
        let [marker, axis, amp] = f[..] else {
            return Err(row(format!("expected three fields, found {line:?}")));
        };
        let marker: usize = marker
            .parse()
            .map_err(|_| row(format!("marker {marker:?} is not a marker index")))?;
        let amp: f64 = amp
            .parse()
            .ok()
            .filter(|v: &f64| v.is_finite() && *v >= 0.0)
            .ok_or_else(|| row(format!("amplitude {amp:?} is not a number ≥ 0")))?;
        within_reach(amp * scale, unit).map_err(row)?;
        if let Some(first) = rows.iter().position(|(m, a, _)| *m == marker && a == axis) {
            return Err(row(format!(
                "marker {marker}, axis {axis} is given twice: on line {} and here",
                row_lines[first]
            )));
        }
        row_lines.push(i + 1);
        rows.push((marker, axis.to_string(), amp * scale));
    }
    if rows.is_empty() {
        return Err(ReferenceError::Row {
            path: name,
            line: 1,
            what: "the table has no rows".into(),
        });
    }
    Ok(ReferenceAmplitudes { rows, unit })
}

/// Reads a reference time history.
pub fn read_reference(path: &Path) -> Result<ReferenceHistory, ReferenceError> {
    let (name, text) = read_text(path)?;
    let mut lines = numbered_lines(&text);
    let header = lines.next().map(|(_, l)| l.trim()).unwrap_or("");
    let bad_header = || ReferenceError::Header {
        path: name.clone(),
        found: header.to_string(),
    };
    let columns: Vec<&str> = header.split(',').map(str::trim).collect();
    let [time, column] = columns[..] else {
        return Err(bad_header());
    };
    if time != "t_s" {
        return Err(bad_header());
    }
    let Some((unit, scale)) = column_unit(column) else {
        return Err(bad_header());
    };
    let (mut t_s, mut values) = (Vec::new(), Vec::new());
    for (i, line) in lines {
        let row = |what: String| ReferenceError::Row {
            path: name.clone(),
            line: i + 1,
            what,
        };
        let mut fields = line.split(',').map(str::trim);
        let (Some(t), Some(v), None) = (fields.next(), fields.next(), fields.next()) else {
            return Err(row(format!("expected two fields, found {line:?}")));
        };
        let number = |s: &str, what: &str| {
            s.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| row(format!("{what} {s:?} is not a finite number")))
        };
        let t = number(t, "time")?;
        if t_s.last().is_some_and(|&last| t <= last) {
            return Err(row(format!(
                "time {t} s does not increase (the row before is at {} s)",
                t_s[t_s.len() - 1]
            )));
        }
        t_s.push(t);
        let value = number(v, "value")? * scale;
        within_reach(value, unit).map_err(row)?;
        values.push(value);
    }
    if t_s.len() < 16 {
        return Err(ReferenceError::Row {
            path: name,
            line: text.lines().count(),
            what: format!("{} samples; a comparison needs at least 16", t_s.len()),
        });
    }
    Ok(ReferenceHistory {
        t_s,
        values,
        unit,
        column: column.to_string(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn file(name: &str, text: &str) -> std::path::PathBuf {
        let p = std::env::temp_dir().join(format!("oscilens-ref-{name}-{}", std::process::id()));
        std::fs::write(&p, text).unwrap();
        p
    }

    #[test]
    fn micrometres_are_read_as_millimetres_and_bad_files_say_why() {
        let rows: String = (0..20)
            .map(|k| format!("{},{}\n", k as f64 * 1e-3, k * 10))
            .collect();
        let r = read_reference(&file("um", &format!("t_s,tip_um\n{rows}"))).unwrap();
        assert_eq!((r.unit, r.values[3]), ("mm", 0.03));
        let e = read_reference(&file("unit", &format!("t_s,tip_inch\n{rows}"))).unwrap_err();
        assert!(e.to_string().contains("t_s,<name>_<unit>"), "{e}");
        let e = read_reference(&file("order", "t_s,z_mm\n0,1\n0,2\n")).unwrap_err();
        assert!(
            e.to_string().contains("line 3") && e.to_string().contains("increase"),
            "{e}"
        );
        let e = read_reference(&file("short", "t_s,z_mm\n0,1\n1,2\n")).unwrap_err();
        assert!(e.to_string().contains("at least 16"), "{e}");
        let t =
            read_reference_amplitudes(&file("table", "marker,axis,amp_um\n28,z,4160\n")).unwrap();
        assert_eq!(
            (t.unit, t.rows[0].clone()),
            ("mm", (28, "z".to_string(), 4.16))
        );
        let e = read_reference_amplitudes(&file("table-bad", "marker,axis,amp_um\n28,z,-1\n"))
            .unwrap_err();
        assert!(
            e.to_string().contains("line 2") && e.to_string().contains("≥ 0"),
            "{e}"
        );
    }

    #[test]
    fn a_row_given_twice_or_a_value_beyond_any_sensor_is_refused_with_its_line() {
        let e = read_reference_amplitudes(&file(
            "table-twice",
            "marker,axis,amp_mm\n28,z,4.1\n3,z,1.0\n28,z,4.5\n",
        ))
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("line 4") && e.contains("marker 28, axis z is given twice: on line 2"),
            "{e}"
        );
        let rows: String = (0..20).map(|k| format!("{k},1\n")).collect();
        let e = read_reference(&file("huge", &format!("t_s,z_m\n{rows}30,1e300\n")))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("line 22") && e.contains("1e303 mm is beyond"),
            "{e}"
        );
    }
}
