//! What is printed on a calibration target: its kind (chessboard, circle grids,
//! ChArUco), its size and pitch, and the board points it gives (mm, on the board's
//! Z = 0 plane), their lattice and their labellings.

use nalgebra::Vector2;

/// Inner corners of a chessboard (a grid's points): `cols` along its long side, `rows`
/// along the other.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BoardSize {
    /// Inner corners per row.
    pub cols: usize,
    /// Inner corners per column.
    pub rows: usize,
}

impl BoardSize {
    /// Number of inner corners.
    pub fn corners(&self) -> usize {
        self.cols * self.rows
    }

    /// The corner order after the board is turned by `quarter_turns` × 90° in its
    /// plane: `turned[k]` is the corner that takes label k. Right-handedness is kept;
    /// odd turns only exist for square boards (None otherwise).
    pub fn turned(&self, quarter_turns: usize) -> Option<Vec<usize>> {
        let (cols, rows) = (self.cols, self.rows);
        if quarter_turns % 2 == 1 && cols != rows {
            return None;
        }
        let n = self.corners();
        let quarter: Vec<usize> = if quarter_turns % 2 == 1 {
            // Label (c, r) after a quarter turn is the corner (cols − 1 − r, c) before
            // it: the new column axis is the old row axis, the new row axis the old
            // column axis reversed.
            (0..rows)
                .flat_map(|r| (0..cols).map(move |c| c * cols + (cols - 1 - r)))
                .collect()
        } else {
            (0..n).collect()
        };
        // A half turn reverses the row-major order.
        let order = if quarter_turns % 4 >= 2 {
            quarter.iter().rev().copied().collect()
        } else {
            quarter
        };
        Some(order)
    }

    /// Whether turning the board by `quarter_turns` × 90° leaves its printed pattern
    /// as it was, colours included: then the detector's rule (the square outside
    /// corner 0 is dark) cannot tell the two labellings apart. A half turn maps square
    /// (i, j) of the (cols + 1) × (rows + 1) squares to (cols − i, rows − j), the same
    /// colour when cols + rows is even; a quarter turn of an n × n board keeps the
    /// colours when n is even.
    pub(super) fn turn_keeps_colours(&self, quarter_turns: usize) -> bool {
        match quarter_turns % 4 {
            0 => true,
            2 => (self.cols + self.rows).is_multiple_of(2),
            _ => self.cols == self.rows && self.cols.is_multiple_of(2),
        }
    }

    /// Every labelling of the corners that the printed pattern allows: the identity
    /// first, then the turned orders (`labellings()[g][k]`, the corner labelled k in
    /// labelling g). One entry for a board with an odd and an even count of inner
    /// corners (e.g. 9 × 6); two for even × even, odd × odd or odd square boards
    /// (a half turn looks the same); four for even square boards.
    pub fn labellings(&self) -> Vec<Vec<usize>> {
        (0..4)
            .filter(|&q| self.turn_keeps_colours(q))
            .filter_map(|q| self.turned(q))
            .collect()
    }

    /// Whether the pattern looks the same after a turn ([`BoardSize::labellings`]).
    pub fn is_symmetric(&self) -> bool {
        self.labellings().len() > 1
    }
}

/// What is printed on a calibration target.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum BoardKind {
    /// A chessboard: its inner corners.
    #[default]
    Chessboard,
    /// Dark dots on white, their centres on a square grid (`calib::circles`).
    Circles,
    /// OpenCV's asymmetric circle grid: `cols` dots per row, every other row shifted by
    /// half the row's spacing (`calib::circles`).
    AsymmetricCircles,
    /// A ChArUco board (`calib::charuco`): its size counts inner corners, one fewer
    /// than squares each way.
    Charuco(CharucoMarkers),
    /// A stereo-DIC dot plate (`calib::dot_grid`): dots on a square grid, three of them
    /// hollow ("donuts") marking the origin and the x and y axes; it may be larger than
    /// the view.
    DonutDots(DonutMarkers),
}

