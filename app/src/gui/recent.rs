//! Recently used session files, remembered across runs: a JSON list of paths in
//! `recent.json` of the user's configuration folder (`$XDG_CONFIG_HOME/oscilens`, else
//! `~/.config/oscilens`), written atomically.

use std::path::{Path, PathBuf};

use oscilens_core::report::write_atomic;

/// Where the list lives for this user; None without a home folder.
pub fn default_path() -> Option<PathBuf> {
    let config = std::env::var_os("XDG_CONFIG_HOME")
        .map(PathBuf::from)
        .filter(|p| p.is_absolute())
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".config")))?;
    Some(config.join("oscilens").join("recent.json"))
}

/// Reads the list; a missing file is an empty list.
pub fn load(path: &Path) -> Result<Vec<PathBuf>, String> {
    match std::fs::read(path) {
        Ok(bytes) => serde_json::from_slice(&bytes)
            .map_err(|e| format!("{}: not a list of session paths: {e}", path.display())),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(Vec::new()),
        Err(e) => Err(format!("{}: {e}", path.display())),
    }
}

/// Writes the list, creating the folder.
pub fn save(path: &Path, recent: &[PathBuf]) -> Result<(), String> {
    let write = || -> std::io::Result<()> {
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir)?;
        }
        let json = serde_json::to_vec_pretty(recent).map_err(std::io::Error::other)?;
        write_atomic(path, &json)
    };
    write().map_err(|e| format!("{}: {e}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_missing_and_broken_files() {
        let dir = std::env::temp_dir().join(format!("oscilens-recent-{}", std::process::id()));
        let path = dir.join("nested/recent.json");
        assert_eq!(load(&path), Ok(vec![]));
        let list = vec![PathBuf::from("/a/one.json"), PathBuf::from("/b/two.json")];
        save(&path, &list).unwrap();
        assert_eq!(load(&path), Ok(list));
        std::fs::write(&path, b"{\"not\": \"a list\"}").unwrap();
        let err = load(&path).unwrap_err();
        assert!(
            err.contains("recent.json") && err.contains("not a list"),
            "{err}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
