//! Dark regions of an image and the shapes of point sets, for the targets' detectors
//! (`circles`, `aruco`): the regions below a threshold as runs of each row joined by
//! union-find (one comparison per pixel), each with its pixel count, moments and
//! bounding box; a point set's convex hull and the largest quadrilateral on it.

use nalgebra::Vector2;

use crate::imgproc::ImageView;

/// A dark region: its label, whether it touches the image's edge, pixel count, sums
/// of x, y, x², y², xy and its bounding box.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Blob {
    pub(super) label: u32,
    /// Whether a pixel of it lies on the image's edge.
    pub(super) edge: bool,
    pub(super) area: f64,
    pub(super) sums: [f64; 5],
    pub(super) min: (usize, usize),
    pub(super) max: (usize, usize),
}

impl Blob {
    pub(super) fn centroid(&self) -> Vector2<f64> {
        Vector2::new(self.sums[0], self.sums[1]) / self.area
    }

    /// Second moments about the centroid (px², each pixel a unit square).
    pub(super) fn moments(&self) -> nalgebra::Matrix2<f64> {
        let c = self.centroid();
        let sxx = self.sums[2] / self.area - c.x * c.x + 1.0 / 12.0;
        let syy = self.sums[3] / self.area - c.y * c.y + 1.0 / 12.0;
        let sxy = self.sums[4] / self.area - c.x * c.y;
        nalgebra::Matrix2::new(sxx, sxy, sxy, syy)
    }

    /// Area over that of the ellipse of the same second moments (1 for an ellipse).
    pub(super) fn ellipse_fill(&self) -> f64 {
        let det = self.moments().determinant();
        self.area / (4.0 * std::f64::consts::PI * det.max(1e-12).sqrt())
    }

    /// Whether the region is an ellipse to within its pixels: its area within
    /// 0.01 + 0.6 / √area (at most 0.15) of that of the ellipse of its second moments.
    /// Clean rendered dots keep within half of that at every size (at 60°: 0.0065 at
    /// most above 250 px², 0.039 at 60–120 px²), real photos' dots within 0.006
    /// (BoofCV's Sony circle grid); a dot merged with a speck of a third its size falls
    /// outside (0.91 at 460 px²), as does a piece of a clipboard's edge (0.915 at 448).
    pub(super) fn is_elliptic(&self) -> bool {
        let tolerance = (0.01 + 0.6 / self.area.sqrt()).min(0.15);
        (self.ellipse_fill() - 1.0).abs() <= tolerance
    }
}

/// No region: a pixel at or above the threshold.
pub(super) const NO_REGION: u32 = u32::MAX;

/// A run of dark pixels in row `y`, columns `x0..x1`, and its region.
#[derive(Debug, Clone, Copy)]
struct Run {
    y: usize,
    x0: usize,
    x1: usize,
    region: u32,
}

/// The image's dark pixels as runs, row by row (`row_start[y]..row_start[y + 1]`).
pub(super) struct DarkRuns {
    runs: Vec<Run>,
    row_start: Vec<usize>,
}

impl DarkRuns {
    /// The regions of the pixels of the window `x0..=x1` × `y0..=y1`, row-major.
    pub(super) fn window(&self, (x0, y0): (usize, usize), (x1, y1): (usize, usize)) -> Vec<u32> {
        let w = x1 - x0 + 1;
        let mut labels = vec![NO_REGION; w * (y1 - y0 + 1)];
        for y in y0..=y1 {
            for run in &self.runs[self.row_start[y]..self.row_start[y + 1]] {
                for x in run.x0.max(x0)..run.x1.min(x1 + 1) {
                    labels[(y - y0) * w + x - x0] = run.region;
                }
            }
        }
        labels
    }
}

impl DarkRuns {
    /// The outline of region `blob` as the outer corners of its runs' end pixels (px,
    /// pixel centres at integers): its convex hull is the region's.
    pub(super) fn outline(&self, blob: &Blob) -> Vec<Vector2<f64>> {
        let mut points = Vec::new();
        for y in blob.min.1..=blob.max.1 {
            for run in &self.runs[self.row_start[y]..self.row_start[y + 1]] {
                if run.region != blob.label {
                    continue;
                }
                let (left, right) = (run.x0 as f64 - 0.5, run.x1 as f64 - 0.5);
                let (top, bottom) = (y as f64 - 0.5, y as f64 + 0.5);
                points.extend([
                    Vector2::new(left, top),
                    Vector2::new(left, bottom),
                    Vector2::new(right, top),
                    Vector2::new(right, bottom),
                ]);
            }
        }
        points
    }
}

/// The root of run `k` in the union-find `parent`, the path halved on the way.
fn root(parent: &mut [u32], mut k: u32) -> u32 {
    while parent[k as usize] != k {
        parent[k as usize] = parent[parent[k as usize] as usize];
        k = parent[k as usize];
    }
    k
}

