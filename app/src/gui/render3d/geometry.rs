//! What the GPU draws, built on the CPU from a [`Scene`]: line vertices (trajectories,
//! axes, camera frusta, the deformed grid at the time cursor) and marker sprites. World
//! frame: the nominal grid's, mm. Every vertex is a base point plus a displacement that
//! the shader magnifies.

use bytemuck::{Pod, Zeroable};
use egui::Color32;
use nalgebra::Vector3;

use crate::gui::colour_map::amplitude_colour;
use crate::gui::scene::{Scene, SceneCamera};

/// Length of the drawn axes (mm).
pub const AXIS_MM: f64 = 50.0;
/// Depth of the drawn camera frusta (mm).
pub const FRUSTUM_MM: f64 = 60.0;
/// Radius of a drawn marker (mm); the shader keeps it between 3 and 14 points.
pub const MARKER_RADIUS_MM: f32 = 2.5;
/// Colours of the X, Y, Z axes.
pub const AXIS_COLOURS: [Color32; 3] = [
    Color32::from_rgb(220, 80, 80),
    Color32::from_rgb(80, 200, 80),
    Color32::from_rgb(90, 140, 240),
];

/// One vertex of a line: drawn at base + magnification · disp (mm).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct LineVertex {
    /// Base point (mm).
    pub base: [f32; 3],
    /// Displacement from the base (mm), magnified by the shader.
    pub disp: [f32; 3],
    /// sRGB colour and alpha.
    pub colour: [u8; 4],
}

/// One marker sprite: a disc at base + magnification · disp (mm).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct MarkerInstance {
    /// Mean position of the marker (mm).
    pub base: [f32; 3],
    /// Displacement at the time cursor (mm).
    pub disp: [f32; 3],
    /// sRGB colour.
    pub colour: [u8; 4],
    /// Radius (mm) and 1.0 when selected (drawn with a ring).
    pub size: [f32; 2],
}

/// Vertices and indices: pairs of a line list, or line strips.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Lines {
    /// The vertices.
    pub vertices: Vec<LineVertex>,
    /// Two indices per segment (list) or one per point (strips).
    pub indices: Vec<u32>,
}

impl Lines {
    fn vertex(&mut self, base: Vector3<f64>, disp: Vector3<f64>, colour: Color32) -> u32 {
        self.vertices.push(LineVertex {
            base: base.cast::<f32>().into(),
            disp: disp.cast::<f32>().into(),
            colour: colour.to_array(),
        });
        (self.vertices.len() - 1) as u32
    }

    /// A segment between two fixed points.
    fn segment(&mut self, a: Vector3<f64>, b: Vector3<f64>, colour: Color32) {
        let ia = self.vertex(a, Vector3::zeros(), colour);
        let ib = self.vertex(b, Vector3::zeros(), colour);
        self.indices.extend([ia, ib]);
    }
}

fn colour_of(scene: &Scene, marker: usize) -> Color32 {
    amplitude_colour(scene.amplitude_mm[marker] / scene.max_amplitude_mm())
}

/// Index that ends a line strip.
pub const STRIP_RESTART: u32 = u32::MAX;

/// Every marker's trajectory as line strips: one vertex per frame and marker
/// (marker-major); a strip runs through consecutive observed frames and ends at a
/// missing one ([`STRIP_RESTART`]).
pub fn trajectories(scene: &Scene) -> Lines {
    let frames = scene.frames();
    let mut lines = Lines {
        vertices: Vec::with_capacity(frames * scene.markers),
        indices: Vec::with_capacity(frames * scene.markers + scene.markers),
    };
    for j in 0..scene.markers {
        let colour = colour_of(scene, j);
        let mean = scene.mean[j];
        for f in 0..frames {
            let position = scene.position(f, j);
            let disp = position.map_or(Vector3::zeros(), |p| p - mean);
            let index = lines.vertex(mean, disp, colour);
            if position.is_some() {
                lines.indices.push(index);
            } else if lines.indices.last().is_some_and(|&i| i != STRIP_RESTART) {
                lines.indices.push(STRIP_RESTART);
            }
        }
        if lines.indices.last().is_some_and(|&i| i != STRIP_RESTART) {
            lines.indices.push(STRIP_RESTART);
        }
    }
    lines
}

