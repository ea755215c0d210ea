//! Decode rate of the event readers (events per second, the whole file per iteration,
//! page cache warm): the shared Prophesee EVT 2.0 and EVT 3.0 samples, the DVXplorer
//! AEDAT 4.0 sample, and a 20-million-event AEDAT 4.0 file written by dv-processing
//! (made by `python3 scripts/events_bench.py`, which also times dv-processing, `aedat`
//! and `expelliarmus` on the same files; set OSCILENS_BENCH_AEDAT4 to its path, by
//! default /tmp/oscilens-bench/dv_20M.aedat4; the bench is skipped when it is absent).
//!
//! Run: `cargo bench -p oscilens-core --bench event_readers`.

use std::path::{Path, PathBuf};

use divan::counter::ItemsCount;
use oscilens_core::events::{self, Event};

fn data(name: &str) -> PathBuf {
    std::env::var_os("OSCILENS_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/data"))
        .join("events")
        .join(name)
}

/// The 20 M-event file, None (and a line saying how to make it) when it is absent.
fn big_aedat4() -> Option<PathBuf> {
    let path = std::env::var_os("OSCILENS_BENCH_AEDAT4")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("/tmp/oscilens-bench/dv_20M.aedat4"));
    if !path.is_file() {
        eprintln!(
            "{} absent: run scripts/events_bench.py first",
            path.display()
        );
        return None;
    }
    Some(path)
}

/// Reads every event; returns how many.
fn read_all(path: &Path, chunk: &mut Vec<Event>) -> u64 {
    let mut source = events::open(path).expect("event file");
    let mut n = 0;
    loop {
        chunk.clear();
        let more = source.next_chunk(chunk).expect("decodes");
        n += chunk.len() as u64;
        if !more {
            return n;
        }
    }
}

fn bench_file(bencher: divan::Bencher, path: &Path) {
    let mut chunk = Vec::new();
    let n = read_all(path, &mut chunk);
    bencher
        .counter(ItemsCount::new(n))
        .bench_local(|| read_all(path, &mut chunk));
}

fn main() {
    divan::main();
}

#[divan::bench(sample_count = 20)]
fn evt2_gen3_sample(bencher: divan::Bencher) {
    bench_file(bencher, &data("prophesee_gen3_640x480.evt2.raw"));
}

#[divan::bench(sample_count = 20)]
fn evt3_gen4_sample(bencher: divan::Bencher) {
    bench_file(bencher, &data("prophesee_gen4_1280x720.evt3.raw"));
}

#[divan::bench(sample_count = 20)]
fn aedat4_dvxplorer_sample(bencher: divan::Bencher) {
    bench_file(bencher, &data("dvxplorer_320x240.aedat4"));
}

#[divan::bench(sample_count = 5, sample_size = 1)]
fn aedat4_20m_dv_processing(bencher: divan::Bencher) {
    let Some(path) = big_aedat4() else {
        return;
    };
    bench_file(bencher, &path);
}

/// The path of `oscilens events info`: open, then the summary of every event.
#[divan::bench(sample_count = 5, sample_size = 1)]
fn info_20m_dv_processing(bencher: divan::Bencher) {
    let Some(path) = big_aedat4() else {
        return;
    };
    let summary = |path: &Path| {
        let mut source = events::open(path).expect("event file");
        events::info(source.as_mut()).expect("decodes").events
    };
    let n = summary(&path);
    bencher
        .counter(ItemsCount::new(n))
        .bench_local(|| summary(&path));
}
