//! Full bundle adjustment on 27 markers × 4 cameras × 10,000 frames (1.08 M
//! observations, 270,000 points): the final least-squares stage alone, and the whole
//! reconstruction (resection, partial BA, robust BA, rejection, final BA).
//!
//! Run: `cargo bench -p oscilens-core --bench full_ba`. Peak resident memory of the
//! process (VmHWM) is printed at the end; divan's allocation profiler gives the bytes
//! each solve allocates.

use std::sync::OnceLock;

use oscilens_core::bundle::models::PoseModel;
use oscilens_core::bundle::{BundleOptions, BundleProblem, PointPrior, solve};
use oscilens_core::camera::Camera;
use oscilens_core::evaluate::triangulate_all;
use oscilens_core::pipeline::{ReconstructOptions, full_problem, reconstruct};
use oscilens_core::progress::Silent;
use oscilens_core::synth::{SynthOptions, SyntheticRecording, synthesize, true_cameras};

#[global_allocator]
static ALLOC: divan::AllocProfiler = divan::AllocProfiler::system();

const FRAMES: usize = 10_000;
const ROWS: usize = 9;

fn recording() -> &'static SyntheticRecording {
    static REC: OnceLock<SyntheticRecording> = OnceLock::new();
    REC.get_or_init(|| {
        synthesize(&SynthOptions {
            frames: FRAMES,
            rows: ROWS,
            ..SynthOptions::default()
        })
        .expect("synthesis")
    })
}

/// The full problem as the pipeline starts it: cameras off by what a partial BA on a
/// nominal grid leaves (≈ 1 mrad, ≈ 1 mm), points triangulated with those cameras.
fn start_problem() -> (PoseModel, BundleProblem<6>) {
    let rec = recording();
    let markers = rec.rig.grid.markers();
    let cams: Vec<Camera> = true_cameras(&rec.true_rig)
        .unwrap()
        .into_iter()
        .map(|c| Camera {
            pose: c.pose.perturbed(&[1e-3, -8e-4, 6e-4, 0.8, -0.5, 1.0]),
            ..c
        })
        .collect();
    let start = triangulate_all(&rec.tracks, markers, &cams, None);
    let (mut problem, keys) =
        full_problem(&rec.tracks, &start.positions, markers, &cams).expect("points");
    problem.priors = keys
        .iter()
        .enumerate()
        .filter(|(_, (frame, _))| *frame == 0)
        .map(|(i, (_, j))| PointPrior {
            point: i as u32,
            position: rec.rig.grid.nominal(*j),
            sigma_mm: 10.0,
        })
        .collect();
    let model = PoseModel {
        intrinsics: rec.rig.cameras.iter().map(|c| c.intrinsics()).collect(),
    };
    (model, problem)
}

#[divan::bench(sample_count = 5, sample_size = 1)]
fn full_ba_27_markers_4_cameras_10000_frames(bencher: divan::Bencher) {
    let (model, problem) = start_problem();
    bencher
        .with_inputs(|| problem.clone())
        .bench_local_values(|mut p| {
            let report = solve(
                &model,
                &mut p,
                &BundleOptions {
                    covariance: true,
                    ..Default::default()
                },
                &Silent,
            )
            .unwrap();
            assert!(report.rms_px < 0.07, "rms {}", report.rms_px);
            report.iterations
        });
}

#[divan::bench(sample_count = 3, sample_size = 1)]
fn reconstruct_27_markers_4_cameras_10000_frames(bencher: divan::Bencher) {
    let rec = recording();
    bencher.bench(|| {
        reconstruct(
            &rec.rig,
            &rec.tracks,
            &ReconstructOptions::default(),
            &Silent,
        )
        .unwrap()
        .summary
        .reprojection_rms_px
    });
}

fn main() {
    divan::main();
    if let Ok(status) = std::fs::read_to_string("/proc/self/status") {
        for line in status
            .lines()
            .filter(|l| l.starts_with("VmHWM") || l.starts_with("VmRSS"))
        {
            println!("{line}");
        }
    }
}