/// The trajectories as the GPU draws them, in line lists.
#[derive(Debug, Clone, PartialEq)]
pub struct TrajectoryGeometry {
    /// One vertex per frame and marker (marker-major).
    pub vertices: Vec<LineVertex>,
    /// Segments between all consecutive observed frames.
    pub all: Vec<u32>,
    /// Segments of one block of frames in every `stride` (a moving camera).
    pub coarse: Vec<u32>,
    /// Blocks skipped per block drawn, plus one; 1 draws everything.
    pub stride: usize,
}

/// The trajectories of a scene with a coarse version of at most about
/// `coarse_vertices` vertices.
pub fn trajectory_geometry(scene: &Scene, coarse_vertices: usize) -> TrajectoryGeometry {
    let lines = trajectories(scene);
    let stride = lines.vertices.len().div_ceil(coarse_vertices.max(1)).max(1);
    TrajectoryGeometry {
        all: segments(&lines.indices),
        coarse: segments(&every_kth_block(&lines.indices, stride)),
        vertices: lines.vertices,
        stride,
    }
}

/// The segments of line strips as index pairs of a line list (wgpu's OpenGL backend
/// does not restart strips).
pub fn segments(strips: &[u32]) -> Vec<u32> {
    let mut out = Vec::with_capacity(2 * strips.len());
    for pair in strips.windows(2) {
        if pair[0] != STRIP_RESTART && pair[1] != STRIP_RESTART {
            out.extend(pair);
        }
    }
    out
}

/// Consecutive points per block of [`every_kth_block`].
pub const BLOCK_POINTS: usize = 256;

/// Line strips through one block of [`BLOCK_POINTS`] consecutive points in every
/// `stride` blocks of each strip of `indices` (the trajectories drawn while the camera
/// moves). Whole blocks keep the drawn lines as long as in the full trajectories, so a
/// steady vibration looks the same, at a `stride`-th of the vertices and line length.
pub fn every_kth_block(indices: &[u32], stride: usize) -> Vec<u32> {
    let stride = stride.max(1);
    let mut out = Vec::with_capacity(indices.len() / stride + 2 * BLOCK_POINTS);
    for strip in indices
        .split(|&i| i == STRIP_RESTART)
        .filter(|s| !s.is_empty())
    {
        // Blocks share their end point with the next, so a kept run has no gap.
        let blocks = strip.len().saturating_sub(1).div_ceil(BLOCK_POINTS).max(1);
        for b in (0..blocks).step_by(stride) {
            let start = b * BLOCK_POINTS;
            let end = (start + BLOCK_POINTS + 1).min(strip.len());
            out.extend(&strip[start..end]);
            out.push(STRIP_RESTART);
        }
    }
    out
}

/// The axes at the origin, the camera frusta and the grid of markers at `frame`
/// (neighbours joined, displaced like the markers).
pub fn overlay_lines(scene: &Scene, frame: usize, frame_colour: Color32) -> Lines {
    let mut lines = Lines::default();
    for (axis, colour) in AXIS_COLOURS.iter().enumerate() {
        lines.segment(Vector3::zeros(), Vector3::ith(axis, AXIS_MM), *colour);
    }
    for cam in &scene.cameras {
        frustum(&mut lines, cam, frame_colour);
    }
    let (rows, cols) = scene.grid;
    if rows * cols == scene.markers {
        let at = |j: usize| {
            let mean = scene.mean[j];
            scene.position(frame, j).map(|p| (mean, p - mean))
        };
        let mut join = |a: usize, b: usize| {
            if let (Some((ma, da)), Some((mb, db))) = (at(a), at(b)) {
                let ia = lines.vertex(ma, da, frame_colour);
                let ib = lines.vertex(mb, db, frame_colour);
                lines.indices.extend([ia, ib]);
            }
        };
        for r in 0..rows {
            for c in 0..cols {
                let j = r * cols + c;
                if c + 1 < cols {
                    join(j, j + 1);
                }
                if r + 1 < rows {
                    join(j, j + cols);
                }
            }
        }
    }
    lines
}

fn frustum(lines: &mut Lines, cam: &SceneCamera, colour: Color32) {
    let [tx, ty] = cam.half_fov_tan;
    let axis = |i: usize| cam.world_from_cam.column(i).into_owned();
    let corner = |sx: f64, sy: f64| {
        cam.centre + (axis(0) * (sx * tx) + axis(1) * (sy * ty) + axis(2)) * FRUSTUM_MM
    };
    let corners = [
        corner(-1.0, -1.0),
        corner(1.0, -1.0),
        corner(1.0, 1.0),
        corner(-1.0, 1.0),
    ];
    for (i, c) in corners.iter().enumerate() {
        lines.segment(cam.centre, *c, colour);
        lines.segment(*c, corners[(i + 1) % 4], colour);
    }
}

