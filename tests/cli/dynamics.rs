//! `dynamics`: the report of a reconstruction or of 2-D points, a vibrometer compared.

use std::path::Path;

use crate::common::{fails_with, header, read_json, succeeds, synthesised, temp_dir};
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
    let dir = synthesised("dynamics", &["tracks", "--frames", "300"]);
    let d = dir.to_str().unwrap();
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
    let column = |name: &str| {
        let head = shapes.lines().next().unwrap();
        let k = head.split(',').position(|c| c == name).unwrap();
        tip.split(',').nth(k).unwrap().parse::<f64>().unwrap()
    };
    assert!(column("amp_std_datum_mm") > 0.0, "{tip}");
    // No calibration covariance in this rig: none claimed.
    assert_eq!(column("amp_std_calibration_mm"), 0.0, "{tip}");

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

/// The amplitude σ with the calibration: a rig holding its calibration's covariance
/// triangulates positions whose full covariance exceeds the one given the cameras, and
/// `dynamics --rig` adds the calibration's σ to each amplitude (0 without the rig).
#[test]
fn a_rigs_calibration_covariance_reaches_the_amplitudes_sigma() {
    let dir = synthesised("dynamics-calibration", &["tracks", "--frames", "300"]);
    let d = dir.to_str().unwrap();
    let mut rig = read_json(&dir.join("truth_rig.json"));
    // σ: cam1's fx 0.5 px, cam2's tx 0.1 mm, cam3's rotation about z 1e-4 rad.
    rig["calibration"] = serde_json::json!({
        "source": "this test",
        "parameters": ["cam1.fx", "cam2.tx", "cam3.rz"],
        "covariance": [[0.25, 0.0, 0.0], [0.0, 0.01, 0.0], [0.0, 0.0, 1e-8]],
    });
    let rig_path = dir.join("calibrated_rig.json");
    std::fs::write(&rig_path, rig.to_string()).unwrap();
    let tri = dir.join("tri");
    succeeds(&[
        "triangulate",
        "--rig",
        rig_path.to_str().unwrap(),
        "--tracks",
        &format!("{d}/tracks2d.csv"),
        "--out",
        tri.to_str().unwrap(),
    ]);
    let summary = read_json(&tri.join("summary.json"));
    assert_eq!(
        summary["calibration_uncertainty"],
        format!("included, from this test")
    );
    let covariance = std::fs::read_to_string(tri.join("covariance.csv")).unwrap();
    let row: Vec<f64> = covariance
        .lines()
        .nth(1)
        .unwrap()
        .split(',')
        .skip(2)
        .map(|v| v.parse().unwrap())
        .collect();
    // Full sxx, syy, szz against given the cameras': never less, and more in all.
    for a in 0..3 {
        assert!(row[a] >= row[6 + a], "axis {a}: {row:?}");
    }
    assert!(
        row[..3].iter().sum::<f64>() > 1.5 * row[6..9].iter().sum::<f64>(),
        "{row:?}"
    );
    let shapes = |with_rig: bool| {
        let out = dir.join(if with_rig { "with" } else { "without" });
        let mut args = vec![
            "dynamics".to_string(),
            "--trajectories".into(),
            tri.join("trajectories.csv").display().to_string(),
            "--out".into(),
            out.display().to_string(),
        ];
        if with_rig {
            args.extend(["--rig".into(), rig_path.display().to_string()]);
        }
        succeeds(&args.iter().map(String::as_str).collect::<Vec<_>>());
        assert!(
            header(&out.join("shapes.csv")).ends_with(",amp_std_datum_mm,amp_std_calibration_mm")
        );
        let text = std::fs::read_to_string(out.join("shapes.csv")).unwrap();
        text.lines()
            .skip(1)
            .map(|l| {
                let f: Vec<f64> = l.split(',').filter_map(|v| v.parse().ok()).collect();
                // amp, amp_std, noise, calibration (the axis is not a number).
                (f[4], f[6], f[8], f[10])
            })
            .collect::<Vec<_>>()
    };
    let (with, without) = (shapes(true), shapes(false));
    assert!(without.iter().all(|r| r.3 == 0.0));
    let largest = with.iter().max_by(|a, b| a.0.total_cmp(&b.0)).unwrap();
    assert!(largest.3 > 0.0, "{with:?}");
    for r in &with {
        let total = r.2.hypot(r.3);
        assert!((r.1 - total).abs() <= 1e-3 * total + 1e-12, "{r:?}");
    }
}
