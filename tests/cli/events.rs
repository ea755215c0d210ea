//! `events info`, `convert`, `frames` and `sync` on real and converted recordings.

use crate::common::{fails_with, shared, succeeds, temp_dir};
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
