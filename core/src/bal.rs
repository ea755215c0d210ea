//! Reader of the "Bundle Adjustment in the Large" text format (Agarwal et al. 2010):
//! a header `cameras points observations`, one line `camera point x y` per observation,
//! then 9 numbers per camera (Rodrigues rotation, translation, f, k1, k2) and 3 per
//! point, whitespace-separated. The camera model is [`crate::bundle::models::BalModel`].
//! Only decodes text; solving is [`crate::bundle::solve`].

use nalgebra::{SVector, Vector2, Vector3};

use crate::bundle::{BundleProblem, Observation};

/// Largest number of entries reserved before they are read.
const MAX_RESERVE: usize = 1 << 20;

/// Errors of the BAL reader; `file` names the file.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BalError {
    /// A token is missing or is not a number.
    #[error("{file}: line {line}: expected {expected}, found {found:?}")]
    Parse {
        /// File name.
        file: String,
        /// 1-based line number.
        line: usize,
        /// What was expected.
        expected: String,
        /// What was there ("end of file" when nothing).
        found: String,
    },
    /// An observation names a camera or point outside the header's counts.
    #[error(
        "{file}: line {line}: observation of camera {camera}, point {point} exceeds {cameras} cameras / {points} points"
    )]
    Index {
        /// File name.
        file: String,
        /// 1-based line number.
        line: usize,
        /// Camera index read.
        camera: usize,
        /// Point index read.
        point: usize,
        /// Cameras in the header.
        cameras: usize,
        /// Points in the header.
        points: usize,
    },
}

/// Whitespace tokens with their line numbers.
struct Tokens<'a> {
    source: &'a str,
    lines: std::iter::Enumerate<std::str::Lines<'a>>,
    current: std::str::SplitWhitespace<'a>,
    line: usize,
}

impl<'a> Tokens<'a> {
    fn new(text: &'a str, source: &'a str) -> Self {
        Self {
            source,
            lines: text.lines().enumerate(),
            current: "".split_whitespace(),
            line: 0,
        }
    }

    fn next_token(&mut self) -> Option<&'a str> {
        loop {
            if let Some(t) = self.current.next() {
                return Some(t);
            }
            let (i, l) = self.lines.next()?;
            self.line = i + 1;
            self.current = l.split_whitespace();
        }
    }

    fn parse<T: std::str::FromStr>(&mut self, expected: &str) -> Result<T, BalError> {
        let token = self.next_token();
        token
            .and_then(|t| t.parse().ok())
            .ok_or_else(|| BalError::Parse {
                file: self.source.to_string(),
                line: self.line,
                expected: expected.to_string(),
                found: token.unwrap_or("end of file").to_string(),
            })
    }
}

/// Parses a BAL problem; `source` names the file in errors.
pub fn parse(text: &str, source: &str) -> Result<BundleProblem<9>, BalError> {
    let mut tokens = Tokens::new(text, source);
    let n_cams: usize = tokens.parse("the number of cameras")?;
    let n_points: usize = tokens.parse("the number of points")?;
    let n_obs: usize = tokens.parse("the number of observations")?;
    // Capacities are capped: a corrupt header must not reserve gigabytes up front.
    let mut observations = Vec::with_capacity(n_obs.min(MAX_RESERVE));
    for _ in 0..n_obs {
        let camera: usize = tokens.parse("a camera index")?;
        let point: usize = tokens.parse("a point index")?;
        let x: f64 = tokens.parse("an image x coordinate")?;
        let y: f64 = tokens.parse("an image y coordinate")?;
        if camera >= n_cams || point >= n_points {
            return Err(BalError::Index {
                file: source.into(),
                line: tokens.line,
                camera,
                point,
                cameras: n_cams,
                points: n_points,
            });
        }
        observations.push(Observation {
            camera: camera as u32,
            point: point as u32,
            pixel: Vector2::new(x, y),
        });
    }
    let mut cameras = Vec::with_capacity(n_cams.min(MAX_RESERVE));
    for k in 0..n_cams {
        let mut c = SVector::<f64, 9>::zeros();
        for v in c.iter_mut() {
            *v = tokens.parse(&format!("parameter of camera {k}"))?;
        }
        cameras.push(c);
    }
    let mut points = Vec::with_capacity(n_points.min(MAX_RESERVE));
    for j in 0..n_points {
        let mut p = Vector3::zeros();
        for v in p.iter_mut() {
            *v = tokens.parse(&format!("coordinate of point {j}"))?;
        }
        points.push(p);
    }
    Ok(BundleProblem {
        cameras,
        points,
        observations,
        priors: vec![],
        fixed_cameras: vec![],
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn truncated_file_names_the_line_and_expectation() {
        let text = "1 1 1\n0 0 1.5 2.5\n0.1 0.2\n";
        let err = parse(text, "tiny.txt").unwrap_err();
        assert_eq!(
            err.to_string(),
            "tiny.txt: line 3: expected parameter of camera 0, found \"end of file\""
        );
    }

    #[test]
    fn out_of_range_observation_is_an_error() {
        let err = parse("1 1 1\n2 0 1 1\n", "x.txt").unwrap_err();
        assert!(
            matches!(
                err,
                BalError::Index {
                    camera: 2,
                    line: 2,
                    ..
                }
            ),
            "{err}"
        );
    }
}
