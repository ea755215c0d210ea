//! Chessboard detection by inner-corner count, written here because no crate on
//! crates.io covered the three steps with the accuracy asked for (OpenCV's
//! `findChessboardCornersSB` level):
//!
//! 1. **Saddle points.** The image is blurred (σ = `blur_px`) and every pixel's Hessian
//!    gives the saddle response `I_xy² − I_xx·I_yy`, positive only where two edges
//!    cross; local maxima above a fraction of the strongest are the candidates.
//! 2. **Sub-pixel saddle.** Around each candidate a quadratic surface is fitted by least
//!    squares to the blurred image sampled on a window centred on the current
//!    estimate, and the estimate moves to the surface's saddle, until it stops (the
//!    polynomial fit of the ROCHADE method, Placht et al. 2014). An X-junction is point
//!    symmetric about its centre, so the fit's odd terms vanish exactly there: the fixed
//!    point is unbiased whatever the window, which therefore grows with the square
//!    size to average the noise. The quadratic's zero set gives the two edge directions.
//! 3. **Grid.** From a seed whose four neighbours lie along its edge directions, the
//!    lattice grows by extrapolating each row and column and taking the nearest
//!    candidate whose own edges point back along the connection. A board is reported
//!    only when the lattice is exactly `cols × rows` (either way round), complete and
//!    regular; otherwise the image has no board (never a wrong board).
//!
//! Ordering: row-major, `corners[r·cols + c]`, columns along the `cols` direction; the
//! column axis × row axis points into the image (a right-handed board seen from its
//! front), and the square outside corner 0 is the dark one — so that every view, and
//! both cameras of a pair, label the same physical corner alike.
//! Pixels in the convention of [`crate::imgproc`].

use std::collections::{HashMap, VecDeque};

use nalgebra::{Matrix2, Vector2};

use crate::imgproc::{GrayImage, ImageView, filter::gaussian_blur, sample::bilinear};

pub use super::board::{Board, BoardKind, BoardSize, CharucoMarkers};

/// Inner corners of a chessboard: `cols` along its long side, `rows` along the other.
/// Settings of the detector.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChessboardOptions {
    /// Blur before the saddle response and the sub-pixel fit (px).
    pub blur_px: f64,
    /// Candidates respond at least this fraction of the strongest.
    pub min_response: f64,
    /// Most candidates kept (strongest first).
    pub max_candidates: usize,
    /// Largest angle between a lattice step and the edges of the corners it joins (rad).
    pub max_angle_rad: f64,
}

impl Default for ChessboardOptions {
    fn default() -> Self {
        Self {
            blur_px: 1.5,
            min_response: 0.03,
            max_candidates: 400,
            max_angle_rad: 0.55,
        }
    }
}

/// A detected board.
#[derive(Debug, Clone, PartialEq)]
pub struct Chessboard {
    /// Its size.
    pub size: BoardSize,
    /// Inner corners (px), row-major: `corners[r·cols + c]`.
    pub corners: Vec<Vector2<f64>>,
    /// Median distance between neighbouring corners (px).
    pub spacing_px: f64,
}

/// A saddle point with its edge directions.
#[derive(Debug, Clone, Copy)]
struct Saddle {
    p: Vector2<f64>,
    /// Unit directions of the two edges through it.
    edges: [Vector2<f64>; 2],
}

/// Finds a `size` chessboard in `image`; None when there is no complete board of that
/// size.
pub fn detect_chessboard(
    image: &ImageView,
    size: BoardSize,
    options: &ChessboardOptions,
) -> Option<Chessboard> {
    let owned = image.to_image();
    // One blur serves both: the saddle fit is unbiased under any symmetric blur, and
    // σ = 1.5 px averages the noise best of 0.7, 1.0 and 1.5 px on rendered boards.
    let fine = gaussian_blur(&owned, options.blur_px);
    let candidates = saddle_candidates(&fine, options);
    // One least-squares fit per window size, shared by every corner.
    let fits: Vec<QuadraticFit> = (MIN_FIT_RADIUS..=MAX_FIT_RADIUS)
        .map(QuadraticFit::new)
        .collect();
    let saddles: Vec<Saddle> = candidates
        .iter()
        .filter_map(|&p| refine_saddle(&fine.view(), p, &fits[0]))
        .collect();
    let saddles = dedupe(saddles, 2.0);
    let lattice = grow_lattice(&saddles, size, options)?;
    let mut board = order(&lattice, size, &fine)?;
    // Final sub-pixel fit with a window that grows with the squares around each
    // corner (smaller where the first does not converge).
    let near = neighbour_distances(&board);
    for (c, d) in board.corners.iter_mut().zip(near) {
        let widest = ((0.3 * d).round() as usize).clamp(MIN_FIT_RADIUS, MAX_FIT_RADIUS);
        *c = (MIN_FIT_RADIUS..=widest)
            .rev()
            .find_map(|r| refine_saddle_lit(&fine.view(), *c, &fits[r - MIN_FIT_RADIUS]))?;
    }
    Some(board)
}

