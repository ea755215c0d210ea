//! The renderer against analytic geometry: a disc's image through a pinhole camera is
//! an ellipse whose area and centroid follow from its conic.

use nalgebra::{Matrix3, Vector2, Vector3};

use super::*;
use crate::synth::{SynthOptions, synthesize};

/// The 4-camera mode-1 rig with the lens distortion removed.
fn pinhole_rig() -> (Rig, crate::tracks::Trajectories) {
    let rec = synthesize(&SynthOptions {
        frames: 3,
        ..SynthOptions::default()
    })
    .unwrap();
    let mut rig = rec.true_rig.clone();
    rig.cameras.iter_mut().for_each(|c| c.dist = [0.0; 5]);
    // Larger markers than the rig's 3.8 mm: the renderer's figures below are for 5 mm.
    rig.grid.marker_diameter_mm = Some(5.0);
    (rig, rec.truth)
}

/// The image conic (pixels, homogeneous) of the disc of radius r about `centre` in the
/// world X–Y plane, seen by an undistorted camera: xᵀ C x ≤ 0 inside.
fn conic(camera: &Camera, centre: &Vector3<f64>, r: f64) -> Matrix3<f64> {
    let i = &camera.intrinsics;
    let k = Matrix3::new(i.fx, i.skew, i.cx, 0.0, i.fy, i.cy, 0.0, 0.0, 1.0);
    let rot = camera.pose.rotation.matrix();
    let t = camera.pose.transform(centre);
    let g = k * Matrix3::from_columns(&[rot.column(0).into_owned(), rot.column(1).into_owned(), t]);
    let gi = g.try_inverse().unwrap();
    gi.transpose() * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, -r * r)) * gi
}

/// Fraction of the pixel centred at `px` inside the conic, from n × n samples.
fn sampled_coverage(c: &Matrix3<f64>, px: Vector2<f64>, n: usize) -> f64 {
    let inside_sign = {
        let centre = -c
            .fixed_view::<2, 2>(0, 0)
            .into_owned()
            .try_inverse()
            .unwrap()
            * c.fixed_view::<2, 1>(0, 2).into_owned();
        let v = Vector3::new(centre.x, centre.y, 1.0);
        (v.transpose() * c * v)[0].signum()
    };
    let mut count = 0;
    for b in 0..n {
        for a in 0..n {
            let x = px.x - 0.5 + (a as f64 + 0.5) / n as f64;
            let y = px.y - 0.5 + (b as f64 + 0.5) / n as f64;
            let v = Vector3::new(x, y, 1.0);
            if (v.transpose() * c * v)[0] * inside_sign >= 0.0 {
                count += 1;
            }
        }
    }
    count as f64 / (n * n) as f64
}

/// Area (px²) and centre (px) of the image of the disc of radius r about `centre` in
/// the world X–Y plane, seen by an undistorted camera.
fn ellipse(camera: &Camera, centre: &Vector3<f64>, r: f64) -> (f64, Vector2<f64>) {
    let i = &camera.intrinsics;
    let k = Matrix3::new(i.fx, i.skew, i.cx, 0.0, i.fy, i.cy, 0.0, 0.0, 1.0);
    let rot = camera.pose.rotation.matrix();
    let t = camera.pose.transform(centre);
    let g = k * Matrix3::from_columns(&[rot.column(0).into_owned(), rot.column(1).into_owned(), t]);
    let gi = g.try_inverse().unwrap();
    let c = gi.transpose() * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, -r * r)) * gi;
    let a = c.fixed_view::<2, 2>(0, 0).into_owned();
    let b = c.fixed_view::<2, 1>(0, 2).into_owned();
    let x0 = -a.try_inverse().unwrap() * b;
    let f0 = c[(2, 2)] + b.dot(&x0);
    (
        std::f64::consts::PI * f0.abs() / a.determinant().abs().sqrt(),
        x0,
    )
}

/// Coverage of each pixel around `near` by a marker: the frame against the same frame
/// without markers (`empty`), as fractions of the marker's contrast.
fn coverage_map(
    img: &GrayImage,
    empty: &GrayImage,
    marker: f64,
    near: Vector2<f64>,
) -> Vec<(Vector2<f64>, f64)> {
    let (cx, cy) = (near.x.round() as usize, near.y.round() as usize);
    let mut out = Vec::new();
    for y in cy - 10..=cy + 10 {
        for x in cx - 10..=cx + 10 {
            let f = empty.get(x, y) as f64;
            out.push((
                Vector2::new(x as f64, y as f64),
                (img.get(x, y) as f64 - f) / (marker - f),
            ));
        }
    }
    out
}

/// Area (px²) and centroid (px) of a coverage map.
fn moments(map: &[(Vector2<f64>, f64)]) -> (f64, Vector2<f64>) {
    let area: f64 = map.iter().map(|(_, m)| m).sum();
    let sum: Vector2<f64> = map.iter().map(|(p, m)| p * *m).sum();
    (area, sum / area)
}

