//! The calibration's uncertainty in a rig (`rig.json`'s `calibration`, from a stereo
//! file through `oscilens rig`): the covariance of the cameras' calibrated parameters,
//! and what it does to a triangulated point and to a small displacement there.
//!
//! A parameter is named `CAMERA.P`, P one of `fx`, `fy`, `cx`, `cy`, `skew` (px), `k1`,
//! `k2`, `p1`, `p2`, `k3`, and of the camera's pose cam_from_world `rx`, `ry`, `rz`
//! (its rotation vector, rad) and `tx`, `ty`, `tz` (mm). Every derivative is a central
//! difference over ± one σ of the parameter.
//!
//! A point triangulated with cameras θ from pixels u moves by
//! dX/dθ = −(JₓᵀJₓ)⁻¹ Jₓᵀ ∂π/∂θ when θ is wrong (Gauss–Newton, the point's residuals
//! small). A displacement d near X is measured as (I + Σₖ δθₖ Eₖ)·d, with
//! Eₖ = ∂(M(θ)·P)/∂θₖ, P the projections' Jacobian of the cameras as calibrated and
//! M(θ) the least-squares inverse of the perturbed cameras' at the point they
//! triangulate from the same pixels: the calibration's error is the same in every
//! frame, so it scales and turns amplitudes instead of averaging out.

use nalgebra::{DMatrix, Matrix3, Matrix3xX, Rotation3, Vector3};
use serde::{Deserialize, Serialize};

use crate::camera::Camera;
use crate::geometry::{View, triangulate};

/// The covariance of a rig's calibrated parameters, as `rig.json` holds it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CalibrationCovariance {
    /// Where it comes from, in words (a stereo file).
    #[serde(default)]
    pub source: String,
    /// The parameters, `CAMERA.P`.
    pub parameters: Vec<String>,
    /// Their covariance, rows (units of the parameters, squared).
    pub covariance: Vec<Vec<f64>>,
}

/// One calibrated parameter of a camera.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Parameter {
    /// Focal length along u (px).
    Fx,
    /// Focal length along v (px).
    Fy,
    /// Principal point u (px).
    Cx,
    /// Principal point v (px).
    Cy,
    /// Skew (px).
    Skew,
    /// Distortion coefficient `[k1, k2, p1, p2, k3][i]`.
    Dist(usize),
    /// Component i of the pose's rotation vector (rad).
    Rotation(usize),
    /// Component i of the pose's translation (mm).
    Translation(usize),
}

/// The names of [`Parameter`], in its order.
pub const PARAMETER_NAMES: [&str; 16] = [
    "fx", "fy", "cx", "cy", "skew", "k1", "k2", "p1", "p2", "k3", "rx", "ry", "rz", "tx", "ty",
    "tz",
];

impl Parameter {
    /// The parameter of a name in [`PARAMETER_NAMES`].
    pub fn parse(name: &str) -> Option<Self> {
        let i = PARAMETER_NAMES.iter().position(|n| *n == name)?;
        Some(match i {
            0 => Self::Fx,
            1 => Self::Fy,
            2 => Self::Cx,
            3 => Self::Cy,
            4 => Self::Skew,
            5..=9 => Self::Dist(i - 5),
            10..=12 => Self::Rotation(i - 10),
            _ => Self::Translation(i - 13),
        })
    }

    /// `camera` with this parameter moved by `delta` (its unit).
    pub fn moved(self, camera: &Camera, delta: f64) -> Camera {
        let mut c = *camera;
        let k = &mut c.intrinsics;
        match self {
            Self::Fx => k.fx += delta,
            Self::Fy => k.fy += delta,
            Self::Cx => k.cx += delta,
            Self::Cy => k.cy += delta,
            Self::Skew => k.skew += delta,
            Self::Dist(i) => k.dist[i] += delta,
            Self::Rotation(i) => {
                let mut w = c.pose.rotation.scaled_axis();
                w[i] += delta;
                c.pose.rotation = Rotation3::from_scaled_axis(w);
            }
            Self::Translation(i) => c.pose.translation[i] += delta,
        }
        c
    }
}

impl CalibrationCovariance {
    /// The covariance `matrix` of `parameters`.
    pub fn from_matrix(parameters: Vec<String>, matrix: &DMatrix<f64>) -> Self {
        let covariance = matrix
            .row_iter()
            .map(|row| row.iter().copied().collect())
            .collect();
        Self {
            source: String::new(),
            parameters,
            covariance,
        }
    }

