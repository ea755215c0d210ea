//! The dynamics on reconstructed trajectories of the synthetic rig (mode 1, the demo,
//! and mode 2): the excitation frequency, the Z deflection shape against the truth's,
//! the fitted mode and its MAC, and whether the amplitudes' σ are honest.

use oscilens_core::dynamics::analysis::{DynamicsSettings, analyse};
use oscilens_core::dynamics::shapes::{
    excitation_frequency, fit_cantilever_mode, marker_harmonics, signed_shape,
};
use oscilens_core::pipeline::{ReconstructOptions, Reconstruction, reconstruct};
use oscilens_core::progress::Silent;
use oscilens_core::synth::{
    PLACEMENT_SIGMA_MM, Preset, SynthOptions, SyntheticRecording, synthesize,
};
use oscilens_core::tracks::Trajectories;

/// Figures of one reconstructed recording.
struct Figures {
    freq_error: f64,
    shape_rms_mm: f64,
    mode: usize,
    mac: f64,
}

/// A synthetic recording and its reconstructed trajectories.
fn reconstructed(preset: Preset, seed: u64) -> (SyntheticRecording, Trajectories) {
    let (rec, recon) = reconstruction(preset, seed, ReconstructOptions::default());
    (rec, recon.trajectories)
}

/// A synthetic recording and its reconstruction with `options`.
fn reconstruction(
    preset: Preset,
    seed: u64,
    options: ReconstructOptions,
) -> (SyntheticRecording, Reconstruction) {
    let rec = synthesize(&SynthOptions {
        preset,
        seed,
        ..SynthOptions::default()
    })
    .unwrap();
    let recon = reconstruct(&rec.rig, &rec.tracks, &options, &Silent).unwrap();
    (rec, recon)
}

fn figures(preset: Preset, seed: u64) -> Figures {
    let (rec, recon) = reconstruction(preset, seed, ReconstructOptions::default());
    let traj = &recon.trajectories;
    let f = excitation_frequency(traj, 1.0, 0.45 * rec.rig.fps).unwrap();
    let measured = marker_harmonics(traj, f);
    let truth = marker_harmonics(&rec.truth, rec.frequency_hz);
    let tip = traj.markers - 2;
    let shape = signed_shape(&measured, 2, tip);
    let true_shape = signed_shape(&truth, 2, tip);
    let (mut sq, mut n) = (0.0, 0);
    let (mut xs, mut values) = (Vec::new(), Vec::new());
    for j in 0..traj.markers {
        let (Some(s), Some(t)) = (shape[j], true_shape[j]) else {
            continue;
        };
        sq += (s - t).powi(2);
        n += 1;
        xs.push(rec.motion.beam_x_mm(j));
        values.push(s);
    }
    let fit = fit_cantilever_mode(&xs, &values, rec.motion.beam_length_mm(), 3).unwrap();
    Figures {
        freq_error: f / rec.frequency_hz - 1.0,
        shape_rms_mm: (sq / n as f64).sqrt(),
        mode: fit.mode,
        mac: fit.mac,
    }
}

#[test]
fn reconstructed_mode1_and_mode2_give_their_frequency_shape_and_mode() {
    for (preset, mode) in [(Preset::BeamMode1, 1), (Preset::BeamMode2, 2)] {
        let g = figures(preset, SynthOptions::default().seed);
        println!(
            "{preset:?}: frequency error {:.5} %, Z shape RMS {:.4} mm from the truth's, mode {} MAC {:.6}",
            100.0 * g.freq_error,
            g.shape_rms_mm,
            g.mode,
            g.mac
        );
        assert!(g.freq_error.abs() < 1e-3, "{preset:?}: {:e}", g.freq_error);
        assert!(g.shape_rms_mm <= 0.02, "{preset:?}: {} mm", g.shape_rms_mm);
        assert_eq!(g.mode, mode, "{preset:?}");
        assert!(g.mac >= 0.999, "{preset:?}: MAC {}", g.mac);
    }
}

/// The dynamics of a reconstruction of `rec`, its excitation frequency found.
fn analysed(
    rec: &SyntheticRecording,
    recon: &Reconstruction,
) -> oscilens_core::dynamics::analysis::DynamicsResult {
    let settings = DynamicsSettings {
        freq_hz: None,
        ..DynamicsSettings::default()
    };
    analyse(
        &oscilens_core::pipeline::dynamics::histories(recon),
        &settings,
        rec.rig.grid.beam,
    )
    .unwrap()
}

