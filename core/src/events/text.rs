//! Events as text: one event per line with a timestamp, a column, a row and a polarity,
//! separated by commas, blanks or tabs (the format of the RPG/ETH event datasets and of
//! most scripts). The columns' order and the time unit are options; a first line that
//! does not parse as numbers (after any `#` comment lines) is a header and skipped;
//! `#` starts a comment line.
//! Polarity may be 1/0, 1/−1, true/false or ON/OFF. [`TextWriter`] writes `t_us,x,y,on`.

use std::io::{BufRead, BufReader, BufWriter, Write};
use std::path::{Path, PathBuf};

use super::{Event, EventError, EventSource};

/// Lines read per chunk.
const CHUNK_LINES: usize = 65_536;

/// The unit of the timestamps in a text file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TimeUnit {
    /// Seconds (decimal fractions allowed).
    S,
    /// Milliseconds (decimal fractions allowed).
    Ms,
    /// Microseconds (default).
    #[default]
    Us,
    /// Nanoseconds (rounded to µs).
    Ns,
}

impl std::str::FromStr for TimeUnit {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s.to_ascii_lowercase().as_str() {
            "s" => Ok(Self::S),
            "ms" => Ok(Self::Ms),
            "us" | "µs" => Ok(Self::Us),
            "ns" => Ok(Self::Ns),
            _ => Err(format!("time unit `{s}`: one of s, ms, us, ns")),
        }
    }
}

/// How a text file lays out its events.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TextLayout {
    /// Zero-based fields of t, x, y and polarity.
    pub columns: [usize; 4],
    /// The unit of t.
    pub time_unit: TimeUnit,
}

impl Default for TextLayout {
    fn default() -> Self {
        Self {
            columns: [0, 1, 2, 3],
            time_unit: TimeUnit::Us,
        }
    }
}

/// A streaming text reader.
pub struct TextReader {
    path: PathBuf,
    reader: BufReader<std::fs::File>,
    layout: TextLayout,
    line_number: u64,
    /// Whether a line other than a comment has been read (the first may be a header).
    seen_data: bool,
    line: String,
    /// Bytes read and the file's length.
    read: u64,
    len: u64,
}

impl TextReader {
    /// Opens a file with the given layout.
    pub fn open(path: &Path, layout: TextLayout) -> Result<Self, EventError> {
        let file = std::fs::File::open(path).map_err(|source| EventError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let len = file.metadata().map_or(0, |m| m.len());
        Ok(Self {
            path: path.to_path_buf(),
            read: 0,
            len,
            reader: BufReader::new(file),
            layout,
            line_number: 0,
            seen_data: false,
            line: String::new(),
        })
    }

    fn parse(&self, line: &str) -> Result<Event, String> {
        let fields: Vec<&str> = line
            .split([',', ' ', '\t', ';'])
            .filter(|f| !f.is_empty())
            .collect();
        let field = |i: usize, name: &str| {
            fields
                .get(self.layout.columns[i])
                .copied()
                .ok_or_else(|| format!("a {name} in field {}", self.layout.columns[i] + 1))
        };
        let t = field(0, "timestamp")?;
        let t_us = parse_time(t, self.layout.time_unit)
            .ok_or_else(|| format!("a timestamp in {:?}, not `{t}`", self.layout.time_unit))?;
        let coordinate = |i, name| {
            let v = field(i, name)?;
            v.parse::<u16>()
                .map_err(|_| format!("a {name} from 0 to 65535, not `{v}`"))
        };
        let x = coordinate(1, "column")?;
        let y = coordinate(2, "row")?;
        let p = field(3, "polarity")?;
        let on = match p.to_ascii_lowercase().as_str() {
            "1" | "+1" | "true" | "on" => true,
            "0" | "-1" | "false" | "off" => false,
            _ => {
                return Err(format!(
                    "a polarity (1/0, 1/-1, true/false, ON/OFF), not `{p}`"
                ));
            }
        };
        Ok(Event { t_us, x, y, on })
    }
}

fn parse_time(text: &str, unit: TimeUnit) -> Option<i64> {
    let scale = match unit {
        TimeUnit::S => 1e6,
        TimeUnit::Ms => 1e3,
        TimeUnit::Us => return text.parse().ok().or_else(|| decimal(text, 1.0)),
        TimeUnit::Ns => {
            return text
                .parse::<i64>()
                .ok()
                .map(|ns| (ns + 500).div_euclid(1000));
        }
    };
    decimal(text, scale)
}

fn decimal(text: &str, scale: f64) -> Option<i64> {
    let v: f64 = text.parse().ok()?;
    let us = (v * scale).round();
    (us.is_finite() && us.abs() < 9.0e18).then_some(us as i64)
}

impl EventSource for TextReader {
    fn geometry(&self) -> Option<(u16, u16)> {
        None
    }

