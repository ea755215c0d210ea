//! Dark markers on a light face: the rendered rig's frames turned over (255 − v, so the
//! face is light and the markers dark) and written as AVI videos, as a lab whose
//! targets are printed black on white records them. With the rig's `dark_markers` the
//! session tracks and reconstructs them as well as the bright originals; without it the
//! grid tracker, which looks for bright markers, does not.

use oscilens_core::evaluate::displacement_rms;
use oscilens_core::frames::FrameSource;
use oscilens_core::pipeline::frames::write_synthetic_frames;
use oscilens_core::pipeline::session::run::process;
use oscilens_core::pipeline::session::{CameraFramesInput, Session, SessionInput};
use oscilens_core::progress::Silent;
use oscilens_core::rig::Rig;
use oscilens_core::synth::render::RenderOptions;
use oscilens_core::synth::{SynthOptions, synthesize};
use oscilens_core::tracks::Trajectories;
use oscilens_core::video::avi_writer::AviWriter;

#[test]
fn dark_markers_on_a_light_face_are_tracked_as_well_as_bright_ones() {
    let dir = std::env::temp_dir().join(format!("oscilens-dark-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let mut rec = synthesize(&SynthOptions {
        frames: 6,
        ..SynthOptions::default()
    })
    .unwrap();
    rec.rig.grid.marker_diameter_mm = Some(3.8);
    rec.true_rig.grid.marker_diameter_mm = Some(3.8);
    let corners = write_synthetic_frames(&rec, &RenderOptions::default(), &dir, &Silent).unwrap();
    let names: Vec<String> = rec.rig.cameras.iter().map(|c| c.name.clone()).collect();
    for name in &names {
        let mut source = oscilens_core::frames::open(&dir.join(name)).unwrap();
        let path = dir.join(format!("{name}_dark.avi"));
        let mut avi = AviWriter::create(&path, source.size(), rec.rig.fps).unwrap();
        for f in 0..source.frames() {
            let mut image = source.read(f).unwrap();
            oscilens_core::frames::invert(&mut image, source.bit_depth());
            avi.write(&image).unwrap();
        }
        avi.finish().unwrap();
    }
    let mut dark_rig = Rig::read(&dir.join("rig.json")).unwrap();
    assert!(!dark_rig.grid.dark_markers);
    dark_rig.grid.dark_markers = true;
    dark_rig.write(&dir.join("dark_rig.json")).unwrap();
    let session = |rig: &str, frames: &dyn Fn(&str) -> std::path::PathBuf| Session {
        input: SessionInput::Frames {
            rig: dir.join(rig),
            cameras: names
                .iter()
                .map(|n| CameraFramesInput {
                    camera: n.clone(),
                    frames: frames(n),
                    corners_px: corners.cameras[n],
                    points_px: Vec::new(),
                })
                .collect(),
        },
        ..Session::default()
    };
    let bright_frames = |n: &str| dir.join(n);
    let dark_frames = |n: &str| dir.join(format!("{n}_dark.avi"));
    let rms = |t: &Trajectories| {
        let e = displacement_rms(t, &rec.truth, None);
        let n = e.len() as f64;
        [0, 1, 2].map(|a| (e.iter().map(|x| x[a] * x[a]).sum::<f64>() / n).sqrt())
    };
    let bright = process(&session("rig.json", &bright_frames), None, &Silent).unwrap();
    let dark = process(&session("dark_rig.json", &dark_frames), None, &Silent).unwrap();
    let found = |p: &oscilens_core::pipeline::session::run::Processed| {
        p.tracking
            .as_ref()
            .expect("grid tracks")
            .tracks
            .observations
            .len()
    };
    let (b, d) = (
        rms(&bright.reconstruction.trajectories),
        rms(&dark.reconstruction.trajectories),
    );
    println!(
        "displacement RMS per axis (mm): bright markers {b:.4?} ({} observations), dark markers {d:.4?} ({} observations)",
        found(&bright),
        found(&dark)
    );
    assert_eq!(found(&dark), found(&bright));
    let norm = |e: [f64; 3]| e.iter().map(|v| v * v).sum::<f64>().sqrt();
    assert!(norm(d) <= 1.05 * norm(b), "{d:?} vs {b:?}");
    // The same dark frames with a rig that says the markers are bright.
    // The same dark frames with a rig that says the markers are bright: an error that
    // says what to change.
    let e = process(&session("rig.json", &dark_frames), None, &Silent).unwrap_err();
    println!("dark frames, bright rig: {e}");
    assert!(
        e.to_string().contains("found no marker") && e.to_string().contains("dark_markers"),
        "{e}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
