//! OpenCV's calibration files (`cv::FileStorage`, YAML or XML), for exchange with other
//! tools: a camera as `camera_matrix`, `distortion_coefficients`, `image_width`,
//! `image_height` (what OpenCV's calibration sample writes), a pair as `M1`, `D1`,
//! `M2`, `D2`, `R`, `T` (what its stereo sample writes; `R1`, `R2`, `P1`, `P2` added
//! when rectified). Written by hand because no crate reads FileStorage's dialect
//! (`%YAML:1.0`, `!!opencv-matrix` tags, matrices as rows/cols/dt/data); only its
//! top-level numbers, strings and matrices are read — sequences and nested maps are
//! skipped.
//!
//! Units: pixels for the camera matrix, T in the units of the board (mm in Oscilens).

use std::collections::BTreeMap;
use std::path::Path;

/// A value of a top-level key.
#[derive(Debug, Clone, PartialEq)]
pub enum Node {
    /// A number.
    Number(f64),
    /// A string.
    Text(String),
    /// A matrix, row-major.
    Matrix {
        /// Rows.
        rows: usize,
        /// Columns.
        cols: usize,
        /// rows × cols values.
        data: Vec<f64>,
    },
}

/// The top-level keys of a file, in name order.
pub type Storage = BTreeMap<String, Node>;

/// A FileStorage file that cannot be read.
#[derive(Debug, thiserror::Error)]
pub enum OpenCvFileError {
    /// The file system said no.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// What the system said.
        source: std::io::Error,
    },
    /// The text is not what FileStorage writes.
    #[error("{path}:{line}: {what}")]
    Format {
        /// The file.
        path: String,
        /// 1-based line.
        line: usize,
        /// What was expected.
        what: String,
    },
    /// A key that is needed is missing or has the wrong shape.
    #[error("{path}: {what}")]
    Missing {
        /// The file.
        path: String,
        /// What is missing.
        what: String,
    },
}

/// Reads a `.yml`/`.yaml` or `.xml` FileStorage file.
pub fn read(path: &Path) -> Result<Storage, OpenCvFileError> {
    let text = crate::text::read_text(path).map_err(|source| OpenCvFileError::Io {
        path: path.display().to_string(),
        source,
    })?;
    let name = path.display().to_string();
    if text.trim_start().starts_with("<?xml") || text.contains("<opencv_storage>") {
        parse_xml(&text, &name)
    } else {
        parse_yaml(&text, &name)
    }
}

/// Writes `storage` as YAML (`.yml`, `.yaml`) or XML (`.xml`) by the extension,
/// atomically.
pub fn write(path: &Path, storage: &Storage) -> Result<(), OpenCvFileError> {
    let xml = path
        .extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("xml"));
    let text = if xml {
        to_xml(storage)
    } else {
        to_yaml(storage)
    };
    crate::report::write_atomic(path, text.as_bytes()).map_err(|source| OpenCvFileError::Io {
        path: path.display().to_string(),
        source,
    })
}

fn bad(path: &str, line: usize, what: impl Into<String>) -> OpenCvFileError {
    OpenCvFileError::Format {
        path: path.to_string(),
        line,
        what: what.into(),
    }
}

fn scalar(text: &str) -> Node {
    let t = text.trim().trim_matches('"');
    match t.parse::<f64>() {
        Ok(v) => Node::Number(v),
        Err(_) => Node::Text(t.to_string()),
    }
}

fn numbers(text: &str, path: &str, line: usize) -> Result<Vec<f64>, OpenCvFileError> {
    text.split(|c: char| c == ',' || c.is_whitespace())
        .filter(|s| !s.is_empty())
        .map(|s| {
            s.parse::<f64>()
                .map_err(|_| bad(path, line, format!("{s:?} is not a number")))
        })
        .collect()
}

fn matrix(
    rows: usize,
    cols: usize,
    data: Vec<f64>,
    path: &str,
    line: usize,
) -> Result<Node, OpenCvFileError> {
    if rows.checked_mul(cols) != Some(data.len()) {
        return Err(bad(
            path,
            line,
            format!("a {rows}×{cols} matrix with {} values", data.len()),
        ));
    }
    Ok(Node::Matrix { rows, cols, data })
}

