//! End to end with event cameras on the synthetic rig: the simulator writes one AEDAT 4
//! file per camera; each is made into frames by the range-anchored reconstruction,
//! tracked by the grid tracker, and the four cameras' tracks are reconstructed in 3-D
//! (each marker's mean position as its reference, as method 2 of ARCHITECTURE.md says for event
//! cameras) and compared with the true motion at the frames' times.

use std::path::PathBuf;

use nalgebra::Vector2;
use oscilens_core::evaluate::displacement_rms;
use oscilens_core::events::OpenOptions;
use oscilens_core::events::reconstruct::Method;
use oscilens_core::events::to_frames::{EventFrameOptions, EventFrames, Timing};
use oscilens_core::frames::FrameSource;
use oscilens_core::pipeline::event_tracking::{CameraEvents, MomentOptions, track_event_cameras};
use oscilens_core::pipeline::recordings::{
    EventSync, SyncOptions, SyncSignal, sync_events, write_synthetic_events,
};
use oscilens_core::pipeline::{ReconstructOptions, Reconstruction, Reference, reconstruct};
use oscilens_core::progress::Silent;
use oscilens_core::sync::PeakFit;
use oscilens_core::synth::events::EventSimOptions;
use oscilens_core::synth::{Preset, SynthOptions, SyntheticRecording, synthesize};
use oscilens_core::track::grid::{GridTracker, GridTrackerOptions, corner_markers};
use oscilens_core::tracks::{MarkerObservation, Tracks2d, Trajectories};
use rayon::prelude::*;

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("oscilens-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// The synthetic rig `preset` with `cameras` cameras, simulated as event cameras for
/// `duration_s` with the simulator's defaults and the clock offsets `offsets_us`, into
/// a fresh directory named after `name`.
fn simulate(
    preset: Preset,
    cameras: usize,
    (duration_s, offsets_us): (f64, &[f64]),
    name: &str,
) -> (SyntheticRecording, PathBuf) {
    let rec = synthesize(&SynthOptions {
        preset,
        frames: 2,
        cameras,
        ..SynthOptions::default()
    })
    .unwrap();
    let sim = EventSimOptions {
        duration_s,
        clock_offsets_us: offsets_us.to_vec(),
        ..EventSimOptions::default()
    };
    let dir = temp_dir(name);
    write_synthetic_events(&rec, &sim, &dir, &Silent).unwrap();
    (rec, dir)
}

/// The deflection shape of a reconstruction against the true one, as the
/// four-event-camera paper (003) reports it.
struct ShapeFigures {
    /// Excitation frequency found (Hz) and the truth's.
    freq_hz: (f64, f64),
    /// The mode fitted to the Z shape and its MAC against the clamped-free mode.
    mode: (usize, f64),
    /// MAC of the measured Z shape against the true one at the same markers.
    mac_truth: f64,
    /// E_RMS,w of the paper: RMS over the markers of the difference of the Z
    /// amplitudes (mean peak-to-peak per cycle, halved), camera against truth (mm).
    e_rms_p2p_mm: f64,
    /// The same with the sine fit's amplitudes (mm).
    e_rms_fit_mm: f64,
    /// The largest true Z amplitude (mm).
    tip_mm: f64,
    /// Markers in the shape.
    markers: usize,
}

/// The dynamics of `recon` (frames at `times` on the true clock) against the truth's.
fn shape_against_truth(
    rec: &SyntheticRecording,
    recon: &Reconstruction,
    times: &[f64],
) -> ShapeFigures {
    use oscilens_core::dynamics::analysis::{DynamicsSettings, analyse};
    use oscilens_core::dynamics::harmonic::{AmplitudeMethod, estimate};
    use oscilens_core::dynamics::shapes::mac;
    let result = analyse(
        &oscilens_core::pipeline::dynamics::histories(recon),
        &DynamicsSettings::default(),
        rec.rig.grid.beam,
    )
    .unwrap();
    let fit = result.modes.iter().find(|m| m.axis == 2).unwrap().fit;
    let (mut measured, mut true_signed) = (Vec::new(), Vec::new());
    let (mut sq_p2p, mut sq_fit, mut tip) = (0.0, 0.0, 0.0f64);
    for h in result.harmonics.iter().filter(|h| h.axis == 2) {
        let j = h.marker;
        let (t, z): (Vec<f64>, Vec<f64>) = (0..recon.trajectories.frames())
            .filter_map(|f| {
                recon
                    .trajectories
                    .get(f, j)
                    .map(|p| (recon.trajectories.t_s[f], p.z))
            })
            .unzip();
        let true_z: Vec<f64> = (0..recon.trajectories.frames())
            .filter(|&f| recon.trajectories.get(f, j).is_some())
            .map(|f| rec.motion.position(j, times[f]).z)
            .collect();
        let p2p = |x: &[f64]| estimate(&t, x, result.freq_hz, AmplitudeMethod::PeakToPeak).unwrap();
        let fitted = |x: &[f64]| estimate(&t, x, result.freq_hz, AmplitudeMethod::SineFit).unwrap();
        sq_p2p += (p2p(&z).amplitude - p2p(&true_z).amplitude).powi(2);
        let true_fit = fitted(&true_z);
        sq_fit += (h.harmonic.amplitude - true_fit.amplitude).powi(2);
        tip = tip.max(true_fit.amplitude);
        measured.push(h.signed_amp);
        let (phi, _) = rec.motion.mode_shape_at(j);
        true_signed.push(phi);
    }
    let n = measured.len() as f64;
    ShapeFigures {
        freq_hz: (result.freq_hz, rec.frequency_hz),
        mode: (fit.mode, fit.mac),
        mac_truth: mac(&measured, &true_signed),
        e_rms_p2p_mm: (sq_p2p / n).sqrt(),
        e_rms_fit_mm: (sq_fit / n).sqrt(),
        tip_mm: tip,
        markers: measured.len(),
    }
}

impl std::fmt::Display for ShapeFigures {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{:.3} Hz (truth {:.3}), {} markers, mode {} MAC {:.6} (against the true shape {:.6}), \
             E_RMS,w {:.4} mm by peak-to-peak ({:.4} mm by the sine fit), tip {:.3} mm",
            self.freq_hz.0,
            self.freq_hz.1,
            self.markers,
            self.mode.0,
            self.mode.1,
            self.mac_truth,
            self.e_rms_p2p_mm,
            self.e_rms_fit_mm,
            self.tip_mm
        )
    }
}

