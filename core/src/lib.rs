//! Oscilens core: every algorithm of the workbench, headless.
//!
//! See ARCHITECTURE.md at the repository root for the map and the conventions
//! (pixel origin, frames, units).

// `!(x > 0.0)` is used on purpose: it also rejects NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]
#![warn(missing_docs)]

pub mod audio;
pub mod bal;
pub mod bundle;
pub mod calib;
pub mod camera;
pub mod dynamics;
pub mod evaluate;
pub mod events;
pub mod frames;
pub mod geometry;
pub mod imgproc;
pub mod lsq;
pub mod pipeline;
pub mod progress;
pub mod report;
pub mod rig;
pub mod stats;
pub mod sync;
pub mod synth;
pub mod text;
pub mod track;
pub mod tracks;
pub mod video;