fn parse_yaml(text: &str, path: &str) -> Result<Storage, OpenCvFileError> {
    let lines: Vec<&str> = text.lines().collect();
    if !lines.first().is_some_and(|l| l.starts_with("%YAML")) {
        return Err(bad(path, 1, "expected %YAML:1.0 on the first line"));
    }
    let mut out = Storage::new();
    let mut i = 1;
    while i < lines.len() {
        let line = lines[i];
        let number = i + 1;
        i += 1;
        if line.trim().is_empty() || line.starts_with("---") || line.trim_start().starts_with('#') {
            continue;
        }
        // Top-level keys start in column 0; anything indented belongs to the last.
        if line.starts_with(' ') || line.starts_with('-') {
            continue;
        }
        let Some((key, value)) = line.split_once(':') else {
            return Err(bad(path, number, "expected KEY: VALUE"));
        };
        let value = value.trim();
        if value.starts_with("!!opencv-matrix") {
            let (mut rows, mut cols, mut data) = (None, None, None);
            while i < lines.len() && lines[i].starts_with(' ') {
                let l = lines[i].trim();
                let n = i + 1;
                i += 1;
                if let Some(v) = l.strip_prefix("rows:") {
                    rows = v.trim().parse::<usize>().ok();
                } else if let Some(v) = l.strip_prefix("cols:") {
                    cols = v.trim().parse::<usize>().ok();
                } else if let Some(v) = l.strip_prefix("data:") {
                    let mut body = v.trim().to_string();
                    while !body.contains(']') && i < lines.len() {
                        body.push(' ');
                        body.push_str(lines[i].trim());
                        i += 1;
                    }
                    let inner = body
                        .trim()
                        .strip_prefix('[')
                        .and_then(|b| b.split(']').next())
                        .ok_or_else(|| bad(path, n, "expected data: [ … ]"))?;
                    data = Some(numbers(inner, path, n)?);
                }
            }
            let (Some(r), Some(c), Some(d)) = (rows, cols, data) else {
                return Err(bad(
                    path,
                    number,
                    format!("matrix {key}: needs rows, cols and data"),
                ));
            };
            out.insert(key.trim().to_string(), matrix(r, c, d, path, number)?);
        } else if !value.is_empty() && !value.starts_with('[') && !value.starts_with('{') {
            out.insert(key.trim().to_string(), scalar(value));
        }
    }
    Ok(out)
}

fn parse_xml(text: &str, path: &str) -> Result<Storage, OpenCvFileError> {
    let line_of = |offset: usize| text[..offset].matches('\n').count() + 1;
    let start = text
        .find("<opencv_storage>")
        .ok_or_else(|| bad(path, 1, "expected <opencv_storage>"))?
        + "<opencv_storage>".len();
    let end = text
        .rfind("</opencv_storage>")
        .ok_or_else(|| bad(path, line_of(start), "expected </opencv_storage>"))?;
    let mut out = Storage::new();
    let mut at = start;
    while let Some(open) = text[at..end].find('<').map(|o| o + at) {
        if text[open..].starts_with("<!--") {
            at = text[open..].find("-->").map_or(end, |c| open + c + 3);
            continue;
        }
        let close_tag = text[open..]
            .find('>')
            .map(|c| open + c)
            .ok_or_else(|| bad(path, line_of(open), "an unclosed tag"))?;
        let tag = &text[open + 1..close_tag];
        let name = tag.split_whitespace().next().unwrap_or("").to_string();
        if name.is_empty() || name.starts_with('/') {
            return Err(bad(path, line_of(open), format!("unexpected <{tag}>")));
        }
        let closing = format!("</{name}>");
        let body_end = text[close_tag..]
            .find(&closing)
            .map(|c| close_tag + c)
            .ok_or_else(|| bad(path, line_of(open), format!("<{name}> is not closed")))?;
        let body = &text[close_tag + 1..body_end];
        if tag.contains("opencv-matrix") {
            let field = |f: &str| {
                let a = body.find(&format!("<{f}>"))? + f.len() + 2;
                let b = body.find(&format!("</{f}>"))?;
                Some(body[a..b].trim())
            };
            let line = line_of(open);
            let rows = field("rows").and_then(|v| v.parse::<usize>().ok());
            let cols = field("cols").and_then(|v| v.parse::<usize>().ok());
            let (Some(r), Some(c), Some(d)) = (rows, cols, field("data")) else {
                return Err(bad(
                    path,
                    line,
                    format!("matrix {name}: needs rows, cols and data"),
                ));
            };
            out.insert(name, matrix(r, c, numbers(d, path, line)?, path, line)?);
        } else if !body.contains('<') {
            out.insert(name, scalar(body));
        }
        at = body_end + closing.len();
    }
    Ok(out)
}

