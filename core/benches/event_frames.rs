//! Frames reconstructed per second at 640×480 from a 35 MB/s event stream: 35 MB/s of
//! AEDAT 4 event structs (16 bytes each) is 2.19 M events/s. The recording is one
//! second of such events (uniform over the sensor and in time, seeded), written to a
//! temporary AEDAT 4 file; each iteration makes all of its 2,000 frames (2 kHz, 50 %
//! overlap) with one method, reading and decoding the file included.
//!
//! Run: `cargo bench -p oscilens-core --bench event_frames`.

use std::path::PathBuf;
use std::sync::OnceLock;

use divan::counter::ItemsCount;
use oscilens_core::events::aedat4::{Aedat4Writer, Compression};
use oscilens_core::events::reconstruct::Method;
use oscilens_core::events::to_frames::{EventFrameOptions, EventFrames, Timing};
use oscilens_core::events::{Event, OpenOptions};
use oscilens_core::frames::FrameSource;
use rand::{Rng, SeedableRng};

const EVENTS_PER_S: u64 = 35_000_000 / 16;

fn recording() -> &'static PathBuf {
    static PATH: OnceLock<PathBuf> = OnceLock::new();
    PATH.get_or_init(|| {
        let path = std::env::temp_dir().join(format!(
            "oscilens-bench-frames-{}.aedat4",
            std::process::id()
        ));
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(35);
        let mut w = Aedat4Writer::create(&path, 640, 480, Compression::Lz4).unwrap();
        let events: Vec<Event> = (0..EVENTS_PER_S)
            .map(|i| Event {
                t_us: (i * 1_000_000 / EVENTS_PER_S) as i64,
                x: rng.random_range(0..640),
                y: rng.random_range(0..480),
                on: rng.random(),
            })
            .collect();
        w.write(&events).unwrap();
        w.finish().unwrap();
        path
    })
}

fn make_all(method: Method) -> usize {
    let options = EventFrameOptions {
        timing: Timing::fixed(2000.0, None, Some(0.5)).unwrap(),
        method,
        full_scale: None,
    };
    let mut frames = EventFrames::open(recording(), OpenOptions::default(), options).unwrap();
    let n = frames.frames();
    for k in 0..n {
        divan::black_box(frames.read(k).unwrap());
    }
    n
}

fn bench(bencher: divan::Bencher, name: &str) {
    let method = Method::from_name(name).unwrap();
    let n = make_all(method);
    bencher
        .counter(ItemsCount::new(n))
        .bench_local(|| make_all(method));
}

fn main() {
    divan::main();
}

#[divan::bench(sample_count = 5, sample_size = 1)]
fn accumulate(bencher: divan::Bencher) {
    bench(bencher, "accumulate");
}

#[divan::bench(sample_count = 5, sample_size = 1)]
fn time_surface(bencher: divan::Bencher) {
    bench(bencher, "time-surface");
}

#[divan::bench(sample_count = 5, sample_size = 1)]
fn high_pass(bencher: divan::Bencher) {
    bench(bencher, "high-pass");
}

/// The range-anchored image (a window of ±30 ms read ahead, several passes per frame).
#[divan::bench(sample_count = 2, sample_size = 1)]
fn anchored(bencher: divan::Bencher) {
    bench(bencher, "anchored");
}