/// Reconstructs `tracks` (each marker's mean as its reference) and compares them with
/// the truth at `times` (s, the true clock): the worst marker's displacement RMS error
/// per axis (mm) over the markers reconstructed, how many those are, and the full
/// adjustment's reprojection RMS (px); and the deflection shape against the truth's.
fn reconstruct_with_shape(
    rec: &SyntheticRecording,
    tracks: &Tracks2d,
    times: &[f64],
) -> (([f64; 3], usize, f64), ShapeFigures) {
    let options = ReconstructOptions {
        reference: Reference::Mean,
        ..ReconstructOptions::default()
    };
    let result = reconstruct(&rec.rig, tracks, &options, &Silent).unwrap();
    let markers = rec.motion.markers();
    let mut truth = Trajectories::new(times.to_vec(), markers);
    for (f, &t) in times.iter().enumerate() {
        for j in 0..markers {
            truth.positions[f * markers + j] = Some(rec.motion.position(j, t));
        }
    }
    let rms = displacement_rms(&result.trajectories, &truth, None);
    let seen: Vec<&[f64; 3]> = rms.iter().filter(|e| e[2].is_finite()).collect();
    let worst = [0, 1, 2].map(|a| seen.iter().map(|e| e[a]).fold(0.0, f64::max));
    let shape = shape_against_truth(rec, &result, times);
    (
        (
            worst,
            seen.len(),
            result.summary.reprojection_rms_px.full_ba,
        ),
        shape,
    )
}

/// Simulate → frames → track → reconstruct; the worst displacement RMS error per axis
/// (mm) and the worst camera's 2-D RMS error (px).
/// The grid tracker's options for frames made from events, as the pipeline sets them
/// (`FrameSource::made_from_events`): no spot check, a marker's rim there is not an
/// optical edge.
fn event_frame_options() -> GridTrackerOptions {
    GridTrackerOptions {
        max_spot_shift_px: f64::INFINITY,
        ..GridTrackerOptions::default()
    }
}