/// The markers at `frame` (at their mean where the frame misses them).
pub fn markers(scene: &Scene, frame: usize, selected: &[usize]) -> Vec<MarkerInstance> {
    (0..scene.markers)
        .map(|j| {
            let mean = scene.mean[j];
            let disp = scene
                .position(frame, j)
                .map_or(Vector3::zeros(), |p| p - mean);
            MarkerInstance {
                base: mean.cast::<f32>().into(),
                disp: disp.cast::<f32>().into(),
                colour: colour_of(scene, j).to_array(),
                size: [
                    MARKER_RADIUS_MM,
                    if selected.contains(&j) { 1.0 } else { 0.0 },
                ],
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gui::scene::tests::small_scene;

    #[test]
    fn trajectories_join_observed_consecutive_frames_only() {
        // 3 markers × 4 frames; marker 1 misses frame 2.
        let scene = small_scene();
        let lines = trajectories(&scene);
        assert_eq!(lines.vertices.len(), 12);
        let r = STRIP_RESTART;
        assert_eq!(
            lines.indices,
            vec![0, 1, 2, 3, r, 4, 5, r, 7, r, 8, 9, 10, 11, r]
        );
        let v = lines.vertices[4 + 3]; // marker 1, frame 3
        let expected = scene.position(3, 1).unwrap() - scene.mean[1];
        assert!((v.disp[2] as f64 - expected.z).abs() < 1e-6);
    }

    #[test]
    fn uploaded_trajectories_are_segments_of_consecutive_frames() {
        let scene = small_scene();
        let g = trajectory_geometry(&scene, 1000);
        assert_eq!(g.stride, 1);
        assert_eq!(g.all.len(), 2 * (3 + 1 + 3));
        for pair in g.all.chunks(2).chain(g.coarse.chunks(2)) {
            assert_eq!(pair[1], pair[0] + 1, "{pair:?}");
            assert_ne!(
                pair[0] as usize % 4,
                3,
                "a segment crosses markers: {pair:?}"
            );
        }
        let coarse = trajectory_geometry(&scene, 4);
        assert_eq!(coarse.stride, 3);
        assert!(
            coarse
                .coarse
                .iter()
                .all(|&i| (i as usize) < coarse.vertices.len())
        );
    }

    #[test]
    fn strips_become_segments() {
        let r = STRIP_RESTART;
        assert_eq!(
            segments(&[0, 1, 2, r, 4, r, 5, 6, r]),
            vec![0, 1, 1, 2, 5, 6]
        );
    }

    #[test]
    fn every_kth_block_keeps_whole_blocks() {
        let r = STRIP_RESTART;
        let n = 3 * BLOCK_POINTS as u32;
        // One strip of 3 blocks (3·256 + 1 points) and a single-point strip.
        let mut strips: Vec<u32> = (0..=n).collect();
        strips.extend([r, n + 5, r]);
        let coarse = every_kth_block(&strips, 2);
        let b = BLOCK_POINTS as u32;
        let mut expected: Vec<u32> = (0..=b).collect();
        expected.push(r);
        expected.extend(2 * b..=3 * b);
        expected.extend([r, n + 5, r]);
        assert_eq!(coarse, expected);
        // Stride 1 draws everything, blocks joined end to start.
        let all = every_kth_block(&strips, 1);
        let points: Vec<u32> = all.iter().copied().filter(|&i| i != r).collect();
        assert_eq!(points.len(), strips.len() - 2 + 2, "shared block ends");
    }

    #[test]
    fn markers_carry_displacement_and_selection() {
        let scene = small_scene();
        let m = markers(&scene, 2, &[2]);
        assert_eq!(m.len(), 3);
        assert_eq!(
            m[1].disp, [0.0; 3],
            "missing observation: drawn at the mean"
        );
        assert_eq!(m[2].size[1], 1.0);
        assert_eq!(m[0].size[1], 0.0);
        let expected = scene.position(2, 0).unwrap() - scene.mean[0];
        assert!((m[0].disp[2] as f64 - expected.z).abs() < 1e-6);
    }

    #[test]
    fn overlay_has_axes_frusta_and_grid() {
        let scene = small_scene();
        let lines = overlay_lines(&scene, 0, Color32::GRAY);
        // 3 axes + 8 segments per camera (1 camera) + 2 grid segments (1×3 grid).
        assert_eq!(lines.indices.len(), 2 * (3 + 8 + 2));
    }
}
