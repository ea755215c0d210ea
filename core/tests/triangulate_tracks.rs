//! Triangulation of 2-D tracks by cameras with known poses (no grid, no bundle
//! adjustment): the synthetic rig's noisy tracks through its true cameras give the
//! noise floor of `evaluate::triangulate_all`, error bars that cover the truth, and the
//! gross outliers left out; points files of two cameras do the same.

use oscilens_core::evaluate::{displacement_rms, triangulate_all};
use oscilens_core::pipeline::triangulate::{
    TriangulateOptions, tracks_from_points, triangulate_tracks,
};
use oscilens_core::progress::Silent;
use oscilens_core::synth::{SynthOptions, synthesize, true_cameras};

#[test]
fn known_cameras_triangulate_to_the_noise_floor_with_honest_error_bars() {
    let rec = synthesize(&SynthOptions {
        frames: 100,
        outlier_fraction: 0.01,
        ..SynthOptions::default()
    })
    .unwrap();
    let markers = rec.rig.grid.markers();
    let t = triangulate_tracks(
        &rec.true_rig,
        &rec.tracks,
        markers,
        TriangulateOptions::default(),
        &Silent,
    )
    .unwrap();
    let s = &t.summary;
    println!(
        "{} points, {} left out, noise σ {:.4} px (truth 0.05), RMS {:.4} px, median σ {:.4?} mm",
        s.points, s.rejected_points, s.noise_sigma_px, s.reprojection_rms_px, s.median_sigma_mm
    );
    // The noise σ found is the simulated one.
    assert!(
        (s.noise_sigma_px / 0.05 - 1.0).abs() < 0.1,
        "{}",
        s.noise_sigma_px
    );
    // About 1 % of the observations are 50 px outliers: their points are left out.
    let outliers = rec.is_outlier.iter().filter(|&&o| o).count();
    assert!(
        s.rejected_points > outliers / 2 && s.rejected_points <= outliers,
        "{} of {outliers}",
        s.rejected_points
    );
    // Where no outlier is, the result is the noise floor's triangulation itself.
    let cams = true_cameras(&rec.true_rig).unwrap();
    let floor = triangulate_all(&rec.tracks, markers, &cams, Some(&rec.is_outlier));
    let ours = displacement_rms(&t.trajectories, &rec.truth, Some(&floor));
    let theirs = displacement_rms(&floor, &rec.truth, Some(&t.trajectories));
    for (a, b) in ours.iter().zip(&theirs) {
        for axis in 0..3 {
            assert!(
                (a[axis] - b[axis]).abs() <= 1e-9 + 1e-6 * b[axis],
                "{a:?} vs {b:?}"
            );
        }
    }
    // Error bars: the truth's normalised errors have a unit RMS per axis.
    let mut sq = [0.0; 3];
    let mut n = 0usize;
    for f in 0..t.trajectories.frames() {
        for j in 0..markers {
            let (Some(p), Some(c)) = (t.trajectories.get(f, j), t.covariances[f * markers + j])
            else {
                continue;
            };
            let e = p - rec.truth.get(f, j).unwrap();
            for a in 0..3 {
                sq[a] += e[a] * e[a] / c.full[(a, a)];
            }
            n += 1;
        }
    }
    let z = sq.map(|v| (v / n as f64).sqrt());
    println!("normalised error RMS per axis {z:.3?}");
    assert!(z.iter().all(|v| (0.85..1.15).contains(v)), "{z:?}");
}

#[test]
fn points_files_of_two_cameras_triangulate_and_one_camera_is_refused() {
    let rec = synthesize(&SynthOptions {
        frames: 20,
        ..SynthOptions::default()
    })
    .unwrap();
    let dir = std::env::temp_dir().join(format!("oscilens-triangulate-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // Each camera's observations as the points.csv of `track points`.
    let mut files = Vec::new();
    for (k, name) in ["cam1", "cam3"].iter().enumerate() {
        let camera = rec.rig.camera_index(name).unwrap();
        let mut text = String::from("frame,t_s,point,u_px,v_px,quality\n");
        for o in rec
            .tracks
            .observations
            .iter()
            .filter(|o| o.camera as usize == camera)
        {
            text += &format!(
                "{},{},{},{:.6},{:.6},0.99\n",
                o.frame, rec.tracks.t_s[o.frame as usize], o.marker, o.pixel.x, o.pixel.y
            );
        }
        let path = dir.join(format!("points{k}.csv"));
        std::fs::write(&path, text).unwrap();
        files.push((name.to_string(), path));
    }
    let (tracks, markers) = tracks_from_points(&rec.true_rig, &files).unwrap();
    assert_eq!(markers, 30);
    let t = triangulate_tracks(
        &rec.true_rig,
        &tracks,
        markers,
        TriangulateOptions::default(),
        &Silent,
    )
    .unwrap();
    let worst = (0..20)
        .flat_map(|f| (0..markers).map(move |j| (f, j)))
        .filter_map(|(f, j)| Some((t.trajectories.get(f, j)? - rec.truth.get(f, j)?).norm()))
        .fold(0.0, f64::max);
    assert!(worst < 0.2, "worst 3-D error {worst} mm from two cameras");
    assert!(
        t.summary.single_view > 0,
        "a dropped observation leaves a point to one camera"
    );
    let e = tracks_from_points(&rec.true_rig, &files[..1]).unwrap_err();
    assert!(e.to_string().contains("two or more cameras"), "{e}");
    let e = triangulate_tracks(
        &rec.rig,
        &tracks,
        markers,
        TriangulateOptions::default(),
        &Silent,
    )
    .unwrap_err();
    assert!(e.to_string().contains("known poses"), "{e}");
}
