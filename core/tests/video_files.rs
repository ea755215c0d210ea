//! The video readers on the shared pyIDI recordings, against the figures in
//! ../shared/data/pyidi/SOURCE.txt (pyMRAW's decode of the MRAW) and
//! scripts/cine_pyidi.py (the CINE's packed codes, checked there against pyIDI).

use std::path::PathBuf;

use oscilens_core::frames::{self, FrameSource, info};

fn data(name: &str) -> PathBuf {
    std::env::var_os("OSCILENS_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/data"))
        .join("pyidi")
        .join(name)
}

fn sum(img: &oscilens_core::imgproc::GrayImage) -> f64 {
    let (w, h) = (img.width(), img.height());
    (0..h)
        .flat_map(|y| (0..w).map(move |x| (x, y)))
        .map(|(x, y)| f64::from(img.get(x, y)))
        .sum()
}

#[test]
fn the_photron_showcase_decodes_as_pymraw_does_at_its_stored_frame_rate() {
    let mut video = frames::open(&data("data_showcase.cih")).unwrap();
    let i = info(video.as_ref());
    assert_eq!((i.frames, i.width, i.height, i.bit_depth), (75, 640, 40, 8));
    // 15,000 fps with save step 100: 150 stored frames per second.
    assert_eq!(i.fps, Some(150.0));
    assert!((i.duration_s.unwrap() - 0.5).abs() < 1e-12);
    assert_eq!(video.frame_time_s(3), Some(300.0 / 15_000.0));
    let f0 = video.read(0).unwrap();
    let row: Vec<f32> = (0..5).map(|x| f0.get(x, 0)).collect();
    assert_eq!(row, [33.0, 36.0, 42.0, 37.0, 39.0]);
    assert_eq!(sum(&f0), 2_598_732.0);
    let (mut lo, mut hi, mut total) = (f32::MAX, f32::MIN, 0.0);
    for k in 0..75 {
        let f = video.read(k).unwrap();
        for y in 0..40 {
            for x in 0..640 {
                lo = lo.min(f.get(x, y));
                hi = hi.max(f.get(x, y));
            }
        }
        total += sum(&f);
    }
    assert_eq!((lo, hi), (0.0, 255.0));
    let mean = total / (75.0 * 640.0 * 40.0);
    assert!((mean - 102.8818).abs() < 5e-5, "mean {mean}");
    // The .mraw opens the same recording through its header.
    let same = frames::open(&data("data_showcase.mraw")).unwrap();
    assert_eq!(info(same.as_ref()), i);
}

#[test]
fn the_phantom_cine_decodes_its_packed_10_bit_codes() {
    let mut video = frames::open(&data("data_small_cine.cine")).unwrap();
    let i = info(video.as_ref());
    assert_eq!(
        (i.frames, i.width, i.height, i.bit_depth),
        (235, 256, 32, 10)
    );
    assert_eq!(i.fps, Some(100.0));
    assert_eq!(sum(&video.read(0).unwrap()), 4_095_585.0);
    assert_eq!(sum(&video.read(234).unwrap()), 8_290_304.0);
    let all: f64 = (0..235).map(|k| sum(&video.read(k).unwrap())).sum();
    assert_eq!(all, 964_524_957.0);
    assert!(video.read(235).is_err());
}