/// The hollow dots of a dot plate, as DICe describes them (`cal_origin_x`,
/// `cal_origin_y`, `num_cal_fiducials_origin_to_x_marker`, `…_to_y_marker`): the origin
/// dot and how many dots lie from it to the x and the y marker, both ends counted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DonutMarkers {
    /// The origin marker's dot (column, row; from 0 at the plate's first dot).
    pub origin: (usize, usize),
    /// Dots from the origin to the x marker along the origin's row (+x), the origin
    /// and the marker counted: the marker is `x_marker − 1` places from the origin.
    pub x_marker: usize,
    /// Dots from the origin to the y marker along the origin's column (+y), both
    /// counted.
    pub y_marker: usize,
    /// White dots on black (else black dots on white).
    pub white_on_black: bool,
}

impl DonutMarkers {
    /// The grid positions (column, row) of the origin, x and y markers.
    pub fn positions(&self) -> [(usize, usize); 3] {
        let (c, r) = self.origin;
        let (x, y) = self.steps();
        [(c, r), (c + x, r), (c, r + y)]
    }

    /// Places from the origin to the x and to the y marker.
    pub fn steps(&self) -> (usize, usize) {
        (
            self.x_marker.saturating_sub(1),
            self.y_marker.saturating_sub(1),
        )
    }

    /// Why these markers cannot be on a plate of `size` dots, None when they can:
    /// each marker on the plate, at least 2 places from the origin.
    pub fn problem(&self, size: BoardSize) -> Option<String> {
        let (c, r) = self.origin;
        if c >= size.cols || r >= size.rows {
            return Some(format!(
                "origin {c}:{r} is not on a plate of {}x{} dots (columns and rows count from 0)",
                size.cols, size.rows
            ));
        }
        if self.x_marker < 3 || self.y_marker < 3 {
            return Some(format!(
                "x-marker {} and y-marker {}: each counts the dots from the origin to its \
                 marker, both included, and must be at least 3",
                self.x_marker, self.y_marker
            ));
        }
        let (x, y) = self.steps();
        if c + x >= size.cols || r + y >= size.rows {
            return Some(format!(
                "the x marker (column {}) or the y marker (row {}) is beyond a plate of {}x{} dots \
                 (x-marker and y-marker count the origin and the marker)",
                c + x,
                r + y,
                size.cols,
                size.rows
            ));
        }
        None
    }

    /// The options of `--board donut-dots:COLSxROWS,…` after the size:
    /// `origin=C:R,x-marker=N,y-marker=M[,white-on-black]`.
    pub fn parse(options: &str) -> Result<Self, String> {
        let (mut origin, mut x_marker, mut y_marker, mut white_on_black) =
            (None, None, None, false);
        let count = |key: &str, v: &str| {
            v.trim()
                .parse::<usize>()
                .map_err(|_| format!("{key}={v}: expected a whole number of dots"))
        };
        for part in options.split(',').map(str::trim).filter(|p| !p.is_empty()) {
            match part.split_once('=') {
                Some(("origin", v)) => {
                    let (c, r) = v.split_once(':').ok_or_else(|| {
                        format!("origin={v}: expected COLUMN:ROW, e.g. origin=2:2")
                    })?;
                    origin = Some((count("origin", c)?, count("origin", r)?));
                }
                Some(("x-marker", v)) => x_marker = Some(count("x-marker", v)?),
                Some(("y-marker", v)) => y_marker = Some(count("y-marker", v)?),
                None if part == "white-on-black" => white_on_black = true,
                _ => {
                    return Err(format!(
                        "{part:?}: expected origin=C:R, x-marker=N, y-marker=M or white-on-black"
                    ));
                }
            }
        }
        match (origin, x_marker, y_marker) {
            (Some(origin), Some(x_marker), Some(y_marker)) => Ok(Self {
                origin,
                x_marker,
                y_marker,
                white_on_black,
            }),
            _ => Err("a dot plate needs origin=C:R, x-marker=N and y-marker=M, \
                 e.g. donut-dots:10x8,origin=2:2,x-marker=6,y-marker=4"
                .into()),
        }
    }

