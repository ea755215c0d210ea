//! The epipolar match helper on rendered frames of two cameras of the synthetic rig,
//! against the projections of the true marker centres.

use oscilens_core::synth::render::{FrameRenderer, RenderOptions};
use oscilens_core::synth::{SynthOptions, synthesize};
use oscilens_core::track::epipolar::{EpipolarOptions, match_along_epipolar};

#[test]
fn every_marker_picked_in_one_camera_is_found_in_the_other() {
    let rec = synthesize(&SynthOptions {
        frames: 1,
        ..SynthOptions::default()
    })
    .unwrap();
    let mut rig = rec.true_rig.clone();
    rig.grid.marker_diameter_mm = Some(3.8);
    let render = RenderOptions {
        marker_diameter_mm: Some(3.8),
        ..RenderOptions::default()
    };
    let renderer = FrameRenderer::new(&rig, render).unwrap();
    let markers: Vec<_> = (0..rec.truth.markers)
        .map(|j| rec.truth.get(0, j))
        .collect();
    let (a, b) = (0, 1);
    let (img_a, img_b) = (
        renderer.render(a, 0, &markers),
        renderer.render(b, 0, &markers),
    );
    let (cam_a, cam_b) = (
        rig.cameras[a].camera().unwrap(),
        rig.cameras[b].camera().unwrap(),
    );
    let mut worst: f64 = 0.0;
    for (j, m) in markers.iter().enumerate() {
        let m = m.unwrap();
        let picked = cam_a.project(&m).unwrap();
        let depth = cam_a.pose.transform(&m).z;
        let options = EpipolarOptions {
            depth_mm: (0.7 * depth, 1.4 * depth),
            ..EpipolarOptions::default()
        };
        let found = match_along_epipolar(
            &img_a.view(),
            &cam_a,
            picked,
            &img_b.view(),
            &cam_b,
            options,
        )
        .unwrap_or_else(|| panic!("marker {j}: no match"));
        let e = (found.pixel - cam_b.project(&m).unwrap()).norm();
        // The two views see each disc as a different ellipse: a proposal, not a
        // measurement.
        assert!(e < 0.5, "marker {j}: {e:.3} px off (NCC {:.3})", found.ncc);
        assert!(
            (found.depth_mm - depth).abs() < 0.01 * depth,
            "marker {j}: depth"
        );
        worst = worst.max(e);
    }
    println!("worst epipolar match error {worst:.3} px");
    // A flat patch (the background) has nothing to match.
    let flat = nalgebra::Vector2::new(5.0, 5.0);
    assert!(
        match_along_epipolar(
            &img_a.view(),
            &cam_a,
            flat,
            &img_b.view(),
            &cam_b,
            EpipolarOptions::default()
        )
        .is_none()
    );
}
