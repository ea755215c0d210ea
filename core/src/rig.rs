//! The measurement rig: cameras (intrinsics, optional poses) and the nominal marker
//! grid, with its `rig.json` file format.
//!
//! `rig.json`: `{"fps", "cameras": [{"name", "width", "height", "fx", "fy", "cx", "cy",
//! "skew", "dist": [k1,k2,p1,p2,k3], "pose"?: {"R": 3×3 rows, "t": [mm]}}], "grid":
//! {"rows", "cols", "nominal_mm": [[x,y,z], …], "marker_diameter_mm"?}}`.
//! Marker j = row·cols + col. The nominal grid defines the world frame (grid in its
//! Z = 0 plane, mm); poses are cam_from_world.

use std::path::Path;

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use crate::camera::{Camera, Intrinsics, Pose};
use crate::text::shown;

pub mod uncertainty;

use uncertainty::{CalibrationCovariance, CalibrationModel};

/// Errors reading or checking a rig.
#[derive(Debug, thiserror::Error)]
pub enum RigError {
    /// The file could not be read or written.
    #[error("{path}")]
    Io {
        /// File path.
        path: String,
        /// Cause.
        source: std::io::Error,
    },
    /// The JSON does not match the schema.
    #[error("{path}: line {line}, column {column}: {message}")]
    Json {
        /// File path.
        path: String,
        /// 1-based line.
        line: usize,
        /// 1-based column.
        column: usize,
        /// What serde expected.
        message: String,
    },
    /// The content is well-formed but inconsistent.
    #[error("{path}: {what}")]
    Invalid {
        /// File path.
        path: String,
        /// What is wrong.
        what: String,
    },
}

/// A pose as stored in `rig.json`: rotation rows and translation (mm).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PoseJson {
    /// Rotation cam_from_world, row by row.
    #[serde(rename = "R")]
    pub r: [[f64; 3]; 3],
    /// Translation (mm).
    pub t: [f64; 3],
}

impl From<&Pose> for PoseJson {
    fn from(p: &Pose) -> Self {
        let m = p.rotation.matrix();
        let r = [0, 1, 2].map(|i| [m[(i, 0)], m[(i, 1)], m[(i, 2)]]);
        Self {
            r,
            t: [p.translation.x, p.translation.y, p.translation.z],
        }
    }
}

impl From<&PoseJson> for Pose {
    fn from(p: &PoseJson) -> Self {
        let r = Matrix3::from_fn(|i, j| p.r[i][j]);
        Pose::new(r, Vector3::from(p.t))
    }
}

/// One camera of the rig.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RigCamera {
    /// Name used in tracks files.
    pub name: String,
    /// Image width (px).
    pub width: u32,
    /// Image height (px).
    pub height: u32,
    /// Focal length along u (px).
    pub fx: f64,
    /// Focal length along v (px).
    pub fy: f64,
    /// Principal point u (px).
    pub cx: f64,
    /// Principal point v (px).
    pub cy: f64,
    /// Skew (px).
    #[serde(default)]
    pub skew: f64,
    /// Distortion `[k1, k2, p1, p2, k3]`.
    #[serde(default)]
    pub dist: [f64; 5],
    /// Pose cam_from_world, when known.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pose: Option<PoseJson>,
}

impl RigCamera {
    /// The interior orientation.
    pub fn intrinsics(&self) -> Intrinsics {
        Intrinsics {
            fx: self.fx,
            fy: self.fy,
            cx: self.cx,
            cy: self.cy,
            skew: self.skew,
            dist: self.dist,
        }
    }

    /// The camera with its pose, when the pose is known.
    pub fn camera(&self) -> Option<Camera> {
        self.pose.as_ref().map(|p| Camera {
            intrinsics: self.intrinsics(),
            pose: p.into(),
        })
    }
}

