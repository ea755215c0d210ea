//! The kinds of recording the frame readers read, by file extension: the one list the
//! reader is chosen from and the help texts are made from.

use std::path::Path;

/// The kinds of recording [`open`](super::open) reads besides image folders.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RecordingKind {
    /// Photron FASTCAM.
    Photron,
    /// Phantom.
    Cine,
    /// RIFF AVI.
    Avi,
    /// MP4 / QuickTime with H.264.
    Mp4,
    /// An event recording, made into frames.
    Events,
}

/// What [`open`](super::open) reads, by file extension, with the words the command line's help and
/// the messages use: the one list the reader is chosen from, so that what is said to
/// be read and what is read cannot drift apart. Anything else is a folder of images
/// or one image ([`IMAGE_EXTENSIONS`](crate::imgproc::IMAGE_EXTENSIONS)).
pub const RECORDING_KINDS: [(RecordingKind, &[&str], &str); 5] = [
    (
        RecordingKind::Photron,
        &["cih", "cihx", "mraw"],
        "Photron .cih/.cihx/.mraw (8, 12 or 16 bit; Mono or Raw)",
    ),
    (RecordingKind::Cine, &["cine"], "Phantom .cine"),
    (
        RecordingKind::Avi,
        &["avi"],
        ".avi (uncompressed, raw YUV or MJPEG)",
    ),
    (
        RecordingKind::Mp4,
        &["mp4", "m4v", "mov"],
        ".mp4/.m4v/.mov (H.264)",
    ),
    (
        RecordingKind::Events,
        &["aedat4", "raw", "dat"],
        "event recordings .aedat4/.raw/.dat made into frames",
    ),
];

/// Every kind of recording [`open`](super::open) reads, in words (for help texts and messages).
pub fn readable_recordings() -> String {
    let images = crate::imgproc::IMAGE_EXTENSIONS
        .iter()
        .filter(|e| !["tif", "jpg"].contains(e))
        .map(|e| e.to_ascii_uppercase())
        .collect::<Vec<_>>()
        .join(", ");
    let mut kinds = vec![format!(
        "a folder of images or one image ({images}; 8 or 16 bit)"
    )];
    kinds.extend(
        RECORDING_KINDS
            .iter()
            .map(|(_, _, words)| words.to_string()),
    );
    kinds.join(", ")
}

/// The kind of the recording at `path` by its extension, when it is a file of one of
/// [`RECORDING_KINDS`]; None for a folder or an image.
pub fn recording_kind(path: &Path) -> Option<RecordingKind> {
    let ext = path.extension()?.to_str()?.to_ascii_lowercase();
    if !path.is_file() {
        return None;
    }
    RECORDING_KINDS
        .iter()
        .find(|(_, extensions, _)| extensions.contains(&ext.as_str()))
        .map(|(kind, _, _)| *kind)
}