/// Every camera of `rig` with its focal lengths known to `focal_px` and its principal
/// point to `centre_px` (1σ, independent).
fn intrinsics_known_to(
    rig: &oscilens_core::rig::Rig,
    focal_px: f64,
    centre_px: f64,
) -> oscilens_core::rig::uncertainty::CalibrationCovariance {
    let (mut names, mut variances) = (Vec::new(), Vec::new());
    for c in &rig.cameras {
        for (p, s) in [
            ("fx", focal_px),
            ("fy", focal_px),
            ("cx", centre_px),
            ("cy", centre_px),
        ] {
            names.push(format!("{}.{p}", c.name));
            variances.push(s * s);
        }
    }
    let n = names.len();
    oscilens_core::rig::uncertainty::CalibrationCovariance::from_matrix(
        names,
        &nalgebra::DMatrix::from_fn(n, n, |i, j| if i == j { variances[i] } else { 0.0 }),
    )
}

/// The share of markers whose true Z amplitude lies within 2σ of the measured one,
/// σ from the analysis (the noise's and the datum's), and with the noise's σ alone;
/// `prior_sigma_mm` is the grid's placement σ told to the reconstruction
/// (`PLACEMENT_SIGMA_MM` is the truth of this rig).
fn within_two_sigma(preset: Preset, seed: u64, prior_sigma_mm: f64) -> (f64, f64) {
    let options = ReconstructOptions {
        prior_sigma_mm,
        ..ReconstructOptions::default()
    };
    let (rec, recon) = reconstruction(preset, seed, options);
    let result = analysed(&rec, &recon);
    let truth = marker_harmonics(&rec.truth, rec.frequency_hz);
    let (mut within, mut within_noise_only) = (0, 0);
    for (j, truth) in truth.iter().enumerate() {
        let h = result.harmonic(j, 2).unwrap();
        let error = (h.harmonic.amplitude - truth[2].unwrap().amplitude).abs();
        within += (error <= 2.0 * h.amp_std()) as usize;
        within_noise_only += (error <= 2.0 * h.amp_std_noise) as usize;
    }
    let n = recon.trajectories.markers as f64;
    (within as f64 / n, within_noise_only as f64 / n)
}

/// The seed sweep of the amplitude σ: the truth within 2σ for ≥ 90 % of markers.
#[test]
#[ignore]
fn amplitude_sigmas_are_honest_over_a_seed_sweep() {
    for preset in [Preset::BeamMode1, Preset::BeamMode2] {
        let (fractions, noise_only): (Vec<f64>, Vec<f64>) = (0..10)
            .map(|s| within_two_sigma(preset, 100 + s, PLACEMENT_SIGMA_MM))
            .unzip();
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
        let default_prior = ReconstructOptions::default().prior_sigma_mm;
        let (stated, _): (Vec<f64>, Vec<f64>) = (0..10)
            .map(|s| within_two_sigma(preset, 100 + s, default_prior))
            .unzip();
        println!(
            "{preset:?}: truth within 2σ for {:.1} % of markers on average ({fractions:.2?}); \
             with the noise's σ alone {:.1} %; with the default prior σ {default_prior} mm {:.1} %",
            100.0 * mean(&fractions),
            100.0 * mean(&noise_only),
            100.0 * mean(&stated)
        );
        assert!(mean(&fractions) >= 0.9, "{preset:?}: {}", mean(&fractions));
    }
}

/// One seed of the sweep, in the default run: the datum's σ is what makes the error
/// bars honest.
#[test]
fn amplitude_sigmas_with_the_datum_cover_the_truth() {
    let (with_datum, noise_only) = within_two_sigma(Preset::BeamMode1, 101, PLACEMENT_SIGMA_MM);
    println!(
        "seed 101: truth within 2σ for {:.0} % of markers ({:.0} % with the noise's σ alone)",
        100.0 * with_datum,
        100.0 * noise_only
    );
    assert!(with_datum >= 0.9, "{with_datum}");
    assert!(noise_only < with_datum, "{noise_only}");
}

