//! What every family of CLI tests shares: running the binary (and asserting it
//! succeeds, or fails with a message), a fresh folder per test, the shared data, and
//! reading what the commands write.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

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

/// A fresh folder `name` with `oscilens synth KIND --out FOLDER ARGS…` written into it
/// (`kind_and_args`: KIND, then ARGS).
pub fn synthesised(name: &str, kind_and_args: &[&str]) -> PathBuf {
    let dir = temp_dir(name);
    let (kind, args) = kind_and_args.split_first().expect("a kind of synthesis");
    let mut command = vec!["synth", kind, "--out", dir.to_str().unwrap()];
    command.extend_from_slice(args);
    succeeds(&command);
    dir
}

/// Three frames of two cameras of the synthetic rig (`synth frames --frames 3 --cameras
/// 2`), made once per test binary; the tests that share them only read them.
pub fn two_camera_frames() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        synthesised(
            "shared-frames",
            &["frames", "--frames", "3", "--cameras", "2"],
        )
    })
}