fn format_number(v: f64) -> String {
    if v == v.trunc() && v.abs() < 1e15 {
        format!("{v:.1}")
    } else {
        format!("{v:.17e}")
    }
}

fn to_yaml(storage: &Storage) -> String {
    let mut s = String::from("%YAML:1.0\n---\n");
    for (key, node) in storage {
        match node {
            Node::Number(v) if v.fract() == 0.0 && v.abs() < 1e15 => {
                s += &format!("{key}: {}\n", *v as i64)
            }
            Node::Number(v) => s += &format!("{key}: {}\n", format_number(*v)),
            Node::Text(t) => s += &format!("{key}: \"{t}\"\n"),
            Node::Matrix { rows, cols, data } => {
                let values: Vec<String> = data.iter().map(|v| format_number(*v)).collect();
                s += &format!(
                    "{key}: !!opencv-matrix\n   rows: {rows}\n   cols: {cols}\n   dt: d\n   data: [ {} ]\n",
                    values.join(", ")
                );
            }
        }
    }
    s
}

fn to_xml(storage: &Storage) -> String {
    let mut s = String::from("<?xml version=\"1.0\"?>\n<opencv_storage>\n");
    for (key, node) in storage {
        match node {
            Node::Number(v) if v.fract() == 0.0 && v.abs() < 1e15 => {
                s += &format!("<{key}>{}</{key}>\n", *v as i64)
            }
            Node::Number(v) => s += &format!("<{key}>{}</{key}>\n", format_number(*v)),
            Node::Text(t) => s += &format!("<{key}>\"{t}\"</{key}>\n"),
            Node::Matrix { rows, cols, data } => {
                let values: Vec<String> = data.iter().map(|v| format_number(*v)).collect();
                s += &format!(
                    "<{key} type_id=\"opencv-matrix\">\n  <rows>{rows}</rows>\n  <cols>{cols}</cols>\n  <dt>d</dt>\n  <data>\n    {}</data></{key}>\n",
                    values.join(" ")
                );
            }
        }
    }
    s + "</opencv_storage>\n"
}

/// The camera matrix and distortion of `storage` under the keys `k` and `d`
/// (`camera_matrix` / `distortion_coefficients`, or `M1` / `D1` …): fx, fy, cx, cy,
/// skew and `[k1, k2, p1, p2, k3]` (fewer coefficients are padded with 0; more are an
/// error: Oscilens has no rational or thin-prism model).
pub fn intrinsics(
    storage: &Storage,
    k: &str,
    d: &str,
    path: &Path,
) -> Result<crate::camera::Intrinsics, OpenCvFileError> {
    let missing = |what: String| OpenCvFileError::Missing {
        path: path.display().to_string(),
        what,
    };
    let Some(Node::Matrix {
        rows: 3,
        cols: 3,
        data: m,
    }) = storage.get(k)
    else {
        return Err(missing(format!("no 3×3 matrix {k}")));
    };
    let mut dist = [0.0; 5];
    match storage.get(d) {
        Some(Node::Matrix { data, .. }) if data.len() <= 5 => {
            dist[..data.len()].copy_from_slice(data)
        }
        Some(Node::Matrix { data, .. }) => {
            if data[5..].iter().any(|v| *v != 0.0) {
                return Err(missing(format!(
                    "{d} has {} coefficients: only k1, k2, p1, p2, k3 are supported",
                    data.len()
                )));
            }
            dist.copy_from_slice(&data[..5]);
        }
        Some(_) => return Err(missing(format!("{d} is not a matrix"))),
        None => {}
    }
    Ok(crate::camera::Intrinsics {
        fx: m[0],
        fy: m[4],
        cx: m[2],
        cy: m[5],
        skew: m[1],
        dist,
    })
}

