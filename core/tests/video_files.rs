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