/// A simulated laser vibrometer at the tip (Z, 2,500 samples/s, its clock 3.37 ms
/// ahead, its own noise): the alignment finds the offset within a tenth of a camera
/// frame, and the RMSE reported against it equals the camera's RMSE against the truth
/// within 5 %.
#[test]
fn a_simulated_vibrometer_is_aligned_and_gives_the_cameras_true_error() {
    use oscilens_core::dynamics::compare::compare;
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};
    let (rec, traj) = reconstructed(Preset::BeamMode1, SynthOptions::default().seed);
    let traj = &traj;
    let tip = traj.markers - 2;
    let (camera_t, camera_z): (Vec<f64>, Vec<f64>) = (0..traj.frames())
        .filter_map(|f| traj.get(f, tip).map(|p| (traj.t_s[f], p.z)))
        .unzip();
    let offset_s = 3.37e-3;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(77);
    let noise = Normal::new(0.0, 0.002).unwrap();
    let (ref_t, ref_z): (Vec<f64>, Vec<f64>) = (0..)
        .map(|k| -0.02 + k as f64 / 2500.0)
        .take_while(|&tau| tau < camera_t[camera_t.len() - 1] + 0.02)
        .map(|tau| {
            (
                tau,
                rec.motion.position(tip, tau - offset_s).z + 5.0 + noise.sample(&mut rng),
            )
        })
        .unzip();
    let c = compare(
        (&camera_t, &camera_z),
        (&ref_t, &ref_z),
        0.010,
        Some(rec.frequency_hz),
    )
    .unwrap();
    // The camera against the truth at its own times, means off.
    let truth: Vec<f64> = camera_t
        .iter()
        .map(|&t| rec.motion.position(tip, t).z)
        .collect();
    let (mc, mt) = (
        camera_z.iter().sum::<f64>() / camera_z.len() as f64,
        truth.iter().sum::<f64>() / truth.len() as f64,
    );
    let true_rmse = (camera_z
        .iter()
        .zip(&truth)
        .map(|(c, t)| ((c - mc) - (t - mt)).powi(2))
        .sum::<f64>()
        / camera_z.len() as f64)
        .sqrt();
    let (cam_h, ref_h) = c.harmonics.unwrap();
    println!(
        "vibrometer: offset {:.4} ms (truth 3.3700), RMSE {:.4} mm (against the truth {:.4}), NRMSE {:.4} %, \
         max {:.4} mm; amplitude {:.4} / {:.4} mm, phase difference {:.3}°",
        1e3 * c.offset_s,
        c.rmse,
        true_rmse,
        100.0 * c.nrmse,
        c.max_error,
        cam_h.amplitude,
        ref_h.amplitude,
        (cam_h.phase_rad - ref_h.phase_rad).to_degrees()
    );
    assert!(
        (c.offset_s - offset_s).abs() < 0.1e-3,
        "offset {} s",
        c.offset_s
    );
    assert!(
        (c.rmse / true_rmse - 1.0).abs() < 0.05,
        "RMSE {} vs {}",
        c.rmse,
        true_rmse
    );
    // A search wider than half the period finds rival peaks: an error, not a pick.
    let wide = compare((&camera_t, &camera_z), (&ref_t, &ref_z), 0.040, None);
    assert!(wide.is_err_and(|e| e.to_string().contains("ambiguous")));
}

