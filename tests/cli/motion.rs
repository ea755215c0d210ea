//! The motion commands: `rigid`, `resect`, `platform`, `audio-sync`.

use std::path::Path;

use crate::common::{fails_with, header, read_json, succeeds, temp_dir, text_lines};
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
        calibration: None,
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
