//! The text readers on the synthetic rig's files at 10,000 frames: `tracks2d.csv`
//! (4 cameras × 30 markers, 1.16 M observations, 44 MB), `trajectories.csv` (truth,
//! 300,000 positions, 12 MB) read plain and against the posed rig (its working
//! volume), and `rig.json`; every check of the reading included (rows given twice,
//! times, bounds).
//!
//! Run: `cargo bench -p oscilens-core --bench text_readers`.

use std::path::PathBuf;
use std::sync::OnceLock;

use oscilens_core::rig::Rig;
use oscilens_core::synth::{SynthOptions, synthesize};
use oscilens_core::tracks::{Tracks2d, Trajectories};

fn main() {
    divan::main();
}

/// The folder of the rig's files (written once) and the posed rig.
fn files() -> &'static (PathBuf, Rig) {
    static FILES: OnceLock<(PathBuf, Rig)> = OnceLock::new();
    FILES.get_or_init(|| {
        let rec = synthesize(&SynthOptions {
            frames: 10_000,
            ..SynthOptions::default()
        })
        .unwrap();
        let dir = std::env::temp_dir().join(format!("oscilens-bench-text-{}", std::process::id()));
        oscilens_core::pipeline::files::write_synthetic(&rec, &dir).unwrap();
        (dir, rec.true_rig)
    })
}

#[divan::bench(sample_count = 5)]
fn tracks2d(bencher: divan::Bencher) {
    let (dir, rig) = files();
    bencher.bench_local(|| Tracks2d::read(&dir.join("tracks2d.csv"), rig).unwrap());
}

#[divan::bench(sample_count = 5)]
fn trajectories(bencher: divan::Bencher) {
    let (dir, _) = files();
    bencher.bench_local(|| Trajectories::read_all(&dir.join("truth.csv")).unwrap());
}

#[divan::bench(sample_count = 5)]
fn trajectories_in_the_rigs_volume(bencher: divan::Bencher) {
    let (dir, rig) = files();
    bencher.bench_local(|| Trajectories::read_in(&dir.join("truth.csv"), rig).unwrap());
}

#[divan::bench(sample_count = 20)]
fn rig_json(bencher: divan::Bencher) {
    let (dir, _) = files();
    bencher.bench_local(|| Rig::read(&dir.join("truth_rig.json")).unwrap());
}
