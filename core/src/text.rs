//! Text inputs as labs' tools write them: UTF-8, with or without the byte-order mark
//! that Windows editors and spreadsheets put first (a file is the same file either way).

use std::path::Path;

/// The UTF-8 byte-order mark.
const BOM: char = '\u{feff}';

/// `text` without a leading byte-order mark.
pub fn without_bom(text: &str) -> &str {
    text.strip_prefix(BOM).unwrap_or(text)
}

/// Reads a UTF-8 text file, a leading byte-order mark left out.
pub fn read_text(path: &Path) -> std::io::Result<String> {
    let mut text = std::fs::read_to_string(path)?;
    if text.starts_with(BOM) {
        text.drain(..BOM.len_utf8());
    }
    Ok(text)
}

/// A number as a message shows it: as Rust writes it for everyday magnitudes, in
/// exponent form (1e308) beyond a billion, where the digits would fill the line.
pub fn shown(v: f64) -> String {
    if v.abs() >= 1e9 {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_byte_order_mark_is_left_out_and_nothing_else() {
        assert_eq!(without_bom("\u{feff}{\"a\": 1}"), "{\"a\": 1}");
        assert_eq!(without_bom("x\u{feff}"), "x\u{feff}");
        let path = std::env::temp_dir().join(format!("oscilens-bom-{}", std::process::id()));
        std::fs::write(&path, "\u{feff}t_s,z_mm\n").unwrap();
        assert_eq!(read_text(&path).unwrap(), "t_s,z_mm\n");
    }

    #[test]
    fn absurd_magnitudes_are_shown_in_exponent_form() {
        assert_eq!(shown(1e308), "1e308");
        assert_eq!(shown(-4e9), "-4e9");
        assert_eq!(shown(1180.5), "1180.5");
    }
}