/// The saddle fits of every window size, made once and used for many corners.
pub(super) struct CornerRefiner {
    fits: Vec<QuadraticFit>,
}

impl CornerRefiner {
    pub(super) fn new() -> Self {
        Self {
            fits: (MIN_FIT_RADIUS..=MAX_FIT_RADIUS)
                .map(QuadraticFit::new)
                .collect(),
        }
    }

    /// The saddle near `guess` (px) in the blurred image `fine`: the detector's fit,
    /// then its final fit with a window of half-width `widest` px (3 to 9; smaller
    /// where that does not converge); None when no saddle is there.
    pub(super) fn refine(
        &self,
        fine: &ImageView,
        guess: Vector2<f64>,
        widest: usize,
    ) -> Option<Vector2<f64>> {
        let start = refine_saddle(fine, guess, &self.fits[0])?.p;
        let widest = widest.clamp(MIN_FIT_RADIUS, MAX_FIT_RADIUS);
        (MIN_FIT_RADIUS..=widest)
            .rev()
            .find_map(|r| refine_saddle_lit(fine, start, &self.fits[r - MIN_FIT_RADIUS]))
    }
}

/// Each corner's distance to its nearest neighbour on the board (px).
fn neighbour_distances(board: &Chessboard) -> Vec<f64> {
    let BoardSize { cols, rows } = board.size;
    let at = |c: usize, r: usize| board.corners[r * cols + c];
    (0..rows)
        .flat_map(|r| (0..cols).map(move |c| (c, r)))
        .map(|(c, r)| {
            let p = at(c, r);
            [(-1i64, 0i64), (1, 0), (0, -1), (0, 1)]
                .iter()
                .filter_map(|&(dc, dr)| {
                    let (nc, nr) = (c as i64 + dc, r as i64 + dr);
                    ((0..cols as i64).contains(&nc) && (0..rows as i64).contains(&nr))
                        .then(|| (at(nc as usize, nr as usize) - p).norm())
                })
                .fold(f64::MAX, f64::min)
        })
        .collect()
}

/// Local maxima of the saddle response, strongest first.
fn saddle_candidates(img: &GrayImage, options: &ChessboardOptions) -> Vec<Vector2<f64>> {
    let (w, h) = (img.width(), img.height());
    if w < 8 || h < 8 {
        return Vec::new();
    }
    let mut response = vec![0.0f32; w * h];
    let mut strongest = 0.0f32;
    for y in 1..h - 1 {
        let (up, row, down) = (
            img.view().row(y - 1),
            img.view().row(y),
            img.view().row(y + 1),
        );
        for x in 1..w - 1 {
            let ixx = row[x + 1] + row[x - 1] - 2.0 * row[x];
            let iyy = down[x] + up[x] - 2.0 * row[x];
            let ixy = 0.25 * (down[x + 1] - down[x - 1] - up[x + 1] + up[x - 1]);
            let s = ixy * ixy - ixx * iyy;
            response[y * w + x] = s;
            strongest = strongest.max(s);
        }
    }
    let threshold = strongest * options.min_response as f32;
    let mut peaks = Vec::new();
    const R: usize = 3;
    for y in R..h - R {
        for x in R..w - R {
            let s = response[y * w + x];
            if s <= threshold || s <= 0.0 {
                continue;
            }
            let mut is_max = true;
            'window: for yy in y - R..=y + R {
                for xx in x - R..=x + R {
                    let t = response[yy * w + xx];
                    // Ties go to the first in scan order.
                    if t > s || (t == s && (yy, xx) < (y, x)) {
                        is_max = false;
                        break 'window;
                    }
                }
            }
            if is_max {
                peaks.push((s, Vector2::new(x as f64, y as f64)));
            }
        }
    }
    peaks.sort_by(|a, b| b.0.total_cmp(&a.0));
    peaks.truncate(options.max_candidates);
    peaks.into_iter().map(|(_, p)| p).collect()
}