    /// The options as [`DonutMarkers::parse`] reads them.
    pub fn spec(&self) -> String {
        let (c, r) = self.origin;
        format!(
            "origin={c}:{r},x-marker={},y-marker={}{}",
            self.x_marker,
            self.y_marker,
            if self.white_on_black {
                ",white-on-black"
            } else {
                ""
            }
        )
    }
}

/// The markers of a ChArUco board.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CharucoMarkers {
    /// Their dictionary.
    pub dictionary: super::aruco::Dictionary,
    /// Their side (mm).
    pub marker_mm: f64,
    /// OpenCV's layout before 4.6 (differs only for an even number of rows).
    pub legacy: bool,
}

impl BoardKind {
    /// Every kind, in the order menus list them.
    pub const ALL: [BoardKind; 3] = [
        BoardKind::Chessboard,
        BoardKind::Circles,
        BoardKind::AsymmetricCircles,
    ];

    /// The kind as `--board` names it: `chessboard`, `circles` or `acircles`.
    pub fn name(&self) -> &'static str {
        match self {
            BoardKind::Chessboard => "chessboard",
            BoardKind::Circles => "circles",
            BoardKind::AsymmetricCircles => "acircles",
            BoardKind::Charuco(_) => "charuco",
            BoardKind::DonutDots(_) => "donut-dots",
        }
    }
}

/// A calibration target: a chessboard's inner corners and its square size, or a
/// circle grid's dots and their pitch.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Board {
    /// What is printed.
    pub kind: BoardKind,
    /// Inner corners (a circle grid: dots) along the columns and the rows.
    pub size: BoardSize,
    /// Side of a square (a circle grid: the dots' pitch), mm.
    pub square_mm: f64,
}

impl Board {
    /// The inner corners on the board plane (mm), row-major, corner 0 at the origin,
    /// x along the columns: the [`Board::lattice`] times the square.
    pub fn points_mm(&self) -> Vec<Vector2<f64>> {
        self.lattice()
            .into_iter()
            .map(|(x, y)| Vector2::new(x as f64, y as f64) * self.square_mm)
            .collect()
    }

    /// The points on the board plane in squares (pitches), row-major: (c, r) for a
    /// chessboard or a symmetric circle grid; for an asymmetric one, OpenCV's
    /// (2c + r mod 2, r), so that a row's dots are two pitches apart and a dot's
    /// nearest neighbours lie on the diagonals.
    pub fn lattice(&self) -> Vec<(i32, i32)> {
        let (cols, rows) = (self.size.cols as i32, self.size.rows as i32);
        let asymmetric = self.kind == BoardKind::AsymmetricCircles;
        (0..rows)
            .flat_map(|r| {
                (0..cols).map(move |c| {
                    if asymmetric {
                        (2 * c + r % 2, r)
                    } else {
                        (c, r)
                    }
                })
            })
            .collect()
    }

    /// The largest lattice coordinates along x and y (squares): the points span
    /// 0..=x × 0..=y.
    pub fn extent(&self) -> (f64, f64) {
        let (cols, rows) = (self.size.cols as f64, self.size.rows as f64);
        match self.kind {
            BoardKind::AsymmetricCircles if rows > 1.0 => (2.0 * cols - 1.0, rows - 1.0),
            BoardKind::AsymmetricCircles => (2.0 * cols - 2.0, rows - 1.0),
            _ => (cols - 1.0, rows - 1.0),
        }
    }