    /// The parameters of `parts` side by side, uncorrelated between parts.
    pub fn block_diagonal(parts: &[&Self]) -> Self {
        let parameters: Vec<String> = parts.iter().flat_map(|p| p.parameters.clone()).collect();
        let n = parameters.len();
        let mut matrix = DMatrix::zeros(n, n);
        let mut at = 0;
        for p in parts {
            let m = p.matrix();
            matrix.view_mut((at, at), m.shape()).copy_from(&m);
            at += m.nrows();
        }
        Self::from_matrix(parameters, &matrix)
    }

    /// The same parameters named `PREFIX.P`.
    pub fn prefixed(&self, prefix: &str) -> Self {
        Self {
            parameters: self
                .parameters
                .iter()
                .map(|p| format!("{prefix}.{p}"))
                .collect(),
            ..self.clone()
        }
    }

    /// The covariance as a matrix.
    pub fn matrix(&self) -> DMatrix<f64> {
        let n = self.parameters.len();
        DMatrix::from_fn(n, n, |i, j| self.covariance[i][j])
    }

    /// Each parameter as (camera index into `names`, parameter), after checking that
    /// every name is `CAMERA.P` of a camera in `names`, each named once, and that the
    /// matrix is square of their number, finite, symmetric, its diagonal ≥ 0.
    pub fn resolve(&self, names: &[&str]) -> Result<Vec<(usize, Parameter)>, String> {
        let n = self.parameters.len();
        let mut out = Vec::with_capacity(n);
        for (i, full) in self.parameters.iter().enumerate() {
            let parsed = full.rsplit_once('.').and_then(|(camera, p)| {
                Some((
                    names.iter().position(|c| *c == camera)?,
                    Parameter::parse(p)?,
                ))
            });
            let Some(parsed) = parsed else {
                return Err(format!(
                    "calibration: parameter {full:?} is not CAMERA.P with CAMERA one of the rig's cameras ({}) and P one of {}",
                    names.join(", "),
                    PARAMETER_NAMES.join(", ")
                ));
            };
            if self.parameters[..i].contains(full) {
                return Err(format!("calibration: parameter {full:?} is named twice"));
            }
            out.push(parsed);
        }
        if self.covariance.len() != n || self.covariance.iter().any(|row| row.len() != n) {
            return Err(format!(
                "calibration: {n} parameters need a {n} × {n} covariance"
            ));
        }
        for i in 0..n {
            let v = self.covariance[i][i];
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!(
                    "calibration: the variance of {} is {v}: a variance is a finite number ≥ 0",
                    self.parameters[i]
                ));
            }
            for j in 0..i {
                let (a, b) = (self.covariance[i][j], self.covariance[j][i]);
                let scale = (self.covariance[i][i] * self.covariance[j][j]).sqrt();
                if !(a.is_finite() && (a - b).abs() <= 1e-9 * scale.max(f64::MIN_POSITIVE)) {
                    return Err(format!(
                        "calibration: the covariance of {} and {} is {a} one way and {b} the other",
                        self.parameters[i], self.parameters[j]
                    ));
                }
                if a.abs() > 1.000001 * scale {
                    return Err(format!(
                        "calibration: {} and {} have a correlation of {:.3}, beyond ±1",
                        self.parameters[i],
                        self.parameters[j],
                        a / scale
                    ));
                }
            }
        }
        Ok(out)
    }

    /// The covariance of the parameters whose names `keep` accepts, renamed by it.
    pub fn select(&self, keep: impl Fn(&str) -> Option<String>) -> Option<Self> {
        let chosen: Vec<(usize, String)> = self
            .parameters
            .iter()
            .enumerate()
            .filter_map(|(i, p)| Some((i, keep(p)?)))
            .collect();
        (!chosen.is_empty()).then(|| Self {
            source: self.source.clone(),
            parameters: chosen.iter().map(|c| c.1.clone()).collect(),
            covariance: chosen
                .iter()
                .map(|&(i, _)| chosen.iter().map(|&(j, _)| self.covariance[i][j]).collect())
                .collect(),
        })
    }
}

/// Given the cameras (intrinsics moved), the pose of each as the reconstruction finds it.
pub type PoseAgain<'a> =
    dyn Fn(&[Option<Camera>]) -> Result<Vec<crate::camera::Pose>, String> + Sync + 'a;

/// One parameter's perturbation: its camera, the cameras with it at +σ and at −σ, σ.
type Step = (usize, Vec<Option<Camera>>, Vec<Option<Camera>>, f64);

