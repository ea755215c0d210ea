//! What every family of CLI tests shares: running the binary (and asserting it
//! succeeds, or fails with a message), a fresh folder per test, the shared data, and
//! reading what the commands write.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

pub fn oscilens(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_oscilens"))
        .args(args)
        .output()
        .expect("oscilens runs")
}

pub fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("oscilens-cli-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A file of the shared test data beside the checkout; OSCILENS_DATA overrides the place.
pub fn shared(path: &str) -> PathBuf {
    std::env::var_os("OSCILENS_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data"))
        .join(path)
}

/// Runs oscilens and asserts it succeeds, showing its stderr otherwise.
pub fn succeeds(args: &[&str]) -> Output {
    let out = oscilens(args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// Runs oscilens and asserts it fails with a message containing `expected`.
pub fn fails_with(args: &[&str], expected: &str) {
    let out = oscilens(args);
    assert!(!out.status.success(), "{args:?} succeeded");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains(expected), "{err}");
}

pub fn read_json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

pub fn header(path: &Path) -> String {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .next()
        .unwrap()
        .to_string()
}

/// The arguments as `&str`.
pub fn strs(a: &[String]) -> Vec<&str> {
    a.iter().map(String::as_str).collect()
}

/// `trajectories.csv` or `truth.csv` as (frame, marker) → position (mm).
pub fn positions(path: &Path) -> std::collections::HashMap<(u32, u32), [f64; 3]> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            let v = |i: usize| f[i].parse::<f64>().unwrap();
            (
                (f[0].parse().unwrap(), f[2].parse().unwrap()),
                [v(3), v(4), v(5)],
            )
        })
        .collect()
}

/// The first `n` lines of `text`.
pub fn text_lines(text: &str, n: usize) -> String {
    text.lines().take(n).map(|l| format!("{l}\n")).collect()
}
