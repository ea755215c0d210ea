//! The binocular paper's (000) experiment replicated on the renderer: a stereo camera
//! with an 18 mm baseline (f ≈ 907 px) 381 mm in front of a marker vibrating at 5 Hz
//! along X, side-by-side 2560 × 720 MJPEG AVI at 60 frames/s, a 60 samples/s laser on
//! its own clock as the reference; the recording is read back through the views
//! `stereo.avi#left` / `#right`, the marker followed in each, triangulated with the
//! stereo file and compared with the laser as the paper does (RMSE, NRMSE, the
//! largest amplitude error).
//!
//! The paper's figures (real hardware, DaSiamRPN on magnified frames): RMSE 0.0298 /
//! 0.0153 / 0.0454 mm and NRMSE 14.57 / 11.21 / 7.85 % at 0.1 / 0.2 / 0.4 mm, the
//! largest amplitude error 0.0153 / 0.0182 / 0.0591 mm, the mean Z 381.0566 mm for a
//! ruler's 381 mm, the 5 Hz peak. Goal: RMSE at most half the paper's.
//!
//! In CI: 1.5 s at 0.2 mm, well exposed (plain, linear and phase-based
//! magnification) and over-exposed with a hot spot clipping the marker's rim (the
//! template over every pixel, and with the clipped pixels masked). The whole replica
//! adds a broad lamp's over-exposure. The whole replica (10 s, three amplitudes) is ignored:
//! `cargo test --release -p oscilens-core --test binocular -- --ignored --nocapture`.
//!
//! Two RMSE figures per run: against the laser (the paper's, the laser's 2 µm noise
//! and its alignment included) and against the truth.

use nalgebra::Vector2;
use oscilens_core::dynamics::compare::compare;
use oscilens_core::dynamics::reference::read_reference;
use oscilens_core::dynamics::signal::{Detrend, Window};
use oscilens_core::dynamics::spectrum::{amplitude_spectrum, peak};
use oscilens_core::pipeline::binocular::{
    Magnification, MagnifyMethod, TargetSettings, measure_target,
};
use oscilens_core::pipeline::scenes::binocular::{
    BinocularFiles, BinocularScene, DISTANCE_MM, Exposure, FOCAL_PX, FPS, FREQ_HZ,
    write_binocular_scene,
};
use oscilens_core::progress::Silent;

/// The paper's figures per amplitude: (amplitude, RMSE, NRMSE %, largest amplitude
/// error) in mm.
const PAPER: [(f64, f64, f64, f64); 3] = [
    (0.1, 0.0298, 14.57, 0.0153),
    (0.2, 0.0153, 11.21, 0.0182),
    (0.4, 0.0454, 7.85, 0.0591),
];

/// What a run gives.
#[derive(Debug, Clone, Copy)]
struct Figures {
    rmse_mm: f64,
    nrmse_pct: f64,
    max_error_mm: f64,
    /// The largest difference of one cycle's half peak-to-peak (camera − laser).
    amplitude_error_mm: f64,
    /// RMSE against the true X (mm).
    truth_rmse_mm: f64,
    mean_z_mm: f64,
    peak_hz: f64,
    offset_s: f64,
    lost: usize,
}

fn scene_dir(name: &str) -> std::path::PathBuf {
    std::env::temp_dir().join(format!("oscilens-binocular-{name}-{}", std::process::id()))
}

fn write(name: &str, scene: BinocularScene) -> BinocularFiles {
    let dir = scene_dir(name);
    let _ = std::fs::remove_dir_all(&dir);
    write_binocular_scene(&dir, scene, &Silent).unwrap()
}

/// The recording's view `view` (`left`, `right`).
fn view(files: &BinocularFiles, view: &str) -> std::path::PathBuf {
    let mut p = files.recording.clone().into_os_string();
    p.push(format!("#{view}"));
    p.into()
}