/// Most a lens may stretch or shrink the radius of a point inside the image: a
/// distortion that moves a point of the image more than this factor from where the
/// pinhole puts it (or folds the image back) is not a lens but a wrong file.
const MAX_DISTORTION_FACTOR: f64 = 2.0;

/// Largest position coordinate read (mm): 10 km, beyond any camera rig's reach.
pub const MAX_COORDINATE_MM: f64 = 1e7;

/// Largest image side read (px): 100,000, several times the largest sensors made.
pub const MAX_IMAGE_SIDE_PX: u32 = 100_000;

/// Largest focal length read, in image sides: 1000 (a field of view of 0.06°; a
/// 1000 mm lens on 3.45 µm pixels of a 2448 px sensor is 118).
pub const MAX_FOCAL_PER_SIDE: f64 = 1000.0;

/// Largest frame rate read (frames/s): 10 million, the fastest cameras made.
pub const MAX_FPS: f64 = 1e7;

/// The keys a camera of `rig.json` may have: its own, and those of a calibration's
/// camera file (which can be pasted in whole).
const CAMERA_KEYS: [&str; 15] = [
    "name", "width", "height", "fx", "fy", "cx", "cy", "skew", "dist", "pose", "model", "rms_px",
    "std", "warnings", "views",
];

impl RigCamera {
    /// What makes the camera impossible: an image with no pixels, a pose whose rotation
    /// is not one, a radial distortion that folds back or stretches a point of the image
    /// beyond [`MAX_DISTORTION_FACTOR`].
    pub fn check(&self) -> Result<(), String> {
        if self.width == 0 || self.height == 0 {
            return Err(format!(
                "an image of {} × {} px: a camera has pixels",
                self.width, self.height
            ));
        }
        if self.width.max(self.height) > MAX_IMAGE_SIDE_PX {
            return Err(format!(
                "an image of {} × {} px: no camera's side is over {MAX_IMAGE_SIDE_PX} px",
                self.width, self.height
            ));
        }
        let side = self.width.max(self.height) as f64;
        if self.fx.max(self.fy) > MAX_FOCAL_PER_SIDE * side {
            return Err(format!(
                "a focal length of {} px is over {MAX_FOCAL_PER_SIDE} × the image's {side} px side (a field of view under 0.06°): no lens does",
                shown(self.fx.max(self.fy))
            ));
        }
        let (w, h) = (self.width as f64, self.height as f64);
        if !((-w..=2.0 * w).contains(&self.cx) && (-h..=2.0 * h).contains(&self.cy)) {
            return Err(format!(
                "the principal point ({}, {}) px is more than an image's size outside the {} × {} px image",
                shown(self.cx),
                shown(self.cy),
                self.width,
                self.height
            ));
        }
        if !(self.skew.abs() <= self.fx.min(self.fy)) {
            return Err(format!(
                "a skew of {} px is over the focal length (pixel axes 45° or more from square)",
                shown(self.skew)
            ));
        }
        if let Some(p) = &self.pose {
            let r = Matrix3::from_fn(|i, j| p.r[i][j]);
            let off = (r.transpose() * r - Matrix3::identity()).norm();
            if !(off < 1e-6 && r.determinant() > 0.0) {
                return Err(format!(
                    "the pose's R is not a rotation (‖RᵀR − I‖ = {off:.3e}, det R = {:.6})",
                    r.determinant()
                ));
            }
            if p.t.iter().any(|v| !(v.abs() <= MAX_COORDINATE_MM)) {
                return Err(format!(
                    "the pose's t ({}, {}, {}) mm is beyond ±{:e} mm (10 km): no rig is that large",
                    shown(p.t[0]),
                    shown(p.t[1]),
                    shown(p.t[2]),
                    MAX_COORDINATE_MM
                ));
            }
        }
        // The image's farthest corner from the principal point, in distorted
        // normalised coordinates; the radius the lens maps there must be reached with
        // the radial map still rising, and not too far from it.
        let k = self.intrinsics();
        let corner = [0.0, self.width as f64]
            .iter()
            .flat_map(|&u| [0.0, self.height as f64].map(|v| (u, v)))
            .map(|(u, v)| k.distorted_from_pixel(nalgebra::Vector2::new(u, v)).norm())
            .fold(0.0, f64::max);
        let [k1, k2, _, _, k3] = k.dist;
        let radial = |r: f64| {
            let r2 = r * r;
            r * (1.0 + r2 * (k1 + r2 * (k2 + r2 * k3)))
        };
        let steps = 2000;
        let r_max = corner * MAX_DISTORTION_FACTOR;
        let mut before = 0.0;
        for i in 1..=steps {
            let r = r_max * i as f64 / steps as f64;
            let rd = radial(r);
            if rd <= before {
                return Err(format!(
                    "the distortion (k1 {k1}, k2 {k2}, k3 {k3}) folds the image back at {:.0} % of its corner's radius",
                    100.0 * before / corner
                ));
            }
            if rd >= corner {
                let factor = rd / r;
                if !(1.0 / MAX_DISTORTION_FACTOR..=MAX_DISTORTION_FACTOR).contains(&factor) {
                    return Err(format!(
                        "the distortion (k1 {k1}, k2 {k2}, k3 {k3}) stretches the image's corner {factor:.3e} times: no lens does"
                    ));
                }
                return Ok(());
            }
            before = rd;
        }
        Err(format!(
            "the distortion (k1 {k1}, k2 {k2}, k3 {k3}) shrinks the image's corner over {MAX_DISTORTION_FACTOR} times: no lens does"
        ))
    }
}