/// Half-width of the saddle fit's window while detecting, and the smallest (px).
const MIN_FIT_RADIUS: usize = 3;
/// Largest half-width of the saddle fit's window (px).
const MAX_FIT_RADIUS: usize = 9;

/// Most steps of the saddle fit (a real corner converges in 2 to 4).
const MAX_ITERATIONS: usize = 8;

/// The saddle of the quadratic fitted on a (2r + 1)² window centred on the estimate,
/// iterated to its fixed point; None when the surface is no saddle or the point runs
/// away (more than r px) or leaves the image.
fn refine_saddle(img: &ImageView, start: Vector2<f64>, fit: &QuadraticFit) -> Option<Saddle> {
    let r = fit.radius;
    let mut c = start;
    let mut values = vec![0.0f64; fit.offsets.len()];
    for _ in 0..MAX_ITERATIONS {
        for (v, (dx, dy)) in values.iter_mut().zip(&fit.offsets) {
            *v = bilinear(img, c.x + dx, c.y + dy)? as f64;
        }
        let [a, b, cc, d, e] = fit.coefficients(&values);
        // f = a x² + b xy + c y² + d x + e y + g; ∇f = 0.
        let hessian = Matrix2::new(2.0 * a, b, b, 2.0 * cc);
        let det = hessian.determinant();
        if !(det < 0.0) {
            return None;
        }
        let step = -hessian.try_inverse()? * Vector2::new(d, e);
        c += step.map(|s| s.clamp(-1.0, 1.0));
        if (c - start).norm() > r as f64 {
            return None;
        }
        if step.norm() < 1e-3 {
            return Some(Saddle {
                p: c,
                edges: edge_directions(a, b, cc)?,
            });
        }
    }
    None
}

/// The final sub-pixel position: the saddle fit with two more terms, x·s and y·s, where
/// s = ±1 is the sector of the fitted saddle each sample lies in. A brightness that
/// changes across the window (uneven light) multiplies the pattern by 1 + g·p, whose
/// odd part g·p·s would otherwise pull the linear terms, and so the saddle, aside;
/// with it the fixed point stays at the corner. Without a gradient the two terms
/// vanish and this is [`refine_saddle`]'s fixed point.
fn refine_saddle_lit(
    img: &ImageView,
    start: Vector2<f64>,
    fit: &QuadraticFit,
) -> Option<Vector2<f64>> {
    use nalgebra::{SMatrix, SVector};
    let r = fit.radius;
    let mut c = start;
    let mut values = vec![0.0f64; fit.offsets.len()];
    for _ in 0..MAX_ITERATIONS {
        for (v, (dx, dy)) in values.iter_mut().zip(&fit.offsets) {
            *v = bilinear(img, c.x + dx, c.y + dy)? as f64;
        }
        let [a0, b0, c0, _, _] = fit.coefficients(&values);
        // The 6 × 6 block of the normal matrix is the window's; only the two new
        // columns and the right-hand side depend on the samples.
        let mut normal = SMatrix::<f64, 8, 8>::zeros();
        normal.fixed_view_mut::<6, 6>(0, 0).copy_from(&fit.gram);
        let mut rhs = SVector::<f64, 8>::zeros();
        for ((x, y), v) in fit.offsets.iter().zip(&values) {
            let q = a0 * x * x + b0 * x * y + c0 * y * y;
            let s = if q > 0.0 {
                1.0
            } else if q < 0.0 {
                -1.0
            } else {
                0.0
            };
            let basis = [x * x, x * y, y * y, *x, *y, 1.0];
            let (xs, ys) = (x * s, y * s);
            for k in 0..6 {
                normal[(k, 6)] += basis[k] * xs;
                normal[(k, 7)] += basis[k] * ys;
                rhs[k] += basis[k] * v;
            }
            normal[(6, 6)] += xs * xs;
            normal[(6, 7)] += xs * ys;
            normal[(7, 7)] += ys * ys;
            rhs[6] += xs * v;
            rhs[7] += ys * v;
        }
        for k in 0..6 {
            normal[(6, k)] = normal[(k, 6)];
            normal[(7, k)] = normal[(k, 7)];
        }
        normal[(7, 6)] = normal[(6, 7)];
        let k = normal.cholesky()?.solve(&rhs);
        let hessian = Matrix2::new(2.0 * k[0], k[1], k[1], 2.0 * k[2]);
        if !(hessian.determinant() < 0.0) {
            return None;
        }
        let step = -hessian.try_inverse()? * Vector2::new(k[3], k[4]);
        c += step.map(|s| s.clamp(-1.0, 1.0));
        if (c - start).norm() > r as f64 {
            return None;
        }
        if step.norm() < 1e-3 {
            return Some(c);
        }
    }
    None
}