/// Measures the scene with `settings`, the clicks `click_error_px` off the true
/// centres (a user's click), from `skip_s` on (a magnifier's settling), and compares
/// with the laser.
fn measure(files: &BinocularFiles, settings: &TargetSettings, skip_s: f64) -> Figures {
    let click = |k: usize| files.first_px[k] + Vector2::new(0.6, -0.4);
    let m = measure_target(
        (&view(files, "left"), click(0)),
        (&view(files, "right"), click(1)),
        &files.stereo,
        None,
        settings,
        &Silent,
    )
    .unwrap();
    let traj = &m.triangulation.trajectories;
    let skip = (skip_s * FPS).round() as usize;
    let mut t = Vec::new();
    let mut x = Vec::new();
    let mut z = Vec::new();
    let mut truth = Vec::new();
    for f in skip..traj.frames() {
        // Every frame has a point here; a missing one would shift the times.
        let p = traj
            .get(f, 0)
            .unwrap_or_else(|| panic!("frame {f}: no point"));
        t.push(f as f64 / FPS);
        x.push(p.x);
        z.push(p.z);
        truth.push(files.truth.get(f, 0).unwrap().x);
    }
    let laser = read_reference(&files.laser).unwrap();
    let c = compare((&t, &x), (&laser.t_s, &laser.values), 0.05, Some(FREQ_HZ)).unwrap();
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let (mx, mt) = (mean(&x), mean(&truth));
    let truth_rmse = (x
        .iter()
        .zip(&truth)
        .map(|(a, b)| ((a - mx) - (b - mt)).powi(2))
        .sum::<f64>()
        / x.len() as f64)
        .sqrt();
    // Each cycle's half peak-to-peak, the camera's against the laser's (aligned by
    // the offset found: the laser's sample nearest).
    let cycle = (FPS / FREQ_HZ).round() as usize;
    let laser_at = |tc: f64| {
        let tl = tc + c.offset_s;
        let k = laser
            .t_s
            .partition_point(|&s| s < tl)
            .min(laser.t_s.len() - 1);
        laser.values[k]
    };
    let mut amplitude_error: f64 = 0.0;
    for start in (0..x.len().saturating_sub(cycle)).step_by(cycle) {
        let range = |v: &mut dyn Iterator<Item = f64>| {
            let (lo, hi) = v.fold((f64::MAX, f64::MIN), |a, b| (a.0.min(b), a.1.max(b)));
            (hi - lo) / 2.0
        };
        let cam = range(&mut x[start..start + cycle].iter().copied());
        let reference = range(&mut t[start..start + cycle].iter().map(|&tc| laser_at(tc)));
        amplitude_error = amplitude_error.max((cam - reference).abs());
    }
    let spectrum = amplitude_spectrum(&x, FPS, Window::Hann, Detrend::Mean).unwrap();
    let p = peak(&spectrum, 0.5, FPS / 2.0).unwrap();
    Figures {
        rmse_mm: c.rmse,
        nrmse_pct: 100.0 * c.nrmse,
        max_error_mm: c.max_error,
        amplitude_error_mm: amplitude_error,
        truth_rmse_mm: truth_rmse,
        mean_z_mm: mean(&z),
        peak_hz: p.freq_hz,
        offset_s: c.offset_s,
        lost: m.views.iter().map(|v| v.lost).sum(),
    }
}

fn magnified(method: MagnifyMethod, alpha: f64) -> TargetSettings {
    TargetSettings {
        magnify: Some(Magnification {
            method,
            alpha,
            band_hz: (3.0, 8.0),
        }),
        ..TargetSettings::default()
    }
}

/// Plain tracking: the template's fit over every pixel, the clipped ones too,
/// without the light model or the exposure's decoupling.
fn unmasked() -> TargetSettings {
    let mut settings = TargetSettings {
        mask_clipped: false,
        decouple_exposure: false,
        ..TargetSettings::default()
    };
    settings.tracker.light_order = 0;
    settings
}

fn print(label: &str, f: &Figures) {
    println!(
        "{label}: RMSE {:.4} mm, NRMSE {:.2} %, max |error| {:.4} mm, amplitude error {:.4} mm, \
         RMSE vs truth {:.4} mm, mean Z {:.3} mm, peak {:.3} Hz, laser offset {:.2} ms, {} lost",
        f.rmse_mm,
        f.nrmse_pct,
        f.max_error_mm,
        f.amplitude_error_mm,
        f.truth_rmse_mm,
        f.mean_z_mm,
        f.peak_hz,
        1e3 * f.offset_s,
        f.lost
    );
}