/// The nominal marker grid.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Grid {
    /// Rows (along the beam).
    pub rows: usize,
    /// Columns (across the beam).
    pub cols: usize,
    /// Nominal marker centres (mm), marker j = row·cols + col.
    pub nominal_mm: Vec<[f64; 3]>,
    /// Marker diameter (mm).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub marker_diameter_mm: Option<f64>,
    /// The clamped-free beam the grid sits on, when it is one (for the mode fits of
    /// `dynamics`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub beam: Option<BeamSpan>,
    /// Markers darker than the face (dark on white): the grid tracker sees the frames
    /// turned over ([`crate::frames::invert`]).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub dark_markers: bool,
}

/// Where a clamped-free beam lies in the grid's frame: along world `axis` (+X unless
/// said) from its clamp at `clamp_x_mm` on that axis to its free end `length_mm`
/// further on — further towards −axis when `reversed`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BeamSpan {
    /// The clamp's coordinate on the beam's axis (mm).
    pub clamp_x_mm: f64,
    /// Free length (mm).
    pub length_mm: f64,
    /// The world axis the beam lies along: 0 X, 1 Y.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub axis: usize,
    /// The beam runs from its clamp towards −axis.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub reversed: bool,
}

fn is_zero(v: &usize) -> bool {
    *v == 0
}

impl BeamSpan {
    /// A beam along world +X from its clamp at x = `clamp_x_mm`.
    pub fn along_x(clamp_x_mm: f64, length_mm: f64) -> Self {
        Self {
            clamp_x_mm,
            length_mm,
            axis: 0,
            reversed: false,
        }
    }

    /// Distance from the clamp along the beam of a point at world `p` (mm).
    pub fn along_mm(&self, p: &nalgebra::Vector3<f64>) -> f64 {
        let d = p[self.axis.min(2)] - self.clamp_x_mm;
        if self.reversed { -d } else { d }
    }

    /// The world axis's name.
    pub fn axis_name(&self) -> &'static str {
        ["x", "y", "z"][self.axis.min(2)]
    }
}

impl Grid {
    /// No grid: natural keypoints or single targets.
    pub fn none() -> Self {
        Self {
            rows: 0,
            cols: 0,
            nominal_mm: Vec::new(),
            marker_diameter_mm: None,
            beam: None,
            dark_markers: false,
        }
    }

