//! End-to-end accuracy of resection → partial BA → full BA on the synthetic beam rig,
//! against ground truth and the rig's noise floor (triangulation with the true cameras).

use oscilens_core::evaluate::{displacement_rms, triangulate_all};
use oscilens_core::pipeline::{ReconstructOptions, Reference, RobustLoss, reconstruct};
use oscilens_core::progress::Silent;
use oscilens_core::synth::{NODAL_ROW, Preset, SynthOptions, synthesize, true_cameras};

/// Displacement RMS may exceed the noise floor by this factor.
const MAX_FLOOR_RATIO: f64 = 1.3;
/// Absolute bound on the displacement RMS of every marker and axis (mm).
const MAX_DISP_RMS_MM: f64 = 0.03;
/// Final reprojection RMS within this fraction of the value the injected noise predicts.
const MAX_RMS_DEVIATION: f64 = 0.15;
/// The noise part of the error bars (covariance given the cameras) must match the noise
/// floor, per axis and on average over the markers, to this fraction.
const MAX_SIGMA_DEVIATION: f64 = 0.15;

struct Outcome {
    worst_ratio: f64,
    worst_rms_mm: f64,
}

fn check(opts: SynthOptions, recon: ReconstructOptions) -> Outcome {
    let rec = synthesize(&opts).unwrap();
    let markers = rec.rig.grid.markers();
    let result = reconstruct(&rec.rig, &rec.tracks, &recon, &Silent).unwrap();
    let s = &result.summary;
    println!("{}", serde_json::to_string(s).unwrap());

    let cams = true_cameras(&rec.true_rig).unwrap();
    let floor_traj = triangulate_all(&rec.tracks, markers, &cams, Some(&rec.is_outlier));
    let floor = displacement_rms(&floor_traj, &rec.truth, Some(&result.trajectories));
    let found = displacement_rms(&result.trajectories, &rec.truth, Some(&floor_traj));

    let mut worst_ratio: f64 = 0.0;
    let mut worst_rms_mm: f64 = 0.0;
    for j in 0..markers {
        for axis in 0..3 {
            let (e, f) = (found[j][axis], floor[j][axis]);
            worst_ratio = worst_ratio.max(e / f);
            worst_rms_mm = worst_rms_mm.max(e);
            assert!(
                e <= MAX_FLOOR_RATIO * f && e <= MAX_DISP_RMS_MM,
                "marker {j} axis {}: displacement RMS {e:.5} mm, noise floor {f:.5} mm",
                ["X", "Y", "Z"][axis]
            );
        }
    }
    // Expected RMS of ‖r‖ for Gaussian noise σ: σ·√(2·redundancy).
    let expected = opts.noise_px * (2.0 * s.redundancy).sqrt();
    let rms = s.reprojection_rms_px.full_ba;
    assert!(
        (rms / expected - 1.0).abs() <= MAX_RMS_DEVIATION,
        "final RMS {rms:.4} px, noise predicts {expected:.4} px"
    );
    let st = s.reprojection_rms_px;
    assert!(
        st.resection > st.partial_ba && st.partial_ba > st.full_ba,
        "stage RMS must decrease: {st:?}"
    );
    for axis in 0..3 {
        let actual = floor.iter().map(|e| e[axis]).sum::<f64>() / markers as f64;
        let predicted = s.median_sigma_mm.given_cameras[axis];
        assert!(
            (predicted / actual - 1.0).abs() <= MAX_SIGMA_DEVIATION,
            "axis {axis}: error bar {predicted:.5} mm vs noise floor {actual:.5} mm"
        );
        // The absolute error bar also holds the datum and camera uncertainty.
        assert!(s.median_sigma_mm.absolute[axis] > predicted);
    }
    println!("worst ratio to floor {worst_ratio:.3}, worst displacement RMS {worst_rms_mm:.5} mm");
    Outcome {
        worst_ratio,
        worst_rms_mm,
    }
}

/// Smallest angle between the optical axes of the outermost cameras (degrees).
const MIN_VERGENCE_DEG: f64 = 70.0;

#[test]
fn mode1_four_cameras_reach_the_noise_floor() {
    let rec = synthesize(&SynthOptions::default()).unwrap();
    let axes: Vec<_> = true_cameras(&rec.true_rig)
        .unwrap()
        .iter()
        .map(|c| c.pose.rotation.inverse() * nalgebra::Vector3::z())
        .collect();
    let vergence = axes
        .iter()
        .flat_map(|a| axes.iter().map(move |b| a.angle(b)))
        .fold(0.0, f64::max)
        .to_degrees();
    assert!(vergence >= MIN_VERGENCE_DEG, "vergence {vergence:.1}°");
    check(SynthOptions::default(), ReconstructOptions::default());
}