/// The two directions t where a·tx² + b·tx·ty + c·ty² = 0 (the edges of the saddle).
fn edge_directions(a: f64, b: f64, c: f64) -> Option<[Vector2<f64>; 2]> {
    let disc = b * b - 4.0 * a * c;
    if !(disc > 0.0) {
        return None;
    }
    let root = disc.sqrt();
    let dirs = if a.abs() >= c.abs() {
        // a tx² + b tx + c = 0 with ty = 1.
        [(-b + root) / (2.0 * a), (-b - root) / (2.0 * a)].map(|tx| Vector2::new(tx, 1.0))
    } else {
        // c ty² + b ty + a = 0 with tx = 1.
        [(-b + root) / (2.0 * c), (-b - root) / (2.0 * c)].map(|ty| Vector2::new(1.0, ty))
    };
    Some(dirs.map(|d| d.normalize()))
}

/// Least-squares fit of a x² + b xy + c y² + d x + e y + g on a square window, by
/// a pseudo-inverse computed once per window size.
struct QuadraticFit {
    radius: usize,
    offsets: Vec<(f64, f64)>,
    /// Rows: a, b, c, d, e (g is not needed).
    pinv: Vec<[f64; 5]>,
    /// DᵀD of the six basis functions x², xy, y², x, y, 1 over the window.
    gram: nalgebra::SMatrix<f64, 6, 6>,
}

impl QuadraticFit {
    fn new(radius: usize) -> Self {
        let r = radius as i64;
        let offsets: Vec<(f64, f64)> = (-r..=r)
            .flat_map(|y| (-r..=r).map(move |x| (x as f64, y as f64)))
            .collect();
        let design = nalgebra::DMatrix::from_fn(offsets.len(), 6, |i, k| {
            let (x, y) = offsets[i];
            [x * x, x * y, y * y, x, y, 1.0][k]
        });
        let gram_d = design.transpose() * &design;
        let gram = nalgebra::SMatrix::<f64, 6, 6>::from_fn(|i, j| gram_d[(i, j)]);
        let pinv = gram_d
            .try_inverse()
            .expect("the quadratic design of a square window is full rank")
            * design.transpose();
        let pinv = (0..offsets.len())
            .map(|i| std::array::from_fn(|k| pinv[(k, i)]))
            .collect();
        Self {
            radius,
            offsets,
            pinv,
            gram,
        }
    }

    fn coefficients(&self, values: &[f64]) -> [f64; 5] {
        let mut out = [0.0; 5];
        for (v, row) in values.iter().zip(&self.pinv) {
            for k in 0..5 {
                out[k] += row[k] * v;
            }
        }
        out
    }
}

/// Keeps one saddle of each cluster closer than `min_px`.
fn dedupe(saddles: Vec<Saddle>, min_px: f64) -> Vec<Saddle> {
    let mut kept: Vec<Saddle> = Vec::with_capacity(saddles.len());
    for s in saddles {
        if kept.iter().all(|k| (k.p - s.p).norm() >= min_px) {
            kept.push(s);
        }
    }
    kept
}