    /// Number of markers.
    pub fn markers(&self) -> usize {
        self.nominal_mm.len()
    }

    /// Nominal position of marker j (mm).
    pub fn nominal(&self, j: usize) -> Vector3<f64> {
        Vector3::from(self.nominal_mm[j])
    }
}

/// How far a rig is taken to reach: this many times the distance from the centre of
/// its cameras and markers to the farthest of them.
pub const WORKING_VOLUME_REACH: f64 = 10.0;

/// The region a rig can measure in (world frame, mm): a sphere about its cameras and
/// markers, [`WORKING_VOLUME_REACH`] times as wide as they spread. A position outside
/// was not seen by these cameras.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WorkingVolume {
    /// The centre: the mean of the cameras' centres and the nominal markers (mm).
    pub centre_mm: Vector3<f64>,
    /// The radius (mm).
    pub radius_mm: f64,
}

impl WorkingVolume {
    /// Whether `p` (world frame, mm) lies inside.
    pub fn holds(&self, p: &Vector3<f64>) -> bool {
        (p - self.centre_mm).norm() <= self.radius_mm
    }
}

/// A rig: frame rate, cameras, grid.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Rig {
    /// Frame rate of the synchronised recordings (frames/s).
    pub fps: f64,
    /// The cameras.
    pub cameras: Vec<RigCamera>,
    /// The marker grid.
    pub grid: Grid,
    /// The covariance of the cameras' calibrated parameters, where a calibration gave
    /// it (a stereo file through `oscilens rig`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub calibration: Option<CalibrationCovariance>,
}

/// Refuses a camera key of `rig.json` that is neither a camera's nor a camera file's
/// (a misspelt `skew` or `dist` would otherwise be read as 0): the rig's other objects
/// refuse unknown keys as they are parsed.
fn check_camera_keys(text: &str, path: &str) -> Result<(), RigError> {
    let Ok(serde_json::Value::Object(root)) =
        serde_json::from_str::<serde_json::Value>(crate::text::without_bom(text))
    else {
        return Ok(());
    };
    let cameras = root.get("cameras").and_then(|c| c.as_array());
    for (k, camera) in cameras.into_iter().flatten().enumerate() {
        let Some(camera) = camera.as_object() else {
            continue;
        };
        if let Some(key) = camera
            .keys()
            .find(|key| !CAMERA_KEYS.contains(&key.as_str()))
        {
            let name = camera.get("name").and_then(|n| n.as_str()).unwrap_or("?");
            return Err(RigError::Invalid {
                path: path.into(),
                what: format!(
                    "camera {k} ({name}): unknown field {key:?}, expected one of {}",
                    CAMERA_KEYS.join(", ")
                ),
            });
        }
    }
    Ok(())
}

impl Rig {
    /// Parses and checks `rig.json` text; `path` names the file in errors.
    pub fn from_json(text: &str, path: &str) -> Result<Self, RigError> {
        let rig: Rig =
            serde_json::from_str(crate::text::without_bom(text)).map_err(|e| RigError::Json {
                path: path.into(),
                line: e.line(),
                column: e.column(),
                // serde_json appends " at line L column C", which the variant already says.
                message: e
                    .to_string()
                    .split(" at line ")
                    .next()
                    .unwrap_or_default()
                    .to_string(),
            })?;
        check_camera_keys(text, path)?;
        rig.validate(path)?;
        Ok(rig)
    }

    /// Reads and checks a `rig.json` file.
    pub fn read(path: &Path) -> Result<Self, RigError> {
        let name = path.display().to_string();
        let text = crate::text::read_text(path).map_err(|source| RigError::Io {
            path: name.clone(),
            source,
        })?;
        Self::from_json(&text, &name)
    }

