//! Renders the frames every camera of the synthetic rig would record: a dark beam face
//! on a mid-grey background and bright circular markers, each drawn with its exact
//! projected shape — the circle in its plane mapped through the camera's perspective
//! and lens distortion — anti-aliased by exact area coverage up to a dense
//! supersampling of the edge pixels. Optional blur, illumination gradient, Gaussian and
//! shot noise, spurious bright spots (clutter) and a partly or wholly occluded marker;
//! 8- or 16-bit grey levels.
//!
//! Geometry: each marker is a disc of the nominal diameter in the plane through its
//! true position parallel to the grid plane (world X–Y); the face is the nominal grid's
//! rectangle plus a margin, deflected with the beam: its height z(x) follows the mean
//! height of each marker row, interpolated (and extrapolated) linearly along the beam.
//! Pixels map to plane points through a per-camera table of normalised coordinates at
//! the pixel corners (exact undistortion, computed once) and the plane's homography (or
//! the ray's intersection with the deflected face); inside a pixel the map is
//! interpolated bilinearly, far below 10⁻⁴ px of error for these lenses.

use nalgebra::{Matrix3, Vector2, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use crate::camera::Camera;
use crate::imgproc::filter::gaussian_blur;
use crate::imgproc::{BitDepth, GrayImage};
use crate::rig::Rig;

use super::SynthError;

/// A marker hidden, wholly or in part, over a range of frames.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Occlusion {
    /// The marker.
    pub marker: usize,
    /// First occluded frame.
    pub first_frame: usize,
    /// Number of occluded frames.
    pub frames: usize,
    /// Fraction of the marker's diameter covered, from its +X side (1 = all of it).
    pub fraction: f64,
}

/// How the frames look.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RenderOptions {
    /// Marker diameter (mm); None = the rig's.
    pub marker_diameter_mm: Option<f64>,
    /// Margin of the beam face around the outer markers (mm).
    pub face_margin_mm: f64,
    /// Background, face and marker grey levels on the 8-bit scale (×257 at 16 bits).
    pub levels: [f32; 3],
    /// Subsamples per axis in an edge pixel.
    pub supersampling: usize,
    /// Gaussian blur σ (px); 0 = none.
    pub blur_px: f64,
    /// Illumination change from the left to the right edge, as a fraction.
    pub gradient: f64,
    /// Gaussian noise σ (grey levels of the output depth).
    pub noise: f64,
    /// Shot noise: grey levels per photo-electron (variance = level · gain); 0 = none.
    pub shot_gain: f64,
    /// Output bit depth.
    pub depth: BitDepth,
    /// Spurious bright spots per frame, never touching a marker; every other one
    /// beside a marker, within reach of a tracker's search window.
    pub clutter: usize,
    /// An occluded marker.
    pub occlusion: Option<Occlusion>,
    /// Seed of the noise and clutter.
    pub seed: u64,
}

impl Default for RenderOptions {
    fn default() -> Self {
        Self {
            marker_diameter_mm: None,
            face_margin_mm: 6.0,
            levels: [110.0, 35.0, 225.0],
            supersampling: 16,
            blur_px: 0.0,
            gradient: 0.0,
            noise: 2.0,
            shot_gain: 0.0,
            depth: BitDepth::Eight,
            clutter: 0,
            occlusion: None,
            seed: 1,
        }
    }
}

/// Normalised undistorted coordinates at every pixel corner of one camera.
pub(crate) struct CornerTable {
    pub(crate) width: usize,
    pub(crate) height: usize,
    /// (width + 1) × (height + 1) corners; corner (i, j) is pixel position (i − ½, j − ½).
    normalised: Vec<Vector2<f64>>,
}

impl CornerTable {
    pub(crate) fn new(camera: &Camera, width: usize, height: usize) -> Result<Self, SynthError> {
        let mut normalised = Vec::with_capacity((width + 1) * (height + 1));
        for j in 0..=height {
            for i in 0..=width {
                let px = Vector2::new(i as f64 - 0.5, j as f64 - 0.5);
                let n = camera.intrinsics.normalised_from_pixel(px).map_err(|e| {
                    SynthError::Option {
                        option: "camera",
                        what: format!("cannot undistort pixel ({}, {}): {e}", px.x, px.y),
                    }
                })?;
                normalised.push(n);
            }
        }
        Ok(Self {
            width,
            height,
            normalised,
        })
    }

