//! The 3-D view's virtual camera: an eye orbiting a target point, with a perspective
//! projection onto a screen rectangle. World frame: the nominal grid's, mm; screen:
//! egui points, y down. The same camera gives the GPU's clip-space matrix and the CPU
//! projection used for picking and labels, so both always agree.

use egui::{Pos2, Rect};
use nalgebra::{Matrix4, Vector3};

/// Vertical field of view (rad).
pub const FOV_Y_RAD: f64 = 0.6;

/// An orbit camera looking at a rectangle of the screen.
#[derive(Debug, Clone)]
pub struct OrbitCamera {
    /// Eye position (mm).
    pub eye: Vector3<f64>,
    /// Unit viewing direction.
    pub forward: Vector3<f64>,
    /// Unit screen-right direction.
    pub right: Vector3<f64>,
    /// Unit screen-up direction.
    pub up: Vector3<f64>,
    /// Focal length (points).
    pub focal_pt: f64,
    /// The screen rectangle (points).
    pub rect: Rect,
}

impl OrbitCamera {
    /// The eye at `distance_mm` from `target`, at azimuth `yaw_rad` about the world's y
    /// axis and elevation `pitch_rad`, looking at `target`, drawing into `rect`.
    pub fn new(
        yaw_rad: f64,
        pitch_rad: f64,
        distance_mm: f64,
        target: Vector3<f64>,
        rect: Rect,
    ) -> Self {
        let (cy, sy) = (yaw_rad.cos(), yaw_rad.sin());
        let (cp, sp) = (pitch_rad.cos(), pitch_rad.sin());
        let eye = target + Vector3::new(sy * cp, sp, cy * cp) * distance_mm;
        let forward = (target - eye).normalize();
        let right = forward.cross(&Vector3::y()).normalize();
        let up = right.cross(&forward);
        let focal_pt = 0.5 * rect.height().max(1.0) as f64 / (FOV_Y_RAD / 2.0).tan();
        Self {
            eye,
            forward,
            right,
            up,
            focal_pt,
            rect,
        }
    }

    /// Screen position (points) and depth along the view (mm) of a world point; None
    /// behind the eye.
    pub fn project(&self, p: &Vector3<f64>) -> Option<(Pos2, f64)> {
        let d = p - self.eye;
        let z = d.dot(&self.forward);
        if z < 1.0 {
            return None;
        }
        let x = self.focal_pt * d.dot(&self.right) / z;
        let y = self.focal_pt * d.dot(&self.up) / z;
        let c = self.rect.center();
        Some((Pos2::new(c.x + x as f32, c.y - y as f32), z))
    }

    /// World-to-clip matrix for wgpu (depth 0 at `near_mm`, 1 at `far_mm`); the same
    /// projection as [`OrbitCamera::project`] once clip space is mapped onto `rect`.
    pub fn view_proj(&self, near_mm: f64, far_mm: f64) -> Matrix4<f32> {
        let fy = 2.0 * self.focal_pt / self.rect.height().max(1.0) as f64;
        let fx = 2.0 * self.focal_pt / self.rect.width().max(1.0) as f64;
        let a = far_mm / (far_mm - near_mm);
        let b = -far_mm * near_mm / (far_mm - near_mm);
        let row = |v: &Vector3<f64>, s: f64| [s * v.x, s * v.y, s * v.z, -s * v.dot(&self.eye)];
        let r0 = row(&self.right, fx);
        let r1 = row(&self.up, fy);
        let r3 = row(&self.forward, 1.0);
        let r2 = [a * r3[0], a * r3[1], a * r3[2], a * r3[3] + b];
        Matrix4::from_row_slice(&[r0, r1, r2, r3].concat()).cast::<f32>()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clip_matrix_and_cpu_projection_agree() {
        let rect = Rect::from_min_size(Pos2::new(230.0, 60.0), egui::vec2(1040.0, 650.0));
        let cam = OrbitCamera::new(0.5, 0.6, 1400.0, Vector3::new(200.0, 100.0, 0.0), rect);
        let m = cam.view_proj(10.0, 10_000.0);
        for p in [
            Vector3::new(0.0, 0.0, 0.0),
            Vector3::new(400.0, 200.0, 5.0),
            Vector3::new(-300.0, 50.0, 250.0),
        ] {
            let (screen, depth) = cam.project(&p).expect("in front");
            let clip = m * nalgebra::Vector4::new(p.x as f32, p.y as f32, p.z as f32, 1.0);
            let ndc = clip.xyz() / clip.w;
            let sx = rect.center().x + ndc.x * rect.width() / 2.0;
            let sy = rect.center().y - ndc.y * rect.height() / 2.0;
            assert!((sx - screen.x).abs() < 0.01, "{sx} vs {}", screen.x);
            assert!((sy - screen.y).abs() < 0.01, "{sy} vs {}", screen.y);
            assert!((clip.w as f64 - depth).abs() < 1e-3);
            assert!((0.0..=1.0).contains(&ndc.z));
        }
    }
}