    /// Writes the rig as pretty JSON.
    pub fn write(&self, path: &Path) -> Result<(), RigError> {
        let text = serde_json::to_string_pretty(self).expect("rig serialises");
        crate::report::write_atomic(path, text.as_bytes()).map_err(|source| RigError::Io {
            path: path.display().to_string(),
            source,
        })
    }

    /// The working volume, when the cameras' poses place them (None without a posed
    /// camera, or when the cameras and markers are all at one point).
    pub fn working_volume(&self) -> Option<WorkingVolume> {
        let centres: Vec<Vector3<f64>> = self
            .cameras
            .iter()
            .filter_map(|c| c.camera())
            .map(|c| c.pose.centre())
            .collect();
        if centres.is_empty() {
            return None;
        }
        let points: Vec<Vector3<f64>> = centres
            .into_iter()
            .chain((0..self.grid.markers()).map(|j| self.grid.nominal(j)))
            .collect();
        let centre_mm = points.iter().sum::<Vector3<f64>>() / points.len() as f64;
        let spread = points
            .iter()
            .map(|p| (p - centre_mm).norm())
            .fold(0.0, f64::max);
        (spread > 0.0).then_some(WorkingVolume {
            centre_mm,
            radius_mm: WORKING_VOLUME_REACH * spread,
        })
    }

    /// Index of the camera with this name.
    pub fn camera_index(&self, name: &str) -> Option<usize> {
        self.cameras.iter().position(|c| c.name == name)
    }

    /// Checks counts, names and parameter values.
    pub fn validate(&self, path: &str) -> Result<(), RigError> {
        let invalid = |what: String| RigError::Invalid {
            path: path.into(),
            what,
        };
        if !(self.fps > 0.0 && self.fps <= MAX_FPS) {
            return Err(invalid(format!(
                "fps must be a positive number up to {MAX_FPS:e} (the fastest cameras), found {}",
                shown(self.fps)
            )));
        }
        if self.cameras.is_empty() {
            return Err(invalid("the rig has no cameras".into()));
        }
        for (k, c) in self.cameras.iter().enumerate() {
            c.intrinsics()
                .validate()
                .map_err(|e| invalid(format!("camera {k} ({}): {e}", c.name)))?;
            c.check()
                .map_err(|e| invalid(format!("camera {k} ({}): {e}", c.name)))?;
            if self.cameras[..k].iter().any(|o| o.name == c.name) {
                return Err(invalid(format!("camera name {:?} appears twice", c.name)));
            }
        }
        let g = &self.grid;
        let expected = g.rows.checked_mul(g.cols);
        if expected != Some(g.nominal_mm.len()) {
            return Err(invalid(format!(
                "grid is {}×{} markers but nominal_mm has {}",
                g.rows,
                g.cols,
                g.nominal_mm.len()
            )));
        }
        let far = MAX_COORDINATE_MM;
        if let Some(j) = g
            .nominal_mm
            .iter()
            .position(|p| p.iter().any(|v| !(v.abs() <= far)))
        {
            return Err(invalid(format!(
                "nominal marker {j} at {:?} mm is beyond ±{far:e} mm (10 km)",
                g.nominal_mm[j]
            )));
        }
        if let Some(d) = g.marker_diameter_mm
            && !(d > 0.0 && d <= far)
        {
            return Err(invalid(format!(
                "the marker diameter must be a positive length, found {d} mm"
            )));
        }
        if let Some(b) = g.beam
            && !(b.clamp_x_mm.abs() <= MAX_COORDINATE_MM
                && b.length_mm > 0.0
                && b.length_mm <= MAX_COORDINATE_MM)
        {
            return Err(invalid(format!(
                "the beam needs a finite clamp_x_mm and a positive length_mm, found {} and {}",
                b.clamp_x_mm, b.length_mm
            )));
        }
        if let Some(b) = g.beam
            && b.axis > 1
        {
            return Err(invalid(format!(
                "the beam's axis is 0 (x) or 1 (y), found {}",
                b.axis
            )));
        }
        if let Some(c) = &self.calibration {
            c.resolve(&self.camera_names()).map_err(invalid)?;
        }
        Ok(())
    }