/// A 3 × 3 camera matrix entry.
pub fn camera_matrix(k: &crate::camera::Intrinsics) -> Node {
    Node::Matrix {
        rows: 3,
        cols: 3,
        data: vec![k.fx, k.skew, k.cx, 0.0, k.fy, k.cy, 0.0, 0.0, 1.0],
    }
}

/// A 1 × 5 distortion entry.
pub fn distortion(k: &crate::camera::Intrinsics) -> Node {
    Node::Matrix {
        rows: 1,
        cols: 5,
        data: k.dist.to_vec(),
    }
}

/// A matrix entry from rows.
pub fn rows_node<const C: usize>(rows: &[[f64; C]]) -> Node {
    Node::Matrix {
        rows: rows.len(),
        cols: C,
        data: rows.iter().flatten().copied().collect(),
    }
}

/// Whether a path names an OpenCV file (`.yml`, `.yaml`, `.xml`).
pub fn is_opencv_path(path: &Path) -> bool {
    path.extension().and_then(|e| e.to_str()).is_some_and(|e| {
        ["yml", "yaml", "xml"]
            .iter()
            .any(|k| e.eq_ignore_ascii_case(k))
    })
}

/// The OpenCV entries of a calibrated camera (as OpenCV's calibration sample writes).
pub fn camera_storage(file: &super::files::CameraFile) -> Storage {
    let k = file.camera.intrinsics();
    let mut s = Storage::new();
    s.insert("image_width".into(), Node::Number(file.camera.width as f64));
    s.insert(
        "image_height".into(),
        Node::Number(file.camera.height as f64),
    );
    s.insert("camera_matrix".into(), camera_matrix(&k));
    s.insert("distortion_coefficients".into(), distortion(&k));
    s.insert("avg_reprojection_error".into(), Node::Number(file.rms_px));
    let per_view: Vec<[f64; 1]> = file
        .views
        .iter()
        .filter_map(|v| v.rms_px.map(|r| [r]))
        .collect();
    if !per_view.is_empty() {
        s.insert("per_view_reprojection_errors".into(), rows_node(&per_view));
    }
    s
}

/// The OpenCV entries of a calibrated pair (as OpenCV's stereo sample writes its
/// intrinsics and extrinsics, in one file).
pub fn stereo_storage(file: &super::files::StereoFile) -> Storage {
    let (kl, kr) = (
        file.left.camera.intrinsics(),
        file.right.camera.intrinsics(),
    );
    let mut s = Storage::new();
    s.insert(
        "image_width".into(),
        Node::Number(file.left.camera.width as f64),
    );
    s.insert(
        "image_height".into(),
        Node::Number(file.left.camera.height as f64),
    );
    s.insert("M1".into(), camera_matrix(&kl));
    s.insert("D1".into(), distortion(&kl));
    s.insert("M2".into(), camera_matrix(&kr));
    s.insert("D2".into(), distortion(&kr));
    s.insert("R".into(), rows_node(&file.r));
    s.insert("T".into(), rows_node(&file.t.map(|v| [v])));
    let r = &file.rectification;
    s.insert("R1".into(), rows_node(&r.r1));
    s.insert("R2".into(), rows_node(&r.r2));
    let p = |tx: f64| {
        [
            [r.f_px, 0.0, r.cx, tx * r.f_px],
            [0.0, r.f_px, r.cy, 0.0],
            [0.0, 0.0, 1.0, 0.0],
        ]
    };
    s.insert("P1".into(), rows_node(&p(0.0)));
    s.insert("P2".into(), rows_node(&p(r.tx_mm)));
    s.insert("rms".into(), Node::Number(file.rms_px));
    s
}

/// A camera from an OpenCV file: `camera_matrix` / `distortion_coefficients` (or
/// `M1` / `D1`), the size from `image_width` / `image_height`.
pub fn read_camera(path: &Path, name: &str) -> Result<crate::rig::RigCamera, OpenCvFileError> {
    let s = read(path)?;
    let (k, d) = if s.contains_key("camera_matrix") {
        ("camera_matrix", "distortion_coefficients")
    } else {
        ("M1", "D1")
    };
    camera_of(&s, (k, d), path, name)
}