#[test]
fn a_grid_reconstruction_predicts_what_a_focal_length_error_does_to_its_amplitudes() {
    use nalgebra::{Complex, Vector3};
    let rec = synthesize(&SynthOptions {
        preset: Preset::BeamMode1,
        seed: 7,
        ..SynthOptions::default()
    })
    .unwrap();
    // Each camera's intrinsics known to 0.5 px (focal lengths) and 1 px (centre).
    let mut rig = rec.rig.clone();
    rig.calibration = Some(intrinsics_known_to(&rig, 0.5, 1.0));
    let options = ReconstructOptions::default();
    let recon = reconstruct(&rig, &rec.tracks, &options, &Silent).unwrap();
    assert!(
        recon
            .summary
            .calibration_uncertainty
            .starts_with("included")
    );
    let file = recon.calibration.as_ref().expect("sensitivities");
    let sensitivities = file.sensitivities().unwrap();
    // The same recording reconstructed with camera 0's fx 20 px off.
    let delta = 20.0;
    let mut wrong = rig.clone();
    wrong.cameras[0].fx += delta;
    let moved = reconstruct(&wrong, &rec.tracks, &options, &Silent).unwrap();
    let f = rec.frequency_hz;
    let complex = |h: &[Option<oscilens_core::dynamics::harmonic::Harmonic>; 3]| {
        Vector3::from_fn(|a, _| {
            let h = h[a].as_ref().unwrap();
            Complex::from_polar(h.amplitude, h.phase_rad)
        })
    };
    let (before, after) = (
        marker_harmonics(&recon.trajectories, f),
        marker_harmonics(&moved.trajectories, f),
    );
    let k = file
        .parameters
        .iter()
        .position(|p| p.ends_with(".fx"))
        .unwrap();
    let (mut predicted_sq, mut error_sq) = (0.0, 0.0);
    for j in 0..recon.trajectories.markers {
        let Some(s) = &sensitivities[j] else { continue };
        let c = complex(&before[j]);
        let e = s.per_parameter[k].map(|v| Complex::new(v, 0.0));
        let predicted = e * c * Complex::new(delta, 0.0);
        let actual = complex(&after[j]) - c;
        predicted_sq += predicted.norm_squared();
        error_sq += (actual - predicted).norm_squared();
    }
    let (predicted, error) = (predicted_sq.sqrt(), error_sq.sqrt());
    println!(
        "fx of camera 0 off by {delta} px: amplitude vectors move by {predicted:.5} mm (predicted, all markers), \
         the prediction off by {error:.5} mm"
    );
    // (The cameras kept where they are would predict 0.070 mm, off by 0.098; each
    // posed again alone on the grid, 0.118 mm, off by 0.052.)
    assert!(
        predicted > 0.05,
        "the focal length must move the amplitudes: {predicted}"
    );
    assert!(
        error < 0.2 * predicted,
        "predicted {predicted} mm, off by {error} mm"
    );
    // Written beside the trajectories, read back by the dynamics.
    let dir =
        std::env::temp_dir().join(format!("oscilens-grid-calibration-{}", std::process::id()));
    oscilens_core::pipeline::files::write_reconstruction(&recon, &dir).unwrap();
    let histories = oscilens_core::pipeline::dynamics::histories_from_files(
        &dir.join("trajectories.csv"),
        Some(&rig),
    )
    .unwrap();
    assert_eq!(
        histories.calibration.as_ref().map(Vec::len),
        Some(recon.trajectories.markers)
    );
    let text = std::fs::read_to_string(dir.join("summary.json")).unwrap();
    assert!(
        text.contains("\"calibration_uncertainty\": \"included"),
        "{text}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The calibration's part of the σ on grid reconstructions, over 20 seeds: the
/// intrinsics each reconstruction takes drawn from their covariance (focal lengths
/// σ 3 px, centre σ 4 px); the truth of each marker's Z amplitude within 2σ with the
/// calibration included against noise and datum alone.
#[test]
#[ignore]
fn grid_amplitude_sigmas_with_the_calibration_cover_the_truth_over_20_seeds() {
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};
    let (mut with, mut without, mut n) = (0, 0, 0);
    for seed in 0..20u64 {
        let rec = synthesize(&SynthOptions {
            preset: Preset::BeamMode1,
            seed: 300 + seed,
            ..SynthOptions::default()
        })
        .unwrap();
        let mut rig = rec.rig.clone();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let calibration = intrinsics_known_to(&rig, 3.0, 4.0);
        for c in &mut rig.cameras {
            for (value, s) in [
                (&mut c.fx, 3.0),
                (&mut c.fy, 3.0),
                (&mut c.cx, 4.0),
                (&mut c.cy, 4.0),
            ] {
                *value += Normal::new(0.0, s).unwrap().sample(&mut rng);
            }
        }
        rig.calibration = Some(calibration);
        let options = ReconstructOptions {
            prior_sigma_mm: PLACEMENT_SIGMA_MM,
            ..ReconstructOptions::default()
        };
        let recon = reconstruct(&rig, &rec.tracks, &options, &Silent).unwrap();
        let result = analysed(&rec, &recon);
        let truth = marker_harmonics(&rec.truth, rec.frequency_hz);
        for (j, truth) in truth.iter().enumerate() {
            let h = result.harmonic(j, 2).unwrap();
            let error = (h.harmonic.amplitude - truth[2].unwrap().amplitude).abs();
            with += (error <= 2.0 * h.amp_std()) as usize;
            without += (error <= 2.0 * h.amp_std_noise.hypot(h.amp_std_datum)) as usize;
            n += 1;
        }
    }
    let (with, without) = (with as f64 / n as f64, without as f64 / n as f64);
    println!(
        "grid reconstructions, 20 seeds, {n} marker amplitudes (Z): truth within 2σ for {:.1} % with the calibration, {:.1} % with noise and datum alone",
        100.0 * with,
        100.0 * without
    );
    assert!(with >= 0.9, "{with}");
    assert!(without < with, "{without}");
}