/// The calibration's parameters against the rig's cameras, ready to perturb.
#[derive(Debug, Clone)]
pub struct CalibrationModel {
    /// The parameters taking part, `CAMERA.P`, in the order of `steps`.
    parameters: Vec<String>,
    /// The cameras as calibrated (None without a pose).
    cameras: Vec<Option<Camera>>,
    /// Per parameter: its camera, every camera with it at +σ and at −σ (the others as
    /// calibrated, or posed again), and σ.
    steps: Vec<Step>,
    /// The parameters' covariance.
    covariance: DMatrix<f64>,
}

/// How the calibration moves a displacement measured near one point: Eₖ per parameter
/// (dimensionless per unit of the parameter), and the parameters' covariance.
#[derive(Debug, Clone, PartialEq)]
pub struct DisplacementSensitivity {
    /// Eₖ, one per parameter.
    pub per_parameter: Vec<Matrix3<f64>>,
    /// The parameters' covariance.
    pub covariance: DMatrix<f64>,
}

impl CalibrationModel {
    /// The model of `covariance` over `cameras` (their names in `names`); parameters of
    /// a camera without a pose, or with σ 0, take no part.
    pub fn new(
        covariance: &CalibrationCovariance,
        names: &[&str],
        cameras: Vec<Option<Camera>>,
    ) -> Result<Self, String> {
        let parameters = covariance.resolve(names)?;
        let matrix = covariance.matrix();
        let mut kept = Vec::new();
        let mut steps = Vec::new();
        for (i, &(k, p)) in parameters.iter().enumerate() {
            let sigma = matrix[(i, i)].sqrt();
            if let Some(camera) = cameras[k].filter(|_| sigma > 0.0) {
                kept.push(i);
                let with = |moved: Camera| {
                    let mut all = cameras.clone();
                    all[k] = Some(moved);
                    all
                };
                steps.push((
                    k,
                    with(p.moved(&camera, sigma)),
                    with(p.moved(&camera, -sigma)),
                    sigma,
                ));
            }
        }
        let names_kept = kept
            .iter()
            .map(|&i| covariance.parameters[i].clone())
            .collect();
        let covariance =
            DMatrix::from_fn(kept.len(), kept.len(), |i, j| matrix[(kept[i], kept[j])]);
        Ok(Self {
            parameters: names_kept,
            cameras,
            steps,
            covariance,
        })
    }

    /// The model of a reconstruction whose cameras' poses come from a grid of known
    /// points rather than from the calibration: only the intrinsics of `covariance`
    /// take part, and with each of them moved every camera is posed again by `pose`
    /// (given the cameras, the new pose of each), as the reconstruction would pose them
    /// with those intrinsics.
    pub fn reposed(
        covariance: &CalibrationCovariance,
        names: &[&str],
        cameras: Vec<Option<Camera>>,
        pose: &PoseAgain,
    ) -> Result<Self, String> {
        let intrinsics = covariance
            .select(|name| {
                let (_, p) = name.rsplit_once('.')?;
                let pose = matches!(
                    Parameter::parse(p)?,
                    Parameter::Rotation(_) | Parameter::Translation(_)
                );
                (!pose).then(|| name.to_string())
            })
            .ok_or("the calibration covariance has no intrinsics")?;
        use rayon::prelude::*;
        let mut model = Self::new(&intrinsics, names, cameras)?;
        // Every moved set of cameras posed on its own: in parallel.
        model
            .steps
            .par_iter_mut()
            .flat_map(|(_, plus, minus, _)| [plus, minus])
            .try_for_each(|set| -> Result<(), String> {
                let poses = pose(set)?;
                for (camera, p) in set.iter_mut().zip(poses) {
                    if let Some(c) = camera {
                        c.pose = p;
                    }
                }
                Ok(())
            })?;
        Ok(model)
    }

    /// The parameters taking part (`CAMERA.P`), in the order of every
    /// [`DisplacementSensitivity::per_parameter`] it gives.
    pub fn parameters(&self) -> &[String] {
        &self.parameters
    }

