//! What is drawn over a frame: tracks with their motion amplified about their mean
//! position, and the reconstructed markers reprojected into the frame. Positions in
//! the core's pixel convention, drawn through the frame's [`Placement`].

use egui::{Color32, Painter, Pos2, Rect, Stroke, Vec2};
use nalgebra::Vector2;
use oscilens_core::pipeline::session::run::Processed;
use oscilens_core::track::keypoint::PointTrack;
use oscilens_core::tracks::Tracks2d;

/// Where a frame was drawn: the screen rectangle of the whole image and the points
/// per image pixel.
pub type Placement = (Rect, f32);

/// The screen position of an image pixel position in a frame drawn at `placement`.
pub fn screen_from((rect, scale): Placement, p: Vector2<f64>) -> Pos2 {
    rect.min + Vec2::new((p.x as f32 + 0.5) * scale, (p.y as f32 + 0.5) * scale)
}

/// The image pixel position under a screen position.
pub fn pixel_from((rect, scale): Placement, s: Pos2) -> Vector2<f64> {
    let d = (s - rect.min) / scale;
    Vector2::new(d.x as f64 - 0.5, d.y as f64 - 0.5)
}

/// Each marker's pixel path through the frames of camera `camera` (rig index).
pub fn marker_paths(tracks: &Tracks2d, camera: usize, markers: usize) -> Vec<Vec<Vector2<f64>>> {
    let mut paths = vec![Vec::new(); markers];
    for o in tracks
        .observations
        .iter()
        .filter(|o| o.camera as usize == camera)
    {
        if let Some(path) = paths.get_mut(o.marker as usize) {
            path.push(o.pixel);
        }
    }
    paths
}

/// Each keypoint's pixel path through the frames, lost frames left out.
pub fn point_paths(tracks: &[Vec<PointTrack>]) -> Vec<Vec<Vector2<f64>>> {
    let points = tracks.first().map_or(0, Vec::len);
    (0..points)
        .map(|k| {
            tracks
                .iter()
                .filter_map(|frame| frame.get(k).filter(|t| !t.lost).map(|t| t.pixel))
                .collect()
        })
        .collect()
}

/// Draws each path with its motion about its mean position multiplied by
/// `amplification`.
pub fn draw_amplified(
    painter: &Painter,
    placement: Placement,
    paths: &[Vec<Vector2<f64>>],
    amplification: f64,
    colour: Color32,
) {
    for path in paths.iter().filter(|p| p.len() > 1) {
        let mean = path.iter().sum::<Vector2<f64>>() / path.len() as f64;
        let points: Vec<Pos2> = path
            .iter()
            .map(|p| screen_from(placement, mean + (p - mean) * amplification))
            .collect();
        painter.add(egui::Shape::line(points, Stroke::new(1.0, colour)));
    }
}

/// A small cross at a screen position.
pub fn cross(painter: &Painter, at: Pos2, half: f32, stroke: Stroke) {
    painter.line_segment(
        [at - Vec2::new(half, 0.0), at + Vec2::new(half, 0.0)],
        stroke,
    );
    painter.line_segment(
        [at - Vec2::new(0.0, half), at + Vec2::new(0.0, half)],
        stroke,
    );
}

/// Pixel positions of the reconstructed markers of `frame` seen by `camera` (its
/// estimated pose and the rig's intrinsics); None when the result lacks that camera.
pub fn reprojected_markers(
    result: &Processed,
    camera: &str,
    frame: usize,
) -> Option<Vec<Vector2<f64>>> {
    let k = result.rig.camera_index(camera)?;
    let cam = oscilens_core::camera::Camera {
        intrinsics: result.rig.cameras[k].intrinsics(),
        pose: *result.reconstruction.poses.get(k)?,
    };
    let t = &result.reconstruction.trajectories;
    (frame < t.frames()).then(|| {
        (0..t.markers)
            .filter_map(|j| t.get(frame, j).and_then(|p| cam.project(&p).ok()))
            .collect()
    })
}
