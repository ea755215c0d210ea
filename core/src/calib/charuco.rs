//! ChArUco boards: a chessboard whose white squares carry ArUco markers, so that each
//! inner corner is named by the markers beside it and a board seen in part still
//! gives its corners.
//!
//! Layout as OpenCV's `cv::aruco::CharucoBoard` (4.6 and later): `squares_x ×
//! squares_y` squares of side `square_mm`, the top-left square black, the markers
//! (side `marker_mm`, centred in their squares) in the other colour's squares, ids
//! 0, 1, … row by row; with `legacy` (OpenCV's `setLegacyPattern`, the layout before
//! 4.6) and an even number of rows the colours swap, the top-left square carrying
//! marker 0. The inner corners are the chessboard's, `(squares_x − 1) ×
//! (squares_y − 1)` row-major; corner (c, r) lies at (c, r)·`square_mm` in Oscilens'
//! board frame (inner corner 0 at the origin, as for chessboards) — OpenCV's frame
//! puts the board's outer corner there, one square up and left.
//!
//! Detection: the markers (`aruco`), each marker's homography from its printed
//! corners, every inner corner whose two neighbouring markers are both found
//! predicted by each (the two must agree within a quarter of a square) and refined
//! to the chessboard detector's sub-pixel saddle in a window that stops short of the
//! markers' corners.

use nalgebra::{Matrix3, Vector2};
use rayon::prelude::*;

use super::aruco::{Dictionary, Marker, detect_markers};
use super::chessboard::{Board, BoardKind, ChessboardOptions, CornerRefiner};
use crate::imgproc::{ImageView, filter::gaussian_blur};

/// A ChArUco board.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CharucoBoard {
    /// Squares along x.
    pub squares_x: usize,
    /// Squares along y.
    pub squares_y: usize,
    /// Side of a square (mm).
    pub square_mm: f64,
    /// Side of a marker (mm), inside its square.
    pub marker_mm: f64,
    /// The markers' dictionary.
    pub dictionary: Dictionary,
    /// OpenCV's layout before 4.6 (differs only for an even number of rows).
    pub legacy: bool,
}

/// What the board shows at a point: the colour and a key of the uniform patch (a
/// square, a marker's cell or a marker's white margin) it lies in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Patch {
    /// Whether the patch is white.
    pub white: bool,
    /// The patch: equal keys, one uniform patch.
    pub key: (i64, i64),
}

impl CharucoBoard {
    /// A board, checked: at least 2 × 2 squares, the marker inside its square, and
    /// no more markers than the dictionary has.
    pub fn new(
        (squares_x, squares_y): (usize, usize),
        square_mm: f64,
        marker_mm: f64,
        dictionary: Dictionary,
        legacy: bool,
    ) -> Result<Self, String> {
        if squares_x < 2 || squares_y < 2 {
            return Err(format!(
                "a ChArUco board of {squares_x}×{squares_y} squares: it needs at least 2 × 2"
            ));
        }
        if !(square_mm > 0.0 && marker_mm > 0.0 && marker_mm < square_mm) {
            return Err(format!(
                "a marker of {marker_mm} mm in squares of {square_mm} mm: it must be smaller than the square"
            ));
        }
        let board = Self {
            squares_x,
            squares_y,
            square_mm,
            marker_mm,
            dictionary,
            legacy,
        };
        if board.marker_count() > dictionary.len() {
            return Err(format!(
                "{squares_x}×{squares_y} squares carry {} markers; {} has {}",
                board.marker_count(),
                dictionary.name(),
                dictionary.len()
            ));
        }
        Ok(board)
    }

    /// The ChArUco board of a ChArUco target; None for another kind.
    pub fn of(board: &Board) -> Option<Self> {
        let BoardKind::Charuco(m) = board.kind else {
            return None;
        };
        Some(Self {
            squares_x: board.size.cols + 1,
            squares_y: board.size.rows + 1,
            square_mm: board.square_mm,
            marker_mm: m.marker_mm,
            dictionary: m.dictionary,
            legacy: m.legacy,
        })
    }

