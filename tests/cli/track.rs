//! `synth frames` and the trackers: `track grid`, `track points`, `track events`, `track target`.

use std::path::Path;

use crate::common::{
    fails_with, header, positions, read_json, strs, succeeds, synthesised, temp_dir,
    two_camera_frames,
};
#[test]
fn synth_frames_writes_png_frames_truth_and_corners() {
    let dir = synthesised(
        "frames",
        &[
            "frames",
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
        ],
    );
    let d = dir.to_str().unwrap();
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
    let dir = synthesised(
        "track",
        &[
            "frames",
            "--frames",
            "4",
            "--cameras",
            "2",
            "--marker-diameter-mm",
            "4.2",
        ],
    );
    let d = dir.to_str().unwrap();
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

#[test]
fn track_points_with_a_rig_finds_the_picks_in_the_other_camera_and_triangulates() {
    let dir = synthesised("stereo-points", &["speckle", "--frames", "2"]);
    let d = dir.to_str().unwrap();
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
    let recording = two_camera_frames();
    let corners = read_json(&recording.join("corners.json"));
    let p: Vec<String> = corners["cameras"]["cam1"].as_array().unwrap()[..2]
        .iter()
        .map(|p| format!("{},{}", p[0], p[1]))
        .collect();
    let frames = format!("{}/cam1", recording.display());
    let dir = temp_dir("points");
    let d = dir.to_str().unwrap();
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