#[test]
fn marker_images_have_the_area_and_centroid_of_the_projected_ellipse() {
    let (rig, truth) = pinhole_rig();
    let o = RenderOptions {
        noise: 0.0,
        supersampling: 32,
        // Unquantised levels: 16-bit output keeps the coverage to 1/65535.
        depth: BitDepth::Sixteen,
        ..RenderOptions::default()
    };
    let renderer = FrameRenderer::new(&rig, o).unwrap();
    let markers: Vec<Option<Vector3<f64>>> = (0..truth.markers).map(|j| truth.get(0, j)).collect();
    let scaled = RenderOptions {
        levels: o.levels.map(|l| l * 257.0),
        ..o
    };
    let r = rig.grid.marker_diameter_mm.unwrap() / 2.0;
    let mut worst_eccentricity: f64 = 0.0;
    for (k, rc) in rig.cameras.iter().enumerate() {
        let camera = rc.camera().unwrap();
        let img = renderer.render(k, 0, &markers);
        let empty = renderer.face(k, &markers);
        for j in [0, 14, 29] {
            let p = markers[j].unwrap();
            let (area, centre) = ellipse(&camera, &p, r);
            let map = coverage_map(&img, &empty, scaled.levels[2] as f64, centre);
            let (got_area, got_centre) = moments(&map);
            assert!(
                (got_area / area - 1.0).abs() < 1e-3,
                "cam {k} marker {j}: area {got_area} vs {area}"
            );
            // Each pixel's coverage against a 200 × 200 sampling of the exact conic.
            let conic = conic(&camera, &p, r);
            for (px, m) in &map {
                let exact = sampled_coverage(&conic, *px, 200);
                assert!(
                    (m - exact).abs() < 0.01,
                    "cam {k} marker {j} pixel {px:?}: {m} vs {exact}"
                );
            }
            // Σ m·x of pixel centres is not the area centroid to better than ~3e-3 px.
            let err = (got_centre - centre).norm();
            assert!(err < 5e-3, "cam {k} marker {j}: centroid off by {err} px");
            let projected = camera.project(&p).unwrap();
            worst_eccentricity = worst_eccentricity.max((centre - projected).norm());
        }
    }
    // The image of the disc's centre is not the centre of its image: on this rig by up
    // to 0.026 px (5 mm markers, 45° views) — more than the trackers' error budget, so
    // they must correct for it.
    assert!(
        (0.01..0.04).contains(&worst_eccentricity),
        "perspective eccentricity {worst_eccentricity} px"
    );
}

#[test]
fn distorted_markers_centre_on_the_projected_centre() {
    let rec = synthesize(&SynthOptions {
        frames: 2,
        ..SynthOptions::default()
    })
    .unwrap();
    let o = RenderOptions {
        noise: 0.0,
        depth: BitDepth::Sixteen,
        ..RenderOptions::default()
    };
    let renderer = FrameRenderer::new(&rec.true_rig, o).unwrap();
    let markers: Vec<_> = (0..rec.truth.markers)
        .map(|j| rec.truth.get(1, j))
        .collect();
    for (k, rc) in rec.true_rig.cameras.iter().enumerate() {
        let camera = rc.camera().unwrap();
        let img = renderer.render(k, 1, &markers);
        let empty = renderer.face(k, &markers);
        for j in [0, 15, 29] {
            let projected = camera.project(&markers[j].unwrap()).unwrap();
            let (_, centre) = moments(&coverage_map(
                &img,
                &empty,
                o.levels[2] as f64 * 257.0,
                projected,
            ));
            let err = (centre - projected).norm();
            // The perspective eccentricity (≤ 0.026 px here) plus the discretisation.
            assert!(err < 0.035, "cam {k} marker {j} at {projected:?}: {err} px");
        }
    }
}

#[test]
fn noise_clutter_and_occlusion_are_seeded_and_where_asked() {
    let rec = synthesize(&SynthOptions {
        frames: 2,
        ..SynthOptions::default()
    })
    .unwrap();
    let markers: Vec<_> = (0..rec.truth.markers)
        .map(|j| rec.truth.get(0, j))
        .collect();
    let o = RenderOptions {
        clutter: 20,
        occlusion: Some(Occlusion {
            marker: 5,
            first_frame: 0,
            frames: 1,
            fraction: 1.0,
        }),
        ..RenderOptions::default()
    };
    let a = FrameRenderer::new(&rec.true_rig, o).unwrap();
    let first = a.render(0, 0, &markers);
    assert_eq!(first, a.render(0, 0, &markers), "same seed, same frame");
    assert_ne!(
        first,
        a.render(0, 1, &markers),
        "noise differs between frames"
    );
    let camera = rec.true_rig.cameras[0].camera().unwrap();
    let p5 = camera.project(&markers[5].unwrap()).unwrap();
    let at = |img: &GrayImage| img.get(p5.x.round() as usize, p5.y.round() as usize);
    assert!(at(&first) < 80.0, "occluded marker shows: {}", at(&first));
    assert!(
        at(&a.render(0, 1, &markers)) > 180.0,
        "marker back after the occlusion"
    );
    let bright = first.data().iter().filter(|v| **v > 180.0).count();
    let plain = FrameRenderer::new(&rec.true_rig, RenderOptions::default())
        .unwrap()
        .render(0, 0, &markers);
    let plain_bright = plain.data().iter().filter(|v| **v > 180.0).count();
    assert!(
        bright > plain_bright,
        "clutter adds bright spots: {bright} vs {plain_bright}"
    );
}
