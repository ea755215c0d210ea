//! The dynamics' spectra against SciPy: the Welch PSD of a stored signal equals
//! `scipy.signal.welch`'s to 1e-6 relative (core/tests/data/welch, made by
//! scripts/welch_scipy.py).

use oscilens_core::dynamics::spectrum::welch;

#[test]
fn the_welch_psd_equals_scipys_on_the_stored_case() {
    let fs = 1000.0;
    let x: Vec<f64> = (0..2000)
        .map(|n| {
            let t = n as f64 / fs;
            let tau = 2.0 * std::f64::consts::PI;
            1.5 * (tau * 37.5 * t).sin()
                + 0.3 * (tau * 120.0 * t + 0.4).cos()
                + 0.05 * (0.001 * (n * n) as f64).sin()
                + 0.2
        })
        .collect();
    let psd = welch(&x, fs, Some(256)).unwrap();
    let text = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/welch/scipy_psd.csv"),
    )
    .unwrap();
    let scipy: Vec<(f64, f64)> = text
        .lines()
        .skip(1)
        .map(|l| {
            let (f, p) = l.split_once(',').unwrap();
            (f.parse().unwrap(), p.parse().unwrap())
        })
        .collect();
    assert_eq!(scipy.len(), psd.values.len());
    let mut worst: f64 = 0.0;
    for (k, ((f, p), (mf, mp))) in scipy
        .iter()
        .zip(psd.freq_hz.iter().zip(&psd.values))
        .enumerate()
    {
        assert!((f - mf).abs() < 1e-9, "bin {k}: {mf} Hz, SciPy {f} Hz");
        worst = worst.max((mp - p).abs() / p.abs().max(1e-30));
    }
    println!(
        "Welch PSD against SciPy: worst relative difference {worst:.2e} over {} bins",
        scipy.len()
    );
    assert!(worst < 1e-6, "{worst:e}");
}