/// The checks every run must pass: depth, the peak, the laser's clock offset.
fn check_common(label: &str, f: &Figures) {
    assert!(
        (f.mean_z_mm - DISTANCE_MM).abs() < 0.25,
        "{label}: mean Z {:.3} mm for {DISTANCE_MM}",
        f.mean_z_mm
    );
    assert!(
        (f.peak_hz - FREQ_HZ).abs() < 0.05,
        "{label}: peak {} Hz",
        f.peak_hz
    );
    let laser_offset = oscilens_core::pipeline::scenes::binocular::LASER_OFFSET_S;
    assert!(
        (f.offset_s - laser_offset).abs() < 1e-3,
        "{label}: laser offset {} s",
        f.offset_s
    );
    assert_eq!(f.lost, 0, "{label}");
}

/// The magnification for an amplitude: α so that the magnified motion stays about
/// a pixel (linear magnification breaks down beyond the edges' blur), at least 1.
fn alpha_for(amplitude_mm: f64) -> f64 {
    let amplitude_px =
        amplitude_mm * oscilens_core::pipeline::scenes::binocular::FOCAL_PX / DISTANCE_MM;
    (1.0 / amplitude_px - 1.0).round().max(1.0)
}

/// Every figure of one amplitude.
struct Replica {
    /// Well exposed: the default (clipped pixels masked: none here).
    plain: Figures,
    /// Magnified, linear and phase-based (α for about a pixel of magnified motion).
    linear: Figures,
    phase: Figures,
    /// Over-exposed with a broad lamp, and with a hot spot on the marker's rim: the
    /// template over every pixel, and with the clipped ones masked.
    over: Option<[Figures; 2]>,
    hot_spot: [Figures; 2],
}

/// The replica at one amplitude; the broad lamp's variant when `broad_lamp`.
fn replica(amplitude_mm: f64, seconds: f64, broad_lamp: bool) -> Replica {
    let scene = BinocularScene {
        amplitude_mm,
        seconds,
        ..BinocularScene::default()
    };
    let name = format!("{amplitude_mm}-{seconds}");
    let files = write(&name, scene);
    let alpha = alpha_for(amplitude_mm);
    // The magnifier's band-pass settles in about half a second.
    let plain = measure(&files, &TargetSettings::default(), 0.0);
    let linear = measure(&files, &magnified(MagnifyMethod::Linear, alpha), 0.5);
    let phase = measure(&files, &magnified(MagnifyMethod::Phase, alpha), 0.5);
    std::fs::remove_dir_all(scene_dir(&name)).unwrap();
    print(&format!("{amplitude_mm} mm, plain"), &plain);
    print(
        &format!("{amplitude_mm} mm, linear magnification α {alpha}"),
        &linear,
    );
    print(
        &format!("{amplitude_mm} mm, phase-based magnification α {alpha}"),
        &phase,
    );
    let exposed = |exposure: Exposure, label: &str| {
        let variant = format!("{name}-{label}");
        let files = write(&variant, BinocularScene { exposure, ..scene });
        let every = measure(&files, &unmasked(), 0.0);
        let masked = measure(&files, &TargetSettings::default(), 0.0);
        std::fs::remove_dir_all(scene_dir(&variant)).unwrap();
        print(
            &format!("{amplitude_mm} mm, {label}, plain tracking (every pixel)"),
            &every,
        );
        print(
            &format!("{amplitude_mm} mm, {label}, clipped pixels masked"),
            &masked,
        );
        [every, masked]
    };
    let over = broad_lamp.then(|| exposed(Exposure::Over, "over-exposed"));
    let hot_spot = exposed(Exposure::HotSpot, "hot spot");
    Replica {
        plain,
        linear,
        phase,
        over,
        hot_spot,
    }
}