/// The test MP4 files' luma against ffmpeg's decode (core/tests/data/mp4/reference.csv,
/// made by scripts/mp4_ffmpeg.py): H.264 decoding is exact, so every sum and hash must
/// match, but for one B-frame where OpenH264 departs from the standard.
#[test]
fn h264_mp4_files_decode_exactly_as_ffmpeg_does_in_any_order() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/mp4");
    let reference = std::fs::read_to_string(dir.join("reference.csv")).unwrap();
    let mut rows: Vec<(String, usize, f64, u64, String)> = Vec::new();
    for line in reference.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        rows.push((
            f[0].into(),
            f[1].parse().unwrap(),
            f[2].parse().unwrap(),
            f[3].parse().unwrap(),
            f[4].into(),
        ));
    }
    let fnv = |data: &[u8]| {
        let h = data.iter().fold(0xCBF2_9CE4_8422_2325u64, |h, &b| {
            (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01B3)
        });
        format!("{h:016x}")
    };
    for (name, frames, size, fps, full) in [
        ("high_bframes.mp4", 20, (176, 144), 25.0, false),
        ("baseline_full_range.mp4", 15, (180, 100), 30.0, true),
    ] {
        let path = dir.join(name);
        let mut mp4 = oscilens_core::video::mp4::Mp4Reader::open(&path).unwrap();
        assert_eq!(
            (mp4.frames(), mp4.size(), mp4.full_range()),
            (frames, size, full)
        );
        assert!(
            (mp4.fps().unwrap() - fps).abs() < 1e-9,
            "{name}: {:?}",
            mp4.fps()
        );
        let expected: Vec<_> = rows.iter().filter(|r| r.0 == name).collect();
        assert_eq!(expected.len(), frames);
        // Backwards first (every group decoded for its last frame), then forwards.
        for i in (0..frames).rev().chain(0..frames) {
            let (_, _, t, sum, hash) = expected[i];
            let time = mp4.frame_time_s(i).unwrap();
            assert!((time - t).abs() < 1e-6, "{name} frame {i}: {time} s");
            let luma = mp4.read_luma(i).unwrap();
            if name == "high_bframes.mp4" && i == 2 {
                // OpenH264 computes one B_L1 macroblock's deblocking strength unlike the
                // standard (cisco/openh264#3269): 5 pixels by ±1 on one edge.
                let ffmpeg = std::fs::read(dir.join("high_bframes_frame2.y")).unwrap();
                let diff: Vec<i16> = luma
                    .iter()
                    .zip(&ffmpeg)
                    .map(|(&a, &b)| i16::from(a) - i16::from(b))
                    .filter(|d| *d != 0)
                    .collect();
                assert!(
                    diff.len() <= 5 && diff.iter().all(|d| d.abs() == 1),
                    "{diff:?}"
                );
                continue;
            }
            let found = luma.iter().map(|&v| u64::from(v)).sum::<u64>();
            assert_eq!((found, fnv(luma)), (*sum, hash.clone()), "{name} frame {i}");
        }
        let grey = mp4.read(3).unwrap();
        let raw = mp4.read_luma(3).unwrap()[size.0 + 5];
        let expect = if full {
            f32::from(raw)
        } else {
            ((f32::from(raw) - 16.0) * 255.0 / 219.0).clamp(0.0, 255.0)
        };
        assert_eq!(grey.get(5, 1), expect);
        let via_open = frames::open(&path).unwrap();
        assert_eq!(info(via_open.as_ref()).frames, frames);
    }
}

/// A cut or damaged MP4 gives an error naming the file, never a panic.
#[test]
fn a_truncated_or_damaged_mp4_is_an_error() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/mp4");
    let bytes = std::fs::read(dir.join("high_bframes.mp4")).unwrap();
    // The sample table (stbl) runs from byte 18,254 to 18,772; 18,600 cuts it.
    let tmp = std::env::temp_dir().join(format!("oscilens-mp4-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).unwrap();
    for (k, cut) in [100, bytes.len() / 2, 18_600].into_iter().enumerate() {
        let path = tmp.join(format!("cut{k}.mp4"));
        std::fs::write(&path, &bytes[..cut]).unwrap();
        let result = oscilens_core::video::mp4::Mp4Reader::open(&path)
            .and_then(|mut m| (0..m.frames()).try_for_each(|i| m.read(i).map(|_| ())));
        let err = result
            .err()
            .unwrap_or_else(|| panic!("cut at {cut}: no error"));
        assert!(err.to_string().contains(&*path.to_string_lossy()), "{err}");
    }
    // Found by the fuzzer: a box inside stbl with a size below its header made
    // re_mp4 loop forever; the box walk before it names the box.
    let err = oscilens_core::video::mp4::Mp4Reader::open(&dir.join("fuzz_zero_size_box.mp4"))
        .err()
        .expect("an error");
    assert!(
        err.to_string().contains("to hold its 8-byte header"),
        "{err}"
    );
    // Found by the fuzzer: a sample-to-chunk table naming chunks beyond the chunk
    // offsets (re_mp4's own table builder indexes out of bounds).
    let err = oscilens_core::video::mp4::Mp4Reader::open(&dir.join("fuzz_chunk_index.mp4"))
        .err()
        .expect("an error");
    assert!(err.to_string().contains("sample table"), "{err}");
    let mut damaged = bytes.clone();
    for b in &mut damaged[bytes.len() / 3..bytes.len() / 3 + 400] {
        *b ^= 0x5A;
    }
    let path = tmp.join("damaged.mp4");
    std::fs::write(&path, &damaged).unwrap();
    if let Ok(mut m) = oscilens_core::video::mp4::Mp4Reader::open(&path) {
        let _ = (0..m.frames()).map(|i| m.read(i).is_ok()).count();
    }
    std::fs::remove_dir_all(&tmp).unwrap();
}
