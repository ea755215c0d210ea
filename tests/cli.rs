//! End-to-end runs of the `oscilens` binary: demo, synth → reconstruct, BAL, bad files.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The Ladybug BAL problem's initial cost ½Σr² (../shared/data/README.md).
const BAL_INITIAL_COST: f64 = 2.345198e5;
/// SciPy's least_squares (trf, ftol 1e-8) reaches 3001.38; the issue asks ≤ 3001.40.
const BAL_MAX_FINAL_COST: f64 = 3001.40;

fn oscilens(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_oscilens"))
        .args(args)
        .output()
        .expect("oscilens runs")
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("oscilens-cli-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A file of the shared test data beside the checkout; OSCILENS_DATA overrides the place.
fn shared(path: &str) -> PathBuf {
    std::env::var_os("OSCILENS_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data"))
        .join(path)
}

/// Runs oscilens and asserts it succeeds, showing its stderr otherwise.
fn succeeds(args: &[&str]) -> Output {
    let out = oscilens(args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// Runs oscilens and asserts it fails with a message containing `expected`.
fn fails_with(args: &[&str], expected: &str) {
    let out = oscilens(args);
    assert!(!out.status.success(), "{args:?} succeeded");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains(expected), "{err}");
}

fn read_json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn header(path: &Path) -> String {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .next()
        .unwrap()
        .to_string()
}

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

/// Writes a simulated vibrometer file of marker `j`'s Z from `truth.csv`: its clock
/// `offset_s` ahead, in µm.
fn vibrometer_from_truth(truth: &Path, j: usize, offset_s: f64, out: &Path) {
    let text = std::fs::read_to_string(truth).unwrap();
    let mut rows = String::from("t_s,tip_um\n");
    for line in text.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        if f[2] == j.to_string() {
            let t: f64 = f[1].parse().unwrap();
            let z: f64 = f[5].parse().unwrap();
            rows += &format!("{:.7},{:.4}\n", t + offset_s, 1e3 * z);
        }
    }
    std::fs::write(out, rows).unwrap();
}

#[test]
fn dynamics_reports_a_reconstruction_and_compares_a_vibrometer() {
    let dir = temp_dir("dynamics");
    let d = dir.to_str().unwrap();
    succeeds(&["synth", "tracks", "--out", d, "--frames", "300"]);
    let rec = format!("{d}/rec");
    succeeds(&[
        "reconstruct",
        "--rig",
        &format!("{d}/rig.json"),
        "--tracks",
        &format!("{d}/tracks2d.csv"),
        "--out",
        &rec,
    ]);
    let vib = dir.join("vibrometer.csv");
    vibrometer_from_truth(&dir.join("truth.csv"), 28, 0.0042, &vib);
    let report = format!("{d}/report");
    let trajectories = format!("{rec}/trajectories.csv");
    let out = succeeds(&[
        "dynamics",
        "--trajectories",
        &trajectories,
        "--rig",
        &format!("{d}/rig.json"),
        "--out",
        &report,
        "--reference",
        vib.to_str().unwrap(),
        "--reference-marker",
        "28",
        "--reference-axis",
        "z",
    ]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("mode 1 fitted"), "{text}");
    let s = read_json(&Path::new(&report).join("summary.json"));
    let c = &s["dynamics"]["comparison"];
    // The offset within a tenth of a frame (1 ms).
    assert!(
        (c["offset_s"].as_f64().unwrap() - 0.0042).abs() < 1e-4,
        "{c}"
    );
    assert!(c["rmse_mm"].as_f64().unwrap() < 0.05, "{c}");
    assert!(s["dynamics"]["inputs"]["reference"]["sha256"].is_string());
    assert_eq!(
        header(&Path::new(&report).join("comparison.csv")),
        "t_s,camera_mm,reference_mm,error_mm"
    );
    for f in ["comparison.png", "shape.png", "report.uff"] {
        assert!(Path::new(&report).join(f).is_file(), "{f}");
    }
    // The other form of reference: a table of amplitudes per marker, here the truth's.
    let table = dir.join("amplitudes.csv");
    {
        let truth = std::fs::read_to_string(dir.join("truth.csv")).unwrap();
        let z: Vec<(usize, f64)> = truth
            .lines()
            .skip(1)
            .map(|l| l.split(',').collect::<Vec<_>>())
            .map(|f| (f[2].parse().unwrap(), f[5].parse().unwrap()))
            .collect();
        let mut rows = String::from("marker,axis,amp_um\n");
        for j in [10, 19, 28] {
            let v: Vec<f64> = z.iter().filter(|p| p.0 == j).map(|p| p.1).collect();
            let (lo, hi) = v
                .iter()
                .fold((f64::MAX, f64::MIN), |m, x| (m.0.min(*x), m.1.max(*x)));
            rows += &format!("{j},z,{:.3}\n", 500.0 * (hi - lo));
        }
        std::fs::write(&table, rows).unwrap();
    }
    let out = succeeds(&[
        "dynamics",
        "--trajectories",
        &trajectories,
        "--out",
        &report,
        "--reference-amplitudes",
        table.to_str().unwrap(),
    ]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("3 markers, RMS difference"), "{text}");
    let s = read_json(&Path::new(&report).join("summary.json"));
    let rms = s["dynamics"]["amplitude_comparison"]["rms_difference_mm"]
        .as_f64()
        .unwrap();
    // The truth's half peak-to-peak of sampled cycles is within 1 % of the amplitude.
    assert!(rms < 0.02, "{rms} mm");
    assert_eq!(
        header(&Path::new(&report).join("amplitude_comparison.csv")),
        "marker,axis,camera_amp_mm,camera_amp_std_mm,reference_amp_mm,difference_mm"
    );

    // The error bars came from covariance.csv and summary.json beside the trajectories.
    let shapes = std::fs::read_to_string(Path::new(&report).join("shapes.csv")).unwrap();
    let tip = shapes
        .lines()
        .find(|l| l.starts_with("28,") && l.contains(",z,"))
        .unwrap();
    let datum_std: f64 = tip.rsplit(',').next().unwrap().parse().unwrap();
    assert!(datum_std > 0.0, "{tip}");

    // Refused: a reference in pixels for millimetres, a band that is not one, a
    // frequency past Nyquist, a marker the file does not have.
    let px = dir.join("px.csv");
    std::fs::write(
        &px,
        std::fs::read_to_string(&vib)
            .unwrap()
            .replace("tip_um", "tip_px"),
    )
    .unwrap();
    let base = [
        "dynamics",
        "--trajectories",
        &trajectories,
        "--out",
        &report,
    ];
    let with = |extra: &[&str]| -> Vec<String> {
        base.iter().chain(extra).map(|s| s.to_string()).collect()
    };
    let run = |args: Vec<String>, expected: &str| {
        fails_with(
            &args.iter().map(String::as_str).collect::<Vec<_>>(),
            expected,
        )
    };
    run(
        with(&[
            "--reference",
            px.to_str().unwrap(),
            "--reference-marker",
            "28",
            "--reference-axis",
            "z",
        ]),
        "in px, the histories in mm",
    );
    run(with(&["--bandpass", "40"]), "expected two numbers");
    run(with(&["--freq-hz", "800"]), "Nyquist");
    run(
        with(&[
            "--reference",
            vib.to_str().unwrap(),
            "--reference-marker",
            "99",
            "--reference-axis",
            "z",
        ]),
        "beyond the 30 markers",
    );
    run(
        with(&["--reference", vib.to_str().unwrap()]),
        "--reference-marker",
    );
}

#[test]
fn reconstruct_applies_a_frame_cameras_clock_offset() {
    let dir = temp_dir("clock-offset");
    let d = dir.to_str().unwrap();
    succeeds(&[
        "synth",
        "tracks",
        "--out",
        d,
        "--frames",
        "100",
        "--late-camera",
        "cam2:400",
    ]);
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
    let dir = temp_dir("triangulate");
    let d = dir.to_str().unwrap();
    succeeds(&["synth", "tracks", "--out", d, "--frames", "50"]);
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
fn dynamics_reads_the_points_of_track_points_in_pixels() {
    let dir = temp_dir("dynamics-points");
    // Two keypoints at 100 frames/s: point 0 moves 1.5 px along u at 12.5 Hz, point 1
    // half as much in antiphase; point 1 is lost for three frames.
    let mut rows = String::from("frame,t_s,point,u_px,v_px,quality\n");
    for f in 0..200 {
        let t = f as f64 / 100.0;
        let s = (2.0 * std::f64::consts::PI * 12.5 * t).sin();
        rows += &format!("{f},{t},0,{:.6},200.0,0.99\n", 320.0 + 1.5 * s);
        if !(50..53).contains(&f) {
            rows += &format!("{f},{t},1,{:.6},210.0,0.98\n", 340.0 - 0.75 * s);
        }
    }
    let points = dir.join("points.csv");
    std::fs::write(&points, rows).unwrap();
    let report = dir.join("report");
    let out = succeeds(&[
        "dynamics",
        "--points",
        points.to_str().unwrap(),
        "--out",
        report.to_str().unwrap(),
    ]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("12.5000 Hz (found)"), "{text}");
    assert!(text.contains("the beam is not known"), "{text}");
    assert_eq!(
        header(&report.join("spectra.csv")),
        "marker,axis,freq_hz,amp_px"
    );
    let shapes = std::fs::read_to_string(report.join("shapes.csv")).unwrap();
    let amp = |prefix: &str| -> f64 {
        let line = shapes.lines().find(|l| l.starts_with(prefix)).unwrap();
        line.split(',').nth(8).unwrap().parse().unwrap()
    };
    // Signed against point 0, the largest: point 1 moves against it.
    assert!(
        (amp("0,") - 1.5).abs() < 1e-4 && (amp("1,") + 0.75).abs() < 1e-4,
        "{shapes}"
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
fn synth_frames_writes_png_frames_truth_and_corners() {
    let dir = temp_dir("frames");
    let d = dir.to_str().unwrap();
    succeeds(&[
        "synth",
        "frames",
        "--out",
        d,
        "--frames",
        "3",
        "--cameras",
        "2",
        "--clutter",
        "4",
        "--occlude",
        "5:1:1:0.5",
        "--bits",
        "16",
    ]);
    for cam in ["cam1", "cam2"] {
        for f in 0..3 {
            let png = std::fs::read(dir.join(cam).join(format!("frame_{f:06}.png"))).unwrap();
            assert_eq!(&png[1..4], b"PNG");
            assert_eq!(u32::from_be_bytes(png[16..20].try_into().unwrap()), 640);
            assert_eq!(u32::from_be_bytes(png[20..24].try_into().unwrap()), 480);
            assert_eq!(png[24], 16, "bit depth");
        }
    }
    let corners = read_json(&dir.join("corners.json"));
    assert_eq!(corners["markers"], serde_json::json!([0, 2, 29, 27]));
    let cam1 = corners["cameras"]["cam1"].as_array().unwrap();
    assert_eq!(cam1.len(), 4);
    assert!(
        cam1.iter()
            .all(|p| (0.0..640.0).contains(&p[0].as_f64().unwrap()))
    );
    assert_eq!(
        header(&dir.join("truth.csv")),
        "frame,t_s,marker,x_mm,y_mm,z_mm"
    );
    assert!(
        read_json(&dir.join("rig.json"))["cameras"][0]
            .get("pose")
            .is_none()
    );

    for (args, expected) in [
        (vec!["--bits", "12"], "--bits 12: must be 8 or 16"),
        (
            vec!["--occlude", "5:1"],
            "expected MARKER:FIRST_FRAME:FRAMES",
        ),
        (vec!["--occlude", "99:0:1"], "marker 99 of 30"),
        (vec!["--preset", "plate"], "unknown preset"),
    ] {
        let mut all = vec!["synth", "frames", "--out", d, "--frames", "1"];
        all.extend(args);
        fails_with(&all, expected);
    }
}

#[test]
fn track_grid_tracks_rendered_frames_and_merges_cameras() {
    let dir = temp_dir("track");
    let d = dir.to_str().unwrap();
    succeeds(&[
        "synth",
        "frames",
        "--out",
        d,
        "--frames",
        "4",
        "--cameras",
        "2",
        "--marker-diameter-mm",
        "4.2",
    ]);
    let corners = read_json(&dir.join("corners.json"));
    let rig = format!("{d}/rig.json");
    // The rig names the marker size the frames show: the tracker's template.
    assert_eq!(
        read_json(&dir.join("rig.json"))["grid"]["marker_diameter_mm"],
        4.2
    );
    let tracks = format!("{d}/tracks2d.csv");
    for cam in ["cam1", "cam2"] {
        let c: Vec<String> = corners["cameras"][cam]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| format!("{},{}", p[0], p[1]))
            .collect();
        let frames = format!("{d}/{cam}");
        let out = succeeds(&[
            "track",
            "grid",
            "--rig",
            &rig,
            "--camera",
            cam,
            "--frames",
            &frames,
            "--corners",
            &c.join(";"),
            "--out",
            &tracks,
        ]);
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(text.contains("120 of 120 marker positions found"), "{text}");
        assert!(text.contains("0 loss events"), "{text}");
    }
    let text = std::fs::read_to_string(&tracks).unwrap();
    assert_eq!(
        text.lines().next().unwrap(),
        "frame,t_s,camera,marker,u_px,v_px"
    );
    assert_eq!(text.lines().filter(|l| l.contains(",cam1,")).count(), 120);
    assert_eq!(text.lines().filter(|l| l.contains(",cam2,")).count(), 120);

    let frames = format!("{d}/cam1");
    for (args, expected) in [
        (
            vec!["--camera", "cam9", "--corners", "1,2;3,4;5,6;7,8"],
            "\"cam9\" is not in",
        ),
        (
            vec!["--camera", "cam1", "--corners", "1,2;3,4;5,6"],
            "expected four pixel positions",
        ),
        (
            vec!["--camera", "cam1", "--corners", "1,2;1,2;1,2;1,2"],
            "do not define a homography",
        ),
    ] {
        let mut all = vec![
            "track", "grid", "--rig", &rig, "--frames", &frames, "--out", &tracks,
        ];
        all.extend(args);
        fails_with(&all, expected);
    }
}

/// The arguments as `&str`.
fn strs(a: &[String]) -> Vec<&str> {
    a.iter().map(String::as_str).collect()
}

/// `trajectories.csv` or `truth.csv` as (frame, marker) → position (mm).
fn positions(path: &Path) -> std::collections::HashMap<(u32, u32), [f64; 3]> {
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

#[test]
fn track_points_with_a_rig_finds_the_picks_in_the_other_camera_and_triangulates() {
    let dir = temp_dir("stereo-points");
    let d = dir.to_str().unwrap();
    succeeds(&["synth", "speckle", "--out", d, "--frames", "2"]);
    let (rig, picks) = (format!("{d}/rig.json"), format!("{d}/picks.csv"));
    let (left, right) = (format!("left={d}/left"), format!("right={d}/right"));
    let tracks = format!("{d}/tracks2d.csv");
    let args = |cams: [&str; 2]| -> Vec<String> {
        let mut a = vec!["track", "points", "--rig", rig.as_str()];
        for c in cams {
            a.extend(["--camera", c]);
        }
        a.extend(["--points-file", picks.as_str(), "--out", tracks.as_str()]);
        a.into_iter().map(String::from).collect()
    };
    let out = succeeds(&strs(&args([&left, &right])));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("right: 180 of 180 found"), "{text}");
    assert_eq!(
        header(&dir.join("tracks2d.csv")),
        "frame,t_s,camera,marker,u_px,v_px"
    );
    assert_eq!(
        header(&dir.join("tracks2d_right_points.csv")),
        "frame,t_s,point,u_px,v_px,zncc,iterations,sigma_px,status"
    );
    let tri = format!("{d}/tri");
    succeeds(&[
        "triangulate",
        "--rig",
        &rig,
        "--tracks",
        &tracks,
        "--out",
        &tri,
    ]);
    let (got, truth) = (
        positions(&dir.join("tri/trajectories.csv")),
        positions(&dir.join("truth.csv")),
    );
    assert_eq!(got.len(), truth.len(), "every pick in both frames");
    let worst = truth
        .iter()
        .map(|(k, t)| {
            let g = got[k];
            ((g[0] - t[0]).powi(2) + (g[1] - t[1]).powi(2) + (g[2] - t[2]).powi(2)).sqrt()
        })
        .fold(0.0, f64::max);
    assert!(worst < 0.1, "3-D positions {worst:.4} mm from the truth");

    // What a lab gets wrong: the recordings given to the wrong cameras, a camera the
    // rig does not have, one camera only.
    let (left_as_right, right_as_left) = (format!("right={d}/left"), format!("left={d}/right"));
    fails_with(
        &strs(&args([&right_as_left, &left_as_right])),
        "given to the right cameras",
    );
    fails_with(&strs(&args([&left, "centre=x"])), "\"centre\" is not in");
    let mut one = vec![
        "track",
        "points",
        "--rig",
        rig.as_str(),
        "--camera",
        left.as_str(),
    ];
    one.extend(["--points-file", picks.as_str(), "--out", tracks.as_str()]);
    fails_with(&one, "two or more --camera");
}

#[test]
fn track_points_writes_points_csv_and_refuses_bad_input() {
    let dir = temp_dir("points");
    let d = dir.to_str().unwrap();
    succeeds(&[
        "synth",
        "frames",
        "--out",
        d,
        "--frames",
        "3",
        "--cameras",
        "2",
    ]);
    let corners = read_json(&dir.join("corners.json"));
    let p: Vec<String> = corners["cameras"]["cam1"].as_array().unwrap()[..2]
        .iter()
        .map(|p| format!("{},{}", p[0], p[1]))
        .collect();
    let frames = format!("{d}/cam1");
    let csv = format!("{d}/points.csv");
    succeeds(&[
        "track",
        "points",
        "--frames",
        &frames,
        "--points",
        &p.join(";"),
        "--out",
        &csv,
        "--fps",
        "1000",
    ]);
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next().unwrap(),
        "frame,t_s,point,u_px,v_px,zncc,iterations,sigma_px,status"
    );
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(
        rows.len(),
        6,
        "a row per point and frame: 2 points × 3 frames"
    );
    assert_eq!(
        rows[2][1].parse::<f64>().unwrap(),
        0.001,
        "t_s of frame 1 at 1000 fps"
    );
    assert!(
        rows.iter()
            .all(|r| r[8] == "ok" && r[5].parse::<f64>().unwrap() > 0.9),
        "{rows:?}"
    );

    // Times are the recording's: an image folder has none, so they must be given.
    let mut no_fps = vec!["track", "points", "--frames", &frames, "--out", &csv];
    no_fps.extend(["--points", p[0].as_str()]);
    fails_with(&no_fps, "does not say its frame rate");

    // A point whose subset leaves the frame is reported lost, the others go on.
    let edge = format!("{};2,2", p[0]);
    succeeds(&[
        "track", "points", "--frames", &frames, "--points", &edge, "--out", &csv, "--fps", "1000",
    ]);
    let text = std::fs::read_to_string(&csv).unwrap();
    let statuses: Vec<&str> = text
        .lines()
        .skip(1)
        .map(|l| l.rsplit(',').next().unwrap())
        .collect();
    assert_eq!(statuses, ["ok", "left_frame"].repeat(3), "{text}");

    for (args, expected) in [
        (vec!["--points", "1,2;3"], "expected pixel positions"),
        (
            vec!["--points", "2,2"],
            "no point was tracked in any frame (3 left_frame)",
        ),
        (vec!["--points", "100,100", "--roi", "24x24"], "must be odd"),
        (vec!["--points", "100,100", "--roi", "big"], "expected WxH"),
        (
            vec!["--points", "100,100", "--shape", "cubic"],
            "translation, affine or quadratic",
        ),
        (vec!["--grid", "10,10,0,5,1"], "must be positive"),
        (vec!["--grid", "10,10,5"], "expected X,Y,W,H,STEP"),
        (
            vec!["--grid", "10,10,5,5,1", "--points", "1,1"],
            "cannot be used with",
        ),
    ] {
        let mut all = vec![
            "track", "points", "--frames", &frames, "--out", &csv, "--fps", "1000",
        ];
        all.extend(args);
        fails_with(&all, expected);
    }
    let list = dir.join("list.csv");
    std::fs::write(&list, "point,u_px,v_px\n0,100,100\n2,50,50\n").unwrap();
    let mut all = vec![
        "track", "points", "--frames", &frames, "--out", &csv, "--fps", "1000",
    ];
    all.extend(["--points-file", list.to_str().unwrap()]);
    fails_with(&all, "line 3, field point: expected point 1");
}

#[test]
fn process_tracks_the_frames_of_a_session_then_reconstructs() {
    let dir = temp_dir("process-frames");
    let d = dir.to_str().unwrap();
    succeeds(&[
        "synth",
        "frames",
        "--out",
        d,
        "--frames",
        "6",
        "--marker-diameter-mm",
        "3.8",
    ]);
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

/// OpenCV's sample images of one camera, as command-line arguments.
fn sample_images(side: &str) -> Vec<String> {
    [1, 2, 3, 4, 5, 6, 7, 8, 9, 11, 12, 13, 14]
        .iter()
        .map(|v| {
            shared(&format!("opencv_stereo_chessboard/{side}{v:02}.jpg"))
                .display()
                .to_string()
        })
        .collect()
}

#[test]
fn calibrate_writes_a_camera_file_and_leaves_out_images_without_a_board() {
    let dir = temp_dir("calibrate");
    // A grey image of the same size has no board: listed, left out.
    let blank = dir.join("blank.png");
    oscilens_core::imgproc::write_png(
        &blank,
        &oscilens_core::imgproc::GrayImage::filled(640, 480, 128.0),
        oscilens_core::imgproc::BitDepth::Eight,
    )
    .unwrap();
    let out = dir.join("camera.json");
    let mut args = vec![
        "calibrate",
        "--board",
        "chessboard:9x6",
        "--square-mm",
        "25",
        "--out",
        out.to_str().unwrap(),
    ];
    let images = sample_images("left");
    args.extend(images.iter().map(String::as_str));
    args.push(blank.to_str().unwrap());
    let text = String::from_utf8_lossy(&succeeds(&args).stdout).to_string();
    assert!(
        text.contains("13 of 14 images with a complete 9x6 board"),
        "{text}"
    );
    assert!(
        text.contains("(no complete board found)") && text.contains("blank.png"),
        "{text}"
    );
    let file = read_json(&out);
    let rms = file["rms_px"].as_f64().unwrap();
    assert!(rms <= 0.24, "RMS {rms}");
    let fx = file["fx"].as_f64().unwrap();
    assert!((fx / 532.3 - 1.0).abs() <= 0.005, "fx {fx}");
    assert!(file["std"]["fx"].as_f64().unwrap() > 0.0);
    let views = file["views"].as_array().unwrap();
    assert_eq!(views.len(), 14);
    assert_eq!(views[0]["corners_px"].as_array().unwrap().len(), 54);
    assert!(views[13]["rms_px"].is_null());
    // --json prints the same object.
    args.push("--json");
    let printed: serde_json::Value = serde_json::from_slice(&succeeds(&args).stdout).unwrap();
    assert_eq!(printed["rms_px"], file["rms_px"]);
    fails_with(
        &[
            "calibrate",
            "--board",
            "circles:4x11",
            "--square-mm",
            "25",
            "--out",
            "x.json",
            "a.png",
        ],
        "expected chessboard:COLSxROWS",
    );
    fails_with(
        &[
            "calibrate",
            "--board",
            "chessboard:9x6",
            "--square-mm",
            "25",
            "--out",
            "x.json",
            "missing.png",
        ],
        "missing.png",
    );
}

#[test]
fn calibrate_stereo_finds_opencvs_baseline() {
    let dir = temp_dir("calibrate-stereo");
    let out = dir.join("stereo.json");
    let (left, right) = (sample_images("left"), sample_images("right"));
    // calibrate-stereo of the 9 × 6 board of 25 mm squares into `out`, as JSON.
    let stereo = |out: &Path, left: &[String], right: &[String]| {
        let mut args = vec![
            "calibrate-stereo".to_string(),
            "--board".into(),
            "chessboard:9x6".into(),
            "--square-mm".into(),
            "25".into(),
            "--out".into(),
            out.display().to_string(),
            "--json".into(),
            "--left".into(),
        ];
        args.extend(left.iter().cloned());
        args.push("--right".into());
        args.extend(right.iter().cloned());
        succeeds(&args.iter().map(String::as_str).collect::<Vec<_>>())
    };
    let printed: serde_json::Value =
        serde_json::from_slice(&stereo(&out, &left, &right).stdout).unwrap();
    let file = read_json(&out);
    assert_eq!(printed, file);
    let baseline = file["baseline_mm"].as_f64().unwrap();
    assert!((baseline - 82.9).abs() <= 0.5, "baseline {baseline} mm");
    assert!(file["rms_px"].as_f64().unwrap() <= 0.27);
    assert_eq!(file["pairs"], 13);
    assert!(file["T"][0].as_f64().unwrap() < -80.0);

    // The same pairs as one side-by-side image each (a stereo camera's frames): the
    // views `#left` and `#right` calibrate to the same figures.
    use oscilens_core::imgproc::{BitDepth, GrayImage, read_image, write_png};
    let sbs = dir.join("side_by_side");
    std::fs::create_dir_all(&sbs).unwrap();
    let mut views: (Vec<String>, Vec<String>) = (Vec::new(), Vec::new());
    for (k, (l, r)) in left.iter().zip(&right).enumerate() {
        let (a, _) = read_image(Path::new(l)).unwrap();
        let (b, _) = read_image(Path::new(r)).unwrap();
        let both = GrayImage::from_fn(a.width() + b.width(), a.height(), |x, y| {
            if x < a.width() {
                a.get(x, y)
            } else {
                b.get(x - a.width(), y)
            }
        });
        let path = sbs.join(format!("pair_{k:02}.png"));
        write_png(&path, &both, BitDepth::Eight).unwrap();
        views.0.push(format!("{}#left", path.display()));
        views.1.push(format!("{}#right", path.display()));
    }
    let split_out = dir.join("stereo_sbs.json");
    stereo(&split_out, &views.0, &views.1);
    let split_file = read_json(&split_out);
    let split_baseline = split_file["baseline_mm"].as_f64().unwrap();
    assert!(
        (split_baseline - baseline).abs() < 1e-6,
        "{split_baseline} vs {baseline} mm"
    );
    assert_eq!(split_file["pairs"], 13);

    // The pair as a rig: the left camera's frame is the world, the right camera at T.
    let rig = dir.join("rig.json");
    let side = |name: &str, file: &Path, side: &str| format!("{name}={}:{side}", file.display());
    let text = succeeds(&[
        "rig",
        "--camera",
        &side("left", &out, "left"),
        "--camera",
        &side("right", &out, "right"),
        "--keypoints",
        "--fps",
        "30",
        "--out",
        rig.to_str().unwrap(),
    ])
    .stdout;
    let text = String::from_utf8_lossy(&text);
    assert!(
        text.contains("2 cameras (2 with poses: left, right), no grid"),
        "{text}"
    );
    let r = read_json(&rig);
    assert_eq!(r["cameras"][1]["pose"]["t"], file["T"]);
    assert_eq!(r["cameras"][1]["pose"]["R"], file["R"]);
    assert_eq!(
        r["cameras"][0]["pose"]["t"],
        serde_json::json!([0.0, 0.0, 0.0])
    );
    assert_eq!(r["cameras"][0]["fx"], file["left"]["fx"]);
    // The same pair in OpenCV's YAML gives the same rig.
    let yml = dir.join("stereo.yml");
    let stereo: oscilens_core::calib::files::StereoFile =
        serde_json::from_value(file.clone()).unwrap();
    oscilens_core::calib::opencv_files::write(
        &yml,
        &oscilens_core::calib::opencv_files::stereo_storage(&stereo),
    )
    .unwrap();
    let rig_yml = dir.join("rig_yml.json");
    succeeds(&[
        "rig",
        "--camera",
        &side("left", &yml, "left"),
        "--camera",
        &side("right", &yml, "right"),
        "--grid",
        "6x9",
        "--spacing-mm",
        "25",
        "--marker-mm",
        "5",
        "--dark-markers",
        "--fps",
        "30",
        "--out",
        rig_yml.to_str().unwrap(),
    ]);
    let ry = read_json(&rig_yml);
    assert_eq!(ry["grid"]["dark_markers"], true);
    assert!(r["grid"].get("dark_markers").is_none(), "bright by default");
    for k in 0..3 {
        let (a, b) = (
            ry["cameras"][1]["pose"]["t"][k].as_f64().unwrap(),
            r["cameras"][1]["pose"]["t"][k].as_f64().unwrap(),
        );
        assert!((a - b).abs() < 1e-9, "T[{k}] {a} vs {b}");
    }
    assert_eq!(
        ry["grid"]["nominal_mm"][10],
        serde_json::json!([25.0, 25.0, 0.0])
    );
    fails_with(
        &[
            "rig",
            "--camera",
            &format!("left={}", out.display()),
            "--keypoints",
            "--fps",
            "30",
            "--out",
            rig.to_str().unwrap(),
        ],
        "a stereo file: name the camera left=FILE:left or :right",
    );
    fails_with(
        &[
            "calibrate-stereo",
            "--board",
            "chessboard:9x6",
            "--square-mm",
            "25",
            "--out",
            "x.json",
            "--left",
            &left[0],
            &left[1],
            "--right",
            &right[0],
        ],
        "give one right image per left image",
    );
}

#[test]
fn rendered_boards_calibrate_back_to_their_camera_in_json_and_opencv_files() {
    let dir = temp_dir("synth-boards");
    let d = dir.to_str().unwrap();
    succeeds(&[
        "synth", "boards", "--out", d, "--views", "12", "--seed", "4",
    ]);
    let truth = read_json(&dir.join("truth.json"));
    assert_eq!(truth["views"].as_array().unwrap().len(), 12);
    let images: Vec<String> = (0..12).map(|i| format!("{d}/view_{i:02}.png")).collect();
    for out in ["cam.json", "cam.yml", "cam.xml"] {
        let path = dir.join(out);
        let mut args = vec![
            "calibrate",
            "--board",
            "chessboard:9x6",
            "--square-mm",
            "25",
            "--out",
            path.to_str().unwrap(),
        ];
        args.extend(images.iter().map(String::as_str));
        succeeds(&args);
    }
    let cam = read_json(&dir.join("cam.json"));
    for key in ["fx", "fy", "cx", "cy"] {
        let (est, sd, t) = (
            cam[key].as_f64().unwrap(),
            cam["std"][key].as_f64().unwrap(),
            truth["camera"][key].as_f64().unwrap(),
        );
        assert!(
            (est - t).abs() <= 4.0 * sd,
            "{key}: {est} ± {sd}, truth {t}"
        );
    }
    // The OpenCV files hold the same camera, and serve as a camera for rendering.
    for out in ["cam.yml", "cam.xml"] {
        let path = dir.join(out);
        let k = oscilens_core::calib::opencv_files::read_camera(&path, "c").unwrap();
        assert!((k.fx - cam["fx"].as_f64().unwrap()).abs() < 1e-9, "{out}");
        succeeds(&[
            "synth",
            "boards",
            "--out",
            &format!("{d}/again"),
            "--views",
            "2",
            "--camera",
            path.to_str().unwrap(),
        ]);
    }
    fails_with(
        &["synth", "boards", "--out", d, "--noise=-1"],
        "must not be negative",
    );
}

#[test]
fn events_info_reports_the_evt2_sample() {
    let file = shared("events/prophesee_gen3_640x480.evt2.raw");
    let out = succeeds(&["events", "info", file.to_str().unwrap(), "--json"]);
    let s: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(s["events"], 539_481);
    assert_eq!(s["on"], 367_855);
    assert_eq!(s["t_first_us"], 1_317_888);
    assert_eq!(s["t_last_us"], 1_367_888);
    assert_eq!(
        (s["x_min"].clone(), s["y_max"].clone()),
        (60.into(), 475.into())
    );
    fails_with(
        &[
            "events",
            "info",
            shared("pyidi/data_showcase.cih").to_str().unwrap(),
        ],
        "an event recording (.aedat4, .raw, .dat, .csv, .txt), not a .cih file",
    );
}

#[test]
fn events_convert_writes_aedat4_that_reads_back_with_every_stream_listed() {
    let dir = temp_dir("events-convert");
    let out = dir.join("evt3.aedat4");
    let file = shared("events/prophesee_gen4_1280x720.evt3.raw");
    succeeds(&[
        "events",
        "convert",
        file.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--compression",
        "zstd",
    ]);
    let info = succeeds(&["events", "info", out.to_str().unwrap(), "--json"]);
    let s: serde_json::Value = serde_json::from_slice(&info.stdout).unwrap();
    assert_eq!(
        (s["events"].clone(), s["on"].clone()),
        (219_596.into(), 115_532.into())
    );
    assert_eq!(
        (s["width"].clone(), s["height"].clone()),
        (1280.into(), 720.into())
    );
    assert_eq!(s["streams"][0]["kind"], "EVTS");
    fails_with(
        &[
            "events",
            "convert",
            file.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--compression",
            "gzip",
        ],
        "one of lz4, zstd, none",
    );
}

#[test]
fn events_frames_writes_overlapping_frames_with_their_times() {
    let dir = temp_dir("events-frames");
    let file = shared("events/dvxplorer_320x240.aedat4");
    let args = |extra: &[&str]| {
        let mut v = vec![
            "events",
            "frames",
            file.to_str().unwrap(),
            "--out",
            dir.to_str().unwrap(),
        ];
        v.extend_from_slice(extra);
        v.iter().map(|s| s.to_string()).collect::<Vec<_>>()
    };
    let a = args(&[
        "--rate-hz",
        "1600",
        "--overlap",
        "0.5",
        "--method",
        "accumulate",
        "--range",
        "0..4",
    ]);
    succeeds(&a.iter().map(String::as_str).collect::<Vec<_>>());
    let times = std::fs::read_to_string(dir.join("times.csv")).unwrap();
    // 1600 Hz, 50 % overlap: 1.25 ms windows every 625 µs from the first event.
    let t: Vec<i64> = times
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(1).unwrap().parse().unwrap())
        .collect();
    assert_eq!(
        t,
        [
            1_605_537_493_719_595,
            1_605_537_493_720_220,
            1_605_537_493_720_845,
            1_605_537_493_721_470
        ]
    );
    let (img, _) = oscilens_core::imgproc::read_image(&dir.join("frame_000003.png")).unwrap();
    assert_eq!((img.width(), img.height()), (320, 240));
    // The anchored image: values from 0 (grey 128) up to 1 (255), never below.
    let anchored = args(&[
        "--method",
        "anchored",
        "--anchor-ms",
        "20",
        "--range",
        "100..101",
    ]);
    succeeds(&anchored.iter().map(String::as_str).collect::<Vec<_>>());
    let (img, _) = oscilens_core::imgproc::read_image(&dir.join("frame_000100.png")).unwrap();
    let values: Vec<f32> = img.data().to_vec();
    assert!(values.iter().all(|&v| (128.0..=255.0).contains(&v)));
    assert!(values.iter().filter(|&&v| v > 200.0).count() > 100);
    let bad = args(&["--rate-hz", "1600", "--window-ms", "1", "--overlap", "0.5"]);
    fails_with(&bad.iter().map(String::as_str).collect::<Vec<_>>(), "agree");
}

#[test]
fn events_sync_finds_a_130_us_shift_of_a_real_recording() {
    // The DVXplorer stamps events in bursts, so its count histogram is nearly periodic:
    // 10 µs bins resolve the shift; 20–100 µs bins can lock onto another period.
    let dir = temp_dir("events-sync");
    let a = shared("events/dvxplorer_320x240.aedat4");
    let convert = |from: &std::path::Path, to: &std::path::Path, shift: i64| {
        let shift = format!("--shift-us={shift}");
        succeeds(&[
            "events",
            "convert",
            from.to_str().unwrap(),
            "--out",
            to.to_str().unwrap(),
            &shift,
        ]);
    };
    let sync_by = |b: &std::path::Path, extra: &[&str]| -> serde_json::Value {
        let mut args = vec!["events", "sync", a.to_str().unwrap(), b.to_str().unwrap()];
        args.extend(extra);
        args.push("--json");
        serde_json::from_slice(&succeeds(&args).stdout).unwrap()
    };
    let sync = |b: &std::path::Path| sync_by(b, &["--bin-us", "10"]);
    let b = dir.join("shifted.aedat4");
    convert(&a, &b, 130);
    // Brightness reversals are shared too, at 20 µs bins as well.
    let s = sync_by(&b, &["--bin-us", "20", "--reversals"]);
    assert!(
        (s["offset_us"].as_f64().unwrap() - 130.0).abs() < 5.0,
        "{s}"
    );
    let s = sync(&b);
    let offset = s["offset_us"].as_f64().unwrap();
    assert!((offset - 130.0).abs() < 20.0, "{s}");
    assert!(
        s["peak"].as_f64().unwrap() > 0.9 && s["alpha"].is_number(),
        "{s}"
    );
    // Shifting back by the measured offset puts B on A's clock.
    let back = dir.join("back.aedat4");
    convert(&b, &back, -offset.round() as i64);
    let s = sync(&back);
    assert!(s["offset_us"].as_f64().unwrap().abs() < 20.0, "{s}");
}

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

/// `track events` on simulated event cameras of the mode-2 rig: every camera's
/// markers from its events into tracks2d.csv, which `reconstruct --reference mean`
/// takes; a missing recording and a corners file of another grid are refused by name.
#[test]
fn track_events_tracks_simulated_event_cameras_for_reconstruct() {
    let dir = temp_dir("track-events");
    let d = dir.to_str().unwrap();
    succeeds(&[
        "synth",
        "events",
        "--preset",
        "beam-mode2",
        "--out",
        d,
        "--duration-s",
        "0.05",
    ]);
    let (rig, corners) = (dir.join("rig.json"), dir.join("corners.json"));
    let tracks = dir.join("tracks2d.csv");
    let args = |corners: &Path, dir: &str| {
        [
            "track",
            "events",
            "--rig",
            rig.to_str().unwrap(),
            "--corners",
            corners.to_str().unwrap(),
            "--dir",
            dir,
            "--rate-hz",
            "1600",
            "--out",
            tracks.to_str().unwrap(),
        ]
        .map(String::from)
    };
    fn run(a: &[String; 12]) -> Vec<&str> {
        a.iter().map(String::as_str).collect()
    }
    let out = succeeds(&run(&args(&corners, d)));
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    // 0.05 s at 1600 Hz, from the latest first event: 79 samples.
    assert!(text.contains("79 samples at 1600 Hz"), "{text}");
    let kappa: f64 = text
        .split("full contrast ")
        .nth(1)
        .and_then(|s| s.split(' ').next())
        .and_then(|s| s.parse().ok())
        .unwrap_or(f64::NAN);
    assert!((kappa - 9.18).abs() < 0.3, "{text}");
    assert!(text.contains("cam1: own full contrast"), "{text}");
    let rows = std::fs::read_to_string(&tracks).unwrap().lines().count();
    assert!(rows > 79 * 40, "{rows} rows");
    succeeds(&[
        "reconstruct",
        "--rig",
        rig.to_str().unwrap(),
        "--tracks",
        tracks.to_str().unwrap(),
        "--reference",
        "mean",
        "--out",
        &format!("{d}/rec"),
    ]);
    assert!(dir.join("rec/trajectories.csv").exists());
    fails_with(
        &run(&args(&corners, "/nonexistent")),
        "no recording of cam1",
    );
    let other = dir.join("other_corners.json");
    std::fs::write(
        &other,
        std::fs::read_to_string(&corners)
            .unwrap()
            .replacen("29", "28", 1),
    )
    .unwrap();
    fails_with(&run(&args(&other, d)), "the rig's grid has its corners at");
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

/// `oscilens rigid`: a body of eight markers turned and moved by a known amount in
/// every frame, one marker knocked 10 mm off in frame 3; the motion comes back in
/// sixdof.csv with that marker left out, and bad arguments are refused.
#[test]
fn rigid_writes_the_six_dof_of_a_known_motion() {
    use nalgebra::Vector3;
    use oscilens_core::dynamics::rigid::{SIXDOF_HEADER, rotation_from_euler};
    let dir = temp_dir("rigid");
    let body: Vec<Vector3<f64>> = (0..8)
        .map(|k| {
            let k = k as f64;
            Vector3::new(300.0 * (k * 1.3).cos(), 200.0 * (k * 0.7).sin(), 40.0 * k)
        })
        .collect();
    let centroid = body.iter().sum::<Vector3<f64>>() / 8.0;
    let pose = |f: usize| {
        let f = f as f64;
        (
            [0.002 * f, -0.001 * f, 0.003 * f],
            Vector3::new(0.5 * f, -0.25 * f, 0.1 * f),
        )
    };
    let mut t =
        oscilens_core::tracks::Trajectories::new((0..6).map(|f| f as f64 / 60.0).collect(), 8);
    for f in 0..6 {
        let (angles, shift) = pose(f);
        let r = rotation_from_euler(angles);
        for (j, p) in body.iter().enumerate() {
            let mut x = r * (p - centroid) + centroid + shift;
            if f == 3 && j == 6 {
                x.z += 10.0;
            }
            t.positions[f * 8 + j] = Some(x);
        }
    }
    let trajectories = dir.join("trajectories.csv");
    t.write(&trajectories).unwrap();
    let out = dir.join("sixdof.csv");
    let args = |markers: &str, reference: &str| {
        vec![
            "rigid".to_string(),
            "--trajectories".into(),
            trajectories.display().to_string(),
            "--markers".into(),
            markers.into(),
            "--reference".into(),
            reference.into(),
            "--out".into(),
            out.display().to_string(),
        ]
    };
    let run = |a: &[String]| succeeds(&a.iter().map(String::as_str).collect::<Vec<_>>());
    let printed = String::from_utf8_lossy(&run(&args("0-7", "first")).stdout).to_string();
    assert!(
        printed.contains("6 of 6 frames posed from 8 markers (reference: frame 0)"),
        "{printed}"
    );
    assert!(printed.contains("1 marker-frames left out"), "{printed}");
    assert!(printed.contains("σ from the fits' residuals"), "{printed}");
    let text = std::fs::read_to_string(&out).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some(SIXDOF_HEADER));
    for (f, line) in lines.enumerate() {
        let v: Vec<f64> = line.split(',').map(|x| x.parse().unwrap()).collect();
        let (angles, shift) = pose(f);
        for a in 0..3 {
            assert!((v[2 + a] - shift[a]).abs() < 1e-5, "frame {f}: {line}");
            assert!(
                (v[5 + a] - angles[a].to_degrees()).abs() < 1e-6,
                "frame {f}: {line}"
            );
        }
        assert!(v[8] < 1e-5, "frame {f}: fit RMS {}", v[8]);
    }
    let a = args("0,1", "first");
    fails_with(
        &a.iter().map(String::as_str).collect::<Vec<_>>(),
        "three or more distinct markers",
    );
    let a = args("0-3,9", "first");
    fails_with(
        &a.iter().map(String::as_str).collect::<Vec<_>>(),
        "marker 9 is not in the trajectories",
    );
    let a = args("5-2", "first");
    fails_with(
        &a.iter().map(String::as_str).collect::<Vec<_>>(),
        "runs backwards",
    );
    let a = args("0-7", "last");
    fails_with(
        &a.iter().map(String::as_str).collect::<Vec<_>>(),
        "first, mean or frame:N",
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// `oscilens resect`: one posed camera 2 m from a body of eight targets that turns and
/// moves by a known amount; the motion comes back in the world frame, and a camera not
/// in the rig, five targets, or a targets file with another header are refused.
#[test]
fn resect_writes_the_six_dof_seen_by_one_camera() {
    use nalgebra::Vector3;
    use oscilens_core::camera::Pose;
    use oscilens_core::dynamics::rigid::rotation_from_euler;
    use oscilens_core::rig::{Grid, Rig, RigCamera};
    use oscilens_core::tracks::{MarkerObservation, Tracks2d};
    let dir = temp_dir("resect");
    // The camera at (0, 0, 2000) looking down −Z (x right, y down): cam_from_world.
    let pose = Pose {
        rotation: nalgebra::Rotation3::from_matrix_unchecked(nalgebra::Matrix3::new(
            1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0,
        )),
        translation: Vector3::new(0.0, 0.0, 2000.0),
    };
    let rig = Rig {
        fps: 50.0,
        cameras: vec![RigCamera {
            name: "solo".into(),
            width: 1280,
            height: 960,
            fx: 2000.0,
            fy: 2000.0,
            cx: 639.5,
            cy: 479.5,
            skew: 0.0,
            dist: [0.0; 5],
            pose: Some((&pose).into()),
        }],
        grid: Grid::none(),
    };
    let rig_path = dir.join("rig.json");
    rig.write(&rig_path).unwrap();
    let body: Vec<Vector3<f64>> = (0..8)
        .map(|k| {
            let k = k as f64;
            Vector3::new(
                200.0 * (k * 1.1).cos(),
                150.0 * (k * 0.9).sin(),
                80.0 * (k % 2.0),
            )
        })
        .collect();
    let targets = dir.join("targets.csv");
    let mut text = String::from("marker,x_mm,y_mm,z_mm\n");
    for (j, b) in body.iter().enumerate() {
        text += &format!("{},{},{},{}\n", 10 + j, b.x, b.y, b.z);
    }
    std::fs::write(&targets, &text).unwrap();
    let centroid = body.iter().sum::<Vector3<f64>>() / 8.0;
    let motion = |f: usize| {
        let f = f as f64;
        (
            [0.001 * f, 0.002 * f, -0.0015 * f],
            Vector3::new(1.5 * f, -0.5 * f, 2.0 * f),
        )
    };
    let camera = rig.cameras[0].camera().unwrap();
    let mut tracks = Tracks2d::default();
    for f in 0..5 {
        tracks.set_time(f, f as f64 / 50.0);
        let (angles, shift) = motion(f);
        let r = rotation_from_euler(angles);
        for (j, b) in body.iter().enumerate() {
            let x = r * (b - centroid) + centroid + shift;
            tracks.observations.push(MarkerObservation {
                frame: f as u32,
                camera: 0,
                marker: (10 + j) as u32,
                pixel: camera.project(&x).unwrap(),
            });
        }
    }
    let tracks_path = dir.join("tracks2d.csv");
    tracks.write(&tracks_path, &rig).unwrap();
    let out = dir.join("sixdof.csv");
    let args = |camera: &str, targets: &Path| {
        vec![
            "resect".to_string(),
            "--rig".into(),
            rig_path.display().to_string(),
            "--camera".into(),
            camera.into(),
            "--tracks".into(),
            tracks_path.display().to_string(),
            "--targets".into(),
            targets.display().to_string(),
            "--out".into(),
            out.display().to_string(),
        ]
    };
    let run = |a: Vec<String>| succeeds(&a.iter().map(String::as_str).collect::<Vec<_>>());
    let printed = String::from_utf8_lossy(&run(args("solo", &targets)).stdout).to_string();
    assert!(printed.contains("5 of 5 frames resected from 8 targets (world frame from the rig's pose; reference frame 0)"), "{printed}");
    let text = std::fs::read_to_string(&out).unwrap();
    for (f, line) in text.lines().skip(1).enumerate() {
        let v: Vec<f64> = line.split(',').map(|x| x.parse().unwrap()).collect();
        let (angles, shift) = motion(f);
        for a in 0..3 {
            // The pixels through tracks2d.csv's six decimals.
            assert!((v[2 + a] - shift[a]).abs() < 1e-3, "frame {f}: {line}");
            assert!(
                (v[5 + a] - angles[a].to_degrees()).abs() < 1e-4,
                "frame {f}: {line}"
            );
        }
    }
    let fail = |a: Vec<String>, expected: &str| {
        fails_with(&a.iter().map(String::as_str).collect::<Vec<_>>(), expected)
    };
    fail(args("other", &targets), "--camera \"other\" is not in");
    let five = dir.join("five.csv");
    std::fs::write(
        &five,
        text_lines(&std::fs::read_to_string(&targets).unwrap(), 6),
    )
    .unwrap();
    fail(
        args("solo", &five),
        "needs 6 or more targets, not all in one plane; found 5",
    );
    let wrong = dir.join("wrong.csv");
    std::fs::write(&wrong, "id,x,y,z\n1,0,0,0\n").unwrap();
    fail(args("solo", &wrong), "expected \"marker,x_mm,y_mm,z_mm\"");
    // A target tracked 15 px off in frame 3: that frame's resection is named.
    let mut bad = tracks.clone();
    bad.observations
        .iter_mut()
        .filter(|o| o.frame == 3 && o.marker == 12)
        .for_each(|o| o.pixel.x += 15.0);
    let bad_path = dir.join("bad_tracks2d.csv");
    bad.write(&bad_path, &rig).unwrap();
    let mut a = args("solo", &targets);
    a[6] = bad_path.display().to_string();
    let warned = String::from_utf8_lossy(&run(a).stderr).to_string();
    assert!(
        warned.contains("1 frames reproject more than 5× worse than the median")
            && warned.contains("first [3]"),
        "{warned}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The first `n` lines of `text`.
fn text_lines(text: &str, n: usize) -> String {
    text.lines().take(n).map(|l| format!("{l}\n")).collect()
}

/// `oscilens platform`: exact measurements of a platform moving over five reference
/// points on the ground while its ROI pair watches three stationary wall points; the
/// pair-to-pair calibration from a target of ground and wall points; the wall points
/// come out still in the global frame, and a second run from the written pair.json
/// gives the same; bad groups are refused.
#[test]
fn platform_holds_stationary_points_still_while_the_platform_moves() {
    use nalgebra::{Rotation3, Vector3};
    use oscilens_core::dynamics::rigid::rotation_from_euler;
    use oscilens_core::tracks::Trajectories;
    let dir = temp_dir("platform");
    // Mounts: camera ← platform rotations and centres (REF looks down, ROI ahead).
    let down = Rotation3::from_matrix_unchecked(nalgebra::Matrix3::new(
        1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0,
    ));
    let ahead = Rotation3::from_matrix_unchecked(nalgebra::Matrix3::new(
        1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 1.0, 0.0,
    ));
    let mounts = [
        (down, Vector3::new(-400.0, 0.0, 0.0)),
        (ahead, Vector3::new(-400.0, 100.0, 0.0)),
    ];
    let platform = |f: usize| {
        let f = f as f64;
        (
            rotation_from_euler([
                0.02 * (f * 0.7).sin(),
                0.03 * (f * 0.5).cos(),
                0.1 * (f * 0.3).sin(),
            ]),
            Vector3::new(
                40.0 * (f * 0.4).sin(),
                30.0 * (f * 0.9).cos(),
                1200.0 + 20.0 * f.sin(),
            ),
        )
    };
    let in_pair = |k: usize, f: usize, x: &Vector3<f64>| {
        let (rp, cp) = platform(f);
        let (rm, m) = mounts[k];
        rm * (rp.inverse() * (x - cp) - m)
    };
    let write =
        |name: &str, k: usize, frames: std::ops::Range<usize>, points: &[Option<Vector3<f64>>]| {
            let n = frames.len();
            let mut t = Trajectories::new((0..n).map(|f| f as f64 / 60.0).collect(), points.len());
            for (i, f) in frames.enumerate() {
                for (j, p) in points.iter().enumerate() {
                    t.positions[i * points.len() + j] = p.map(|p| in_pair(k, f, &p));
                }
            }
            let path = dir.join(name);
            t.write(&path).unwrap();
            path
        };
    let reference: Vec<Option<Vector3<f64>>> = [
        (-450.0, -100.0),
        (-300.0, 120.0),
        (0.0, 0.0),
        (300.0, -120.0),
        (450.0, 100.0),
    ]
    .iter()
    .map(|&(x, y)| Some(Vector3::new(x, y, 0.0)))
    .collect();
    let stationary: Vec<Option<Vector3<f64>>> = [(-150.0, 1250.0), (150.0, 1150.0), (0.0, 1200.0)]
        .iter()
        .map(|&(x, z)| Some(Vector3::new(x, 1600.0, z)))
        .collect();
    // A fourth wall point vibrating 2 mm at 4.5 Hz along (0.6, 0, 0.8).
    let vibrating = |f: usize| {
        Vector3::new(100.0, 1600.0, 1300.0)
            + Vector3::new(0.6, 0.0, 0.8)
                * 2.0
                * (std::f64::consts::TAU * 4.5 * f as f64 / 60.0).sin()
    };
    let target: Vec<Vector3<f64>> = (0..12)
        .map(|k| {
            let (i, j) = ((k % 3) as f64, ((k / 3) % 2) as f64);
            if k < 6 {
                Vector3::new(-200.0 + 200.0 * i, -150.0 + 300.0 * j, 0.0)
            } else {
                Vector3::new(-200.0 + 200.0 * i, 1600.0, 1000.0 + 300.0 * j)
            }
        })
        .collect();
    let mut text = String::from("marker,x_mm,y_mm,z_mm\n");
    for (m, p) in target.iter().enumerate() {
        text += &format!("{m},{},{},{}\n", p.x, p.y, p.z);
    }
    std::fs::write(dir.join("target.csv"), text).unwrap();
    let seen_by = |k: usize| -> Vec<Option<Vector3<f64>>> {
        target
            .iter()
            .enumerate()
            .map(|(m, p)| ((m < 6) == (k == 0)).then_some(*p))
            .collect()
    };
    let calibration_reference = write("calibration_ref.csv", 0, 100..105, &seen_by(0));
    let calibration_roi = write("calibration_roi.csv", 1, 100..105, &seen_by(1));
    let frames = 600;
    let reference_path = write("reference.csv", 0, 0..frames, &reference);
    let roi_path = {
        let mut t = Trajectories::new((0..frames).map(|f| f as f64 / 60.0).collect(), 4);
        for f in 0..frames {
            for (j, p) in stationary.iter().enumerate() {
                t.set(f, j, in_pair(1, f, &p.unwrap()));
            }
            t.set(f, 3, in_pair(1, f, &vibrating(f)));
        }
        let path = dir.join("roi.csv");
        t.write(&path).unwrap();
        path
    };
    let out = dir.join("out");
    let s = |p: &std::path::Path| p.display().to_string();
    let printed = succeeds(&[
        "platform",
        "--roi",
        &s(&roi_path),
        "--reference",
        &s(&reference_path),
        "--target",
        &s(&dir.join("target.csv")),
        "--calibration-reference",
        &s(&calibration_reference),
        "--calibration-roi",
        &s(&calibration_roi),
        "--bandpass",
        "1:20",
        "--out",
        &s(&out),
    ]);
    let printed = String::from_utf8_lossy(&printed.stdout).to_string();
    assert!(printed.contains("600 of 600 frames compensated (global frame from 5 reference points, groups [0, 1, 2] / [2, 3, 4])"), "{printed}");
    assert!(printed.contains("point 3: 1.41"), "{printed}");
    let still = |path: &std::path::Path| {
        let t = Trajectories::read_all(path).unwrap();
        for j in 0..stationary.len() {
            let first = t.get(0, j).unwrap();
            for f in 1..t.frames() {
                let d = (t.get(f, j).unwrap() - first).norm();
                assert!(d < 1e-3, "point {j} frame {f}: moved {d} mm");
            }
        }
        t
    };
    let compensated = still(&out.join("trajectories.csv"));
    let summary = read_json(&out.join("summary.json"));
    assert_eq!(summary["frames_with_a_global_frame"], 600);
    // The vibrating point: its direction, amplitude and frequency in the band.
    let vib = &summary["markers"][3];
    let direction: Vec<f64> = (0..3)
        .map(|a| vib["dominant_direction"][a].as_f64().unwrap())
        .collect();
    // Global axes: u along the groups' centroids (1.5° off the wall's x), w up.
    let (x, y, z) = (direction[0].abs(), direction[1].abs(), direction[2].abs());
    assert!((x / z - 0.75).abs() < 1e-3 && y < 0.02, "{direction:?}");
    let peak = &vib["peaks"][0];
    assert!(
        (peak["freq_hz"].as_f64().unwrap() - 4.5).abs() < 0.01,
        "{peak}"
    );
    // Hann's amplitude between bins, refined: within 5 %.
    assert!(
        (peak["amplitude_mm"].as_f64().unwrap() - 2.0).abs() < 0.1,
        "{peak}"
    );
    assert_eq!(summary["bandpass"]["order"], 3);
    assert!(summary["settling_frames"].as_u64().unwrap() > 0);
    assert!(header(&out.join("psd.csv")).starts_with("freq_hz,marker0_mm2_per_hz"));
    let before = summary["markers"][0]["uncompensated_rms_about_mean_mm"][0]
        .as_f64()
        .unwrap();
    assert!(before > 10.0, "{before} mm of apparent motion");
    assert_eq!(
        header(&out.join("platform_sixdof.csv")),
        oscilens_core::dynamics::platform::PLATFORM_HEADER
    );
    // Again from the pair.json the first run wrote: the same points.
    let again = dir.join("again");
    let from_pair = |extra: &[&str]| -> Vec<String> {
        let mut args = vec![
            "platform".to_string(),
            "--roi".into(),
            s(&roi_path),
            "--reference".into(),
            s(&reference_path),
            "--pair".into(),
            s(&out.join("pair.json")),
            "--out".into(),
            s(&again),
        ];
        args.extend(extra.iter().map(|e| e.to_string()));
        args
    };
    let args = from_pair(&["--no-bandpass"]);
    succeeds(&args.iter().map(String::as_str).collect::<Vec<_>>());
    let second = still(&again.join("trajectories.csv"));
    assert_eq!(second.positions, compensated.positions);
    // The paper's 0.1 Hz band needs 44 s at 60 frames/s; this record is 10 s.
    let args = from_pair(&[]);
    fails_with(
        &args.iter().map(String::as_str).collect::<Vec<_>>(),
        "to settle at each end of a record of 600: widen the band or record longer",
    );
    // A session that is not a platform's.
    let demo = dir.join("demo_session.json");
    oscilens_core::pipeline::session::Session::default()
        .write(&demo)
        .unwrap();
    fails_with(
        &["platform", "--session", &s(&demo), "--out", &s(&again)],
        "not a platform session",
    );
    let args = from_pair(&["--groups", "0,1/2,9"]);
    fails_with(
        &args.iter().map(String::as_str).collect::<Vec<_>>(),
        "reference point 9 is not among the 5",
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// `oscilens audio-sync`: two cameras' files encoded by ffmpeg (scripts/claps_ffmpeg.py:
/// AAC in MP4 and in MOV, camera B started 7.3 ms after A) give B's clock offset
/// within 0.1 ms, in text and JSON; a file without sound and a bad argument are refused.
#[test]
fn audio_sync_finds_a_cameras_clock_offset_from_its_claps() {
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("../core/tests/data/audio");
    let a = format!("cam1={}", data.join("cam_a.mp4").display());
    let b = format!("cam2={}", data.join("cam_b.mov").display());
    let printed = succeeds(&["audio-sync", &a, &b]);
    let printed = String::from_utf8_lossy(&printed.stdout).to_string();
    assert!(
        printed.contains("cam2: its sound is 7.29") && printed.contains("--clock-offset cam2:729"),
        "{printed}"
    );
    let json = succeeds(&["audio-sync", &a, &b, "--json"]);
    let json: serde_json::Value = serde_json::from_slice(&json.stdout).unwrap();
    let us = json["cameras"][0]["clock_offset_us"].as_f64().unwrap();
    assert!((us - 7300.0).abs() < 100.0, "{us} µs");
    assert_eq!(json["reference"], "cam1");
    let readme = format!("cam2={}/../README.md", env!("CARGO_MANIFEST_DIR"));
    fails_with(
        &["audio-sync", &a, &readme],
        "not a readable audio container",
    );
    fails_with(&["audio-sync", &a, "cam_b.mov"], "expected NAME=FILE");
    fails_with(&["audio-sync", &a, &a], "camera \"cam1\" is given twice");
    let missing = format!("cam3={}", data.join("cam_c.mp4").display());
    fails_with(&["audio-sync", &a, &missing], "cam_c.mp4: No such file");
}

/// `oscilens track target` on a side-by-side stereo recording (PNG frames 2 × 96 × 72:
/// a marker in each view, moving 0.4 px at 5 Hz): the views are the cameras left
/// and right, the target's pixels follow the truth within 0.02 px RMS, marker 0 of
/// tracks2d.csv; unknown views and splits are refused.
#[test]
fn track_target_follows_one_marker_in_each_view_of_a_side_by_side_recording() {
    use oscilens_core::imgproc::{BitDepth, GrayImage, write_png};
    let dir = temp_dir("track-target");
    let frames = dir.join("stereo");
    std::fs::create_dir_all(&frames).unwrap();
    let truth = |f: usize, right: bool| {
        let t = f as f64 / 60.0;
        let x = if right { 41.3 } else { 52.6 } + 0.4 * (std::f64::consts::TAU * 5.0 * t).sin();
        (x, 35.2 + 0.1 * f as f64 / 60.0)
    };
    for f in 0..30 {
        let image = GrayImage::from_fn(192, 72, |x, y| {
            let (view_x, right) = if x >= 96 { (x - 96, true) } else { (x, false) };
            let (cx, cy) = truth(f, right);
            let mut inside = 0;
            for s in 0..64 {
                let px = view_x as f64 - 0.5 + ((s % 8) as f64 + 0.5) / 8.0;
                let py = y as f64 - 0.5 + ((s / 8) as f64 + 0.5) / 8.0;
                inside += usize::from((px - cx).powi(2) + (py - cy).powi(2) <= 25.0);
            }
            70.0 + 150.0 * inside as f32 / 64.0
        });
        write_png(
            &frames.join(format!("frame_{f:03}.png")),
            &image,
            BitDepth::Eight,
        )
        .unwrap();
    }
    let out = dir.join("tracks2d.csv");
    let s = |p: &Path| p.display().to_string();
    let (l, r) = (truth(0, false), truth(0, true));
    let base = [
        "track",
        "target",
        "--frames",
        &s(&frames),
        "--split",
        "side-by-side",
        "--at",
        &format!("left={},{}", l.0, l.1),
        "--at",
        &format!("right={},{}", r.0, r.1),
        "--fps",
        "60",
        "--out",
        &s(&out),
    ];
    let printed = succeeds(&base);
    let printed = String::from_utf8_lossy(&printed.stdout).to_string();
    assert!(printed.contains("left: 30 frames, 0 lost"), "{printed}");
    let text = std::fs::read_to_string(&out).unwrap();
    assert!(text.starts_with("frame,t_s,camera,marker,u_px,v_px\n"));
    let mut sq = 0.0;
    let mut rows = 0;
    for line in text.lines().skip(1) {
        let v: Vec<&str> = line.split(',').collect();
        let f: usize = v[0].parse().unwrap();
        let (x, y) = truth(f, v[2] == "right");
        assert_eq!(v[3], "0");
        let (u, w): (f64, f64) = (v[4].parse().unwrap(), v[5].parse().unwrap());
        sq += (u - x).powi(2) + (w - y).powi(2);
        rows += 1;
    }
    assert_eq!(rows, 60);
    let rms = (sq / rows as f64).sqrt();
    assert!(rms < 0.02, "{rms} px");
    // The right view's marker found in a region instead of clicked.
    let by_region = [
        "track",
        "target",
        "--frames",
        &s(&frames),
        "--split",
        "side-by-side",
        "--at",
        &format!("left={},{}", l.0, l.1),
        "--roi",
        "right=24,16,40,40",
        "--fps",
        "60",
        "--out",
        &s(&out),
    ];
    let printed = String::from_utf8_lossy(&succeeds(&by_region).stdout).to_string();
    let line = printed
        .lines()
        .find(|l| l.starts_with("right: the marker in the region at ("))
        .unwrap_or_else(|| panic!("{printed}"));
    let found: Vec<f64> = line
        .split(['(', ',', ')'])
        .filter_map(|t| t.trim().parse().ok())
        .collect();
    assert!(
        (found[0] - r.0).abs() < 0.02 && (found[1] - r.1).abs() < 0.02,
        "{line} against {r:?}"
    );
    assert!(printed.contains("right: 30 frames, 0 lost"), "{printed}");
    fails_with(
        &[&by_region[..9], &["right=60,30,30,30", "--out", &s(&out)]].concat(),
        "no marker stands out near the centre of the region 60,30 30×30 px",
    );
    // The preprocessing's centroid instead of the template: as close.
    succeeds(&[&base[..], &["--threshold", "otsu"]].concat());
    let text = std::fs::read_to_string(&out).unwrap();
    let mut sq = 0.0;
    for line in text.lines().skip(1) {
        let v: Vec<&str> = line.split(',').collect();
        let (x, y) = truth(v[0].parse().unwrap(), v[2] == "right");
        let (u, w): (f64, f64) = (v[4].parse().unwrap(), v[5].parse().unwrap());
        sq += (u - x).powi(2) + (w - y).powi(2);
    }
    let rms = (sq / 60.0).sqrt();
    assert!(rms < 0.02, "preprocessed: {rms} px");
    fails_with(
        &[&base[..], &["--magnify", "4", "--band", "3-8"]].concat(),
        "--band 3-8: expected LO:HI",
    );
    fails_with(
        &[&base[..], &["--threshold", "bright"]].concat(),
        "a grey level (e.g. 128) or otsu",
    );
    fails_with(
        &[
            "track",
            "target",
            "--frames",
            &s(&frames),
            "--split",
            "side-by-side",
            "--at",
            "middle=1,2",
            "--out",
            &s(&out),
        ],
        "the views are left, right",
    );
    fails_with(
        &[
            "track",
            "target",
            "--frames",
            &s(&frames),
            "--split",
            "diagonal",
            "--at",
            "left=1,2",
            "--out",
            &s(&out),
        ],
        "--split diagonal: side-by-side or top-bottom",
    );
    // `oscilens magnify` on the left view: the region beside its magnified copy in
    // an MJPEG AVI or an H.264 MP4; the magnified marker swings ×(1 + α) as far.
    let avi = dir.join("magnified.avi");
    let mp4 = dir.join("magnified.mp4");
    let left = format!("{}#left", s(&frames));
    let magnify = |method: &str, out: &std::path::Path| {
        succeeds(&[
            "magnify",
            &left,
            "--roi",
            "20,8,64,56",
            "--alpha",
            "4",
            "--band",
            "3:8",
            "--fps",
            "60",
            "--method",
            method,
            "--beside",
            "--out",
            &s(out),
        ])
    };
    for (method, out) in [("phase", &avi), ("linear", &avi), ("linear", &mp4)] {
        let printed = String::from_utf8_lossy(&magnify(method, out).stdout).to_string();
        assert!(printed.contains("30 frames of 128×56 px"), "{printed}");
        let mut video = oscilens_core::frames::open(out).unwrap();
        assert_eq!((video.frames(), video.size()), (30, (128, 56)));
        // The marker's centre per frame in each half (preprocessing's centroid).
        let centre = |image: &oscilens_core::imgproc::GrayImage, half: usize| {
            let roi = oscilens_core::imgproc::preprocess::Roi {
                x: half * 64,
                y: 0,
                width: 64,
                height: 56,
            };
            let options = oscilens_core::imgproc::preprocess::PreprocessOptions {
                roi: Some(roi),
                ..Default::default()
            };
            oscilens_core::imgproc::preprocess::preprocess(image, &options, None)
                .unwrap()
                .centroid_px
                .unwrap()
                .x
        };
        let (mut original, mut magnified) = (Vec::new(), Vec::new());
        for f in 15..30 {
            let image = video.read(f).unwrap();
            original.push(centre(&image, 0));
            magnified.push(centre(&image, 1));
        }
        let swing = |v: &[f64]| {
            v.iter().cloned().fold(f64::MIN, f64::max) - v.iter().cloned().fold(f64::MAX, f64::min)
        };
        let (o, m) = (swing(&original), swing(&magnified));
        assert!(
            m > 2.5 * o && o > 0.3,
            "{method} ({}): swing {o:.3} px, magnified {m:.3} px",
            out.display()
        );
    }
    fails_with(
        &[
            "magnify",
            &left,
            "--roi",
            "20,8,64",
            "--alpha",
            "4",
            "--band",
            "3:8",
            "--out",
            &s(&avi),
        ],
        "expected X,Y,W,H",
    );
    fails_with(
        &[
            "magnify",
            &left,
            "--roi",
            "60,8,64,56",
            "--alpha",
            "4",
            "--band",
            "3:8",
            "--fps",
            "60",
            "--out",
            &s(&avi),
        ],
        "does not fit the 96×72 px frames",
    );
    fails_with(
        &[
            "magnify",
            &left,
            "--roi",
            "20,8,64,56",
            "--alpha",
            "4",
            "--band",
            "3:8",
            "--out",
            &s(&dir.join("m.mov")),
        ],
        "written as PNG frames (a folder), .avi (MJPEG) or .mp4 (H.264)",
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
