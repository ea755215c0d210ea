//! The text readers under fuzzing, one entry per cargo-fuzz target: each opens a file
//! holding arbitrary bytes and reads it (trajectories also through the dynamics) —
//! errors are expected; panics, hangs and runaway allocations are not. Shared by the
//! targets and by the CI test replaying the stored corpus (`core/tests/fuzz_replay.rs`).

use std::path::Path;
use std::sync::OnceLock;

use oscilens_core::rig::Rig;

/// Each text target: its name and the file name its input is written under.
#[allow(dead_code)]
pub const TEXT_TARGETS: [(&str, &str); 12] = [
    ("trajectories", "trajectories.csv"),
    ("tracks2d", "tracks2d.csv"),
    ("points", "points.csv"),
    ("rig", "rig.json"),
    ("session", "session.json"),
    ("covariance", "covariance.csv"),
    ("targets", "targets.csv"),
    ("reference", "reference.csv"),
    ("camera_file", "camera.json"),
    ("opencv", "camera.yml"),
    ("pair", "pair.json"),
    ("bal", "problem.txt"),
];

/// The rig the tracks are read against: the synthetic beam rig (4 cameras, 30 markers).
fn rig() -> &'static Rig {
    static RIG: OnceLock<Rig> = OnceLock::new();
    RIG.get_or_init(|| {
        let options = oscilens_core::synth::SynthOptions {
            frames: 1,
            ..Default::default()
        };
        oscilens_core::synth::synthesize(&options)
            .expect("the synthetic rig")
            .rig
    })
}

/// Reads `path` with the reader of `target` (one of [`TEXT_TARGETS`]); whether it
/// was read (an error is `false`).
pub fn read_text_input(target: &str, path: &Path) -> bool {
    use oscilens_core::pipeline::{files, session};
    match target {
        "trajectories" => {
            let Ok(histories) = oscilens_core::pipeline::dynamics::histories_from_files(path, None)
            else {
                return false;
            };
            // The dynamics of what parsed, where it is small enough to be quick.
            if histories.traj.frames() * histories.traj.markers <= 4096 {
                let settings = oscilens_core::dynamics::analysis::DynamicsSettings::default();
                let _ = oscilens_core::dynamics::analysis::analyse(&histories, &settings, None);
            }
            true
        }
        "tracks2d" => oscilens_core::tracks::Tracks2d::read(path, rig()).is_ok(),
        "points" => {
            let tracked = oscilens_core::tracks::read_points(path).is_ok();
            oscilens_core::tracks::read_point_list(path).is_ok() || tracked
        }
        "rig" => Rig::read(path).map(|rig| rig.working_volume()).is_ok(),
        "session" => session::Session::read(path)
            .map(|s| s.settings.options().is_ok())
            .unwrap_or(false),
        "covariance" => files::read_covariances(path, 16, 30).is_ok(),
        "targets" => files::read_targets(path).is_ok(),
        "reference" => {
            let history = oscilens_core::dynamics::reference::read_reference(path).is_ok();
            oscilens_core::dynamics::reference::read_reference_amplitudes(path).is_ok() || history
        }
        "camera_file" => oscilens_core::calib::files::CameraFile::read(path)
            .map(|file| file.camera.check().is_ok())
            .unwrap_or(false),
        "opencv" => {
            use oscilens_core::calib::opencv_files::{read, read_camera, read_stereo_camera};
            let _ = read_camera(path, "camera");
            let _ = read_stereo_camera(path, "camera", true);
            read(path).is_ok()
        }
        "pair" => session::platform::read_pair(path).is_ok(),
        "bal" => std::fs::read_to_string(path)
            .map(|text| oscilens_core::bal::parse(&text, "problem.txt").is_ok())
            .unwrap_or(false),
        other => panic!("no text target {other:?}"),
    }
}