/// Whether an OpenCV file holds a calibrated pair (`M2`, `R`, `T`).
pub fn is_stereo(storage: &Storage) -> bool {
    ["M2", "R", "T"].iter().all(|k| storage.contains_key(*k))
}

/// Camera `right` (else left) of an OpenCV stereo file and its pose with the left
/// camera's frame as the world: identity for the left, `R`, `T` (right_from_left, mm)
/// for the right.
pub fn read_stereo_camera(
    path: &Path,
    name: &str,
    right: bool,
) -> Result<(crate::rig::RigCamera, crate::rig::PoseJson), OpenCvFileError> {
    let s = read(path)?;
    let keys = if right { ("M2", "D2") } else { ("M1", "D1") };
    let camera = camera_of(&s, keys, path, name)?;
    let matrix = |key: &str, rows: usize, cols: usize| match s.get(key) {
        Some(Node::Matrix {
            rows: r,
            cols: c,
            data,
        }) if *r == rows && *c == cols => Ok(data.clone()),
        _ => Err(OpenCvFileError::Missing {
            path: path.display().to_string(),
            what: format!("no {rows}×{cols} matrix {key}"),
        }),
    };
    let pose = if right {
        let (r, t) = (matrix("R", 3, 3)?, matrix("T", 3, 1)?);
        crate::rig::PoseJson {
            r: std::array::from_fn(|i| std::array::from_fn(|j| r[3 * i + j])),
            t: [t[0], t[1], t[2]],
        }
    } else {
        crate::rig::PoseJson {
            r: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            t: [0.0; 3],
        }
    };
    Ok((camera, pose))
}

/// The camera of intrinsics `(k, d)` of a storage, its size from `image_width` /
/// `image_height`.
fn camera_of(
    s: &Storage,
    (k, d): (&str, &str),
    path: &Path,
    name: &str,
) -> Result<crate::rig::RigCamera, OpenCvFileError> {
    let intr = intrinsics(s, k, d, path)?;
    let size = |key: &str| match s.get(key) {
        Some(Node::Number(v)) if *v >= 1.0 => Ok(*v as u32),
        _ => Err(OpenCvFileError::Missing {
            path: path.display().to_string(),
            what: format!("no {key}"),
        }),
    };
    Ok(crate::rig::RigCamera {
        name: name.to_string(),
        width: size("image_width")?,
        height: size("image_height")?,
        fx: intr.fx,
        fy: intr.fy,
        cx: intr.cx,
        cy: intr.cy,
        skew: intr.skew,
        dist: intr.dist,
        pose: None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn yaml_and_xml_round_trip_and_bad_text_names_the_line() {
        let dir = std::env::temp_dir().join(format!("oscilens-fs-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut s = Storage::new();
        s.insert("image_width".into(), Node::Number(640.0));
        s.insert("rms".into(), Node::Number(0.1835123456789));
        s.insert(
            "camera_matrix".into(),
            Node::Matrix {
                rows: 3,
                cols: 3,
                data: vec![533.875, 0.0, 341.74, 0.0, 534.0, 234.33, 0.0, 0.0, 1.0],
            },
        );
        s.insert("T".into(), rows_node(&[[-83.186], [0.947], [-0.05]]));
        for name in ["c.yml", "c.xml"] {
            let path = dir.join(name);
            write(&path, &s).unwrap();
            assert_eq!(read(&path).unwrap(), s, "{name}");
        }
        std::fs::write(
            dir.join("bad.yml"),
            "%YAML:1.0\nK: !!opencv-matrix\n   rows: 3\n   cols: 3\n   data: [ 1, 2 ]\n",
        )
        .unwrap();
        let e = read(&dir.join("bad.yml")).unwrap_err().to_string();
        assert!(
            e.contains("bad.yml:2") && e.contains("3×3 matrix with 2 values"),
            "{e}"
        );
        std::fs::write(
            dir.join("bad.xml"),
            "<?xml version=\"1.0\"?>\n<opencv_storage>\n<a>1</b>\n</opencv_storage>",
        )
        .unwrap();
        let e = read(&dir.join("bad.xml")).unwrap_err().to_string();
        assert!(e.contains("bad.xml:3") && e.contains("not closed"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
