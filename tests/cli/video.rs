//! `video info` and `video export` on a Photron recording and an H.264 MP4.

use std::path::PathBuf;

use crate::common::{fails_with, shared, succeeds, temp_dir};
/// `video info --json` reports `info` (frames, width, height, bit depth) and
/// `timing` (fps, duration s); `video export --range` writes exactly `files`.
fn check_video_info_and_export(
    file: &std::path::Path,
    info: [i64; 4],
    timing: (f64, f64),
    range: &str,
    files: &[&str],
) -> PathBuf {
    let out = succeeds(&["video", "info", file.to_str().unwrap(), "--json"]);
    let s: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let found = ["frames", "width", "height", "bit_depth"].map(|k| s[k].as_i64().unwrap_or(-1));
    assert_eq!(found, info, "{s}");
    assert_eq!(
        (s["fps"].as_f64(), s["duration_s"].as_f64()),
        (Some(timing.0), Some(timing.1))
    );
    let dir = temp_dir(&format!(
        "video-export-{}",
        file.file_stem().unwrap().to_string_lossy()
    ));
    succeeds(&[
        "video",
        "export",
        file.to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
        "--range",
        range,
    ]);
    let mut written: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    written.sort();
    assert_eq!(written, files);
    dir
}

#[test]
fn video_info_and_export_read_the_photron_showcase() {
    let file = shared("pyidi/data_showcase.cih");
    let dir = check_video_info_and_export(
        &file,
        [75, 640, 40, 8],
        (150.0, 0.5),
        "70..",
        &[
            "frame_000070.png",
            "frame_000071.png",
            "frame_000072.png",
            "frame_000073.png",
            "frame_000074.png",
        ],
    );
    fails_with(
        &[
            "video",
            "export",
            file.to_str().unwrap(),
            "--out",
            dir.to_str().unwrap(),
            "--range",
            "9..3",
        ],
        "expected A..B",
    );
}

#[test]
fn video_info_and_export_read_an_h264_mp4() {
    let file = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../core/tests/data/mp4/high_bframes.mp4");
    check_video_info_and_export(
        &file,
        [20, 176, 144, 8],
        (25.0, 0.8),
        "10..13",
        &["frame_000010.png", "frame_000011.png", "frame_000012.png"],
    );
}
