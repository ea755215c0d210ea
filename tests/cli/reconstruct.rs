//! `synth tracks` → `reconstruct` and `triangulate`, BAL, and bad files refused by name.

use std::path::Path;

use crate::common::{
    fails_with, header, oscilens, read_json, shared, succeeds, synthesised, temp_dir,
};
/// The Ladybug BAL problem's initial cost ½Σr² (../shared/data/README.md).
const BAL_INITIAL_COST: f64 = 2.345198e5;

/// SciPy's least_squares (trf, ftol 1e-8) reaches 3001.38; the issue asks ≤ 3001.40.
const BAL_MAX_FINAL_COST: f64 = 3001.40;

#[test]
fn reconstruct_applies_a_frame_cameras_clock_offset() {
    let dir = synthesised(
        "clock-offset",
        &["tracks", "--frames", "100", "--late-camera", "cam2:400"],
    );
    let d = dir.to_str().unwrap();
    let out = format!("{d}/rec");
    let args = |extra: &[&str]| -> Vec<String> {
        [
            "reconstruct",
            "--rig",
            &format!("{d}/rig.json"),
            "--tracks",
            &format!("{d}/tracks2d.csv"),
            "--out",
            &out,
        ]
        .iter()
        .chain(extra)
        .map(|s| s.to_string())
        .collect()
    };
    let run = |a: Vec<String>| succeeds(&a.iter().map(String::as_str).collect::<Vec<_>>());
    run(args(&["--clock-offset", "cam2:400"]));
    let s = read_json(&Path::new(&out).join("summary.json"));
    assert!(
        (s["clock_offsets_s"]["cam2"].as_f64().unwrap() - 4e-4).abs() < 1e-12,
        "{s}"
    );
    let bad = args(&["--clock-offset", "cam9:400"]);
    fails_with(
        &bad.iter().map(String::as_str).collect::<Vec<_>>(),
        "no such camera",
    );
    fails_with(
        &["synth", "tracks", "--out", d, "--late-camera", "2:400"],
        "expected camK:MICROSECONDS",
    );
}

#[test]
fn triangulate_makes_3d_from_the_tracks_of_cameras_with_known_poses() {
    let dir = synthesised("triangulate", &["tracks", "--frames", "50"]);
    let d = dir.to_str().unwrap();
    let out = dir.join("tri");
    let text = succeeds(&[
        "triangulate",
        "--rig",
        &format!("{d}/truth_rig.json"),
        "--tracks",
        &format!("{d}/tracks2d.csv"),
        "--out",
        out.to_str().unwrap(),
    ])
    .stdout;
    let text = String::from_utf8_lossy(&text);
    assert!(text.contains("of 30 markers × 50 frames"), "{text}");
    let s = read_json(&out.join("summary.json"));
    let sigma = s["noise_sigma_px"].as_f64().unwrap();
    assert!((sigma / 0.05 - 1.0).abs() < 0.15, "{sigma} px");
    assert_eq!(
        header(&out.join("trajectories.csv")),
        "frame,t_s,marker,x_mm,y_mm,z_mm"
    );
    assert!(header(&out.join("covariance.csv")).starts_with("frame,marker,sxx_mm2"));
    // The rig without poses cannot triangulate; one camera's points neither.
    fails_with(
        &[
            "triangulate",
            "--rig",
            &format!("{d}/rig.json"),
            "--tracks",
            &format!("{d}/tracks2d.csv"),
            "--out",
            d,
        ],
        "two or more cameras with known poses",
    );
    let points = dir.join("points.csv");
    std::fs::write(
        &points,
        "frame,t_s,point,u_px,v_px,quality\n0,0,0,1,2,0.9\n",
    )
    .unwrap();
    fails_with(
        &[
            "triangulate",
            "--rig",
            &format!("{d}/truth_rig.json"),
            "--points",
            &format!("cam1={}", points.display()),
            "--out",
            d,
        ],
        "two or more cameras' points",
    );
}

