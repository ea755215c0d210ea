//! The subset tracker on real DIC images against a well-regarded DIC code: the
//! open-hole plate of the DIC Challenge (shared data `opencorr_2d_dic`, reference and
//! deformed state, 280 × 900 px) and OpenCorr's FFTCC + IC-GN result at 30,000 points
//! with subset radius 16 (33 × 33 px) and the first-order shape. Same subset, same
//! shape: the points OpenCorr fits with ZNCC > 0.99 must be kept (≥ 99.5 %) and land
//! where OpenCorr puts them (median ≤ 0.01 px, 95th percentile ≤ 0.03 px).
//!
//! CI runs every 7th point (about 4,300); the whole grid is the ignored test
//! (`cargo test --release -p oscilens-core --test subset_opencorr -- --ignored --nocapture`).

use std::path::PathBuf;

use nalgebra::Vector2;
use oscilens_core::imgproc::read_image;
use oscilens_core::track::subset::{Shape, SubsetOptions, SubsetStatus, SubsetTracker};

fn data() -> PathBuf {
    std::env::var_os("OSCILENS_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/data"))
        .join("opencorr_2d_dic")
}

/// OpenCorr's result: reference position, displacement and ZNCC per point.
struct Opencorr {
    at: Vector2<f64>,
    uv: Vector2<f64>,
    zncc: f64,
}

fn opencorr() -> Vec<Opencorr> {
    let path = data().join("oht_cfrp_4_fftcc_icgn1_r16.csv");
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut lines = text.lines();
    assert!(lines.next().unwrap().starts_with("x,y,u,v,u0,v0,ZNCC"));
    lines
        .map(|l| {
            let f: Vec<f64> = l.split(',').map(|v| v.trim().parse().unwrap()).collect();
            Opencorr {
                at: Vector2::new(f[0], f[1]),
                uv: Vector2::new(f[2], f[3]),
                zncc: f[6],
            }
        })
        .collect()
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

fn compare(step: usize) {
    let dir = data();
    let (reference, _) = read_image(&dir.join("oht_cfrp_0.bmp")).unwrap();
    let (deformed, _) = read_image(&dir.join("oht_cfrp_4.bmp")).unwrap();
    let truth: Vec<Opencorr> = opencorr().into_iter().step_by(step).collect();
    let points: Vec<Vector2<f64>> = truth.iter().map(|t| t.at).collect();
    let options = SubsetOptions {
        subset: (33, 33),
        shape: Shape::Affine,
        ..SubsetOptions::default()
    };
    let started = std::time::Instant::now();
    let mut tracker = SubsetTracker::new(&reference.view(), &points, options).unwrap();
    let result = tracker.track(&deformed.view());
    let elapsed = started.elapsed().as_secs_f64();
    let (mut good, mut kept, mut distances) = (0, 0, Vec::new());
    let mut sigmas = Vec::new();
    let mut statuses = std::collections::BTreeMap::<&str, usize>::new();
    for (t, r) in truth.iter().zip(&result) {
        *statuses.entry(r.status.name()).or_default() += 1;
        if t.zncc <= 0.99 {
            continue;
        }
        good += 1;
        if r.status == SubsetStatus::Ok {
            kept += 1;
            let d = (r.pixel.unwrap() - t.at - t.uv).norm();
            if d > 0.05 && std::env::var_os("SHOW").is_some() {
                println!(
                    "  at {:?}: ours {:?} zncc {:.4} it {} sigma {:.4}, opencorr uv {:?} zncc {:.4} d {d:.3}",
                    t.at,
                    r.pixel.unwrap() - t.at,
                    r.zncc,
                    r.iterations,
                    r.sigma_px,
                    t.uv,
                    t.zncc
                );
            }
            distances.push(d);
            sigmas.push((r.sigma_px, d));
        }
    }
    distances.sort_by(f64::total_cmp);
    if std::env::var_os("SHOW").is_some() {
        let mut h = std::collections::BTreeMap::<u32, usize>::new();
        for r in &result {
            *h.entry(r.iterations).or_default() += 1;
        }
        println!("iterations {h:?}");
        sigmas.sort_by(|a, b| a.0.total_cmp(&b.0));
        for q in [0.5, 0.9, 0.95, 0.99, 0.995, 0.999] {
            println!(
                "sigma q{q}: {:.4}",
                sigmas[((sigmas.len() - 1) as f64 * q) as usize].0
            );
        }
    }
    let (median, p95) = (percentile(&distances, 0.5), percentile(&distances, 0.95));
    let kept_fraction = kept as f64 / good as f64;
    println!(
        "{} points ({good} with OpenCorr ZNCC > 0.99) in {elapsed:.2} s: kept {kept} ({:.2} %), \
         distance to OpenCorr median {median:.4} px, 95th percentile {p95:.4} px, max {:.4} px; {statuses:?}",
        points.len(),
        100.0 * kept_fraction,
        distances.last().unwrap()
    );
    assert!(
        kept_fraction >= 0.995,
        "kept {:.2} %",
        100.0 * kept_fraction
    );
    assert!(
        median <= 0.01 && p95 <= 0.03,
        "median {median} px, p95 {p95} px"
    );
}

#[test]
fn the_open_hole_plate_agrees_with_opencorr() {
    compare(7);
}

#[test]
#[ignore = "the whole 30,000-point grid: seconds in release, long in the test profile"]
fn the_whole_open_hole_plate_grid_agrees_with_opencorr() {
    compare(1);
}