#[test]
fn mode1_with_gross_outliers_and_robust_loss_reaches_the_noise_floor() {
    let opts = SynthOptions {
        outlier_fraction: 0.01,
        outlier_px: 50.0,
        ..SynthOptions::default()
    };
    let rec = synthesize(&opts).unwrap();
    let outliers = rec.is_outlier.iter().filter(|&&o| o).count();
    assert!(
        outliers > 1000,
        "the preset should inject ~1 % outliers, found {outliers}"
    );
    let out = check(
        opts,
        ReconstructOptions {
            loss: RobustLoss::Cauchy,
            ..Default::default()
        },
    );
    assert!(out.worst_ratio <= MAX_FLOOR_RATIO && out.worst_rms_mm <= MAX_DISP_RMS_MM);
}

#[test]
fn mode2_with_the_nodal_row_reaches_the_noise_floor() {
    let opts = SynthOptions {
        preset: Preset::BeamMode2,
        ..SynthOptions::default()
    };
    let rec = synthesize(&opts).unwrap();
    // The nodal row barely moves: its Z amplitude is below 1 % of the tip's.
    let z_range = |j: usize| {
        let zs: Vec<f64> = (0..rec.truth.frames())
            .filter_map(|f| rec.truth.get(f, j))
            .map(|p| p.z)
            .collect();
        zs.iter().cloned().fold(f64::MIN, f64::max) - zs.iter().cloned().fold(f64::MAX, f64::min)
    };
    let tip = z_range(rec.rig.grid.markers() - 1);
    assert!(
        z_range(NODAL_ROW * 3 + 1) < 0.01 * tip,
        "nodal row moves {} mm vs tip {tip} mm",
        z_range(NODAL_ROW * 3 + 1)
    );
    check(opts, ReconstructOptions::default());
}

#[test]
fn mean_reference_works_without_a_rest_frame() {
    let opts = SynthOptions {
        frames: 400,
        ..SynthOptions::default()
    };
    check(
        opts,
        ReconstructOptions {
            reference: Reference::Mean,
            ..Default::default()
        },
    );
}

/// Seed 5 holds a marker seen by four cameras of which two are outliers (frame 625,
/// marker 11): dropping the worst view greedily kept the outlier pair (25.9 mm error);
/// the consensus over view pairs keeps the inliers.
#[test]
fn huber_loss_with_gross_outliers_also_reaches_the_noise_floor() {
    let opts = SynthOptions {
        outlier_fraction: 0.01,
        seed: 5,
        ..SynthOptions::default()
    };
    check(
        opts,
        ReconstructOptions {
            loss: RobustLoss::Huber,
            ..Default::default()
        },
    );
}

/// Seed 5 at 300 frames holds an outlier near the epipolar line of an inlier (frame 204,
/// marker 17): the start triangulation with the partial-BA cameras took the wrong pair,
/// which the robust loss alone did not undo (17.8 mm) until suspects were triangulated
/// again with the refined cameras.
#[test]
fn outlier_near_an_epipolar_line_does_not_survive_the_cauchy_stage() {
    let opts = SynthOptions {
        frames: 300,
        outlier_fraction: 0.01,
        seed: 5,
        ..SynthOptions::default()
    };
    let rec = synthesize(&opts).unwrap();
    let result = reconstruct(
        &rec.rig,
        &rec.tracks,
        &ReconstructOptions::default(),
        &Silent,
    )
    .unwrap();
    let (est, truth) = (
        result.trajectories.get(204, 17),
        rec.truth.get(204, 17).unwrap(),
    );
    // Either reconstructed near the truth (the gauge offset is ≈ 0.1 mm) or left out.
    if let Some(p) = est {
        assert!(
            (p - truth).norm() < 0.5,
            "frame 204 marker 17 off by {} mm",
            (p - truth).norm()
        );
    }
}

/// Seed 19 holds an outlier 0.010 px from the epipolar line of an inlier (frame 303,
/// marker 25, cameras 1 and 4), more consistent than the true pair (0.016 px): one frame
/// cannot decide, the neighbouring frames do.
#[test]
fn an_outlier_on_an_epipolar_line_is_settled_by_the_neighbouring_frames() {
    let opts = SynthOptions {
        outlier_fraction: 0.01,
        seed: 19,
        ..SynthOptions::default()
    };
    let rec = synthesize(&opts).unwrap();
    let result = reconstruct(
        &rec.rig,
        &rec.tracks,
        &ReconstructOptions::default(),
        &Silent,
    )
    .unwrap();
    let truth = rec.truth.get(303, 25).unwrap();
    if let Some(p) = result.trajectories.get(303, 25) {
        assert!(
            (p - truth).norm() < 0.5,
            "frame 303 marker 25 off by {} mm",
            (p - truth).norm()
        );
    }
    let worst =
        oscilens_core::pipeline::demo::compare_with_truth(&rec, &result).worst_ratio_to_floor;
    assert!(
        worst <= MAX_FLOOR_RATIO,
        "worst ratio to the noise floor {worst}"
    );
}
