//! Rendered views of a calibration target with known truth, for testing calibration:
//! a chessboard of `cols × rows` inner corners (dark square outside corner 0), or a
//! circle grid of `cols × rows` dark dots on white (symmetric or asymmetric), with a
//! white margin and a grey background, at random poses in front of a known camera,
//! imaged through its lens distortion. A pixel whose four corners see the same square (and, on a circle grid,
//! lie further than its size from a dot's rim) is uniform; the others
//! are integrated over `supersampling²` sub-pixels (their rays interpolated between
//! the pixel's corners), so edges are anti-aliased by their exact area to that
//! resolution. Then an illumination gradient, blur, Gaussian noise and 8-bit
//! quantisation.
//!
//! Frames: board points (mm) in the board's Z = 0 plane, at [`Board::points_mm`]
//! (corner (c, r) of a chessboard at (c·square, r·square)); poses map board to
//! camera; pixels in the convention of [`crate::imgproc`].

use nalgebra::{Matrix3, Rotation3, Vector2, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use super::SynthError;
use super::render::CornerTable;
use crate::calib::charuco::CharucoBoard;
use crate::calib::chessboard::{Board, BoardKind, BoardSize};

/// A circle grid's (and a dot plate's) dot diameter, in pitches.
pub const DOT_DIAMETER: f64 = 0.5;

/// The hole of a dot plate's hollow markers, in pitches.
pub const DONUT_HOLE_DIAMETER: f64 = 0.25;
use crate::camera::{Camera, Intrinsics, Pose};
use crate::imgproc::GrayImage;
use crate::imgproc::filter::gaussian_blur;

/// The board printed on the target.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoardTarget {
    /// A chessboard, or a circle grid, symmetric or asymmetric (dots of
    /// [`DOT_DIAMETER`] × the pitch).
    pub kind: BoardKind,
    /// Inner corners (a circle grid: dots).
    pub size: BoardSize,
    /// Side of a square (a circle grid: the dots' pitch), mm.
    pub square_mm: f64,
    /// White margin around the squares (in squares).
    pub margin_squares: f64,
}

impl BoardTarget {
    /// `board` printed with `synth boards`' margin of 0.6 squares.
    pub fn of(board: &Board) -> Self {
        Self {
            kind: board.kind,
            size: board.size,
            square_mm: board.square_mm,
            margin_squares: 0.6,
        }
    }

    /// The board without its margin.
    pub fn board(&self) -> Board {
        Board {
            kind: self.kind,
            size: self.size,
            square_mm: self.square_mm,
        }
    }
}

/// How views are rendered.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoardRenderOptions {
    /// Sub-pixels per side where a pixel straddles an edge.
    pub supersampling: usize,
    /// Optical blur (px).
    pub blur_px: f64,
    /// Gaussian noise σ (grey levels).
    pub noise: f64,
    /// Illumination change from the left to the right edge, as a fraction.
    pub gradient: f64,
    /// Background, dark square and white grey levels.
    pub levels: [f32; 3],
}

impl Default for BoardRenderOptions {
    fn default() -> Self {
        Self {
            supersampling: 8,
            blur_px: 0.7,
            noise: 2.0,
            gradient: 0.0,
            levels: [100.0, 35.0, 215.0],
        }
    }
}

/// The camera `synth boards` renders with unless told otherwise: 640 × 480 px, a
/// lens like that of OpenCV's stereo sample (barrel distortion, a slight decentring).
pub fn default_camera() -> crate::rig::RigCamera {
    crate::rig::RigCamera {
        name: "camera".into(),
        width: 640,
        height: 480,
        fx: 530.0,
        fy: 531.0,
        cx: 322.0,
        cy: 236.0,
        skew: 0.0,
        dist: [-0.25, 0.08, 0.0005, -0.0003, 0.0],
        pose: None,
    }
}

/// The board `synth boards` renders unless told otherwise: 9 × 6 inner corners of
/// 25 mm, as OpenCV's sample.
pub fn default_target() -> BoardTarget {
    BoardTarget {
        kind: Default::default(),
        size: BoardSize { cols: 9, rows: 6 },
        square_mm: 25.0,
        margin_squares: 0.6,
    }
}

