//! `demo`, `process` and what every command shares: the help, progress on stderr.

use std::process::Command;

use crate::common::{fails_with, header, oscilens, read_json, succeeds, synthesised, temp_dir};
#[test]
fn demo_writes_results_and_reports_errors_at_the_noise_floor() {
    let dir = temp_dir("demo");
    let out = oscilens(&["demo", "--out", dir.to_str().unwrap()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("worst ratio to the noise floor"), "{text}");
    assert!(
        text.contains("truth 37.8919 Hz") && text.contains("mode 1 fitted"),
        "{text}"
    );
    for f in [
        "rig.json",
        "tracks2d.csv",
        "truth.csv",
        "trajectories.csv",
        "covariance.csv",
        "summary.json",
        "errors.txt",
        "spectra.csv",
        "psd.csv",
        "shapes.csv",
        "modes.csv",
        "filtered.csv",
        "report.uff",
        "time_history.png",
        "spectrum.png",
        "shape.png",
    ] {
        assert!(dir.join(f).is_file(), "{f} missing");
    }
    assert_eq!(
        header(&dir.join("trajectories.csv")),
        "frame,t_s,marker,x_mm,y_mm,z_mm"
    );
    assert_eq!(
        header(&dir.join("tracks2d.csv")),
        "frame,t_s,camera,marker,u_px,v_px"
    );
    let s = read_json(&dir.join("summary.json"));
    let stage = &s["reprojection_rms_px"];
    let (res, part, full) = (
        stage["resection"].as_f64().unwrap(),
        stage["partial_ba"].as_f64().unwrap(),
        stage["full_ba"].as_f64().unwrap(),
    );
    assert!(
        res > part && part > full && full < 0.07,
        "stage RMS {res} {part} {full}"
    );
    assert_eq!(s["frames"], 1000);
    assert_eq!(s["markers"], 30);
    assert_eq!(s["cameras"].as_array().unwrap().len(), 4);
    assert!(s["cameras"][0]["R"].is_array() && s["cameras"][0]["rms_px"].is_f64());
    let d = &s["dynamics"];
    assert!(
        (d["freq_hz"].as_f64().unwrap() / 37.8919 - 1.0).abs() < 1e-3,
        "{d}"
    );
    assert_eq!(d["modes"][2]["mode"], 1);
    assert!(d["modes"][2]["mac"].as_f64().unwrap() >= 0.999);
    assert_eq!(d["inputs"]["tracks"]["sha256"].as_str().unwrap().len(), 64);
    assert!(s["datum"]["scale_sigma"].as_f64().unwrap() > 0.0);
}

#[test]
fn process_runs_a_saved_session_like_the_workbench() {
    let dir = temp_dir("process");
    let d = dir.to_str().unwrap();
    assert!(
        oscilens(&["synth", "tracks", "--out", d, "--frames", "40"])
            .status
            .success()
    );
    let session = serde_json::json!({
        "version": 1,
        "input": {"kind": "files", "rig": format!("{d}/rig.json"), "tracks": format!("{d}/tracks2d.csv")},
        "settings": {"reference": "rest:0", "loss": "huber", "prior_sigma_mm": 0.5, "reject_sigmas": 5.0},
        "results": format!("{d}/results"),
    });
    let path = dir.join("session.json");
    std::fs::write(&path, serde_json::to_string_pretty(&session).unwrap()).unwrap();
    let out = oscilens(&["process", path.to_str().unwrap()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let s = read_json(&dir.join("results/summary.json"));
    assert_eq!(
        s["loss"], "huber",
        "the session's settings reach the pipeline"
    );
    assert_eq!(s["frames"], 40);
}

#[test]
fn process_tracks_the_frames_of_a_session_then_reconstructs() {
    let dir = synthesised(
        "process-frames",
        &["frames", "--frames", "6", "--marker-diameter-mm", "3.8"],
    );
    let d = dir.to_str().unwrap();
    let corners = read_json(&dir.join("corners.json"));
    let cameras: Vec<serde_json::Value> = ["cam1", "cam2", "cam3", "cam4"]
        .iter()
        .map(|c| serde_json::json!({"camera": c, "frames": format!("{d}/{c}"), "corners_px": corners["cameras"][c]}))
        .collect();
    let session = serde_json::json!({
        "version": 1,
        "input": {"kind": "frames", "rig": format!("{d}/rig.json"), "cameras": cameras},
        "results": format!("{d}/results"),
    });
    let path = dir.join("session.json");
    std::fs::write(&path, serde_json::to_string_pretty(&session).unwrap()).unwrap();
    let out = succeeds(&["process", path.to_str().unwrap()]);
    let s = read_json(&dir.join("results/summary.json"));
    assert_eq!(s["frames"], 6);
    // Six frames hold no vibration to analyse: said, not made up.
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("no dynamics report: dynamics: 6 samples")
    );
    assert!(
        s["dynamics"]["not_run"]
            .as_str()
            .unwrap()
            .contains("at least 16")
    );
    let rms = s["reprojection_rms_px"]["full_ba"].as_f64().unwrap();
    assert!(rms < 0.05, "full BA RMS {rms} px from tracked frames");
    assert_eq!(
        header(&dir.join("results/tracks2d.csv")),
        "frame,t_s,camera,marker,u_px,v_px"
    );

    let mut bad = session.clone();
    bad["input"]["cameras"][0]["camera"] = "cam9".into();
    std::fs::write(&path, serde_json::to_string(&bad).unwrap()).unwrap();
    fails_with(
        &["process", path.to_str().unwrap()],
        "camera \"cam9\" of the session is not in the rig",
    );
}

/// The help of every command that takes a recording lists every kind `frames::open`
/// reads, from the one list in the core.
#[test]
fn the_help_lists_every_kind_of_recording_that_is_read() {
    use oscilens_core::frames::RECORDING_KINDS;
    for args in [
        &["video", "info", "--help"][..],
        &["video", "export", "--help"],
        &["track", "grid", "--help"],
        &["track", "points", "--help"],
        &["calibrate", "--help"],
    ] {
        let out = succeeds(args);
        // clap wraps long help at the terminal's width: compare without line breaks.
        let text: String = String::from_utf8_lossy(&out.stdout)
            .split_whitespace()
            .collect::<Vec<_>>()
            .join(" ");
        for (_, _, words) in RECORDING_KINDS {
            assert!(
                text.contains(words),
                "{args:?} does not list {words:?}:\n{text}"
            );
        }
        assert!(text.contains("PNG, TIFF, JPEG, BMP"), "{args:?}: {text}");
    }
}

/// Long commands show their stages: a line per stage in a log or a pipe, and on a
/// terminal (here a pseudo-terminal made by `script`, where it is installed) a bar
/// with the fraction, the rate and the time left.
#[test]
fn long_commands_report_their_stages_as_lines_or_on_a_terminal_as_bars() {
    let dir = temp_dir("progress");
    let d = dir.to_str().unwrap();
    let out = succeeds(&[
        "synth",
        "frames",
        "--out",
        d,
        "--frames",
        "3",
        "--cameras",
        "2",
    ]);
    let log = String::from_utf8_lossy(&out.stderr);
    assert!(log.lines().any(|l| l.starts_with("… ")), "{log}");
    let has_script = Command::new("script")
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());
    if !has_script {
        eprintln!("no `script` here: the terminal bar is not checked");
        return;
    }
    let command = format!(
        "{} synth frames --out {d}/tty --frames 3 --cameras 2",
        env!("CARGO_BIN_EXE_oscilens")
    );
    let tty = Command::new("script")
        .args(["-qec", &command, "/dev/null"])
        .output()
        .unwrap();
    assert!(tty.status.success());
    let screen = String::from_utf8_lossy(&tty.stdout);
    assert!(
        screen.contains("%/s") && screen.contains(" left") && screen.contains("100 %"),
        "{screen}"
    );
}
