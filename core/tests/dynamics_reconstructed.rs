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
    let settings = DynamicsSettings {
        freq_hz: None,
        ..DynamicsSettings::default()
    };
    let result = analyse(
        &oscilens_core::pipeline::dynamics::histories(&recon),
        &settings,
        rec.rig.grid.beam,
    )
    .unwrap();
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