fn event_end_to_end(
    preset: Preset,
    duration_s: f64,
    timing: Timing,
) -> ([f64; 3], f64, ShapeFigures) {
    let cameras = SynthOptions::default().cameras;
    let (rec, dir) = simulate(
        preset,
        cameras,
        (duration_s, &[]),
        &format!("event-rig-{}-{duration_s}", preset.name()),
    );
    let method = Method::from_name("anchored").unwrap();
    let options = EventFrameOptions {
        timing,
        method,
        full_scale: None,
    };
    let markers = rec.motion.markers();
    let per_camera: Vec<(Vec<MarkerObservation>, Vec<f64>, f64)> = (0..rec.rig.cameras.len())
        .into_par_iter()
        .map(|k| {
            let c = &rec.true_rig.cameras[k];
            let cam = c.camera().unwrap();
            let path = dir.join(format!("{}.aedat4", c.name));
            let mut frames = EventFrames::open(&path, OpenOptions::default(), options).unwrap();
            let n = frames.frames();
            let times: Vec<f64> = (0..n)
                .map(|f| frames.frame_time_us(f).unwrap() as f64 * 1e-6)
                .collect();
            let truth =
                |f: usize, j: usize| cam.project(&rec.motion.position(j, times[f])).unwrap();
            let corners = corner_markers(&rec.rig.grid).map(|j| truth(0, j));
            let mut tracker =
                GridTracker::new(&rec.rig.grid, corners, event_frame_options()).unwrap();
            let (mut obs, mut sq, mut count) = (Vec::new(), 0.0, 0usize);
            for f in 0..n {
                let image = frames.read(f).unwrap();
                let result = tracker.track(&image.view());
                for (j, p) in result.pixels.iter().enumerate() {
                    let Some(p) = p else { continue };
                    sq += (p - truth(f, j)).norm_squared();
                    count += 1;
                    obs.push(MarkerObservation {
                        frame: f as u32,
                        camera: k as u16,
                        marker: j as u32,
                        pixel: *p,
                    });
                }
            }
            println!(
                "camera {k}: {n} frames, {count} of {} markers found",
                n * markers
            );

            (obs, times, (sq / count.max(1) as f64).sqrt())
        })
        .collect();
    let worst_px = per_camera.iter().map(|(_, _, r)| *r).fold(0.0, f64::max);
    let times = per_camera[0].1.clone();
    let tracks = Tracks2d {
        t_s: times.clone(),
        observations: per_camera.into_iter().flat_map(|(o, _, _)| o).collect(),
    };
    let ((worst, _, ba_px), shape) = reconstruct_with_shape(&rec, &tracks, &times);
    println!(
        "{}: {} frames, 2-D RMS worst camera {worst_px:.4} px, displacement RMS worst marker X {:.4} Y {:.4} Z {:.4} mm; full BA RMS {ba_px:.4} px\n  shape: {shape}",
        preset.name(),
        times.len(),
        worst[0],
        worst[1],
        worst[2],
    );
    std::fs::remove_dir_all(&dir).unwrap();
    (worst, worst_px, shape)
}

