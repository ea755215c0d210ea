//! The marker-grid tracker on rendered 640×480 frames of the synthetic mode-1 rig
//! (27 markers: 9 rows × 3, ≈ 9 px across, noise σ = 2 grey levels): one frame per
//! iteration, 64 frames played back and forth, tracking alone and with the PNG decoding included; and
//! two cameras tracked at once on the two cores.
//!
//! Run: `cargo bench -p oscilens-core --bench grid_tracker`. Frames per second = 1 /
//! the median time (× 2 for the two-camera bench).

use std::path::PathBuf;

use oscilens_core::imgproc::{BitDepth, GrayImage, read_png, write_png};
use oscilens_core::synth::render::{FrameRenderer, RenderOptions};
use oscilens_core::synth::{SynthOptions, SyntheticRecording, synthesize};
use oscilens_core::track::grid::{GridTracker, GridTrackerOptions, Refinement, corner_markers};

const FRAMES: usize = 64;

/// Frames 0, 1, …, 63, 62, …, 1, 0, 1, …: the motion stays continuous.
fn ping_pong(i: usize) -> usize {
    let period = 2 * (FRAMES - 1);
    let k = i % period;
    if k < FRAMES { k } else { period - k }
}

struct Fixture {
    rec: SyntheticRecording,
    /// Frames of cameras 1 and 2.
    frames: [Vec<GrayImage>; 2],
    /// The same frames as PNG files of camera 1.
    files: Vec<PathBuf>,
}

fn fixture() -> Fixture {
    let mut rec = synthesize(&SynthOptions {
        frames: FRAMES,
        rows: 9,
        ..SynthOptions::default()
    })
    .unwrap();
    rec.rig.grid.marker_diameter_mm = Some(3.8);
    rec.true_rig.grid.marker_diameter_mm = Some(3.8);
    let renderer = FrameRenderer::new(&rec.true_rig, RenderOptions::default()).unwrap();
    let frames = [0, 1].map(|k| {
        (0..FRAMES)
            .map(|f| {
                let markers: Vec<_> = (0..rec.truth.markers)
                    .map(|j| rec.truth.get(f, j))
                    .collect();
                renderer.render(k, f, &markers)
            })
            .collect::<Vec<_>>()
    });
    let dir = std::env::temp_dir().join(format!("oscilens-bench-frames-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let files = frames[0]
        .iter()
        .enumerate()
        .map(|(f, img)| {
            let path = dir.join(format!("frame_{f:06}.png"));
            write_png(&path, img, BitDepth::Eight).unwrap();
            path
        })
        .collect();
    Fixture { rec, frames, files }
}

fn tracker(fx: &Fixture, camera: usize, refinement: Refinement) -> GridTracker {
    let cam = fx.rec.true_rig.cameras[camera].camera().unwrap();
    let corners = corner_markers(&fx.rec.rig.grid)
        .map(|j| cam.project(&fx.rec.truth.get(0, j).unwrap()).unwrap());
    let options = GridTrackerOptions {
        refinement,
        ..GridTrackerOptions::default()
    };
    GridTracker::new(&fx.rec.rig.grid, corners, options).unwrap()
}

#[divan::bench(args = [Refinement::Centroid, Refinement::Parabola])]
fn track_one_frame(bencher: divan::Bencher, refinement: Refinement) {
    let fx = fixture();
    let mut t = tracker(&fx, 0, refinement);
    let mut f = 0;
    bencher.bench_local(|| {
        let r = t.track(&fx.frames[0][ping_pong(f)].view());
        f += 1;
        r
    });
}

#[divan::bench]
fn decode_and_track_one_frame(bencher: divan::Bencher) {
    let fx = fixture();
    let mut t = tracker(&fx, 0, Refinement::Centroid);
    let mut f = 0;
    bencher.bench_local(|| {
        let (img, _) = read_png(&fx.files[ping_pong(f)]).unwrap();
        f += 1;
        t.track(&img.view())
    });
}

#[divan::bench]
fn two_cameras_one_frame_each_on_two_cores(bencher: divan::Bencher) {
    let fx = fixture();
    let mut trackers = [
        tracker(&fx, 0, Refinement::Centroid),
        tracker(&fx, 1, Refinement::Centroid),
    ];
    let mut f = 0;
    bencher.bench_local(|| {
        let [a, b] = &mut trackers;
        let frame = ping_pong(f);
        f += 1;
        rayon::join(
            || a.track(&fx.frames[0][frame].view()),
            || b.track(&fx.frames[1][frame].view()),
        )
    });
}

fn main() {
    divan::main();
}