    /// The covariance (mm²) that the calibration adds to a point at `point` (mm, world)
    /// triangulated from the cameras `views` (indices); None where a camera cannot
    /// project it.
    pub fn point_covariance(&self, views: &[usize], point: &Vector3<f64>) -> Option<Matrix3<f64>> {
        let mut jtj = Matrix3::zeros();
        let mut jx = Vec::with_capacity(views.len());
        for &k in views {
            let j = self
                .cameras
                .get(k)?
                .as_ref()?
                .project_with_jacobians(point)
                .ok()?
                .d_point;
            jtj += j.transpose() * j;
            jx.push(j);
        }
        let inverse = jtj.try_inverse()?;
        // dX/dθₖ = −(JₓᵀJₓ)⁻¹ Jₓᵀ ∂π/∂θₖ; only the parameter's own camera projects
        // differently.
        let mut d = Matrix3xX::zeros(self.steps.len());
        for (col, (k, plus, minus, sigma)) in self.steps.iter().enumerate() {
            let Some(v) = views.iter().position(|v| v == k) else {
                continue;
            };
            let (plus, minus) = (plus[*k].as_ref()?, minus[*k].as_ref()?);
            let dpi = (plus.project(point).ok()? - minus.project(point).ok()?) / (2.0 * sigma);
            d.set_column(col, &(-inverse * jx[v].transpose() * dpi));
        }
        Some(&d * &self.covariance * d.transpose())
    }

    /// How a displacement measured near `point` (mm, world) by the cameras that see it
    /// moves with the calibration; None when fewer than two cameras see it.
    pub fn displacement_sensitivity(
        &self,
        point: &Vector3<f64>,
    ) -> Option<DisplacementSensitivity> {
        let seen: Vec<(usize, Camera, nalgebra::Vector2<f64>)> = self
            .cameras
            .iter()
            .enumerate()
            .filter_map(|(k, c)| {
                let c = (*c)?;
                let px = c.project(point).ok()?;
                let inside = c.pose.transform(point).z > 0.0;
                inside.then_some((k, c, px))
            })
            .collect();
        if seen.len() < 2 {
            return None;
        }
        let jacobians = |cameras: &dyn Fn(usize) -> Camera, at: &Vector3<f64>| {
            seen.iter()
                .map(|(k, ..)| Some(cameras(*k).project_with_jacobians(at).ok()?.d_point))
                .collect::<Option<Vec<_>>>()
        };
        let calibrated = jacobians(
            &|k| self.cameras[k].expect("seen cameras have poses"),
            point,
        )?;
        // M(θ')·P: the least-squares inverse of the perturbed cameras' Jacobians (at
        // the point they triangulate from the same pixels) times the calibrated ones'.
        let mapped = |moved: &[Option<Camera>]| -> Option<Matrix3<f64>> {
            let camera = |k: usize| moved[k].expect("seen cameras have poses");
            let views: Vec<View> = seen
                .iter()
                .map(|(k, _, px)| View {
                    camera: camera(*k),
                    pixel: *px,
                })
                .collect();
            let at = triangulate(&views).ok()?.point;
            let perturbed = jacobians(&camera, &at)?;
            let jtj: Matrix3<f64> = perturbed.iter().map(|j| j.transpose() * j).sum();
            let jtp: Matrix3<f64> = perturbed
                .iter()
                .zip(&calibrated)
                .map(|(j, p)| j.transpose() * p)
                .sum();
            Some(jtj.try_inverse()? * jtp)
        };
        let per_parameter = self
            .steps
            .iter()
            .map(|(_, plus, minus, sigma)| Some((mapped(plus)? - mapped(minus)?) / (2.0 * sigma)))
            .collect::<Option<Vec<_>>>()?;
        Some(DisplacementSensitivity {
            per_parameter,
            covariance: self.covariance.clone(),
        })
    }
}

/// Per marker, how a reconstruction's displacements move with the calibration, as
/// `calibration_sensitivity.json` beside its trajectories holds it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensitivityFile {
    /// How the sensitivities were found, in words.
    pub method: String,
    /// The parameters, `CAMERA.P`.
    pub parameters: Vec<String>,
    /// Their covariance, rows (units of the parameters, squared).
    pub covariance: Vec<Vec<f64>>,
    /// Per marker (None: not seen by two cameras), Eₖ per parameter, rows.
    pub markers: Vec<Option<Vec<[[f64; 3]; 3]>>>,
}

impl SensitivityFile {
    /// The file of `per_marker` (each marker's sensitivity to `parameters`).
    pub fn of(
        method: &str,
        parameters: &[String],
        per_marker: &[Option<DisplacementSensitivity>],
    ) -> Self {
        let n = parameters.len();
        let covariance = per_marker
            .iter()
            .flatten()
            .next()
            .map(|s| {
                (0..n)
                    .map(|i| (0..n).map(|j| s.covariance[(i, j)]).collect())
                    .collect()
            })
            .unwrap_or_default();
        let rows = |e: &Matrix3<f64>| std::array::from_fn(|r| std::array::from_fn(|c| e[(r, c)]));
        Self {
            method: method.to_string(),
            parameters: parameters.to_vec(),
            covariance,
            markers: per_marker
                .iter()
                .map(|m| {
                    m.as_ref()
                        .map(|s| s.per_parameter.iter().map(rows).collect())
                })
                .collect(),
        }
    }

