//! Writes the binocular paper's scene (`pipeline::scenes::binocular`) into a folder —
//! `stereo.avi` (side by side, MJPEG), `stereo.json`, `laser.csv`, `truth.csv` — and
//! prints the marker's pixel in each view's first frame, to try `oscilens track
//! target` on and to time it beside `scripts/target_opencv.py`.
//!
//! Run: `cargo run --release -p oscilens-core --example binocular_scene -- DIR
//! [AMPLITUDE_MM] [SECONDS] [normal|over|hot-spot]`.

use oscilens_core::pipeline::scenes::binocular::{BinocularScene, Exposure, write_binocular_scene};
use oscilens_core::progress::Silent;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some(dir) = args.first() else {
        return Err(
            "usage: binocular_scene DIR [AMPLITUDE_MM] [SECONDS] [normal|over|hot-spot]".into(),
        );
    };
    let number = |k: usize, default: f64| -> Result<f64, String> {
        args.get(k).map_or(Ok(default), |s| {
            s.parse().map_err(|_| format!("{s}: not a number"))
        })
    };
    let exposure = match args.get(3).map(String::as_str) {
        None | Some("normal") => Exposure::Normal,
        Some("over") => Exposure::Over,
        Some("hot-spot") => Exposure::HotSpot,
        Some(other) => return Err(format!("{other}: normal, over or hot-spot").into()),
    };
    let scene = BinocularScene {
        amplitude_mm: number(1, 0.2)?,
        seconds: number(2, 10.0)?,
        exposure,
        ..BinocularScene::default()
    };
    let files = write_binocular_scene(std::path::Path::new(dir), scene, &Silent)?;
    let [l, r] = files.first_px;
    println!("{}", files.recording.display());
    println!("left={:.2},{:.2} right={:.2},{:.2}", l.x, l.y, r.x, r.y);
    Ok(())
}
