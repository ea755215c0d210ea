//! Frame sources: one interface for every recording the trackers read — image folders
//! here, the video files in [`crate::video`] — with random access to any frame, the
//! bit depth, the frame rate and each frame's time. A source reads one frame at a
//! time; nothing holds a whole recording in memory.

pub mod ahead;
pub mod folder;
pub mod kinds;
pub mod source;
pub mod split;

use std::path::Path;

pub use folder::{ImageFolder, natural_cmp};
pub use kinds::{RECORDING_KINDS, RecordingKind, readable_recordings, recording_kind};
pub use source::{FrameError, FrameSource, VideoInfo, info, invert};

use crate::events::to_frames::{EventFrameOptions, EventFrames};

/// Opens a recording of frames by its kind ([`readable_recordings`]): a folder of
/// images or one image, Photron `.cih`/`.cihx` (or the `.mraw` beside one), Phantom
/// `.cine`, `.avi`, `.mp4`/`.m4v`/`.mov`; an event recording gives frames made with
/// the default [`EventFrameOptions`] (see [`open_with`] to choose).
pub fn open(path: &Path) -> Result<Box<dyn FrameSource>, FrameError> {
    open_with(path, EventFrameOptions::default())
}

/// [`open`], with the frames of event recordings made as `events` says. A path with a
/// view suffix (`stereo.avi#left`, [`split`]) opens as that view of the recording.
pub fn open_with(
    path: &Path,
    events: EventFrameOptions,
) -> Result<Box<dyn FrameSource>, FrameError> {
    if let Some((base, view)) = split::parse(path) {
        let inner = open_with(&base, events)?;
        return Ok(Box::new(split::SplitSource::new(inner, view, path)?));
    }
    Ok(match recording_kind(path) {
        Some(RecordingKind::Photron) => Box::new(crate::video::photron::PhotronReader::open(path)?),
        Some(RecordingKind::Cine) => Box::new(crate::video::cine::CineReader::open(path)?),
        Some(RecordingKind::Avi) => Box::new(crate::video::avi::AviReader::open(path)?),
        Some(RecordingKind::Mp4) => Box::new(crate::video::mp4::Mp4Reader::open(path)?),
        Some(RecordingKind::Events) => Box::new(EventFrames::open(
            path,
            crate::events::OpenOptions::default(),
            events,
        )?),
        None => Box::new(ImageFolder::open(path)?),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::imgproc::GrayImage;
    use crate::imgproc::{BitDepth, write_png};

    #[test]
    fn natural_order() {
        let mut names = vec!["f10.png", "f2.png", "f1.png", "f02b.png", "g1.png"];
        names.sort_by(|a, b| natural_cmp(a, b));
        assert_eq!(
            names,
            vec!["f1.png", "f2.png", "f02b.png", "f10.png", "g1.png"]
        );
    }

    #[test]
    fn folder_reads_frames_in_order_and_reports_bad_ones() {
        let dir = std::env::temp_dir().join(format!("oscilens-folder-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        assert!(matches!(
            ImageFolder::open(&dir),
            Err(FrameError::Empty { .. })
        ));
        for i in [1, 10, 2] {
            write_png(
                &dir.join(format!("frame_{i}.png")),
                &GrayImage::filled(4, 3, i as f32),
                BitDepth::Eight,
            )
            .unwrap();
        }
        std::fs::write(dir.join("notes.txt"), "ignored").unwrap();
        let mut folder = ImageFolder::open(&dir).unwrap();
        assert_eq!((folder.frames(), folder.size()), (3, (4, 3)));
        let levels: Vec<f32> = (0..3).map(|i| folder.read(i).unwrap().get(0, 0)).collect();
        assert_eq!(levels, vec![1.0, 2.0, 10.0]);
        assert!(
            folder
                .read(3)
                .unwrap_err()
                .to_string()
                .contains("frame 3 of a recording of 3")
        );
        write_png(
            &dir.join("frame_11.png"),
            &GrayImage::filled(5, 3, 0.0),
            BitDepth::Eight,
        )
        .unwrap();
        let mut folder = ImageFolder::open(&dir).unwrap();
        let e = folder.read(3).unwrap_err().to_string();
        assert!(e.contains("frame_11.png") && e.contains("5×3 px"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn tiff_folders_and_single_files_are_sources() {
        use tiff::encoder::{TiffEncoder, colortype};
        let dir = std::env::temp_dir().join(format!("oscilens-tiffs-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        for i in [3u16, 20, 7] {
            let file = std::fs::File::create(dir.join(format!("img{i}.tiff"))).unwrap();
            TiffEncoder::new(file)
                .unwrap()
                .write_image::<colortype::Gray16>(3, 2, &[i * 1000; 6])
                .unwrap();
        }
        let mut folder = ImageFolder::open(&dir).unwrap();
        let levels: Vec<f32> = (0..3).map(|i| folder.read(i).unwrap().get(2, 1)).collect();
        assert_eq!(levels, vec![3000.0, 7000.0, 20000.0]);
        let mut one = ImageFolder::open(&dir.join("img7.tiff")).unwrap();
        assert_eq!((one.frames(), one.size()), (1, (3, 2)));
        assert_eq!(one.read(0).unwrap().get(0, 0), 7000.0);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