    /// The sensitivities again; an error when the covariance is not square over the
    /// parameters or a marker gives another count.
    pub fn sensitivities(&self) -> Result<Vec<Option<DisplacementSensitivity>>, String> {
        let n = self.parameters.len();
        if self.covariance.len() != n || self.covariance.iter().any(|r| r.len() != n) {
            return Err(format!(
                "the covariance is not {n} × {n}, one row per parameter"
            ));
        }
        let covariance = DMatrix::from_fn(n, n, |i, j| self.covariance[i][j]);
        self.markers
            .iter()
            .enumerate()
            .map(|(j, m)| {
                let Some(per) = m else { return Ok(None) };
                if per.len() != n {
                    return Err(format!(
                        "marker {j}: {} matrices for {n} parameters",
                        per.len()
                    ));
                }
                Ok(Some(DisplacementSensitivity {
                    per_parameter: per
                        .iter()
                        .map(|e| Matrix3::from_fn(|r, c| e[r][c]))
                        .collect(),
                    covariance: covariance.clone(),
                }))
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::{Intrinsics, Pose};

    fn pair() -> Vec<Option<Camera>> {
        let k = Intrinsics {
            fx: 1000.0,
            fy: 1000.0,
            cx: 640.0,
            cy: 480.0,
            skew: 0.0,
            dist: [0.0; 5],
        };
        let right = Pose {
            rotation: Rotation3::from_euler_angles(0.0, -0.1, 0.0),
            translation: Vector3::new(-200.0, 0.0, 0.0),
        };
        vec![
            Some(Camera {
                intrinsics: k,
                pose: Pose::identity(),
            }),
            Some(Camera {
                intrinsics: k,
                pose: right,
            }),
        ]
    }

    fn covariance(parameters: &[&str], variances: &[f64]) -> CalibrationCovariance {
        let n = parameters.len();
        CalibrationCovariance {
            source: String::new(),
            parameters: parameters.iter().map(|p| p.to_string()).collect(),
            covariance: (0..n)
                .map(|i| {
                    (0..n)
                        .map(|j| if i == j { variances[i] } else { 0.0 })
                        .collect()
                })
                .collect(),
        }
    }

    #[test]
    fn a_baselines_sigma_scales_points_and_displacements_alike() {
        // σ of tx 0.2 mm on a 200 mm baseline: a relative scale σ of 1e-3 along the
        // baseline, which moves a point 2000 mm away by 2 mm in depth and a 1 mm
        // displacement in depth by 1e-3 mm.
        let cov = covariance(&["right.tx"], &[0.04]);
        let model = CalibrationModel::new(&cov, &["left", "right"], pair()).unwrap();
        let point = Vector3::new(0.0, 0.0, 2000.0);
        let c = model.point_covariance(&[0, 1], &point).unwrap();
        assert!((c[(2, 2)].sqrt() / 2.0 - 1.0).abs() < 0.15, "{c}");
        let s = model.displacement_sensitivity(&point).unwrap();
        let e = s.per_parameter[0] * 0.2;
        assert!((e[(2, 2)].abs() - 1e-3).abs() < 2e-4, "{e}");
    }

    #[test]
    fn a_wrong_name_a_matrix_of_another_size_or_a_negative_variance_is_refused() {
        let names = ["left", "right"];
        let e = covariance(&["middle.fx"], &[1.0])
            .resolve(&names)
            .unwrap_err();
        assert!(e.contains("\"middle.fx\""), "{e}");
        let e = covariance(&["left.focal"], &[1.0])
            .resolve(&names)
            .unwrap_err();
        assert!(e.contains("P one of fx"), "{e}");
        let e = covariance(&["left.fx"], &[-1.0])
            .resolve(&names)
            .unwrap_err();
        assert!(e.contains("variance of left.fx is -1"), "{e}");
        let mut c = covariance(&["left.fx", "left.fy"], &[1.0, 1.0]);
        c.covariance[0].pop();
        assert!(c.resolve(&names).unwrap_err().contains("2 × 2"));
        let mut c = covariance(&["left.fx", "left.fy"], &[1.0, 1.0]);
        c.covariance[0][1] = 2.0;
        c.covariance[1][0] = 2.0;
        assert!(c.resolve(&names).unwrap_err().contains("beyond ±1"));
        c.covariance[1][0] = 0.5;
        assert!(c.resolve(&names).unwrap_err().contains("one way"));
    }
}