/// A camera and the views it takes of a board.
pub struct BoardRenderer {
    camera: Intrinsics,
    table: CornerTable,
    target: BoardTarget,
    /// A ChArUco target's board and its squares' marker ids.
    charuco: Option<(CharucoBoard, Vec<Option<usize>>)>,
    options: BoardRenderOptions,
}

impl BoardRenderer {
    /// A renderer for `camera` (intrinsics, `width × height` px).
    pub fn new(
        camera: Intrinsics,
        (width, height): (usize, usize),
        target: BoardTarget,
        options: BoardRenderOptions,
    ) -> Result<Self, SynthError> {
        let posed = Camera {
            intrinsics: camera,
            pose: Pose::identity(),
        };
        Ok(Self {
            camera,
            table: CornerTable::new(&posed, width, height)?,
            charuco: CharucoBoard::of(&target.board()).map(|b| (b, b.marker_table())),
            target,
            options,
        })
    }

    /// The grey level of the board at a board point (mm).
    fn level(&self, p: Vector2<f64>) -> f32 {
        let t = &self.target;
        let (u, v) = (p.x / t.square_mm, p.y / t.square_mm);
        let (x1, y1) = t.board().extent();
        let [background, dark, white] = self.options.levels;
        let m = t.margin_squares;
        if u < -1.0 - m || v < -1.0 - m || u > x1 + 1.0 + m || v > y1 + 1.0 + m {
            return background;
        }
        if u < -1.0 || v < -1.0 || u > x1 + 1.0 || v > y1 + 1.0 {
            return match t.kind {
                BoardKind::DonutDots(m) if m.white_on_black => dark,
                _ => white,
            };
        }
        if let Some((board, ids)) = &self.charuco {
            return match board.patch(p, ids) {
                Some(patch) if patch.white => white,
                _ => dark,
            };
        }
        if let BoardKind::DonutDots(m) = t.kind {
            let (paper, ink) = if m.white_on_black {
                (dark, white)
            } else {
                (white, dark)
            };
            let d = self.dot_distance(u, v);
            let (c, r) = (u.round(), v.round());
            let hollow = m
                .positions()
                .iter()
                .any(|&(mc, mr)| mc as f64 == c && mr as f64 == r);
            let inside = d < DOT_DIAMETER / 2.0 && !(hollow && d < DONUT_HOLE_DIAMETER / 2.0);
            return if inside { ink } else { paper };
        }
        if t.kind != BoardKind::Chessboard {
            return if self.dot_distance(u, v) < DOT_DIAMETER / 2.0 {
                dark
            } else {
                white
            };
        }
        if (u.floor() as i64 + v.floor() as i64).rem_euclid(2) == 0 {
            dark
        } else {
            white
        }
    }

    /// Distance (pitches) from board point (u, v) (pitches) to the nearest dot's centre.
    fn dot_distance(&self, u: f64, v: f64) -> f64 {
        let t = &self.target;
        let last_row = t.size.rows as f64 - 1.0;
        let last_col = t.size.cols as f64 - 1.0;
        if matches!(t.kind, BoardKind::Circles | BoardKind::DonutDots(_)) {
            let c = u.round().clamp(0.0, last_col);
            let r = v.round().clamp(0.0, last_row);
            return (u - c).hypot(v - r);
        }
        // Asymmetric: the nearest dot is in the nearest row or one beside it.
        let nearest = v.round().clamp(0.0, last_row);
        [nearest - 1.0, nearest, nearest + 1.0]
            .into_iter()
            .filter(|r| (0.0..=last_row).contains(r))
            .map(|r| {
                let shift = r.rem_euclid(2.0);
                let x = 2.0 * ((u - shift) / 2.0).round().clamp(0.0, last_col) + shift;
                (u - x).hypot(v - r)
            })
            .fold(f64::INFINITY, f64::min)
    }