/// The 4-connected regions darker than `threshold` that touch no image edge, and
/// every dark pixel as runs labelled with their region (an index into the regions,
/// edge-touching ones counted, so that their pixels are known as taken). Runs and
/// their union-find keep the cost to one comparison per pixel.
pub(super) fn dark_regions(img: &ImageView, threshold: f32) -> (Vec<Blob>, DarkRuns) {
    let (w, h) = (img.width(), img.height());
    let mut runs = Vec::new();
    let mut row_start = Vec::with_capacity(h + 1);
    let mut parent: Vec<u32> = Vec::new();
    for y in 0..h {
        row_start.push(runs.len());
        let row = img.row(y);
        let mut x = 0;
        while x < w {
            if row[x] >= threshold {
                x += 1;
                continue;
            }
            let x0 = x;
            while x < w && row[x] < threshold {
                x += 1;
            }
            let k = runs.len() as u32;
            runs.push(Run {
                y,
                x0,
                x1: x,
                region: NO_REGION,
            });
            parent.push(k);
        }
        // Join the runs that touch one of the row above (they share a column).
        if y > 0 {
            let (above, here) = (row_start[y - 1]..row_start[y], row_start[y]..runs.len());
            let mut a = above.start;
            for b in here {
                while a < above.end && runs[a].x1 <= runs[b].x0 {
                    a += 1;
                }
                let mut k = a;
                while k < above.end && runs[k].x0 < runs[b].x1 {
                    let (ra, rb) = (root(&mut parent, k as u32), root(&mut parent, b as u32));
                    if ra != rb {
                        parent[ra.max(rb) as usize] = ra.min(rb);
                    }
                    k += 1;
                }
            }
        }
    }
    row_start.push(runs.len());
    let mut region_of_root = vec![NO_REGION; runs.len()];
    let mut blobs: Vec<Blob> = Vec::new();
    for (k, run) in runs.iter_mut().enumerate() {
        let r = root(&mut parent, k as u32) as usize;
        if region_of_root[r] == NO_REGION {
            region_of_root[r] = blobs.len() as u32;
            blobs.push(Blob {
                label: blobs.len() as u32,
                min: (run.x0, run.y),
                max: (run.x1 - 1, run.y),
                ..Blob::default()
            });
        }
        let region = region_of_root[r];
        run.region = region;
        let b = &mut blobs[region as usize];
        let (n, y) = ((run.x1 - run.x0) as f64, run.y as f64);
        // Σx and Σx² over x0..x1 in closed form.
        let (first, last) = (run.x0 as f64, (run.x1 - 1) as f64);
        let sum_x = n * (first + last) / 2.0;
        let squares = |k: f64| k * (k + 1.0) * (2.0 * k + 1.0) / 6.0;
        let sum_xx = squares(last) - squares(first - 1.0);
        b.area += n;
        b.sums[0] += sum_x;
        b.sums[1] += n * y;
        b.sums[2] += sum_xx;
        b.sums[3] += n * y * y;
        b.sums[4] += y * sum_x;
        b.min = (b.min.0.min(run.x0), b.min.1.min(run.y));
        b.max = (b.max.0.max(run.x1 - 1), b.max.1.max(run.y));
        b.edge |= run.x0 == 0 || run.x1 == w || run.y == 0 || run.y + 1 == h;
    }
    blobs.retain(|b| !b.edge);
    (blobs, DarkRuns { runs, row_start })
}

/// The indices of the convex hull's vertices, counter-clockwise (Andrew's chain).
pub(super) fn convex_hull(points: &[Vector2<f64>]) -> Vec<usize> {
    let mut idx: Vec<usize> = (0..points.len()).collect();
    idx.sort_by(|&a, &b| {
        (points[a].x, points[a].y)
            .partial_cmp(&(points[b].x, points[b].y))
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    let cross = |o: usize, a: usize, b: usize| {
        let (oa, ob) = (points[a] - points[o], points[b] - points[o]);
        oa.x * ob.y - oa.y * ob.x
    };
    let mut hull: Vec<usize> = Vec::with_capacity(2 * idx.len());
    for pass in 0..2 {
        let start = hull.len();
        let order: Box<dyn Iterator<Item = &usize>> = if pass == 0 {
            Box::new(idx.iter())
        } else {
            Box::new(idx.iter().rev())
        };
        for &p in order {
            while hull.len() >= start + 2
                && cross(hull[hull.len() - 2], hull[hull.len() - 1], p) <= 0.0
            {
                hull.pop();
            }
            hull.push(p);
        }
        hull.pop();
    }
    hull
}

/// The four hull vertices spanning the largest quadrilateral, in hull order.
pub(super) fn largest_quadrilateral(points: &[Vector2<f64>], hull: &[usize]) -> Option<[usize; 4]> {
    let n = hull.len();
    if n < 4 {
        return None;
    }
    let area = |q: [usize; 4]| {
        let p: Vec<Vector2<f64>> = q.iter().map(|&k| points[k]).collect();
        let twice: f64 = (0..4)
            .map(|i| {
                let (a, b) = (p[i], p[(i + 1) % 4]);
                a.x * b.y - a.y * b.x
            })
            .sum();
        twice.abs() / 2.0
    };
    let mut best = (0.0, [0; 4]);
    for a in 0..n {
        for b in a + 1..n {
            for c in b + 1..n {
                for d in c + 1..n {
                    let q = [hull[a], hull[b], hull[c], hull[d]];
                    let s = area(q);
                    if s > best.0 {
                        best = (s, q);
                    }
                }
            }
        }
    }
    (best.0 > 0.0).then_some(best.1)
}

/// `hull` (indices into `points`, in turning order) reduced to `keep` vertices by
/// dropping, one at a time, the vertex whose triangle with its neighbours is the
/// smallest: the staircase of a digitised edge goes first, true corners last.
pub(super) fn simplified_hull(points: &[Vector2<f64>], hull: &[usize], keep: usize) -> Vec<usize> {
    let mut kept = hull.to_vec();
    let triangle = |kept: &[usize], i: usize| {
        let n = kept.len();
        let (a, b, c) = (
            points[kept[(i + n - 1) % n]],
            points[kept[i]],
            points[kept[(i + 1) % n]],
        );
        ((b - a).x * (c - a).y - (b - a).y * (c - a).x).abs()
    };
    while kept.len() > keep.max(3) {
        let smallest = (0..kept.len())
            .min_by(|&i, &j| triangle(&kept, i).total_cmp(&triangle(&kept, j)))
            .unwrap_or(0);
        kept.remove(smallest);
    }
    kept
}