/// Lattice coordinates → saddle index.
type Lattice = HashMap<(i32, i32), usize>;

/// The lattice of a complete `size` board, with the saddles it holds; tries the
/// strongest candidates as seeds.
fn grow_lattice(
    saddles: &[Saddle],
    size: BoardSize,
    options: &ChessboardOptions,
) -> Option<(Lattice, Vec<Saddle>)> {
    if saddles.len() < size.corners() {
        return None;
    }
    for seed in 0..saddles.len().min(40) {
        let Some(lattice) = grow_from(saddles, seed, options) else {
            continue;
        };
        if let Some(board) = complete_board(&lattice, size) {
            return Some((board, saddles.to_vec()));
        }
    }
    None
}

/// The one complete `size` rectangle of the lattice (either way round), shifted to
/// start at (0, 0). Stray junctions on the board's rim may add partial rows; a second
/// complete placement means a larger board, and no board of this size.
fn complete_board(lattice: &Lattice, size: BoardSize) -> Option<Lattice> {
    if lattice.len() < size.corners() {
        return None;
    }
    let (i0, i1) = span(lattice, |k| k.0);
    let (j0, j1) = span(lattice, |k| k.1);
    let mut found = None;
    for (ni, nj) in [(size.cols, size.rows), (size.rows, size.cols)] {
        let (ni, nj) = (ni as i32, nj as i32);
        for a in i0..=i1 - ni + 1 {
            for b in j0..=j1 - nj + 1 {
                let complete =
                    (a..a + ni).all(|i| (b..b + nj).all(|j| lattice.contains_key(&(i, j))));
                if complete {
                    if found.is_some() {
                        return None;
                    }
                    found = Some((a, b, ni, nj));
                }
            }
        }
        if size.cols == size.rows {
            break;
        }
    }
    let (a, b, ni, nj) = found?;
    Some(
        lattice
            .iter()
            .filter(|((i, j), _)| (a..a + ni).contains(i) && (b..b + nj).contains(j))
            .map(|(&(i, j), &s)| ((i - a, j - b), s))
            .collect(),
    )
}

fn span(lattice: &Lattice, f: impl Fn(&(i32, i32)) -> i32) -> (i32, i32) {
    lattice
        .keys()
        .map(&f)
        .fold((i32::MAX, i32::MIN), |(lo, hi), v| (lo.min(v), hi.max(v)))
}

/// Whether `d` lies along one of the saddle's edges within `max_angle`.
fn along_edge(s: &Saddle, d: Vector2<f64>, max_angle: f64) -> bool {
    let n = d.norm();
    n > 0.0
        && s.edges
            .iter()
            .any(|e| (e.dot(&d) / n).abs() >= max_angle.cos())
}

/// The nearest unused saddle to `predicted` within `radius`, joined to `from` along
/// both their edges.
fn nearest(
    saddles: &[Saddle],
    used: &[bool],
    from: usize,
    predicted: Vector2<f64>,
    radius: f64,
    max_angle: f64,
) -> Option<usize> {
    let mut best: Option<(f64, usize)> = None;
    for (k, s) in saddles.iter().enumerate() {
        if used[k] {
            continue;
        }
        let d = (s.p - predicted).norm();
        if d > radius || best.is_some_and(|(b, _)| b <= d) {
            continue;
        }
        let step = s.p - saddles[from].p;
        if along_edge(&saddles[from], step, max_angle) && along_edge(s, step, max_angle) {
            best = Some((d, k));
        }
    }
    best.map(|(_, k)| k)
}