    /// Whether a pixel whose corners see board points `points` (mm) is uniform: its
    /// corners in one region and, on a circle grid, none nearer a dot's rim than the
    /// pixel's own size (a rim may cross a pixel between its corners).
    fn uniform(&self, points: &[Vector2<f64>; 4]) -> bool {
        let region = self.region(points[0]);
        if !points.iter().all(|p| self.region(*p) == region) {
            return false;
        }
        if matches!(
            self.target.kind,
            BoardKind::Chessboard | BoardKind::Charuco(_)
        ) {
            return true;
        }
        let pitch = self.target.square_mm;
        let extent = (points[3] - points[0])
            .norm()
            .max((points[2] - points[1]).norm())
            / pitch;
        let hole = matches!(self.target.kind, BoardKind::DonutDots(_));
        points.iter().all(|p| {
            let d = self.dot_distance(p.x / pitch, p.y / pitch);
            (d - DOT_DIAMETER / 2.0).abs() > extent
                && !(hole && (d - DONUT_HOLE_DIAMETER / 2.0).abs() <= extent)
        })
    }

    /// Which uniform region a board point lies in (a square, the margin or outside).
    fn region(&self, p: Vector2<f64>) -> (i64, i64) {
        let t = &self.target;
        let (u, v) = (p.x / t.square_mm, p.y / t.square_mm);
        let (x1, y1) = t.board().extent();
        let m = t.margin_squares;
        if u < -1.0 - m || v < -1.0 - m || u > x1 + 1.0 + m || v > y1 + 1.0 + m {
            (i64::MIN, 0)
        } else if u < -1.0 || v < -1.0 || u > x1 + 1.0 || v > y1 + 1.0 {
            (i64::MAX, 0)
        } else if let Some((board, ids)) = &self.charuco {
            board.patch(p, ids).map_or((i64::MAX, 1), |patch| patch.key)
        } else {
            (u.floor() as i64, v.floor() as i64)
        }
    }

    /// The view of the board at `pose` (board → camera), with noise drawn from `seed`.
    pub fn render(&self, pose: &Pose, seed: u64) -> GrayImage {
        let (w, h) = (self.table.width, self.table.height);
        let r = pose.rotation.matrix();
        let homography = Matrix3::from_columns(&[
            r.column(0).into_owned(),
            r.column(1).into_owned(),
            pose.translation,
        ]);
        let inverse = homography.try_inverse().unwrap_or_else(Matrix3::identity);
        let on_board = |n: Vector2<f64>| {
            let q = inverse * Vector3::new(n.x, n.y, 1.0);
            if q.z.abs() < 1e-12 {
                Vector2::new(f64::MAX, f64::MAX)
            } else {
                Vector2::new(q.x / q.z, q.y / q.z)
            }
        };
        let s = self.options.supersampling.max(1);
        let mut img = GrayImage::filled(w, h, 0.0);
        for y in 0..h {
            for x in 0..w {
                let c = [
                    self.table.corner(x, y),
                    self.table.corner(x + 1, y),
                    self.table.corner(x, y + 1),
                    self.table.corner(x + 1, y + 1),
                ];
                let points = c.map(on_board);
                let value = if self.uniform(&points) {
                    self.level(0.25 * (points[0] + points[1] + points[2] + points[3]))
                } else {
                    let mut sum = 0.0;
                    for b in 0..s {
                        let fy = (b as f64 + 0.5) / s as f64;
                        for a in 0..s {
                            let fx = (a as f64 + 0.5) / s as f64;
                            let n = c[0] * (1.0 - fx) * (1.0 - fy)
                                + c[1] * fx * (1.0 - fy)
                                + c[2] * (1.0 - fx) * fy
                                + c[3] * fx * fy;
                            sum += self.level(on_board(n));
                        }
                    }
                    sum / (s * s) as f32
                };
                img.set(x, y, value);
            }
        }
        if self.options.gradient != 0.0 {
            let g = self.options.gradient;
            for y in 0..h {
                for x in 0..w {
                    let f = 1.0 + g * ((x as f64 + 0.5) / w as f64 - 0.5);
                    img.set(x, y, img.get(x, y) * f as f32);
                }
            }
        }
        if self.options.blur_px > 0.0 {
            img = gaussian_blur(&img, self.options.blur_px);
        }
        let gauss = Normal::new(0.0, self.options.noise.max(0.0)).expect("a finite σ");
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        for v in img.data_mut() {
            *v = ((*v as f64 + gauss.sample(&mut rng)).round() as f32).clamp(0.0, 255.0);
        }
        img
    }

