//! Synthetic measurements written to disk as a lab's would be — frames, rig files,
//! sound — with their sessions and the truth to compare with: the rigid body of the
//! photogrammetry paper and the moving platform of the dual-stereo paper. The tests
//! run them end to end; the workbench opens them as demos.

pub mod platform;
pub mod rigid;