/// Simulate with the cameras' clock `offsets_us` (the first camera's 0: the true
/// clock is the reference) → each camera's lag behind the first by the sync check of
/// brightness reversals (20 µs bins, as the workbench's sync button) → the moment
/// tracker on every camera's events shifted by its lag (corners: the true positions at
/// time 0, as clicked) → reconstruct with each marker's mean as its reference, sampled
/// at `rate_hz`. The worst displacement RMS error per axis (mm), the full contrast
/// found (events) and the shape.
fn event_moments_end_to_end(
    preset: Preset,
    duration_s: f64,
    rate_hz: f64,
    offsets_us: &[f64],
) -> ([f64; 3], f64, ShapeFigures) {
    let cameras = SynthOptions::default().cameras;
    let (rec, dir) = simulate(
        preset,
        cameras,
        (duration_s, offsets_us),
        &format!("event-moments-{}-{duration_s}", preset.name()),
    );
    let path = |k: usize| dir.join(format!("{}.aedat4", rec.true_rig.cameras[k].name));
    let lags: Vec<f64> = (0..cameras)
        .map(|k| {
            if k == 0 {
                return 0.0;
            }
            let s = sync_events(
                &path(0),
                &path(k),
                SyncOptions {
                    bin_us: 20.0,
                    signal: SyncSignal::Reversals,
                    ..SyncOptions::default()
                },
                &Silent,
            )
            .unwrap();
            let truth = offsets_us.get(k).copied().unwrap_or(0.0);
            println!(
                "{}: lag {:.1} µs by the sync check (truth {truth} µs, peak {:.3}), repeating every {:.1?} µs, rivals {:.1?}",
                rec.true_rig.cameras[k].name, s.offset_us, s.peak, s.period_us, s.rivals_us
            );
            let lag = s.nearest_zero_us();
            assert!(
                (lag - truth).abs() <= 5.0,
                "camera {k}: {lag} µs, truth {truth}",
            );
            lag
        })
        .collect();
    let cameras: Vec<CameraEvents> = rec
        .true_rig
        .cameras
        .iter()
        .enumerate()
        .map(|(k, c)| {
            let cam = c.camera().unwrap();
            CameraEvents {
                camera: k,
                path: path(k),
                corners_px: corner_markers(&rec.rig.grid)
                    .map(|j| cam.project(&rec.motion.position(j, 0.0)).unwrap()),
                shift_us: -lags[k].round() as i64,
            }
        })
        .collect();
    let options = MomentOptions {
        rate_hz,
        ..MomentOptions::default()
    };
    let tracked = track_event_cameras(&rec.rig, &cameras, options, &Silent).unwrap();
    let start_s = tracked.start_us as f64 * 1e-6;
    let times: Vec<f64> = tracked.tracks.t_s.iter().map(|t| t + start_s).collect();
    let markers = rec.motion.markers();
    for (k, (name, own, unseen)) in tracked.per_camera.iter().enumerate() {
        // 2-D error about each marker's mean (the reference is the mean).
        let cam = rec.true_rig.cameras[k].camera().unwrap();
        let mut sq = (0.0, 0usize);
        for j in (0..markers).filter(|j| !unseen.contains(j)) {
            let obs: Vec<_> = tracked
                .tracks
                .observations
                .iter()
                .filter(|o| o.camera as usize == k && o.marker as usize == j)
                .map(|o| {
                    let t = times[o.frame as usize];
                    (o.pixel, cam.project(&rec.motion.position(j, t)).unwrap())
                })
                .collect();
            let n = obs.len() as f64;
            let mean_found = obs.iter().map(|o| o.0).sum::<Vector2<f64>>() / n;
            let mean_true = obs.iter().map(|o| o.1).sum::<Vector2<f64>>() / n;
            for (p, q) in &obs {
                sq.0 += ((p - mean_found) - (q - mean_true)).norm_squared();
                sq.1 += 1;
            }
        }
        println!(
            "{name}: own full contrast {own:?}, {} markers not seen, 2-D RMS about the means {:.4} px",
            unseen.len(),
            (sq.0 / sq.1.max(1) as f64).sqrt()
        );
    }
    let ((worst, seen, ba_px), shape) = reconstruct_with_shape(&rec, &tracked.tracks, &times);
    println!(
        "{} by moments: {} samples, full contrast {:.2} events, {seen} of {markers} markers in 3-D, displacement RMS worst marker X {:.4} Y {:.4} Z {:.4} mm; full BA RMS {ba_px:.4} px\n  shape: {shape}",
        preset.name(),
        times.len(),
        tracked.full_contrast,
        worst[0],
        worst[1],
        worst[2],
    );
    std::fs::remove_dir_all(&dir).unwrap();
    (worst, tracked.full_contrast, shape)
}

/// The replica of the four-event-camera paper's deflection shapes (003: E_RMS,w
/// 0.17 mm for mode 1 with a 5 mm tip, 0.09 mm for mode 2 with a 0.6 mm tip, against a
/// laser vibrometer): the frequency, the mode fitted, MAC against the true shape at
/// least `min_mac` (reached when written: mode 1 0.999885 over 0.1 s, mode 2 0.998928
/// over 0.1 s by moments, its markers moving under a third of a pixel).
fn check_shape(s: &ShapeFigures, mode: usize, min_mac: f64) {
    assert!((s.freq_hz.0 / s.freq_hz.1 - 1.0).abs() < 1e-3, "{s}");
    assert_eq!(s.mode.0, mode, "{s}");
    assert!(s.mac_truth >= min_mac, "{s}");
    assert!(s.e_rms_p2p_mm < 0.1 * s.tip_mm, "{s}");
}

