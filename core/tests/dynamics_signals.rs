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

/// Butterworth sections equal SciPy's `butter(..., output="sos")` to 1e-10
/// (core/tests/data/butter, made by scripts/butter_scipy.py).
#[test]
fn butterworth_sections_equal_scipys() {
    use oscilens_core::dynamics::butterworth::{Band, butter};
    let designs: [(&str, usize, Band, f64); 8] = [
        ("low4_50_1000", 4, Band::LowPass(50.0), 1000.0),
        ("low5_120_1000", 5, Band::LowPass(120.0), 1000.0),
        ("high3_10_1000", 3, Band::HighPass(10.0), 1000.0),
        ("high6_200_2000", 6, Band::HighPass(200.0), 2000.0),
        ("band4_30_45_1000", 4, Band::BandPass(30.0, 45.0), 1000.0),
        ("band3_5_200_1600", 3, Band::BandPass(5.0, 200.0), 1600.0),
        ("low1_100_1000", 1, Band::LowPass(100.0), 1000.0),
        (
            "band2_1500_1700_10000",
            2,
            Band::BandPass(1500.0, 1700.0),
            10000.0,
        ),
    ];
    let text = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/butter/scipy_sos.csv"),
    )
    .unwrap();
    let rows: Vec<(String, Vec<f64>)> = text
        .lines()
        .skip(1)
        .map(|l| {
            let mut f = l.split(',');
            let name = f.next().unwrap().to_string();
            let _section = f.next();
            (name, f.map(|v| v.parse().unwrap()).collect())
        })
        .collect();
    let mut worst: f64 = 0.0;
    for (name, order, band, fs) in designs {
        let sos = butter(order, band, fs).unwrap();
        let scipy: Vec<&Vec<f64>> = rows
            .iter()
            .filter(|(n, _)| n == name)
            .map(|(_, r)| r)
            .collect();
        assert_eq!(sos.sections.len(), scipy.len(), "{name}: sections");
        for (i, (mine, theirs)) in sos.sections.iter().zip(scipy).enumerate() {
            for (j, (a, b)) in mine.iter().zip(theirs.iter()).enumerate() {
                let e = (a - b).abs();
                worst = worst.max(e);
                assert!(
                    e <= 1e-10 * b.abs().max(1.0),
                    "{name} section {i} coefficient {j}: {a} vs SciPy {b}"
                );
            }
        }
    }
    println!("Butterworth sections against SciPy: worst difference {worst:.2e}");
}

/// A series left out for its missing frames is left out of every result: the
/// harmonics, the largest amplitude, the phase reference, the shapes and the files
/// (shapes.csv, the summary's largest amplitudes, the UFF).
#[test]
fn a_left_out_series_appears_in_no_result() {
    use nalgebra::Vector3;
    use oscilens_core::dynamics::analysis::{DynamicsSettings, Histories, analyse};
    use oscilens_core::tracks::Trajectories;
    let (fs, n, f0) = (500.0, 1000, 37.0);
    let t_s: Vec<f64> = (0..n).map(|k| k as f64 / fs).collect();
    let mut traj = Trajectories::new(t_s.clone(), 6);
    let tau = 2.0 * std::f64::consts::PI;
    for (k, t) in t_s.iter().enumerate() {
        for j in 0..6 {
            // Marker 4 moves most but misses 8 % of its frames.
            let amp = if j == 4 { 5.0 } else { 0.5 + 0.1 * j as f64 };
            if j == 4 && k % 12 == 0 {
                continue;
            }
            let z = amp * (tau * f0 * t + 0.1 * j as f64).sin();
            traj.set(k, j, Vector3::new(10.0 * j as f64, 0.0, z));
        }
    }
    let result = analyse(
        &Histories::trajectories(traj),
        &DynamicsSettings::default(),
        None,
    )
    .unwrap();
    assert!((result.freq_hz - f0).abs() < 0.05, "{} Hz", result.freq_hz);
    assert!(
        result
            .left_out
            .iter()
            .any(|l| l.starts_with("marker 4 z: more than 5 %")),
        "{:?}",
        result.left_out
    );
    assert!(result.harmonics.iter().all(|h| h.marker != 4), "harmonics");
    assert!(result.spectra.iter().all(|s| s.0 != 4), "spectra");
    assert_ne!(result.phase_marker, 4, "phase reference");
    let largest = result
        .harmonics
        .iter()
        .max_by(|a, b| a.harmonic.amplitude.total_cmp(&b.harmonic.amplitude))
        .unwrap();
    assert_eq!(largest.marker, 5, "largest amplitude");

    let dir = std::env::temp_dir().join(format!("oscilens-left-out-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    oscilens_core::dynamics::files::write_dynamics(&result, &[], &dir).unwrap();
    let shapes = std::fs::read_to_string(dir.join("shapes.csv")).unwrap();
    assert!(
        shapes.lines().skip(1).all(|l| !l.starts_with("4,")),
        "shapes.csv names marker 4:\n{shapes}"
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    let largest = &summary["dynamics"]["largest_amplitudes"];
    assert!(
        largest
            .as_array()
            .is_some_and(|l| !l.is_empty() && l.iter().all(|h| h["marker"] != 4)),
        "{summary}"
    );
    let uff = oscilens_core::dynamics::uff::uff_text(&result);
    assert!(uff.contains("marker 5 z displacement") && !uff.contains("marker 4 "));
    std::fs::remove_dir_all(&dir).unwrap();
}