    pub(crate) fn corner(&self, i: usize, j: usize) -> Vector2<f64> {
        self.normalised[j * (self.width + 1) + i]
    }
}

/// A plane seen by a camera: normalised image coordinates → plane coordinates (mm).
struct PlaneMap {
    inverse: Matrix3<f64>,
}

impl PlaneMap {
    /// The plane through `origin` spanned by world X and Y, seen by `camera`.
    fn xy_plane(camera: &Camera, origin: &Vector3<f64>) -> Option<Self> {
        let r = camera.pose.rotation.matrix();
        let t = camera.pose.transform(origin);
        let h = Matrix3::from_columns(&[r.column(0).into_owned(), r.column(1).into_owned(), t]);
        h.try_inverse().map(|inverse| Self { inverse })
    }

    fn plane_point(&self, n: Vector2<f64>) -> Vector2<f64> {
        let p = self.inverse * Vector3::new(n.x, n.y, 1.0);
        Vector2::new(p.x / p.z, p.y / p.z)
    }
}

/// The fraction of a pixel inside a shape, from the plane points of its corners
/// (top-left, top-right, bottom-right, bottom-left): `whole` says when the corners
/// alone decide (Some(1) inside, Some(0) outside), otherwise s × s subsamples.
fn coverage(
    corners: &[Vector2<f64>; 4],
    whole: impl Fn(&[Vector2<f64>; 4]) -> Option<f32>,
    inside: impl Fn(Vector2<f64>) -> bool,
    s: usize,
) -> f32 {
    if let Some(c) = whole(corners) {
        return c;
    }
    let [tl, tr, br, bl] = *corners;
    let mut count = 0usize;
    for b in 0..s {
        let fy = (b as f64 + 0.5) / s as f64;
        let left = tl + (bl - tl) * fy;
        let right = tr + (br - tr) * fy;
        for a in 0..s {
            let fx = (a as f64 + 0.5) / s as f64;
            if inside(left + (right - left) * fx) {
                count += 1;
            }
        }
    }
    count as f32 / (s * s) as f32
}

/// Whole-pixel decision for a disc of radius r at the plane origin.
fn disc_whole(r: f64) -> impl Fn(&[Vector2<f64>; 4]) -> Option<f32> {
    move |c| {
        if c.iter().all(|p| p.norm_squared() <= r * r) {
            return Some(1.0);
        }
        let far = (0..4).all(|k| segment_distance(c[k], c[(k + 1) % 4]) > r);
        (far && !contains_origin(c)).then_some(0.0)
    }
}