/// Grows a lattice from one seed: its four neighbours along its edges, then every
/// row and column extrapolated outwards.
fn grow_from(saddles: &[Saddle], seed: usize, options: &ChessboardOptions) -> Option<Lattice> {
    let s = &saddles[seed];
    let max_angle = options.max_angle_rad;
    // The nearest saddle along each of the four edge directions.
    let mut steps = [Vector2::zeros(); 4];
    for (n, dir) in [s.edges[0], -s.edges[0], s.edges[1], -s.edges[1]]
        .iter()
        .enumerate()
    {
        let k = saddles
            .iter()
            .enumerate()
            .filter(|(k, q)| {
                let d = q.p - s.p;
                *k != seed
                    && d.norm() > 3.0
                    && d.dot(dir) / d.norm() >= max_angle.cos()
                    && along_edge(q, d, max_angle)
            })
            .min_by(|a, b| (a.1.p - s.p).norm().total_cmp(&(b.1.p - s.p).norm()))?
            .0;
        steps[n] = saddles[k].p - s.p;
    }
    for pair in [(0, 1), (2, 3)] {
        let (a, b) = (steps[pair.0].norm(), steps[pair.1].norm());
        if !(a / b).is_finite() || a / b > 2.0 || b / a > 2.0 {
            return None;
        }
    }
    let mut lattice = Lattice::new();
    let mut used = vec![false; saddles.len()];
    lattice.insert((0, 0), seed);
    used[seed] = true;
    let mut queue = VecDeque::from([(0i32, 0i32)]);
    // Lattice unit steps in the image, per direction, from the seed's neighbours.
    let unit = [(1, 0), (-1, 0), (0, 1), (0, -1)];
    while let Some((i, j)) = queue.pop_front() {
        let here = lattice[&(i, j)];
        let p = saddles[here].p;
        for (n, (di, dj)) in unit.iter().enumerate() {
            let next = (i + di, j + dj);
            if lattice.contains_key(&next) {
                continue;
            }
            let back = (i - di, j - dj);
            // Extrapolate along the row or column; else step as the seed did.
            let step = match lattice.get(&back) {
                Some(&b) => p - saddles[b].p,
                None => local_step(&lattice, saddles, (i, j), (*di, *dj)).unwrap_or(steps[n]),
            };
            let predicted = p + step;
            let radius = 0.35 * step.norm();
            if let Some(k) = nearest(saddles, &used, here, predicted, radius, max_angle) {
                lattice.insert(next, k);
                used[k] = true;
                queue.push_back(next);
            }
        }
    }
    regular(&lattice, saddles).then_some(lattice)
}

/// The step from node `at` towards `(di, dj)` seen at a neighbour in the other
/// direction of the lattice (a parallel row or column).
fn local_step(
    lattice: &Lattice,
    saddles: &[Saddle],
    (i, j): (i32, i32),
    (di, dj): (i32, i32),
) -> Option<Vector2<f64>> {
    for (si, sj) in [(dj, di), (-dj, -di)] {
        let side = (i + si, j + sj);
        if let (Some(&a), Some(&b)) = (lattice.get(&side), lattice.get(&(side.0 + di, side.1 + dj)))
        {
            return Some(saddles[b].p - saddles[a].p);
        }
    }
    None
}

/// Every interior node lies near the middle of its neighbours along both axes: no
/// step of the lattice jumped a row.
fn regular(lattice: &Lattice, saddles: &[Saddle]) -> bool {
    for (&(i, j), &k) in lattice {
        for (di, dj) in [(1, 0), (0, 1)] {
            let (Some(&a), Some(&b)) = (
                lattice.get(&(i - di, j - dj)),
                lattice.get(&(i + di, j + dj)),
            ) else {
                continue;
            };
            let (pa, pb, p) = (saddles[a].p, saddles[b].p, saddles[k].p);
            let second = (pa + pb - 2.0 * p).norm();
            if second > 0.25 * (pb - pa).norm() {
                return false;
            }
        }
    }
    true
}

