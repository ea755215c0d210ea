//! Trackers that turn frames into 2-D marker tracks: the four-corner marker-grid
//! tracker (`grid`) with its assignment step (`hungarian`), and the Lucas–Kanade
//! keypoint tracker for natural features (`keypoint`); subset correlation (DIC: IC-GN
//! with affine or quadratic subsets, reliability-guided starts) for natural texture
//! (`subset`); the per-marker track quality
//! (`quality`); one frame as the grid tracker sees it, rectified, for display
//! (`preview`); for a calibrated pair, the match of a picked point along the epipolar
//! curve (`epipolar`), and a region of points found in another camera by the subset
//! fit (`stereo_match`); sub-pixel marker motion straight from events, by the first
//! moment of each marker's brightness change (`event_moments`); one target per view
//! by template NCC with a reference that does not drift (`target`); a track taken
//! apart from the camera's wandering exposure (`exposure`).

pub mod epipolar;
pub mod event_moments;
pub mod exposure;
pub mod grid;
pub mod hungarian;
pub mod keypoint;
pub mod preview;
pub mod quality;
pub mod stereo_match;
pub mod subset;
pub mod target;
