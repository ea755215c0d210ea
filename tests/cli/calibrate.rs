//! `calibrate` and `calibrate stereo` on OpenCV's images and rendered boards.

use std::path::Path;

use crate::common::{fails_with, read_json, shared, succeeds, synthesised, temp_dir};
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
fn circle_grids_charuco_boards_and_dot_plates_rendered_by_synth_boards_calibrate_back_to_their_camera()
 {
    // OpenCV's circle patterns, its ChArUco board and a DIC dot plate; only the
    // symmetric grid has a second labelling.
    for (board, pitch, dots, symmetric) in [
        ("circles:9x6", "20", 54, true),
        ("acircles:4x11", "15", 44, false),
        ("charuco:5x7:DICT_4X4_50", "30", 24, false),
        (
            "donut-dots:12x9,origin=2:2,x-marker=6,y-marker=4",
            "10",
            108,
            false,
        ),
    ] {
        let markers: &[&str] = if board.starts_with("charuco") {
            &["--marker-mm", "22"]
        } else {
            &[]
        };
        let name = board.split(':').next().unwrap();
        let dir = synthesised(
            name,
            &[
                &[
                    "boards",
                    "--board",
                    board,
                    "--square-mm",
                    pitch,
                    "--views",
                    "8",
                ],
                markers,
            ]
            .concat(),
        );
        let truth = read_json(&dir.join("truth.json"));
        assert_eq!(truth["board"], board);
        assert_eq!(truth["points_mm"].as_array().unwrap().len(), dots);
        let out = dir.join("camera.json");
        let mut args = vec![
            "calibrate",
            "--board",
            board,
            "--square-mm",
            pitch,
            "--out",
            out.to_str().unwrap(),
        ];
        args.extend(markers);
        let images: Vec<String> = (0..8)
            .map(|k| dir.join(format!("view_{k:02}.png")).display().to_string())
            .collect();
        args.extend(images.iter().map(String::as_str));
        let text = String::from_utf8_lossy(&succeeds(&args).stdout).to_string();
        assert!(text.contains("8 of 8 images"), "{text}");
        assert_eq!(
            text.contains("looks the same after a half turn"),
            symmetric,
            "{text}"
        );
        let file = read_json(&out);
        // synth boards' default camera: fx 530, cx 322.
        let (fx, cx) = (file["fx"].as_f64().unwrap(), file["cx"].as_f64().unwrap());
        assert!(
            (fx / 530.0 - 1.0).abs() < 1e-3 && (cx - 322.0).abs() < 0.5,
            "{board}: fx {fx}, cx {cx}"
        );
        assert!(file["rms_px"].as_f64().unwrap() < 0.05);
        // Dots: their centres corrected for perspective, the radius (a quarter of the
        // pitch) from their areas.
        let radius = file["dot_radius_mm"].as_f64();
        match board.starts_with("charuco") {
            true => assert!(radius.is_none()),
            false => {
                let quarter = pitch.parse::<f64>().unwrap() / 4.0;
                assert!(
                    radius.is_some_and(|r| (r / quarter - 1.0).abs() < 0.1),
                    "{board}: radius {radius:?}"
                );
            }
        }
    }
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
            "hexagons:4x11",
            "--square-mm",
            "25",
            "--out",
            "x.json",
            "a.png",
        ],
        "expected chessboard:COLSxROWS (inner corners), circles:COLSxROWS or acircles:COLSxROWS",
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
    // A ChArUco board without its markers' size, or of a dictionary OpenCV lacks.
    let charuco = |board: &'static str| {
        vec![
            "calibrate",
            "--board",
            board,
            "--square-mm",
            "30",
            "--out",
            "x.json",
            "a.png",
        ]
    };
    fails_with(&charuco("charuco:5x7:DICT_4X4_50"), "needs --marker-mm");
    fails_with(
        &[
            charuco("charuco:5x7:DICT_4X4_51"),
            vec!["--marker-mm", "22"],
        ]
        .concat(),
        "not one of OpenCV's dictionaries",
    );
    // A dot plate without its markers, or with one off the plate.
    fails_with(&charuco("donut-dots:10x8"), "needs origin=C:R");
    fails_with(
        &charuco("donut-dots:10x8,origin=2:2,x-marker=9,y-marker=4"),
        "beyond a plate of 10x8 dots",
    );
    fails_with(
        &charuco("donut-dots:10x8,origin=2:2,x-marker=6,y-marker=4,centre=1"),
        "expected origin=C:R",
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
    // The calibration's covariance comes with the cameras, named as the rig names
    // them: each camera's intrinsics (calibrated alone, so uncorrelated with the other
    // camera's) and the right camera's pose, its σ the stereo file's.
    let cal = &r["calibration"];
    let names: Vec<&str> = cal["parameters"]
        .as_array()
        .unwrap()
        .iter()
        .map(|n| n.as_str().unwrap())
        .collect();
    let at = |name: &str| names.iter().position(|n| *n == name).unwrap();
    let cov = |a: &str, b: &str| cal["covariance"][at(a)][at(b)].as_f64().unwrap();
    assert_eq!(names.len(), 2 * 9 + 6, "{names:?}");
    for (name, sigma) in [
        ("left.fx", &file["left"]["std"]["fx"]),
        ("right.cy", &file["right"]["std"]["cy"]),
        ("right.k1", &file["right"]["std"]["dist"][0]),
        ("right.tx", &file["t_std_mm"][0]),
        ("right.tz", &file["t_std_mm"][2]),
    ] {
        let sigma = sigma.as_f64().unwrap();
        assert!(
            (cov(name, name).sqrt() / sigma - 1.0).abs() < 1e-9,
            "{name}: σ {} against the file's {sigma}",
            cov(name, name).sqrt()
        );
    }
    assert_eq!(cov("left.fx", "right.fx"), 0.0);
    assert!(cov("right.tx", "right.tz") != 0.0);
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
    assert!(
        ry.get("calibration").is_none(),
        "OpenCV's files hold no covariance"
    );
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
    let dir = synthesised("synth-boards", &["boards", "--views", "12", "--seed", "4"]);
    let d = dir.to_str().unwrap();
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

/// DICe's real stereo calibration photos of a dot plate (dicengine/dice,
/// tests/component/images/CalB-sys2-00NN_{0,1}.jpeg: 14 pairs, 2448 × 2048, Point Grey
/// Grasshopper; the plate as tests/component/cal/stereo_marker_dots_input.xml gives it:
/// 10 × 8 dots of 3.5 mm pitch, origin 2:2, 6 dots to the x marker and 4 to the y
/// marker, y anticlockwise of x as the cameras see it, the plate larger than the
/// views, lit 3.3 : 1 from above). DICe's own test asks a stereo RMS under 0.75 px.
/// Ignored: the photos are not in ../shared/data yet; put them in
/// `dice_stereo_dot_plate/` there (or under OSCILENS_DATA) and run
/// `cargo test --release -p oscilens --test cli -- --ignored dices_real_dot_plate`.
#[test]
#[ignore = "needs DICe's CalB-sys2 photos in shared/data/dice_stereo_dot_plate"]
fn dices_real_dot_plate_photos_calibrate_as_a_pair_under_its_rms() {
    let side = |suffix: &str| -> Vec<String> {
        let names: Vec<String> = (1..=14)
            .map(|n| format!("CalB-sys2-{n:04}_{suffix}.jpeg"))
            .collect();
        photo_paths("dice_stereo_dot_plate", &names)
    };
    let (left, right) = (side("0"), side("1"));
    let dir = temp_dir("dice-dot-plate");
    let out = dir.join("stereo.json");
    let mut args = vec![
        "calibrate-stereo",
        "--board",
        "donut-dots:10x8,origin=2:2,x-marker=6,y-marker=4",
        "--square-mm",
        "3.5",
        "--out",
        out.to_str().unwrap(),
        "--left",
    ];
    args.extend(left.iter().map(String::as_str));
    args.push("--right");
    args.extend(right.iter().map(String::as_str));
    succeeds(&args);
    let stereo = read_json(&out);
    let rms = |v: &serde_json::Value| v.as_f64().unwrap();
    println!(
        "DICe plate: {} pairs, stereo RMS {:.4} px, left {:.4}, right {:.4} px, baseline {:.3} mm",
        stereo["pairs"],
        rms(&stereo["rms_px"]),
        rms(&stereo["left"]["rms_px"]),
        rms(&stereo["right"]["rms_px"]),
        rms(&stereo["baseline_mm"])
    );
    // Every pair read, each camera from all 14 views.
    assert_eq!(stereo["pairs"].as_u64(), Some(14));
    for camera in ["left", "right"] {
        assert_eq!(stereo[camera]["views"].as_array().unwrap().len(), 14);
        assert!(rms(&stereo[camera]["rms_px"]) < 0.75);
    }
    assert!(
        rms(&stereo["rms_px"]) < 0.75,
        "stereo RMS {}",
        stereo["rms_px"]
    );
}

/// The paths of photos `names` in `folder` of the shared data, asserting each is
/// there (the real photo sets are not in ../shared/data yet: see each test's doc).
fn photo_paths(folder: &str, names: &[impl AsRef<str>]) -> Vec<String> {
    let folder = shared(folder);
    names
        .iter()
        .map(|name| {
            let p = folder.join(name.as_ref());
            assert!(p.exists(), "{} missing (see this test's doc)", p.display());
            p.to_string_lossy().into_owned()
        })
        .collect()
}

/// Asserts that each of a camera file's `views` has `corners` points.
fn assert_corners_in_every_view(views: &[serde_json::Value], corners: usize) {
    for v in views {
        assert_eq!(
            v["corners_px"].as_array().unwrap().len(),
            corners,
            "{}",
            v["image"]
        );
    }
}

/// Calibrates `images` (in `folder` of the shared data) with `board` and returns the
/// camera file.
fn calibrated_photos(folder: &str, images: &[&str], board: &[&str]) -> serde_json::Value {
    let paths = photo_paths(folder, images);
    let out = temp_dir("real-photos").join("camera.json");
    let mut args = vec!["calibrate", "--out", out.to_str().unwrap()];
    args.extend_from_slice(board);
    args.extend(paths.iter().map(String::as_str));
    succeeds(&args);
    read_json(&out)
}

/// BoofCV's real photos of a symmetric circle grid (lessthanoptimal/BoofCV-Data,
/// example/calibration/mono/Sony_DSC-HX5V_CircleRegular/image0000{0..5}.jpg: 640 × 480,
/// Sony DSC-HX5V, a printed 10 × 8 grid of 15 mm dots 25 mm apart on a clipboard, per its
/// calibration_target.yaml). OpenCV (findCirclesGrid with CALIB_CB_CLUSTERING and blob
/// areas widened; 4 of 6 without) reads all 6 as Oscilens does (a piece of the
/// clipboard's edge of a dot's size beside the grid is not taken for a dot);
/// calibrateCamera on them: RMS 0.4755 px. Ignored until the photos are in `boofcv_circle_grid/` of the
/// shared data: `cargo test --release -p oscilens --test cli -- --ignored real_circle_grid`.
#[test]
#[ignore = "needs BoofCV's CircleRegular photos in shared/data/boofcv_circle_grid"]
fn a_real_circle_grid_calibrates_within_one_and_a_half_times_opencvs_rms() {
    let images: Vec<String> = (0..6).map(|k| format!("image{k:05}.jpg")).collect();
    let images: Vec<&str> = images.iter().map(String::as_str).collect();
    let camera = calibrated_photos(
        "boofcv_circle_grid",
        &images,
        &["--board", "circles:10x8", "--square-mm", "25"],
    );
    let read = camera["views"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|v| v["corners_px"].as_array().is_some_and(|c| !c.is_empty()))
        .count();
    let rms = camera["rms_px"].as_f64().unwrap();
    println!("BoofCV circle grid: {read} of 6 views, RMS {rms:.4} px (OpenCV 0.4755)");
    assert_eq!(read, 6, "{read} of 6 views read");
    assert!(rms < 1.5 * 0.4755, "RMS {rms} px");
}

/// Real webcam photos of OpenCV's asymmetric circle pattern (CloudCV/cloudcv-bootstrap,
/// test/calibration_2/grid_01…10.png at cd4ba55: 1280 × 720 grey, OpenCV's 4 × 11
/// acircles pattern printed on paper; BSD). The print's pitch is not given, so only the
/// pixel figures mean anything (20 mm is a stand-in). OpenCV (findCirclesGrid; every view
/// read without CALIB_CB_CLUSTERING) and calibrateCamera: RMS 0.3547 px, fx 985.8 px
/// (`scripts/photos_opencv.py --board acircles:4x11 --square-mm 20 …`). Ignored until the
/// photos are in `cloudcv_acircles/` of the shared data:
/// `cargo test --release -p oscilens --test cli -- --ignored real_asymmetric`.
#[test]
#[ignore = "needs CloudCV's grid_01-10.png in shared/data/cloudcv_acircles"]
fn a_real_asymmetric_circle_grid_calibrates_within_one_and_a_half_times_opencvs_rms() {
    let images: Vec<String> = (1..=10).map(|k| format!("grid_{k:02}.png")).collect();
    let images: Vec<&str> = images.iter().map(String::as_str).collect();
    let camera = calibrated_photos(
        "cloudcv_acircles",
        &images,
        &["--board", "acircles:4x11", "--square-mm", "20"],
    );
    let views = camera["views"].as_array().unwrap();
    let rms = camera["rms_px"].as_f64().unwrap();
    println!(
        "CloudCV acircles: {} of 10 views, RMS {rms:.4} px (OpenCV 0.3547)",
        views.len()
    );
    assert_corners_in_every_view(views, 44);
    assert_eq!(views.len(), 10);
    assert!(rms < 1.5 * 0.3547, "RMS {rms} px");
}

/// Real webcam photos of a ChArUco board (AlexEra/camera_calibrating_Charuco,
/// res0…res5.png: 640 × 480, a 4 × 4-square board of DICT_5X5_100, 45 mm squares and 30
/// mm markers, made by OpenCV before 4.6: the legacy layout). OpenCV's CharucoDetector
/// reads 9 corners in each. Nine corners a view do not determine the 5-coefficient
/// model: Oscilens refuses it (its principal point lands off the image; OpenCV's
/// calibrateCamera returns one, RMS 0.1225 px); with k1 and k2 only, calibrateCamera
/// (CALIB_FIX_K3 | CALIB_ZERO_TANGENT_DIST) gives RMS 0.1586 px. Ignored until the
/// photos are in `charuco_webcam_4x4/` of the shared data:
/// `cargo test --release -p oscilens --test cli -- --ignored real_charuco`.
#[test]
#[ignore = "needs AlexEra's res0-5.png in shared/data/charuco_webcam_4x4"]
fn a_real_charuco_board_calibrates_within_one_and_a_half_times_opencvs_rms() {
    let images = [
        "res0.png", "res1.png", "res2.png", "res3.png", "res4.png", "res5.png",
    ];
    let board = [
        "--board",
        "charuco:4x4:DICT_5X5_100:legacy",
        "--square-mm",
        "45",
        "--marker-mm",
        "30",
    ];
    let out = temp_dir("real-charuco").join("camera.json");
    let mut args = vec!["calibrate", "--out", out.to_str().unwrap()];
    args.extend_from_slice(&board);
    let paths = photo_paths("charuco_webcam_4x4", &images);
    args.extend(paths.iter().map(String::as_str));
    fails_with(&args, "lies outside the 640×480 image");
    let camera = calibrated_photos(
        "charuco_webcam_4x4",
        &images,
        &[&board[..], &["--model", "k1k2"]].concat(),
    );
    let views = camera["views"].as_array().unwrap();
    let rms = camera["rms_px"].as_f64().unwrap();
    println!(
        "webcam ChArUco: {} views, RMS {rms:.4} px (OpenCV 0.1586)",
        views.len()
    );
    assert_corners_in_every_view(views, 9);
    assert!(rms < 1.5 * 0.1586, "RMS {rms} px");
}