    /// The board as `--board` names it: `chessboard:9x6`, `acircles:4x11`,
    /// `charuco:5x7:DICT_4X4_50` (squares, not inner corners; `:legacy` after it for
    /// OpenCV's layout before 4.6), `donut-dots:10x8,origin=2:2,x-marker=6,y-marker=4`.
    pub fn spec(&self) -> String {
        let BoardSize { cols, rows } = self.size;
        match self.kind {
            BoardKind::Charuco(m) => format!(
                "charuco:{}x{}:{}{}",
                cols + 1,
                rows + 1,
                m.dictionary.name(),
                if m.legacy { ":legacy" } else { "" }
            ),
            BoardKind::DonutDots(m) => format!("donut-dots:{cols}x{rows},{}", m.spec()),
            kind => format!("{}:{cols}x{rows}", kind.name()),
        }
    }

    /// Every labelling of the points the printed pattern allows (the identity first):
    /// a chessboard's by its colours ([`BoardSize::labellings`]); a circle grid looks
    /// the same after a half turn (and a square one after a quarter turn); an
    /// asymmetric one after a half turn only when its row count is even (its first
    /// and last rows then are shifted alike).
    pub fn labellings(&self) -> Vec<Vec<usize>> {
        match self.kind {
            BoardKind::Chessboard => self.size.labellings(),
            BoardKind::Circles => (0..4).filter_map(|q| self.size.turned(q)).collect(),
            BoardKind::Charuco(_) | BoardKind::DonutDots(_) => {
                vec![(0..self.size.corners()).collect()]
            }
            BoardKind::AsymmetricCircles => [0, 2]
                .into_iter()
                .filter(|&q| q == 0 || self.size.rows.is_multiple_of(2))
                .filter_map(|q| self.size.turned(q))
                .collect(),
        }
    }

    /// The warning of a symmetric board, None for an asymmetric one.
    pub fn symmetry_warning(&self) -> Option<String> {
        if self.kind != BoardKind::Chessboard {
            let BoardSize { cols, rows } = self.size;
            let (name, advice) = if self.kind == BoardKind::Circles {
                (
                    "circle grid",
                    "an asymmetric grid, e.g. acircles:4x11".to_string(),
                )
            } else {
                (
                    "asymmetric circle grid",
                    format!("an odd number of rows, e.g. acircles:{cols}x{}", rows + 1),
                )
            };
            return (self.labellings().len() > 1).then(|| {
                format!(
                    "a {cols}×{rows} {name} looks the same after a half turn: the dot order (the board's frame) \
                     of a view is one of several, so the intrinsics hold but the board poses of different views \
                     or cameras need not agree (a stereo pair is made consistent); prefer {advice}"
                )
            });
        }
        let BoardSize { cols, rows } = self.size;
        let turn = if self.size.labellings().len() == 4 {
            "a quarter or half turn"
        } else {
            "a half turn"
        };
        (self.labellings().len() > 1).then(|| {
            format!(
                "a {cols}×{rows} board looks the same after {turn}: the corner order (the board's frame) \
                 of a view is one of several, so the intrinsics hold but the board poses of \
                 different views or cameras need not agree (a stereo pair is made consistent); \
                 prefer a board with an odd and an even number of inner corners, e.g. {}×{rows}",
                cols + 1
            )
        })
    }
}

impl std::str::FromStr for BoardSize {
    type Err = String;
    /// `9x6`.
    fn from_str(s: &str) -> Result<Self, String> {
        let bad = || format!("{s:?}: expected COLSxROWS inner corners, e.g. 9x6");
        let (c, r) = s.split_once(['x', 'X', '×']).ok_or_else(bad)?;
        let cols: usize = c.trim().parse().map_err(|_| bad())?;
        let rows: usize = r.trim().parse().map_err(|_| bad())?;
        if cols < 2 || rows < 2 {
            return Err(format!("{s:?}: a board needs at least 2 × 2 inner corners"));
        }
        Ok(Self { cols, rows })
    }
}
