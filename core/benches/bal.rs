//! `oscilens bal` on the shared Ladybug problem (49 cameras, 1,800 points, 10,863
//! observations): parse once, then solve from the file's start to ftol 1e-10.
//! SciPy's least_squares reaches 3001.56 (ftol 1e-4) in ≈ 1.4 s and 3001.38 (ftol 1e-8)
//! in ≈ 37 s on the 2-core development machine (scripts/bal_scipy.py).
//!
//! Run: `cargo bench -p oscilens-core --bench bal`.

use std::path::PathBuf;

use oscilens_core::bal;
use oscilens_core::bundle::models::BalModel;
use oscilens_core::bundle::{BundleOptions, solve};
use oscilens_core::progress::Silent;

fn ladybug() -> oscilens_core::bundle::BundleProblem<9> {
    let data = std::env::var_os("OSCILENS_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/data"));
    let path = data.join("bal/bal-ladybug-problem-49-7776-pre-shrink-1800.txt");
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    bal::parse(&text, &path.display().to_string()).expect("valid BAL file")
}

#[divan::bench(sample_count = 10, sample_size = 1)]
fn ladybug_1800_points(bencher: divan::Bencher) {
    let problem = ladybug();
    let options = BundleOptions {
        max_iterations: 200,
        function_tolerance: 1e-10,
        ..Default::default()
    };
    bencher
        .with_inputs(|| problem.clone())
        .bench_local_values(|mut p| {
            let report = solve(&BalModel, &mut p, &options, &Silent).unwrap();
            assert!(
                report.final_cost <= 3001.40,
                "final cost {}",
                report.final_cost
            );
            report.final_cost
        });
}

fn main() {
    divan::main();
}