/// Distance from the origin to the segment a–b.
fn segment_distance(a: Vector2<f64>, b: Vector2<f64>) -> f64 {
    let d = b - a;
    let t = if d.norm_squared() > 0.0 {
        (-a.dot(&d) / d.norm_squared()).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (a + d * t).norm()
}

/// Whether the convex quadrilateral holds the origin.
fn contains_origin(c: &[Vector2<f64>; 4]) -> bool {
    let cross = |k: usize| {
        let (a, b) = (c[k], c[(k + 1) % 4]);
        a.x * b.y - a.y * b.x
    };
    let s: Vec<f64> = (0..4).map(cross).collect();
    s.iter().all(|v| *v >= 0.0) || s.iter().all(|v| *v <= 0.0)
}

/// One camera's fixed part: its corner table.
struct CameraLayer {
    camera: Camera,
    table: CornerTable,
}

/// The deflected beam face: height z(x) interpolated linearly through `profile`
/// (x, z) points sorted by x.
struct Face {
    profile: Vec<(f64, f64)>,
}

impl Face {
    fn height(&self, x: f64) -> f64 {
        let p = &self.profile;
        if p.len() == 1 {
            return p[0].1;
        }
        let k = p.partition_point(|q| q.0 < x).clamp(1, p.len() - 1);
        let ((x0, z0), (x1, z1)) = (p[k - 1], p[k]);
        z0 + (z1 - z0) * (x - x0) / (x1 - x0)
    }

    /// Where the ray from `origin` along `dir` meets the face surface: its (x, y).
    fn hit(&self, origin: &Vector3<f64>, dir: &Vector3<f64>) -> Option<Vector2<f64>> {
        if dir.z.abs() < 1e-12 {
            return None;
        }
        // From the profile's mean height: a camera in the plane z = 0 (the world
        // frame a camera's own) would meet a first guess of 0 at its centre.
        let mut z = self.profile.iter().map(|p| p.1).sum::<f64>() / self.profile.len() as f64;
        let mut point = Vector3::zeros();
        for _ in 0..4 {
            let t = (z - origin.z) / dir.z;
            if !(t > 0.0) {
                return None;
            }
            point = origin + dir * t;
            z = self.height(point.x);
        }
        Some(point.xy())
    }
}

/// Renders the frames of a rig with true poses.
pub struct FrameRenderer {
    layers: Vec<CameraLayer>,
    radius_mm: f64,
    options: RenderOptions,
    scale: f32,
    /// Face rectangle (grid x, y, mm).
    face: (Vector2<f64>, Vector2<f64>),
    /// Markers per row of the grid (rows along the beam's x).
    cols: usize,
}

impl FrameRenderer {
    /// Prepares every camera of `true_rig` (poses required).
    pub fn new(true_rig: &Rig, options: RenderOptions) -> Result<Self, SynthError> {
        let bad = |option, what: String| SynthError::Option { option, what };
        let diameter = options
            .marker_diameter_mm
            .or(true_rig.grid.marker_diameter_mm)
            .ok_or_else(|| {
                bad(
                    "marker_diameter_mm",
                    "the rig has no marker diameter".into(),
                )
            })?;
        if !(diameter > 0.0) || options.supersampling == 0 {
            return Err(bad(
                "marker_diameter_mm",
                format!(
                    "diameter {diameter} mm, supersampling {}",
                    options.supersampling
                ),
            ));
        }
        let scale = match options.depth {
            BitDepth::Eight => 1.0,
            BitDepth::Sixteen => 257.0,
        };
        let nominal: Vec<Vector2<f64>> = true_rig
            .grid
            .nominal_mm
            .iter()
            .map(|p| Vector2::new(p[0], p[1]))
            .collect();
        let m = options.face_margin_mm;
        let lo = nominal
            .iter()
            .fold(Vector2::repeat(f64::MAX), |a, p| a.inf(p))
            - Vector2::repeat(m);
        let hi = nominal
            .iter()
            .fold(Vector2::repeat(f64::MIN), |a, p| a.sup(p))
            + Vector2::repeat(m);
        let mut layers = Vec::new();
        for rc in &true_rig.cameras {
            let camera = rc
                .camera()
                .ok_or_else(|| bad("rig", format!("camera {} has no pose", rc.name)))?;
            let (w, h) = (rc.width as usize, rc.height as usize);
            let table = CornerTable::new(&camera, w, h)?;
            layers.push(CameraLayer { camera, table });
        }
        Ok(Self {
            layers,
            radius_mm: diameter / 2.0,
            options,
            scale,
            face: (lo, hi),
            cols: true_rig.grid.cols.max(1),
        })
    }

    /// The fraction of marker `j` occluded in `frame`.
    fn covered(&self, j: usize, frame: usize) -> f64 {
        self.options
            .occlusion
            .filter(|oc| {
                oc.marker == j && (oc.first_frame..oc.first_frame + oc.frames).contains(&frame)
            })
            .map_or(0.0, |oc| oc.fraction.clamp(0.0, 1.0))
    }

    /// Image centre and radius (px) of every marker given.
    fn marker_discs(
        &self,
        layer: &CameraLayer,
        markers: &[Option<Vector3<f64>>],
    ) -> Vec<(Vector2<f64>, f64)> {
        markers
            .iter()
            .flatten()
            .filter_map(|p| {
                let c = layer.camera.project(p).ok()?;
                let rim = layer
                    .camera
                    .project(&(p + Vector3::new(self.radius_mm, 0.0, 0.0)))
                    .ok()?;
                Some((c, (rim - c).norm()))
            })
            .collect()
    }

    /// Number of cameras.
    pub fn cameras(&self) -> usize {
        self.layers.len()
    }

    /// Frame `frame` of camera `camera` with the markers at `markers` (world, mm; None
    /// = not drawn): grey levels of the output depth, rounded and clamped as a file
    /// stores them.
    pub fn render(
        &self,
        camera: usize,
        frame: usize,
        markers: &[Option<Vector3<f64>>],
    ) -> GrayImage {
        let layer = &self.layers[camera];
        let o = &self.options;
        let (w, h) = (layer.table.width, layer.table.height);
        let mut img = self.face_layer(layer, markers);
        let marker_level = o.levels[2] * self.scale;
        for (j, p) in markers.iter().enumerate() {
            let Some(p) = p else { continue };
            let covered = self.covered(j, frame);
            if covered >= 1.0 {
                continue;
            }
            self.draw_marker(layer, p, covered, marker_level, &mut img);
        }
        let mut rng = ChaCha8Rng::seed_from_u64(
            o.seed
                .wrapping_mul(0x9E37_79B9_7F4A_7C15)
                .wrapping_add((camera as u64) << 40 | frame as u64),
        );
        if o.clutter > 0 {
            // A hidden marker's place is free: a spot there is what a tracker must
            // not take for it.
            let visible: Vec<Option<Vector3<f64>>> = markers
                .iter()
                .enumerate()
                .map(|(j, p)| p.filter(|_| self.covered(j, frame) < 1.0))
                .collect();
            let discs = self.marker_discs(layer, &visible);
            for _ in 0..o.clutter {
                let r = 1.5 + 2.5 * rng.random::<f64>();
                if let Some(c) = clutter_position(&mut rng, &discs, r, (w, h)) {
                    draw_spot(&mut img, c, r, marker_level, o.supersampling);
                }
            }
        }
        if o.gradient != 0.0 {
            for y in 0..h {
                for x in 0..w {
                    let g = 1.0 + o.gradient * ((x as f64 + 0.5) / w as f64 - 0.5);
                    img.set(x, y, img.get(x, y) * g as f32);
                }
            }
        }
        if o.blur_px > 0.0 {
            img = gaussian_blur(&img, o.blur_px);
        }
        let gauss = Normal::new(0.0, 1.0).expect("unit normal");
        let max = o.depth.max_level();
        for v in img.data_mut() {
            let shot = if o.shot_gain > 0.0 {
                (*v as f64).max(0.0) * o.shot_gain
            } else {
                0.0
            };
            let sigma = (o.noise * o.noise + shot).sqrt();
            let noisy = *v as f64 + sigma * gauss.sample(&mut rng);
            *v = (noisy.round() as f32).clamp(0.0, max);
        }
        img
    }

    /// The noise-free background and beam face of camera `camera` for the markers at
    /// `markers` (the face deflects with them), without the markers: grey levels of
    /// the output depth.
    pub fn face(&self, camera: usize, markers: &[Option<Vector3<f64>>]) -> GrayImage {
        self.face_layer(&self.layers[camera], markers)
    }

    /// The background with the beam face deflected like the markers' rows.
    fn face_layer(&self, layer: &CameraLayer, markers: &[Option<Vector3<f64>>]) -> GrayImage {
        let o = &self.options;
        let (bg, face_level) = (o.levels[0] * self.scale, o.levels[1] * self.scale);
        let mut profile: Vec<(f64, f64)> = markers
            .chunks(self.cols)
            .filter_map(|row| {
                let seen: Vec<&Vector3<f64>> = row.iter().flatten().collect();
                (!seen.is_empty()).then(|| {
                    let n = seen.len() as f64;
                    (
                        seen.iter().map(|p| p.x).sum::<f64>() / n,
                        seen.iter().map(|p| p.z).sum::<f64>() / n,
                    )
                })
            })
            .collect();
        let (lo, hi) = self.face;
        let table = &layer.table;
        let mut img = GrayImage::filled(table.width, table.height, bg);
        if profile.is_empty() {
            return img;
        }
        profile.sort_by(|a, b| a.0.total_cmp(&b.0));
        let face = Face { profile };
        // Pixel box of the face: its corners at the extreme heights, plus a margin.
        let (zmin, zmax) = face
            .profile
            .iter()
            .fold((f64::MAX, f64::MIN), |a, p| (a.0.min(p.1), a.1.max(p.1)));
        let (mut bmin, mut bmax) = (Vector2::repeat(f64::MAX), Vector2::repeat(f64::MIN));
        for (x, y) in [(lo.x, lo.y), (hi.x, lo.y), (hi.x, hi.y), (lo.x, hi.y)] {
            for z in [zmin - 1.0, zmax + 1.0] {
                match layer.camera.project(&Vector3::new(x, y, z)) {
                    Ok(px) => {
                        bmin = bmin.inf(&px);
                        bmax = bmax.sup(&px);
                    }
                    // The face reaches behind the camera: look at every pixel.
                    Err(_) => {
                        bmin = Vector2::repeat(f64::MIN);
                        bmax = Vector2::repeat(f64::MAX);
                    }
                }
            }
        }
        let (w, h) = (table.width as f64, table.height as f64);
        let x0 = (bmin.x - 3.0).floor().clamp(0.0, w - 1.0) as usize;
        let x1 = (bmax.x + 3.0).ceil().clamp(0.0, w - 1.0) as usize;
        let y0 = (bmin.y - 3.0).floor().clamp(0.0, h - 1.0) as usize;
        let y1 = (bmax.y + 3.0).ceil().clamp(0.0, h - 1.0) as usize;
        let rt = layer.camera.pose.rotation.inverse();
        let origin = layer.camera.pose.centre();
        let hit = |n: Vector2<f64>| face.hit(&origin, &(rt * Vector3::new(n.x, n.y, 1.0)));
        let inside = |p: Vector2<f64>| p.x >= lo.x && p.x <= hi.x && p.y >= lo.y && p.y <= hi.y;
        let whole = |c: &[Vector2<f64>; 4]| {
            if c.iter().all(|p| inside(*p)) {
                Some(1.0)
            } else if c.iter().all(|p| p.x < lo.x)
                || c.iter().all(|p| p.x > hi.x)
                || c.iter().all(|p| p.y < lo.y)
                || c.iter().all(|p| p.y > hi.y)
            {
                Some(0.0)
            } else {
                None
            }
        };
        // Surface points at the pixel corners of the box.
        let stride = x1 - x0 + 2;
        let mut hits = Vec::with_capacity(stride * (y1 - y0 + 2));
        for j in y0..=y1 + 1 {
            for i in x0..=x1 + 1 {
                hits.push(hit(table.corner(i, j)));
            }
        }
        for y in y0..=y1 {
            for x in x0..=x1 {
                let at = |i: usize, j: usize| hits[(j - y0) * stride + (i - x0)];
                let corners = [at(x, y), at(x + 1, y), at(x + 1, y + 1), at(x, y + 1)];
                let a = match corners {
                    [Some(a), Some(b), Some(c), Some(d)] => {
                        coverage(&[a, b, c, d], whole, inside, o.supersampling)
                    }
                    _ => 0.0,
                };
                img.set(x, y, bg * (1.0 - a) + face_level * a);
            }
        }
        img
    }

    fn draw_marker(
        &self,
        layer: &CameraLayer,
        centre: &Vector3<f64>,
        covered: f64,
        level: f32,
        img: &mut GrayImage,
    ) {
        let r = self.radius_mm;
        let Some(plane) = PlaneMap::xy_plane(&layer.camera, centre) else {
            return;
        };
        // Pixel box of the projected disc.
        let (mut lo, mut hi) = (Vector2::repeat(f64::MAX), Vector2::repeat(f64::MIN));
        for k in 0..32 {
            let a = k as f64 * std::f64::consts::TAU / 32.0;
            let Ok(px) = layer
                .camera
                .project(&(centre + Vector3::new(a.cos(), a.sin(), 0.0) * r))
            else {
                return;
            };
            lo = lo.inf(&px);
            hi = hi.sup(&px);
        }
        let (w, h) = (layer.table.width as f64, layer.table.height as f64);
        let x0 = (lo.x - 2.0).floor().clamp(0.0, w - 1.0) as usize;
        let y0 = (lo.y - 2.0).floor().clamp(0.0, h - 1.0) as usize;
        let x1 = (hi.x + 2.0).ceil().clamp(0.0, w - 1.0) as usize;
        let y1 = (hi.y + 2.0).ceil().clamp(0.0, h - 1.0) as usize;
        let cut = r * (1.0 - 2.0 * covered);
        let inside = |p: Vector2<f64>| p.norm_squared() <= r * r && (covered <= 0.0 || p.x <= cut);
        let whole = disc_whole(r);
        let whole = |c: &[Vector2<f64>; 4]| if covered > 0.0 { None } else { whole(c) };
        for y in y0..=y1 {
            for x in x0..=x1 {
                let corners = [
                    plane.plane_point(layer.table.corner(x, y)),
                    plane.plane_point(layer.table.corner(x + 1, y)),
                    plane.plane_point(layer.table.corner(x + 1, y + 1)),
                    plane.plane_point(layer.table.corner(x, y + 1)),
                ];
                let m = coverage(&corners, whole, inside, self.options.supersampling);
                if m > 0.0 {
                    img.set(x, y, img.get(x, y) * (1.0 - m) + level * m);
                }
            }
        }
    }
}

/// A bright disc of radius r (px) at pixel position c, in image space.
fn draw_spot(img: &mut GrayImage, c: Vector2<f64>, r: f64, level: f32, s: usize) {
    let (w, h) = (img.width() as f64, img.height() as f64);
    let x0 = (c.x - r - 1.0).floor().clamp(0.0, w - 1.0) as usize;
    let x1 = (c.x + r + 1.0).ceil().clamp(0.0, w - 1.0) as usize;
    let y0 = (c.y - r - 1.0).floor().clamp(0.0, h - 1.0) as usize;
    let y1 = (c.y + r + 1.0).ceil().clamp(0.0, h - 1.0) as usize;
    let whole = disc_whole(r);
    for y in y0..=y1 {
        for x in x0..=x1 {
            let p = Vector2::new(x as f64, y as f64) - c;
            let corners = [
                p + Vector2::new(-0.5, -0.5),
                p + Vector2::new(0.5, -0.5),
                p + Vector2::new(0.5, 0.5),
                p + Vector2::new(-0.5, 0.5),
            ];
            let m = coverage(&corners, &whole, |q| q.norm_squared() <= r * r, s);
            if m > 0.0 {
                img.set(x, y, img.get(x, y) * (1.0 - m) + level * m);
            }
        }
    }
}

/// Gap between a spurious spot and a marker (px): a spot that touches a marker is a
/// damaged marker, which [`Occlusion`] models.
const CLUTTER_GAP_PX: f64 = 2.0;

/// Where a spurious spot of radius `r` goes: every other one beside a random marker,
/// 2 to 8 px clear of its rim, where a tracker's wide search windows see it; the rest
/// anywhere in the image; never touching a marker (redrawn up to 32 times, then
/// dropped).
fn clutter_position(
    rng: &mut ChaCha8Rng,
    discs: &[(Vector2<f64>, f64)],
    r: f64,
    (w, h): (usize, usize),
) -> Option<Vector2<f64>> {
    (0..32).find_map(|_| {
        let c = if !discs.is_empty() && rng.random::<bool>() {
            let (m, rm) = discs[rng.random_range(0..discs.len())];
            let d = rm + r + CLUTTER_GAP_PX + 6.0 * rng.random::<f64>();
            let a = std::f64::consts::TAU * rng.random::<f64>();
            m + d * Vector2::new(a.cos(), a.sin())
        } else {
            Vector2::new(
                rng.random::<f64>() * w as f64,
                rng.random::<f64>() * h as f64,
            )
        };
        discs
            .iter()
            .all(|(m, rm)| (c - m).norm() >= rm + r + CLUTTER_GAP_PX)
            .then_some(c)
    })
}

#[cfg(test)]
mod tests;