    /// The cameras' names, in order.
    pub fn camera_names(&self) -> Vec<&str> {
        self.cameras.iter().map(|c| c.name.as_str()).collect()
    }

    /// The calibration's uncertainty over the posed cameras, where the rig has it.
    pub fn calibration_model(&self) -> Option<CalibrationModel> {
        let covariance = self.calibration.as_ref()?;
        let cameras = self.cameras.iter().map(|c| c.camera()).collect();
        CalibrationModel::new(covariance, &self.camera_names(), cameras).ok()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::{SynthOptions, synthesize};

    fn rig_json() -> String {
        let rec = synthesize(&SynthOptions {
            frames: 1,
            ..SynthOptions::default()
        })
        .unwrap();
        serde_json::to_string(&rec.true_rig).unwrap()
    }

    #[test]
    fn rig_round_trips_with_poses() {
        let rec = synthesize(&SynthOptions {
            frames: 1,
            ..SynthOptions::default()
        })
        .unwrap();
        let back = Rig::from_json(&rig_json(), "rig.json").unwrap();
        for (a, b) in back.cameras.iter().zip(&rec.true_rig.cameras) {
            let (pa, pb) = (a.camera().unwrap().pose, b.camera().unwrap().pose);
            assert!((pa.translation - pb.translation).norm() < 1e-9);
        }
    }

    #[test]
    fn impossible_cameras_are_refused_with_the_camera_named() {
        let refused = |edit: &dyn Fn(&mut RigCamera)| {
            let mut rig: Rig = serde_json::from_str(&rig_json()).unwrap();
            edit(&mut rig.cameras[1]);
            rig.validate("r.json").unwrap_err().to_string()
        };
        let e = refused(&|c| c.width = 0);
        assert!(e.contains("camera 1 (cam2): an image of 0 × 480 px"), "{e}");
        let e = refused(&|c| c.pose.as_mut().unwrap().r[0][0] = 2.0);
        assert!(
            e.contains("camera 1 (cam2): the pose's R is not a rotation"),
            "{e}"
        );
        let e = refused(&|c| c.dist[0] = 1e6);
        assert!(e.contains("stretches the image's corner"), "{e}");
        let e = refused(&|c| c.dist = [-3.0, 0.0, 0.0, 0.0, 0.0]);
        assert!(e.contains("folds the image back"), "{e}");
        // A mirror is no rotation either.
        let e = refused(&|c| {
            let p = c.pose.as_mut().unwrap();
            p.r[2] = p.r[2].map(|v| -v);
        });
        assert!(e.contains("det R = -1"), "{e}");
        let e = refused(&|c| c.fx = 1e308);
        assert!(
            e.contains("a focal length of 1e308 px is over 1000 × the image's 640 px side"),
            "{e}"
        );
        let e = refused(&|c| c.cx = -5000.0);
        assert!(e.contains("the principal point (-5000, "), "{e}");
        let e = refused(&|c| c.height = 4_000_000_000);
        assert!(e.contains("no camera's side is over 100000 px"), "{e}");
        let e = refused(&|c| c.pose.as_mut().unwrap().t[2] = 1e308);
        assert!(
            e.contains("camera 1 (cam2): the pose's t") && e.contains("1e308"),
            "{e}"
        );
        // Lenses as labs have them pass: strong barrel, mild pincushion.
        for dist in [[-0.35, 0.12, 0.0, 0.0, -0.02], [0.08, 0.0, 0.001, 0.0, 0.0]] {
            let mut rig: Rig = serde_json::from_str(&rig_json()).unwrap();
            rig.cameras[1].dist = dist;
            rig.validate("r.json").unwrap();
        }
    }

    #[test]
    fn inconsistent_rigs_are_rejected_with_the_reason() {
        let mut rig: Rig = serde_json::from_str(&rig_json()).unwrap();
        rig.cameras[1].name = rig.cameras[0].name.clone();
        let err = rig.validate("r.json").unwrap_err();
        assert!(err.to_string().contains("appears twice"), "{err}");
        let mut rig: Rig = serde_json::from_str(&rig_json()).unwrap();
        rig.grid.rows = 11;
        assert!(
            rig.validate("r.json")
                .unwrap_err()
                .to_string()
                .contains("grid is 11×3 markers but nominal_mm has 30")
        );
        let mut rig: Rig = serde_json::from_str(&rig_json()).unwrap();
        rig.cameras[2].fx = -5.0;
        assert!(
            rig.validate("r.json")
                .unwrap_err()
                .to_string()
                .contains("camera 2 (cam3)")
        );
        let err = Rig::from_json("{\"fps\": 100, \"cameras\": []", "short.json").unwrap_err();
        assert!(err.to_string().starts_with("short.json: line 1"), "{err}");
    }

    #[test]
    fn unknown_keys_absurd_rates_and_far_markers_are_refused_and_a_bom_is_not() {
        let text = rig_json();
        let e = Rig::from_json(&text.replacen("\"skew\"", "\"skwe\"", 1), "r.json")
            .unwrap_err()
            .to_string();
        assert!(e.contains("camera 0 (cam1): unknown field \"skwe\""), "{e}");
        let e = Rig::from_json(
            &text.replacen("\"grid\":{", "\"grid\":{\"cols_mm\":3,", 1),
            "r.json",
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("unknown field `cols_mm`"), "{e}");
        let mut rig: Rig = serde_json::from_str(&text).unwrap();
        rig.fps = 1e9;
        let e = rig.validate("r.json").unwrap_err().to_string();
        assert!(e.contains("up to 1e7") && e.contains("found 1e9"), "{e}");
        let mut rig: Rig = serde_json::from_str(&text).unwrap();
        rig.grid.nominal_mm[4][1] = -2e7;
        let e = rig.validate("r.json").unwrap_err().to_string();
        assert!(e.contains("nominal marker 4 at"), "{e}");
        let with_bom = Rig::from_json(&format!("\u{feff}{text}"), "r.json").unwrap();
        assert_eq!(with_bom, Rig::from_json(&text, "r.json").unwrap());
        // A camera file's keys may stand in a rig's camera: it is pasted in whole.
        let pasted = text.replacen("\"skew\"", "\"rms_px\":0.1,\"model\":\"k1k2\",\"skew\"", 1);
        Rig::from_json(&pasted, "r.json").unwrap();
    }

    #[test]
    fn the_working_volume_holds_the_cameras_and_markers_and_ten_times_their_reach() {
        let rig = Rig::from_json(&rig_json(), "r.json").unwrap();
        let v = rig.working_volume().expect("posed cameras");
        let centres: Vec<Vector3<f64>> = rig
            .cameras
            .iter()
            .map(|c| c.camera().unwrap().pose.centre())
            .collect();
        let reach = centres
            .iter()
            .chain(
                &(0..rig.grid.markers())
                    .map(|j| rig.grid.nominal(j))
                    .collect::<Vec<_>>(),
            )
            .map(|p| (p - v.centre_mm).norm())
            .fold(0.0, f64::max);
        assert!((v.radius_mm - 10.0 * reach).abs() < 1e-9 * reach);
        assert!(centres.iter().all(|c| v.holds(c)));
        assert!(!v.holds(&(v.centre_mm + Vector3::new(0.0, 0.0, 1.01 * v.radius_mm))));
        let mut unposed = rig.clone();
        unposed.cameras.iter_mut().for_each(|c| c.pose = None);
        assert_eq!(unposed.working_volume(), None);
    }
}