    fn fraction_read(&self) -> f64 {
        if self.len == 0 {
            1.0
        } else {
            (self.read as f64 / self.len as f64).min(1.0)
        }
    }

    fn next_chunk(&mut self, out: &mut Vec<Event>) -> Result<bool, EventError> {
        for _ in 0..CHUNK_LINES {
            self.line.clear();
            let n = self
                .reader
                .read_line(&mut self.line)
                .map_err(|source| EventError::Io {
                    path: self.path.clone(),
                    source,
                })?;
            if n == 0 {
                return Ok(false);
            }
            self.read += n as u64;
            self.line_number += 1;
            let text = self.line.trim();
            if text.is_empty() || text.starts_with('#') {
                continue;
            }
            match self.parse(text) {
                Ok(e) => {
                    self.seen_data = true;
                    out.push(e);
                }
                Err(_) if !self.seen_data => {
                    // The first line that is not a comment may be a header, once.
                    self.seen_data = true;
                    continue;
                }
                Err(what) => {
                    return Err(EventError::Line {
                        path: self.path.clone(),
                        line: self.line_number,
                        what,
                    });
                }
            }
        }
        Ok(true)
    }
}

/// Writes events as `t_us,x,y,on` lines under that header.
pub struct TextWriter {
    path: PathBuf,
    file: BufWriter<std::fs::File>,
    written: u64,
}

impl TextWriter {
    /// Creates the file and writes the header line.
    pub fn create(path: &Path) -> Result<Self, EventError> {
        let io = |source| EventError::Io {
            path: path.to_path_buf(),
            source,
        };
        let mut file = BufWriter::new(std::fs::File::create(path).map_err(io)?);
        writeln!(file, "t_us,x,y,on").map_err(io)?;
        Ok(Self {
            path: path.to_path_buf(),
            file,
            written: 0,
        })
    }

    /// Appends events.
    pub fn write(&mut self, events: &[Event]) -> Result<(), EventError> {
        for e in events {
            writeln!(self.file, "{},{},{},{}", e.t_us, e.x, e.y, u8::from(e.on)).map_err(
                |source| EventError::Io {
                    path: self.path.clone(),
                    source,
                },
            )?;
        }
        self.written += events.len() as u64;
        Ok(())
    }

    /// Flushes the file; returns the events written.
    pub fn finish(mut self) -> Result<u64, EventError> {
        self.file.flush().map_err(|source| EventError::Io {
            path: self.path.clone(),
            source,
        })?;
        Ok(self.written)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn read_all(path: &Path, layout: TextLayout) -> Result<Vec<Event>, EventError> {
        let mut r = TextReader::open(path, layout)?;
        let mut out = Vec::new();
        while r.next_chunk(&mut out)? {}
        Ok(out)
    }

    #[test]
    fn columns_units_and_polarity_spellings_parse_and_a_bad_line_is_named() {
        let path = std::env::temp_dir().join(format!("oscilens-text-{}.txt", std::process::id()));
        std::fs::write(
            &path,
            "# comment first\nx y p t\n# comment\n3 4 ON 0.0000015\n5 6 -1 1.25\n\n7 8 true 2\n",
        )
        .unwrap();
        let layout = TextLayout {
            columns: [3, 0, 1, 2],
            time_unit: TimeUnit::S,
        };
        let ev = |t_us, x, y, on| Event { t_us, x, y, on };
        assert_eq!(
            read_all(&path, layout).unwrap(),
            vec![
                ev(2, 3, 4, true),
                ev(1_250_000, 5, 6, false),
                ev(2_000_000, 7, 8, true)
            ]
        );
        let out = path.with_extension("csv");
        let mut w = TextWriter::create(&out).unwrap();
        w.write(&read_all(&path, layout).unwrap()).unwrap();
        assert_eq!(w.finish().unwrap(), 3);
        let back = read_all(&out, TextLayout::default()).unwrap();
        assert_eq!(back, read_all(&path, layout).unwrap());
        std::fs::write(&path, "1,2,3,1\n2,2,70000,0\n").unwrap();
        let e = read_all(&path, TextLayout::default())
            .unwrap_err()
            .to_string();
        assert!(e.contains("line 2") && e.contains("not `70000`"), "{e}");
        assert_eq!(parse_time("1499", TimeUnit::Ns), Some(1));
        std::fs::remove_file(path).unwrap();
        std::fs::remove_file(out).unwrap();
    }
}