    /// The true pixel positions of the inner corners at `pose`, row-major.
    pub fn corners(&self, pose: &Pose) -> Vec<Vector2<f64>> {
        let cam = Camera {
            intrinsics: self.camera,
            pose: *pose,
        };
        self.target
            .board()
            .points_mm()
            .iter()
            .filter_map(|p| cam.project(&Vector3::new(p.x, p.y, 0.0)).ok())
            .collect()
    }

    /// `count` random poses at which the whole board, margin included, is in the image
    /// 10 px clear of its edges: tilted up to `max_tilt_deg` about both board axes,
    /// turned freely about its normal, filling roughly 40–70 % of the image width.
    pub fn random_poses(&self, count: usize, max_tilt_deg: f64, rng: &mut ChaCha8Rng) -> Vec<Pose> {
        let t = &self.target;
        let (x_last, y_last) = t.board().extent();
        let m = (1.0 + t.margin_squares) * t.square_mm;
        let (x1, y1) = (x_last * t.square_mm + m, y_last * t.square_mm + m);
        let outline = [
            Vector2::new(-m, -m),
            Vector2::new(x1, -m),
            Vector2::new(x1, y1),
            Vector2::new(-m, y1),
        ];
        self.random_poses_showing(count, max_tilt_deg, 0.4..0.7, &outline, rng)
    }

    /// `count` random poses at which the board (margin included) spans `fill` times
    /// the image width (above 1: a board larger than the view) about the centre of the
    /// board points `keep` (mm), which are all in the image 10 px clear of its edges;
    /// tilted up to `max_tilt_deg` about both board axes, turned freely about its
    /// normal.
    pub fn random_poses_showing(
        &self,
        count: usize,
        max_tilt_deg: f64,
        fill: std::ops::Range<f64>,
        keep: &[Vector2<f64>],
        rng: &mut ChaCha8Rng,
    ) -> Vec<Pose> {
        let t = &self.target;
        let (w, h) = (self.table.width as f64, self.table.height as f64);
        let (x_last, _) = t.board().extent();
        let extent = (x_last + 2.0 + 2.0 * t.margin_squares) * t.square_mm;
        let mean = keep.iter().sum::<Vector2<f64>>() / keep.len().max(1) as f64;
        let centre = Vector3::new(mean.x, mean.y, 0.0);
        let outline: Vec<Vector3<f64>> = keep.iter().map(|p| Vector3::new(p.x, p.y, 0.0)).collect();
        let mut poses = Vec::with_capacity(count);
        let mut tries = 0;
        while poses.len() < count && tries < 1000 * count.max(1) {
            tries += 1;
            let tilt = max_tilt_deg.to_radians();
            let rotation = Rotation3::from_euler_angles(
                rng.random_range(-tilt..=tilt),
                rng.random_range(-tilt..=tilt),
                rng.random_range(-std::f64::consts::PI..std::f64::consts::PI),
            );
            let fill = rng.random_range(fill.clone());
            let distance = self.camera.fx * extent / (fill * w);
            let offset = Vector3::new(
                rng.random_range(-0.15..0.15) * distance,
                rng.random_range(-0.1..0.1) * distance,
                distance,
            );
            let pose = Pose {
                rotation,
                translation: offset - rotation * centre,
            };
            let cam = Camera {
                intrinsics: self.camera,
                pose,
            };
            let inside = outline.iter().all(|p| {
                cam.project(p)
                    .is_ok_and(|q| q.x >= 10.0 && q.y >= 10.0 && q.x <= w - 11.0 && q.y <= h - 11.0)
            });
            if inside {
                poses.push(pose);
            }
        }
        poses
    }
}
