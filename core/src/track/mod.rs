//! Trackers that turn frames into 2-D marker tracks: the four-corner marker-grid
//! tracker (`grid`) with its assignment step (`hungarian`).

pub mod grid;
pub mod hungarian;