    /// Whether square (i, j) (along x, along y from the top-left) carries a marker.
    pub fn has_marker(&self, i: usize, j: usize) -> bool {
        let odd = (i + j) % 2 == 1;
        if self.legacy && self.squares_y.is_multiple_of(2) {
            !odd
        } else {
            odd
        }
    }

    /// The squares that carry markers, in the order of their ids.
    pub fn marker_squares(&self) -> Vec<(usize, usize)> {
        (0..self.squares_y)
            .flat_map(|j| (0..self.squares_x).map(move |i| (i, j)))
            .filter(|&(i, j)| self.has_marker(i, j))
            .collect()
    }

    /// Number of markers on the board.
    pub fn marker_count(&self) -> usize {
        self.marker_squares().len()
    }

    /// Inner corners along x and along y.
    pub fn inner_corners(&self) -> (usize, usize) {
        (self.squares_x - 1, self.squares_y - 1)
    }

    /// Marker `id`'s corners on the board (mm, Oscilens' board frame), in OpenCV's
    /// order: top-left, top-right, bottom-right, bottom-left.
    pub fn marker_corners_mm(&self, id: usize) -> Option<[Vector2<f64>; 4]> {
        let (i, j) = *self.marker_squares().get(id)?;
        Some(self.corners_in_square(i, j))
    }

    fn corners_in_square(&self, i: usize, j: usize) -> [Vector2<f64>; 4] {
        let l = self.square_mm;
        let d = (l - self.marker_mm) / 2.0;
        let (x0, y0) = ((i as f64 - 1.0) * l + d, (j as f64 - 1.0) * l + d);
        let m = self.marker_mm;
        [(0.0, 0.0), (m, 0.0), (m, m), (0.0, m)].map(|(x, y)| Vector2::new(x0 + x, y0 + y))
    }

    /// What is printed at board point `p` (mm, Oscilens' board frame), inside the
    /// squares; None outside them.
    pub fn patch(&self, p: Vector2<f64>, ids: &[Option<usize>]) -> Option<Patch> {
        let l = self.square_mm;
        let (u, v) = (p.x / l + 1.0, p.y / l + 1.0);
        if !(u >= 0.0 && v >= 0.0 && u < self.squares_x as f64 && v < self.squares_y as f64) {
            return None;
        }
        let (i, j) = (u.floor() as usize, v.floor() as usize);
        let square_key = (i as i64 * 1000, j as i64 * 1000);
        let Some(id) = ids[j * self.squares_x + i] else {
            return Some(Patch {
                white: false,
                key: square_key,
            });
        };
        let cells = self.dictionary.side() + 2;
        let cell = self.marker_mm / cells as f64;
        let margin = (l - self.marker_mm) / 2.0;
        let fx = (u - i as f64) * l - margin;
        let fy = (v - j as f64) * l - margin;
        let (a, b) = ((fx / cell).floor(), (fy / cell).floor());
        if a < 0.0 || b < 0.0 || a >= cells as f64 || b >= cells as f64 {
            return Some(Patch {
                white: true,
                key: square_key,
            });
        }
        let (a, b) = (a as usize, b as usize);
        let key = (square_key.0 + 1 + a as i64, square_key.1 + 1 + b as i64);
        let border = a == 0 || b == 0 || a == cells - 1 || b == cells - 1;
        let white = !border && {
            let n = self.dictionary.side();
            self.dictionary
                .bit(id, (b - 1) * n + (a - 1))
                .unwrap_or(false)
        };
        Some(Patch { white, key })
    }

    /// Each square's marker id (row-major by square), None for a black square: the
    /// table [`CharucoBoard::patch`] reads.
    pub fn marker_table(&self) -> Vec<Option<usize>> {
        let mut table = vec![None; self.squares_x * self.squares_y];
        for (id, (i, j)) in self.marker_squares().into_iter().enumerate() {
            table[j * self.squares_x + i] = Some(id);
        }
        table
    }

    /// The two markers beside inner corner (c, r): the squares diagonal to it that
    /// carry markers.
    fn neighbours(&self, c: usize, r: usize, ids: &[Option<usize>]) -> Vec<usize> {
        [(c, r), (c + 1, r), (c, r + 1), (c + 1, r + 1)]
            .into_iter()
            .filter_map(|(i, j)| ids[j * self.squares_x + i])
            .collect()
    }
}

