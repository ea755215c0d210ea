//! Events per second the moment tracker takes: a 10 × 3 grid of 9 px markers on a
//! 640×480 sensor (windows of 3 px margin, as the mode-2 rig), fed 2.19 M events (one
//! second of a 35 MB/s stream, seeded) with the moments sampled 1600 times: uniform
//! over the sensor (most fall outside every window), or all on the markers.
//! Reading the file is not included (the readers have their own bench).
//!
//! Run: `cargo bench -p oscilens-core --bench event_moments`.

use divan::counter::ItemsCount;
use nalgebra::Vector2;
use oscilens_core::events::Event;
use oscilens_core::track::event_moments::{MomentMarker, MomentTracker};
use rand::{Rng, SeedableRng};

const EVENTS: u64 = 35_000_000 / 16;
const SAMPLES: u64 = 1600;

fn markers() -> Vec<MomentMarker> {
    let mut markers = Vec::new();
    for row in 0..10 {
        for col in 0..3 {
            let c = Vector2::new(120.0 + 40.0 * row as f64, 190.0 + 40.0 * col as f64);
            let outline = (0..64)
                .map(|k| {
                    let a = k as f64 * std::f64::consts::TAU / 64.0;
                    c + 4.5 * Vector2::new(a.cos(), a.sin())
                })
                .collect();
            markers.push(MomentMarker {
                centre_px: c,
                outline_px: outline,
            });
        }
    }
    markers
}

/// Uniform over the sensor, or (`on_markers`) all within 6 px of a marker's centre.
fn events(on_markers: bool) -> Vec<Event> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(16);
    let centres: Vec<Vector2<f64>> = markers().iter().map(|m| m.centre_px).collect();
    (0..EVENTS)
        .map(|i| {
            let (x, y) = if on_markers {
                let c = centres[rng.random_range(0..centres.len())];
                (
                    (c.x + rng.random_range(-4.0..=4.0)).round() as u16,
                    (c.y + rng.random_range(-4.0..=4.0)).round() as u16,
                )
            } else {
                (rng.random_range(0..640), rng.random_range(0..480))
            };
            Event {
                t_us: (i * 1_000_000 / EVENTS) as i64,
                x,
                y,
                on: rng.random(),
            }
        })
        .collect()
}

/// Most events outside every window, as on a real sensor.
#[divan::bench(sample_count = 10)]
fn uniform_events(bencher: divan::Bencher) {
    track(bencher, false);
}

/// Every event on a marker: the tracker's full work per event.
#[divan::bench(sample_count = 10)]
fn events_on_markers(bencher: divan::Bencher) {
    track(bencher, true);
}

fn track(bencher: divan::Bencher, on_markers: bool) {
    let (markers, events) = (markers(), events(on_markers));
    bencher.counter(ItemsCount::new(EVENTS)).bench(|| {
        let mut tracker = MomentTracker::new(&markers, (640, 480), 3.0).unwrap();
        let per_sample = (EVENTS / SAMPLES) as usize;
        let mut moments = Vec::with_capacity(SAMPLES as usize);
        for chunk in events.chunks(per_sample) {
            chunk.iter().for_each(|e| tracker.push(e));
            moments.push(tracker.moments());
        }
        divan::black_box(moments)
    });
}

fn main() {
    divan::main();
}