/// The checks of one amplitude's figures against the paper's.
fn check(amplitude_mm: f64, r: Replica) {
    let &(_, paper_rmse, _, _) = PAPER
        .iter()
        .find(|p| (p.0 - amplitude_mm).abs() < 1e-9)
        .unwrap();
    for (label, f) in [
        ("plain", &r.plain),
        ("linear", &r.linear),
        ("phase", &r.phase),
        ("hot spot", &r.hot_spot[1]),
    ]
    .into_iter()
    .chain(r.over.as_ref().map(|o| ("over-exposed", &o[1])))
    {
        check_common(label, f);
    }
    // The paper's goal, halved, for the plain measurement; for the magnified ones
    // where the magnified motion stays within about a pixel (linear magnification's
    // reach: at 0.4 mm even ×2 is 1.9 px, and it is held to the paper's own RMSE).
    assert!(r.plain.rmse_mm <= paper_rmse / 2.0, "{:?}", r.plain);
    let amplitude_px = amplitude_mm * FOCAL_PX / DISTANCE_MM;
    let magnified_px = (1.0 + alpha_for(amplitude_mm)) * amplitude_px;
    let goal = if magnified_px <= 1.1 {
        paper_rmse / 2.0
    } else {
        paper_rmse
    };
    assert!(
        r.linear.rmse_mm <= goal,
        "{:?} ({magnified_px:.2} px)",
        r.linear
    );
    // Phase-based magnification magnifies 8 % short of 1 + α here (see
    // imgproc::phase_magnify's test): held to the paper's own RMSE.
    assert!(r.phase.rmse_mm <= paper_rmse, "{:?}", r.phase);
    // Over-exposed: with the clipped pixels masked (and the tracker's static-light
    // model and exposure decoupling, on by default), within 1.5× the well-exposed
    // RMSE (the goal) and the halved paper's; the hot spot degrades the fit
    // over every pixel (the clipped rim and the static light pull the track) and
    // the mask takes most of it back.
    for [every, masked] in r.over.into_iter().chain([r.hot_spot]) {
        assert!(masked.rmse_mm <= paper_rmse / 2.0, "{masked:?}");
        assert!(
            masked.rmse_mm <= 1.5 * r.plain.rmse_mm,
            "{masked:?} against well exposed {:?}",
            r.plain
        );
        assert_eq!(every.lost, 0, "{every:?}");
    }
    // Where the rim does not clip, the mask costs nothing.
    if let Some([every, masked]) = r.over {
        assert!(
            masked.rmse_mm <= 1.2 * every.rmse_mm,
            "{masked:?} against {every:?}"
        );
    }
    let [every, masked] = r.hot_spot;
    assert!(
        every.rmse_mm > 2.0 * r.plain.rmse_mm,
        "the hot spot does not degrade: {every:?}"
    );
    assert!(
        masked.rmse_mm < 0.7 * every.rmse_mm,
        "{masked:?} against {every:?}"
    );
}

#[test]
fn binocular_replica_one_and_a_half_seconds_at_0_2_mm() {
    check(0.2, replica(0.2, 1.5, false));
}

/// The whole replica: the paper's three amplitudes, 10 s each.
#[test]
#[ignore]
fn binocular_replica_full() {
    for (amplitude, _, _, _) in PAPER {
        check(amplitude, replica(amplitude, 10.0, true));
    }
}

/// The scene as a session, processed as the workbench and `oscilens process` do: the
/// marker's trajectory and the results layer's comparison with the laser.
#[test]
fn the_binocular_session_runs_to_the_laser_comparison() {
    let files = write(
        "session",
        BinocularScene {
            seconds: 1.0,
            ..BinocularScene::default()
        },
    );
    let session = files.session(TargetSettings::default());
    let text = serde_json::to_string(&session).unwrap();
    let session: oscilens_core::pipeline::session::Session = serde_json::from_str(&text).unwrap();
    let results = scene_dir("session").join("results");
    let processed =
        oscilens_core::pipeline::session::run::process(&session, Some(&results), &Silent).unwrap();
    let traj = &processed.reconstruction.trajectories;
    assert_eq!(traj.frames(), 60);
    assert!((0..60).all(|f| traj.get(f, 0).is_some()));
    let dynamics = processed.dynamics.as_ref().unwrap();
    assert!(
        (dynamics.result.freq_hz - FREQ_HZ).abs() < 0.05,
        "{}",
        dynamics.result.freq_hz
    );
    let reference = dynamics.result.reference.as_ref().unwrap();
    println!("session: laser comparison {:?}", reference.comparison);
    assert!(
        reference.comparison.rmse <= PAPER[1].1 / 2.0,
        "{:?}",
        reference.comparison
    );
    for file in ["trajectories.csv", "summary.json"] {
        assert!(results.join(file).is_file(), "{file}");
    }
    std::fs::remove_dir_all(scene_dir("session")).unwrap();
}