/// The inner corners of `board` seen in `img`: (corner index, row-major over the
/// inner corners; position, px), ordered by index. A corner is given when both of
/// its neighbouring markers are found and agree on where it is.
pub fn detect_charuco(img: &ImageView, board: &CharucoBoard) -> Vec<(usize, Vector2<f64>)> {
    let squares = board.marker_squares();
    let mut by_id: Vec<Option<(Marker, Matrix3<f64>)>> = vec![None; squares.len()];
    for m in detect_markers(img, &board.dictionary) {
        let Some(&(i, j)) = squares.get(m.id) else {
            continue;
        };
        let printed = board.corners_in_square(i, j);
        if let Ok(h) = crate::geometry::homography(&printed, &m.corners) {
            by_id[m.id] = Some((m, h));
        }
    }
    let ids = board.marker_table();
    let (cols, rows) = board.inner_corners();
    let blur = ChessboardOptions::default().blur_px;
    let refiner = CornerRefiner::new();
    // Each corner refined on its own patch: in parallel.
    let places: Vec<(usize, usize)> = (0..rows)
        .flat_map(|r| (0..cols).map(move |c| (c, r)))
        .collect();
    places
        .par_iter()
        .filter_map(|&(c, r)| {
            let around: Vec<&(Marker, Matrix3<f64>)> = board
                .neighbours(c, r, &ids)
                .into_iter()
                .filter_map(|id| by_id[id].as_ref())
                .collect();
            if around.len() < 2 {
                return None;
            }
            let at = Vector2::new(c as f64, r as f64) * board.square_mm;
            let predicted: Vec<Vector2<f64>> = around
                .iter()
                .map(|(_, h)| crate::geometry::apply_h(h, &at))
                .collect();
            let guess = (predicted[0] + predicted[1]) / 2.0;
            // A square's side in the image, from the markers' own sides.
            let square_px = around
                .iter()
                .map(|(m, _)| m.shortest_side() * board.square_mm / board.marker_mm)
                .fold(f64::INFINITY, f64::min);
            if (predicted[0] - predicted[1]).norm() > 0.25 * square_px {
                return None;
            }
            // The window stays inside the white margins: short of the nearest
            // marker corner.
            let clearance = around
                .iter()
                .flat_map(|(m, _)| m.corners)
                .map(|q| (q - guess).norm())
                .fold(f64::INFINITY, f64::min);
            let widest = (0.6 * clearance).floor() as usize;
            let p = refine_in_patch(img, &refiner, blur, guess, widest)?;
            ((p - guess).norm() < 0.25 * square_px).then_some((r * cols + c, p))
        })
        .collect()
}

/// Half-width of the patch blurred around a corner (px): the widest fit window, the
/// fit's travel and the blur's reach.
const PATCH_RADIUS: usize = 32;

/// [`CornerRefiner::refine`] on the blurred patch of `img` around `guess` (px): the
/// same fit as on the whole blurred image, at the cost of a patch per corner.
fn refine_in_patch(
    img: &ImageView,
    refiner: &CornerRefiner,
    blur_px: f64,
    guess: Vector2<f64>,
    widest: usize,
) -> Option<Vector2<f64>> {
    let (w, h) = (img.width(), img.height());
    if !(guess.x >= 0.0 && guess.y >= 0.0 && guess.x < w as f64 && guess.y < h as f64) {
        return None;
    }
    let x0 = (guess.x as usize).saturating_sub(PATCH_RADIUS);
    let y0 = (guess.y as usize).saturating_sub(PATCH_RADIUS);
    let x1 = (guess.x as usize + PATCH_RADIUS + 1).min(w);
    let y1 = (guess.y as usize + PATCH_RADIUS + 1).min(h);
    let patch = gaussian_blur(&img.window(x0, y0, x1 - x0, y1 - y0)?.to_image(), blur_px);
    let offset = Vector2::new(x0 as f64, y0 as f64);
    refiner
        .refine(&patch.view(), guess - offset, widest)
        .map(|p| p + offset)
}