#[test]
fn synth_then_reconstruct_with_mean_reference() {
    let dir = temp_dir("roundtrip");
    let d = dir.to_str().unwrap();
    let out = oscilens(&[
        "synth",
        "tracks",
        "--preset",
        "beam-mode2",
        "--out",
        d,
        "--frames",
        "200",
        "--outliers",
        "0.01",
        "--seed",
        "7",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let rig = read_json(&dir.join("rig.json"));
    assert!(
        rig["cameras"][0].get("pose").is_none(),
        "rig.json must not carry the true poses"
    );
    assert_eq!(rig["grid"]["nominal_mm"].as_array().unwrap().len(), 30);
    let result = dir.join("result");
    let out = oscilens(&[
        "reconstruct",
        "--rig",
        &format!("{d}/rig.json"),
        "--tracks",
        &format!("{d}/tracks2d.csv"),
        "--out",
        result.to_str().unwrap(),
        "--reference",
        "mean",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let s = read_json(&result.join("summary.json"));
    assert_eq!(s["reference"], "mean");
    let rejected = s["rejected_observations"].as_u64().unwrap();
    let observations = s["observations"].as_u64().unwrap();
    // About 1 % of the observations are 50 px outliers.
    assert!(
        (0.006..0.014).contains(&(rejected as f64 / observations as f64)),
        "rejected {rejected} of {observations}"
    );
    assert!(s["reprojection_rms_px"]["full_ba"].as_f64().unwrap() < 0.07);
}

#[test]
fn bal_ladybug_reaches_scipy_cost() {
    let file = shared("bal/bal-ladybug-problem-49-7776-pre-shrink-1800.txt");
    let out = oscilens(&["bal", file.to_str().unwrap(), "--json"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let initial = j["initial_cost"].as_f64().unwrap();
    let fin = j["final_cost"].as_f64().unwrap();
    assert!(
        (initial / BAL_INITIAL_COST - 1.0).abs() < 5e-7,
        "initial cost {initial}"
    );
    assert!(fin <= BAL_MAX_FINAL_COST, "final cost {fin}");
    assert_eq!(j["observations"], 10863);
}

#[test]
fn bad_files_get_errors_that_name_the_place() {
    let dir = temp_dir("bad");
    let d = dir.to_str().unwrap();
    assert!(
        oscilens(&["synth", "tracks", "--out", d, "--frames", "5"])
            .status
            .success()
    );
    let rig_path = dir.join("rig.json");

    // A rig whose first camera lacks "fx".
    let text = std::fs::read_to_string(&rig_path).unwrap();
    let bad_rig = dir.join("bad_rig.json");
    std::fs::write(&bad_rig, text.replacen("\"fx\"", "\"fxx\"", 1)).unwrap();
    let out = oscilens(&[
        "reconstruct",
        "--rig",
        bad_rig.to_str().unwrap(),
        "--tracks",
        &format!("{d}/tracks2d.csv"),
        "--out",
        d,
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        err.contains("bad_rig.json") && err.contains("line") && err.contains("fx"),
        "{err}"
    );

    // A tracks file with a broken number on line 3.
    let tracks = std::fs::read_to_string(dir.join("tracks2d.csv")).unwrap();
    let mut lines: Vec<String> = tracks.lines().map(str::to_string).collect();
    lines[2] = lines[2].replacen(",", ",x", 5);
    let bad_tracks = dir.join("bad_tracks.csv");
    std::fs::write(&bad_tracks, lines.join("\n")).unwrap();
    let out = oscilens(&[
        "reconstruct",
        "--rig",
        rig_path.to_str().unwrap(),
        "--tracks",
        bad_tracks.to_str().unwrap(),
        "--out",
        d,
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(err.contains("bad_tracks.csv: line 3, field"), "{err}");

    // An unknown camera name.
    let renamed = tracks.replace(",cam2,", ",camX,");
    let unknown = dir.join("unknown_camera.csv");
    std::fs::write(&unknown, renamed).unwrap();
    let out = oscilens(&[
        "reconstruct",
        "--rig",
        rig_path.to_str().unwrap(),
        "--tracks",
        unknown.to_str().unwrap(),
        "--out",
        d,
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("camera \"camX\" is not in the rig"), "{err}");

    // A truncated BAL file.
    let bal = dir.join("short.bal");
    std::fs::write(&bal, "2 1 1\n0 0 1.0 2.0\n0.1\n").unwrap();
    let out = oscilens(&["bal", bal.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("short.bal: line 3: expected parameter of camera 0"),
        "{err}"
    );

    // A reference frame past the end.
    let out = oscilens(&[
        "reconstruct",
        "--rig",
        rig_path.to_str().unwrap(),
        "--tracks",
        &format!("{d}/tracks2d.csv"),
        "--out",
        d,
        "--reference",
        "rest:99",
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("reference frame 99 is beyond the last frame 4"),
        "{err}"
    );
}
