//! Synthetic measurements written to disk as a lab's would be — frames, rig files,
//! sound — with their sessions and the truth to compare with: the rigid body of the
//! photogrammetry paper, the moving platform of the dual-stereo paper and the
//! side-by-side stereo camera of the binocular paper. The tests run them end to end;
//! the workbench opens them as demos.

use std::path::Path;

use crate::camera::Pose;
use crate::pipeline::PipelineError;
use crate::rig::Rig;

pub mod binocular;
pub mod platform;
pub mod rigid;
pub mod speckle_stereo;

/// Writes a stereo file of a pair's rig (two cameras, the left at the origin): the
/// true intrinsics and relative pose, σ 0, and `note` (that no calibration made it).
pub(crate) fn write_known_stereo(rig: &Rig, path: &Path, note: &str) -> Result<(), PipelineError> {
    use crate::calib::files::{CameraFile, StereoFile};
    use crate::calib::stereo::{rectify, rows};
    let [left, right] = [&rig.cameras[0], &rig.cameras[1]];
    let relative: Pose = right.pose.as_ref().map(Pose::from).unwrap_or_default();
    let rect = rectify(
        &left.intrinsics(),
        &right.intrinsics(),
        &relative,
        (left.width, left.height),
    );
    let t = relative.translation;
    let stereo = StereoFile {
        left: CameraFile::known(left, note),
        right: CameraFile::known(right, note),
        r: rows(&relative.rotation),
        t: [t.x, t.y, t.z],
        t_std_mm: [0.0; 3],
        baseline_mm: t.norm(),
        baseline_std_mm: 0.0,
        angle_deg: relative.rotation.angle().to_degrees(),
        angle_std_deg: 0.0,
        rms_px: 0.0,
        joint: false,
        pairs: 0,
        warnings: vec![note.into()],
        rectification: (&rect).into(),
        covariance: None,
    };
    Ok(stereo.write(path)?)
}
