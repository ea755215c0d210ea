//! Trackers that turn frames into 2-D marker tracks: the four-corner marker-grid
//! tracker (`grid`) with its assignment step (`hungarian`), and the Lucas–Kanade
//! keypoint tracker for natural features (`keypoint`); the per-marker track quality
//! both report (`quality`).

pub mod grid;
pub mod hungarian;
pub mod keypoint;
pub mod quality;