/// The corners in the board's order (see the module doc).
fn order(
    (lattice, saddles): &(Lattice, Vec<Saddle>),
    size: BoardSize,
    img: &GrayImage,
) -> Option<Chessboard> {
    let (ni, _) = {
        let (_, i1) = span(lattice, |k| k.0);
        let (_, j1) = span(lattice, |k| k.1);
        ((i1 + 1) as usize, (j1 + 1) as usize)
    };
    let at = |i: i32, j: i32| lattice.get(&(i, j)).map(|&k| saddles[k].p);
    // Columns run along the lattice axis with `cols` corners.
    let cols_along_i = ni == size.cols;
    let mut grid: Vec<Vector2<f64>> = Vec::with_capacity(size.corners());
    for r in 0..size.rows as i32 {
        for c in 0..size.cols as i32 {
            grid.push(if cols_along_i { at(c, r)? } else { at(r, c)? });
        }
    }
    let (cols, rows) = (size.cols, size.rows);
    let idx = |c: usize, r: usize| r * cols + c;
    // Right-handed: column axis × row axis > 0 in image coordinates (y down).
    let col_axis = grid[idx(1, 0)] - grid[idx(0, 0)];
    let row_axis = grid[idx(0, 1)] - grid[idx(0, 0)];
    if col_axis.x * row_axis.y - col_axis.y * row_axis.x < 0.0 {
        grid = (0..rows)
            .flat_map(|r| (0..cols).map(move |c| (c, rows - 1 - r)))
            .map(|(c, r)| grid[idx(c, r)])
            .collect();
    }
    // The square outside corner 0 is dark — as is the first square inside, between
    // corners 0, 1, cols and cols + 1 (the same colour, two squares along the
    // diagonal); otherwise turn the board by the first turn that changes that colour
    // (a half turn, or for an odd square board a quarter turn). A symmetric board has
    // none: its labelling stays as the lattice grew (see `BoardSize::labellings`).
    let level = |q: Vector2<f64>| bilinear(&img.view(), q.x, q.y);
    let centre = |c: usize, r: usize| {
        0.25 * (grid[idx(c, r)]
            + grid[idx(c + 1, r)]
            + grid[idx(c, r + 1)]
            + grid[idx(c + 1, r + 1)])
    };
    if level(centre(0, 0))? > level(centre(1, 0))?
        && let Some(turn) = [2, 1, 3]
            .into_iter()
            .filter(|&q| !size.turn_keeps_colours(q))
            .find_map(|q| size.turned(q))
    {
        grid = turn.iter().map(|&k| grid[k]).collect();
    }
    let mut steps: Vec<f64> = (0..rows)
        .flat_map(|r| (1..cols).map(move |c| (c, r)))
        .map(|(c, r)| (grid[idx(c, r)] - grid[idx(c - 1, r)]).norm())
        .collect();
    let mid = steps.len() / 2;
    let spacing_px = *steps.select_nth_unstable_by(mid, f64::total_cmp).1;
    Some(Chessboard {
        size,
        corners: grid,
        spacing_px,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Whether the corners in labelling `order` are the board turned rigidly in its
    /// plane about its centre (no mirror): the same distances to corner 0's neighbours.
    fn is_rotation(size: BoardSize, order: &[usize]) -> bool {
        let points = Board {
            kind: BoardKind::Chessboard,
            size,
            square_mm: 1.0,
        }
        .points_mm();
        let centre = points.iter().sum::<Vector2<f64>>() / points.len() as f64;
        let (a, b) = (points[order[0]] - centre, points[0] - centre);
        // The rotation taking corner 0 to the new corner 0, about the centre.
        let angle = a.y.atan2(a.x) - b.y.atan2(b.x);
        let r = nalgebra::Rotation2::new(angle);
        points
            .iter()
            .zip(order)
            .all(|(p, &k)| (r * (p - centre) + centre - points[k]).norm() < 1e-9)
    }

    #[test]
    fn a_board_has_the_labellings_its_colours_allow() {
        for (cols, rows, count) in [
            (9, 6, 1),
            (12, 8, 2),
            (9, 7, 2),
            (7, 7, 2),
            (8, 8, 4),
            (2, 3, 1),
        ] {
            let size = BoardSize { cols, rows };
            let labellings = size.labellings();
            assert_eq!(labellings.len(), count, "{cols}×{rows}");
            assert_eq!(labellings[0], (0..cols * rows).collect::<Vec<_>>());
            for order in &labellings {
                assert!(is_rotation(size, order), "{cols}×{rows}: {order:?}");
            }
        }
        assert_eq!(BoardSize { cols: 9, rows: 6 }.turned(1), None);
        let square = BoardSize { cols: 3, rows: 3 };
        let quarter = square.turned(1).unwrap();
        assert_eq!(quarter, vec![2, 5, 8, 1, 4, 7, 0, 3, 6]);
        assert!(is_rotation(square, &quarter));
        assert!(is_rotation(square, &square.turned(3).unwrap()));
    }
}
