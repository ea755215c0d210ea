//! Nothing read from a file may panic: seeded random corruptions of valid rig, tracks
//! and BAL files go through the readers (and, where they still parse, through the
//! reconstruction or the solver) and must come back as values or typed errors.

use std::panic::{AssertUnwindSafe, catch_unwind};

use oscilens_core::bal;
use oscilens_core::bundle::models::BalModel;
use oscilens_core::bundle::{BundleOptions, solve};
use oscilens_core::pipeline::{ReconstructOptions, reconstruct};
use oscilens_core::progress::Silent;
use oscilens_core::rig::Rig;
use oscilens_core::synth::{SynthOptions, synthesize};
use oscilens_core::tracks::Tracks2d;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const CORRUPTIONS: usize = 60;
const JUNK: &[&str] = &[
    "",
    "-",
    "1e400",
    "NaN",
    "-7",
    "99999999999",
    "\"",
    ",",
    "}",
    "\n",
    "0.0.1",
    "inf",
];

/// A copy of `text` with a few seeded edits: replaced, deleted or inserted tokens, or
/// a truncation.
fn corrupt(text: &str, rng: &mut ChaCha8Rng) -> String {
    let mut s = text.to_string();
    for _ in 0..rng.random_range(1..4) {
        if s.is_empty() {
            break;
        }
        let mut at = rng.random_range(0..s.len());
        while !s.is_char_boundary(at) {
            at -= 1;
        }
        match rng.random_range(0..4) {
            0 => s.truncate(at),
            1 => {
                let mut end = (at + rng.random_range(1..8)).min(s.len());
                while !s.is_char_boundary(end) {
                    end -= 1;
                }
                s.replace_range(at..end, "");
            }
            _ => s.insert_str(at, JUNK[rng.random_range(0..JUNK.len())]),
        }
    }
    s
}

fn temp(name: &str) -> std::path::PathBuf {
    std::env::temp_dir().join(format!("oscilens-malformed-{name}-{}", std::process::id()))
}

#[test]
fn corrupted_rig_and_tracks_files_never_panic() {
    let rec = synthesize(&SynthOptions {
        frames: 4,
        ..SynthOptions::default()
    })
    .unwrap();
    let rig_text = serde_json::to_string_pretty(&rec.rig).unwrap();
    let tracks_path = temp("tracks.csv");
    rec.tracks.write(&tracks_path, &rec.rig).unwrap();
    let tracks_text = std::fs::read_to_string(&tracks_path).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(17);
    let (mut rig_errors, mut track_errors) = (0, 0);
    for i in 0..CORRUPTIONS {
        let bad_rig = corrupt(&rig_text, &mut rng);
        let bad_tracks = corrupt(&tracks_text, &mut rng);
        let path = temp("bad.csv");
        std::fs::write(&path, &bad_tracks).unwrap();
        let outcome = catch_unwind(AssertUnwindSafe(|| {
            let rig = Rig::from_json(&bad_rig, "bad.json");
            rig_errors += rig.is_err() as usize;
            let rig = rig.unwrap_or_else(|_| rec.rig.clone());
            match Tracks2d::read(&path, &rig) {
                Ok(tracks) => {
                    let _ = reconstruct(&rig, &tracks, &ReconstructOptions::default(), &Silent);
                }
                Err(_) => track_errors += 1,
            }
        }));
        assert!(
            outcome.is_ok(),
            "corruption {i} panicked:\nrig: {bad_rig}\ntracks: {bad_tracks}"
        );
    }
    // The corruptions must actually exercise the error paths.
    assert!(
        rig_errors > CORRUPTIONS / 2 && track_errors > CORRUPTIONS / 4,
        "{rig_errors} rig, {track_errors} tracks errors"
    );
}

#[test]
fn corrupted_bal_files_never_panic() {
    let text = "2 3 5\n0 0 10.0 -3.0\n0 1 12.5 4.0\n1 1 -8.0 2.0\n1 2 3.0 3.0\n0 2 1.0 1.0\n\
                0.01\n0.02\n0.03\n1\n2\n-50\n500\n0.1\n0.01\n\
                -0.01\n0.02\n0.0\n-1\n0\n-55\n480\n0.05\n0.0\n\
                1\n2\n3\n-1\n0.5\n2\n0\n0\n1\n";
    assert!(bal::parse(text, "ok.txt").is_ok());
    let mut rng = ChaCha8Rng::seed_from_u64(23);
    let mut errors = 0;
    for i in 0..CORRUPTIONS {
        let bad = corrupt(text, &mut rng);
        let outcome = catch_unwind(AssertUnwindSafe(|| match bal::parse(&bad, "bad.txt") {
            Ok(mut problem) => {
                let _ = solve(
                    &BalModel,
                    &mut problem,
                    &BundleOptions {
                        max_iterations: 20,
                        ..Default::default()
                    },
                    &Silent,
                );
            }
            Err(_) => errors += 1,
        }));
        assert!(outcome.is_ok(), "corruption {i} panicked:\n{bad}");
    }
    assert!(
        errors > CORRUPTIONS / 4,
        "only {errors} corruptions were errors"
    );
}