/// The reached figure, kept from getting worse: 0.1 s (99 frames at 1000 Hz) of the
/// mode-1 rig. Rows 0–1 (≤ 0.12 mm, a quarter pixel) make too few events to be seen
/// and are missing, not wrong.
#[test]
fn mode1_event_cameras_end_to_end_within_six_hundredths_of_a_millimetre() {
    let (worst, px, shape) = event_end_to_end(
        Preset::BeamMode1,
        0.1,
        Timing::fixed(1000.0, None, Some(0.0)).unwrap(),
    );
    assert!(px <= 0.16, "2-D RMS {px:.4} px");
    check_shape(&shape, 1, 0.9998);
    assert!(worst[2] <= 0.06, "transverse displacement RMS {worst:?} mm");
    assert!(worst[0] <= 0.03 && worst[1] <= 0.02, "{worst:?} mm");
}

/// The issue's figure, mode 1: transverse RMS ≤ 0.05 mm over 1 s (run with
/// `--ignored`, about 4 minutes on 2 cores; 0.043 mm when written).
#[test]
#[ignore]
fn mode1_event_cameras_end_to_end_issue_figure() {
    let (worst, _, _) = event_end_to_end(
        Preset::BeamMode1,
        1.0,
        Timing::fixed(1000.0, None, Some(0.0)).unwrap(),
    );
    assert!(worst[2] <= 0.05, "transverse displacement RMS {worst:?} mm");
}

/// The issue's figure, mode 2 (0.6 mm tip, sampled at 1600 Hz): transverse RMS ≤
/// 0.05 mm over 0.1 s, by the moment tracker (Z 0.027 mm, X 0.012 mm when written;
/// Z 0.035 before the markers were centred a second time from where the first ones
/// place the grid), the cameras' clocks 0, +130, −70 and +250 µs apart and put
/// together by the lags the sync check finds (nearest zero: the steady vibration's
/// correlation repeats every 2.1 ms). The anchored
/// frames cannot do it: most markers move less than a pixel, and the two cameras that
/// see the motion foreshortened found 158 and 324 of 4,740 markers and could not be
/// resected. The full contrast is 9.18 events (ln(226/36)/0.2).
#[test]
fn mode2_event_cameras_end_to_end_by_moments() {
    let (worst, kappa, shape) =
        event_moments_end_to_end(Preset::BeamMode2, 0.1, 1600.0, &[0.0, 130.0, -70.0, 250.0]);
    assert!((kappa - 9.18).abs() < 0.2, "full contrast {kappa} events");
    check_shape(&shape, 2, 0.998);
    assert!(worst[2] <= 0.05, "transverse displacement RMS {worst:?} mm");
    assert!(worst[0] <= 0.03 && worst[1] <= 0.02, "{worst:?} mm");
}

/// The same over 1 s (1,599 samples; run with `--ignored`, about 3 minutes): Z 0.044
/// mm when written (X 0.059, Y 0.007). Without the 0.1 s moving average after the line
/// a slow wander of the counts (cam1's marker 12: 0.058 px of its 0.073 px about the
/// mean, slower than 25 ms) made it 0.055.
#[test]
#[ignore]
fn mode2_event_cameras_end_to_end_by_moments_over_a_second() {
    let (worst, _, _) = event_moments_end_to_end(Preset::BeamMode2, 1.0, 1600.0, &[]);
    assert!(worst[2] <= 0.05, "transverse displacement RMS {worst:?} mm");
}

/// Writes `cameras` simulated event cameras of the mode-1 rig, `duration_s` long, with
/// the given clock offsets (µs) into a fresh directory.
fn simulated_event_cameras(
    name: &str,
    cameras: usize,
    duration_s: f64,
    offsets_us: &[f64],
) -> PathBuf {
    simulate(Preset::BeamMode1, cameras, (duration_s, offsets_us), name).1
}

