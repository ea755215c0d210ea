//! The text header that Prophesee writes before the binary words of EVT 2.0, EVT 3.0
//! and DAT files: lines that start with `%`, optionally closed by `% end`.

use std::io::{BufRead, BufReader, Read};
use std::path::Path;

use super::EventError;

/// The longest header line accepted (bytes).
const MAX_LINE: usize = 4096;
/// The most header lines accepted.
const MAX_LINES: usize = 1024;

/// A parsed `%` header.
#[derive(Debug, Clone, Default)]
pub(crate) struct PercentHeader {
    /// Bytes the header takes; the binary part starts here.
    pub bytes: u64,
    /// The lines without the leading `%` and surrounding blanks.
    pub lines: Vec<String>,
}

impl PercentHeader {
    /// Reads the header from the start of `reader`, leaving it at the first binary byte.
    pub fn read(reader: &mut BufReader<std::fs::File>, path: &Path) -> Result<Self, EventError> {
        let io = |source| EventError::Io {
            path: path.to_path_buf(),
            source,
        };
        let mut header = Self::default();
        loop {
            let peek = reader.fill_buf().map_err(io)?;
            if peek.first() != Some(&b'%') {
                return Ok(header);
            }
            let mut line = Vec::new();
            let n = (&mut *reader)
                .take(MAX_LINE as u64 + 1)
                .read_until(b'\n', &mut line)
                .map_err(io)?;
            if line.len() > MAX_LINE || header.lines.len() >= MAX_LINES {
                return Err(EventError::Format {
                    path: path.to_path_buf(),
                    offset: header.bytes,
                    what: format!(
                        "a header of at most {MAX_LINES} lines of at most {MAX_LINE} bytes"
                    ),
                });
            }
            header.bytes += n as u64;
            let text = String::from_utf8_lossy(&line);
            let text = text.trim_start_matches('%').trim().to_string();
            if text == "end" {
                return Ok(header);
            }
            header.lines.push(text);
        }
    }

    /// Opens `path` and reads its header, which must name `format` (e.g. `EVT3`) when
    /// it names one (`name` is how the error says it); returns the reader positioned
    /// after the header.
    pub fn open_expecting(
        path: &Path,
        format: &str,
        name: &str,
    ) -> Result<(BufReader<std::fs::File>, Self), EventError> {
        let file = std::fs::File::open(path).map_err(|source| EventError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let mut reader = BufReader::new(file);
        let header = Self::read(&mut reader, path)?;
        if let Some(v) = header.evt_format()
            && v != format
        {
            return Err(EventError::Format {
                path: path.to_path_buf(),
                offset: 0,
                what: format!("the header says {v}, not {name}"),
            });
        }
        Ok((reader, header))
    }

    /// The value of the first line `key value…`.
    pub fn value(&self, key: &str) -> Option<&str> {
        self.lines.iter().find_map(|l| {
            let rest = l.strip_prefix(key)?;
            rest.starts_with([' ', '\t']).then(|| rest.trim())
        })
    }

    /// The event format the header names, e.g. `EVT2`, `EVT3` (from `% evt 3.0` or
    /// `% format EVT3;…`), upper case without dots or blanks.
    pub fn evt_format(&self) -> Option<String> {
        let v = self
            .value("format")
            .and_then(|f| f.split(';').next())
            .map(str::to_string)
            .or_else(|| self.value("evt").map(|v| format!("EVT{v}")))?;
        let v = v.replace([' ', '.'], "").to_ascii_uppercase();
        Some(
            v.strip_suffix('0')
                .filter(|s| s.len() > 3)
                .unwrap_or(&v)
                .to_string(),
        )
    }

    /// The sensor size (px): `% geometry WxH`, `% format …;width=W;height=H`,
    /// `% Width W` with `% Height H`, or the sensor generation in `% plugin_name`.
    pub fn geometry(&self) -> Option<(u16, u16)> {
        if let Some(g) = self.value("geometry") {
            let (w, h) = g.split_once('x')?;
            return Some((w.trim().parse().ok()?, h.trim().parse().ok()?));
        }
        if let Some(f) = self.value("format") {
            let field = |name: &str| {
                f.split(';').find_map(|kv| {
                    let (k, v) = kv.split_once('=')?;
                    (k.trim() == name).then(|| v.trim().parse().ok())?
                })
            };
            if let (Some(w), Some(h)) = (field("width"), field("height")) {
                return Some((w, h));
            }
        }
        let number = |key: &str| self.value(key).and_then(|v| v.parse().ok());
        if let (Some(w), Some(h)) = (number("Width"), number("Height")) {
            return Some((w, h));
        }
        let plugin = self.value("plugin_name")?.to_ascii_lowercase();
        if plugin.contains("gen41") || plugin.contains("imx636") || plugin.contains("imx646") {
            Some((1280, 720))
        } else if plugin.contains("gen3") {
            Some((640, 480))
        } else if plugin.contains("imx8") {
            Some((320, 320))
        } else {
            None
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header(text: &str) -> PercentHeader {
        let path = std::env::temp_dir().join(format!(
            "oscilens-header-{}-{}.raw",
            std::process::id(),
            text.len()
        ));
        let mut bytes = text.as_bytes().to_vec();
        bytes.extend([0x2d, 0x8b]);
        std::fs::write(&path, bytes).unwrap();
        let mut reader = BufReader::new(std::fs::File::open(&path).unwrap());
        let h = PercentHeader::read(&mut reader, &path).unwrap();
        let mut rest = Vec::new();
        reader.read_to_end(&mut rest).unwrap();
        assert_eq!(rest, [0x2d, 0x8b]);
        std::fs::remove_file(path).unwrap();
        h
    }

    #[test]
    fn versions_and_sizes_come_from_any_of_the_header_spellings() {
        let h = header("% evt 3.0\n% plugin_name hal_plugin_gen41_evk3\n");
        assert_eq!(h.evt_format().as_deref(), Some("EVT3"));
        assert_eq!(h.geometry(), Some((1280, 720)));
        let h = header("% format EVT2;height=480;width=640\n% end\n");
        assert_eq!(h.evt_format().as_deref(), Some("EVT2"));
        assert_eq!(h.geometry(), Some((640, 480)));
        let h = header("% evt 2.0\n% geometry 304x240\n% end\n");
        assert_eq!(
            (h.evt_format().as_deref(), h.geometry()),
            (Some("EVT2"), Some((304, 240)))
        );
        let h = header("% Version 2\n% Height 100\n% Width 120\n");
        assert_eq!(
            (h.value("Version"), h.geometry()),
            (Some("2"), Some((120, 100)))
        );
        assert_eq!(h.evt_format(), None);
    }
}