/// The sync check of camera files `a` and `b` in `dir`.
fn sync_pair(
    dir: &std::path::Path,
    (a, b): (&str, &str),
    signal: SyncSignal,
    (alpha, fit, bin_us): (Option<f64>, PeakFit, f64),
) -> EventSync {
    sync_events(
        &dir.join(format!("{a}.aedat4")),
        &dir.join(format!("{b}.aedat4")),
        SyncOptions {
            bin_us,
            alpha,
            fit,
            signal,
            ..SyncOptions::default()
        },
        &Silent,
    )
    .unwrap()
}

/// The sync check on two simulated cameras at ±45° (the two-camera rig), camera 2's
/// clock 130 µs ahead, within the issue's 20 µs. Counting brightness reversals (the
/// turning points of the vibration, which both views share) and the papers' whitening
/// and peak fit: 129.7 µs at 20 µs bins, 134.1 µs at 100 µs bins when written.
///
/// The papers' event counts, for comparison: whitened they share too little (peak
/// 0.08–0.13: each view's pixels cross thresholds at their own times) and miss by
/// 100–340 µs; unwhitened (α = 0) they share the vibration's envelope, and a
/// least-squares parabola over the broad peak finds 106–108 µs at every bin from 5 to
/// 100 µs: each view's events lag the turning points by its own amount.
#[test]
fn the_sync_check_finds_a_130_us_offset_between_two_simulated_cameras() {
    let dir = simulated_event_cameras("event-sync", 2, 0.3, &[0.0, 130.0]);
    let pair = ("cam1", "cam2");
    for bin_us in [20.0, 100.0] {
        let s = sync_pair(
            &dir,
            pair,
            SyncSignal::Reversals,
            (None, PeakFit::Triangle, bin_us),
        );
        println!(
            "{bin_us} µs bins, reversals: {:.1} µs (peak {:.3}, α {:.3})",
            s.offset_us, s.peak, s.alpha
        );
        // The triangle fit's bias towards whole bins: up to ~0.1 bin.
        let within = if bin_us <= 20.0 { 5.0 } else { 10.0 };
        assert!(
            (s.offset_us - 130.0).abs() <= within,
            "{bin_us} µs bins: {} µs",
            s.offset_us
        );
        let counts = sync_pair(
            &dir,
            pair,
            SyncSignal::Events,
            (Some(0.0), PeakFit::Broad, bin_us),
        );
        println!(
            "{bin_us} µs bins, event counts, α = 0: {:.1} µs (peak {:.3})",
            counts.offset_us, counts.peak
        );
        assert!(
            (counts.offset_us - 130.0).abs() <= 30.0 && counts.peak > 0.9,
            "{counts:?}"
        );
    }
    let whitened = sync_pair(
        &dir,
        pair,
        SyncSignal::Events,
        (None, PeakFit::Triangle, 100.0),
    );
    println!(
        "event counts whitened (α {:.3}): {:.1} µs (peak {:.3})",
        whitened.alpha, whitened.offset_us, whitened.peak
    );
    assert!(whitened.peak < 0.3, "whitened peak {}", whitened.peak);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Every pair of the four-camera rig (views 30–120° apart), clocks 0, +130, −70 and
/// +250 µs, by reversals at 20 µs bins (run with `--ignored`, about a minute): within
/// 1.2 µs of the truth when written; event counts miss the same pairs by 40–400 µs.
#[test]
#[ignore]
fn the_sync_check_finds_every_offset_of_the_four_camera_rig() {
    let offsets = [0.0, 130.0, -70.0, 250.0];
    let dir = simulated_event_cameras("event-sync-4", 4, 0.3, &offsets);
    for a in 0..4 {
        for b in a + 1..4 {
            let names = (format!("cam{}", a + 1), format!("cam{}", b + 1));
            let s = sync_pair(
                &dir,
                (&names.0, &names.1),
                SyncSignal::Reversals,
                (None, PeakFit::Triangle, 20.0),
            );
            let truth = offsets[b] - offsets[a];
            println!(
                "{} → {}: {:.1} µs (truth {truth} µs)",
                names.0, names.1, s.offset_us
            );
            assert!((s.offset_us - truth).abs() <= 5.0, "{names:?}: {s:?}");
        }
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
