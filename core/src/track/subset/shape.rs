//! A subset's shape function: how a point (Δx, Δy) of the reference subset, taken from
//! the subset's centre, moves into the current frame — a translation, a first-order
//! (affine) or a second-order (quadratic) displacement field — and the inverse
//! compositional update, done on the 6 × 6 matrix that maps the lifted vector
//! (Δx², ΔxΔy, Δy², Δx, Δy, 1) (Gao et al. 2015; exact for the translation and the
//! affine shape, second-order exact for the quadratic one).

use nalgebra::{Matrix6, SVector, Vector2};

/// The shape function of a subset.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Shape {
    /// Rigid translation (u, v): 2 parameters, for small windows.
    Translation,
    /// First order: u, ∂u/∂x, ∂u/∂y and the same for v (6 parameters).
    Affine,
    /// Second order: the affine terms and ∂²u/∂x², ∂²u/∂x∂y, ∂²u/∂y² for u and v
    /// (12 parameters).
    Quadratic,
}

impl Shape {
    /// Parameters fitted.
    pub fn parameters(self) -> usize {
        match self {
            Self::Translation => 2,
            Self::Affine => 6,
            Self::Quadratic => 12,
        }
    }

    /// Parses `translation`, `affine` or `quadratic`.
    pub fn parse(text: &str) -> Option<Self> {
        match text {
            "translation" => Some(Self::Translation),
            "affine" => Some(Self::Affine),
            "quadratic" => Some(Self::Quadratic),
            _ => None,
        }
    }

    /// The name [`Self::parse`] reads.
    pub fn name(self) -> &'static str {
        match self {
            Self::Translation => "translation",
            Self::Affine => "affine",
            Self::Quadratic => "quadratic",
        }
    }
}

/// Where the parameters of `Shape::parameters() == N` sit in [`Warp::p`].
const fn slots<const N: usize>() -> &'static [usize] {
    match N {
        2 => &[0, 6],
        6 => &[0, 1, 2, 6, 7, 8],
        _ => &[0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11],
    }
}

/// A displacement field about a subset's centre (px and px per px):
/// `p = [u, ux, uy, uxx, uxy, uyy, v, vx, vy, vxx, vxy, vyy]`, where
/// u(Δ) = u + ux·Δx + uy·Δy + ½uxx·Δx² + uxy·ΔxΔy + ½uyy·Δy², and v(Δ) likewise.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Warp {
    /// The parameters, in the order above.
    pub p: [f64; 12],
}

impl Warp {
    /// A pure translation (px).
    pub fn translation(d: Vector2<f64>) -> Self {
        let mut p = [0.0; 12];
        p[0] = d.x;
        p[6] = d.y;
        Self { p }
    }

    /// A rotation by `angle_rad` (about the subset's centre) with a translation `d`.
    pub fn rotation(angle_rad: f64, d: Vector2<f64>) -> Self {
        let (s, c) = angle_rad.sin_cos();
        let mut w = Self::translation(d);
        w.p[1] = c - 1.0;
        w.p[2] = -s;
        w.p[7] = s;
        w.p[8] = c - 1.0;
        w
    }

    /// The displacement of the centre (px).
    pub fn displacement(&self) -> Vector2<f64> {
        Vector2::new(self.p[0], self.p[6])
    }

    /// The displacement (px) of the reference point Δ (px from the centre).
    #[inline(always)]
    pub fn displacement_at(&self, dx: f64, dy: f64) -> Vector2<f64> {
        let p = &self.p;
        let q = |o: usize| {
            p[o] + p[o + 1] * dx
                + p[o + 2] * dy
                + 0.5 * p[o + 3] * dx * dx
                + p[o + 4] * dx * dy
                + 0.5 * p[o + 5] * dy * dy
        };
        Vector2::new(q(0), q(6))
    }

    /// This field seen from a point `offset` px away: the same displacement field,
    /// expanded about that point (the start of a neighbour in reliability-guided
    /// propagation).
    pub fn moved_by(&self, offset: Vector2<f64>) -> Self {
        let (dx, dy) = (offset.x, offset.y);
        let d = self.displacement_at(dx, dy);
        let p = &self.p;
        let mut out = *p;
        for (o, at) in [(0, d.x), (6, d.y)] {
            out[o] = at;
            out[o + 1] = p[o + 1] + p[o + 3] * dx + p[o + 4] * dy;
            out[o + 2] = p[o + 2] + p[o + 4] * dx + p[o + 5] * dy;
        }
        Self { p: out }
    }

    /// The parameters a shape with N parameters fits.
    pub fn active<const N: usize>(&self) -> SVector<f64, N> {
        SVector::from_fn(|i, _| self.p[slots::<N>()[i]])
    }

    /// A warp from the N fitted parameters (the others zero).
    pub fn from_active<const N: usize>(v: &SVector<f64, N>) -> Self {
        let mut p = [0.0; 12];
        for (i, &s) in slots::<N>().iter().enumerate() {
            p[s] = v[i];
        }
        Self { p }
    }

    /// The 6 × 6 matrix mapping the lifted reference vector to the lifted warped one.
    fn lifted(&self) -> Matrix6<f64> {
        let p = &self.p;
        let (u, a, b, a1, a2, a3) = (p[0], 1.0 + p[1], p[2], 0.5 * p[3], p[4], 0.5 * p[5]);
        let (v, c, d, b1, b2, b3) = (p[6], p[7], 1.0 + p[8], 0.5 * p[9], p[10], 0.5 * p[11]);
        Matrix6::from_row_slice(&[
            2.0 * u * a1 + a * a,
            2.0 * u * a2 + 2.0 * a * b,
            2.0 * u * a3 + b * b,
            2.0 * u * a,
            2.0 * u * b,
            u * u,
            u * b1 + v * a1 + a * c,
            u * b2 + v * a2 + a * d + b * c,
            u * b3 + v * a3 + b * d,
            u * c + v * a,
            u * d + v * b,
            u * v,
            2.0 * v * b1 + c * c,
            2.0 * v * b2 + 2.0 * c * d,
            2.0 * v * b3 + d * d,
            2.0 * v * c,
            2.0 * v * d,
            v * v,
            a1,
            a2,
            a3,
            a,
            b,
            u,
            b1,
            b2,
            b3,
            c,
            d,
            v,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            1.0,
        ])
    }

    /// The inverse compositional update W(p) ← W(p) ∘ W(Δp)⁻¹; None when W(Δp) cannot
    /// be inverted.
    pub fn compose_inverse(&self, step: &Warp) -> Option<Warp> {
        let second_order = |w: &Warp| [3, 4, 5, 9, 10, 11].iter().any(|&k| w.p[k] != 0.0);
        if !second_order(self) && !second_order(step) {
            return self.compose_inverse_affine(step);
        }
        let m = self.lifted() * step.lifted().try_inverse()?;
        let mut p = [0.0; 12];
        for (o, row) in [(0usize, 3usize), (6, 4)] {
            p[o] = m[(row, 5)];
            p[o + 1] = m[(row, 3)] - if o == 0 { 1.0 } else { 0.0 };
            p[o + 2] = m[(row, 4)] - if o == 6 { 1.0 } else { 0.0 };
            p[o + 3] = 2.0 * m[(row, 0)];
            p[o + 4] = m[(row, 1)];
            p[o + 5] = 2.0 * m[(row, 2)];
        }
        p.iter().all(|v| v.is_finite()).then_some(Warp { p })
    }
}

impl Warp {
    /// [`Self::compose_inverse`] of first-order warps, on their 3 × 3 matrices.
    fn compose_inverse_affine(&self, step: &Warp) -> Option<Warp> {
        let matrix = |w: &Warp| {
            let p = &w.p;
            nalgebra::Matrix3::new(
                1.0 + p[1],
                p[2],
                p[0],
                p[7],
                1.0 + p[8],
                p[6],
                0.0,
                0.0,
                1.0,
            )
        };
        let m = matrix(self) * matrix(step).try_inverse()?;
        let mut p = [0.0; 12];
        p[0] = m[(0, 2)];
        p[1] = m[(0, 0)] - 1.0;
        p[2] = m[(0, 1)];
        p[6] = m[(1, 2)];
        p[7] = m[(1, 0)];
        p[8] = m[(1, 1)] - 1.0;
        p.iter().all(|v| v.is_finite()).then_some(Warp { p })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inverse_composition_undoes_the_step() {
        let w = Warp {
            p: [
                3.2, 0.05, -0.12, 0.001, -0.002, 0.0005, -1.7, 0.1, 0.03, -0.001, 0.0, 0.002,
            ],
        };
        // W ∘ W⁻¹ = identity, to second order for the quadratic shape.
        let id = w.compose_inverse(&w).unwrap();
        assert!(id.p.iter().all(|v| v.abs() < 0.02), "{:?}", id.p);
        // Affine: exact, and the composed field moves points as the two applied in turn.
        let affine = Warp {
            p: [
                3.2, 0.05, -0.12, 0.0, 0.0, 0.0, -1.7, 0.1, 0.03, 0.0, 0.0, 0.0,
            ],
        };
        let step = Warp {
            p: [
                0.3, 0.01, 0.02, 0.0, 0.0, 0.0, -0.2, -0.01, 0.015, 0.0, 0.0, 0.0,
            ],
        };
        let composed = affine.compose_inverse(&step).unwrap();
        for (x, y) in [(4.0, -3.0), (-10.0, 7.5)] {
            // step maps q = Δ + d_step(Δ) ... composed(q) = affine(Δ).
            let q = Vector2::new(x, y) + step.displacement_at(x, y);
            let lhs = q + composed.displacement_at(q.x, q.y);
            let rhs = Vector2::new(x, y) + affine.displacement_at(x, y);
            assert!((lhs - rhs).norm() < 1e-9, "{lhs} {rhs}");
        }
        assert!(
            affine
                .compose_inverse(&affine)
                .unwrap()
                .p
                .iter()
                .all(|v| v.abs() < 1e-12)
        );
    }

    #[test]
    fn a_field_moved_to_a_neighbour_predicts_its_displacement() {
        let w = Warp {
            p: [
                1.0, 0.02, -0.03, 0.001, 0.002, -0.001, 2.0, 0.01, 0.04, 0.0, -0.002, 0.003,
            ],
        };
        let off = Vector2::new(6.0, -4.0);
        let n = w.moved_by(off);
        for (x, y) in [(0.0, 0.0), (3.0, 2.0)] {
            let a = w.displacement_at(off.x + x, off.y + y);
            let b = n.displacement_at(x, y);
            assert!((a - b).norm() < 1e-12, "{a} {b}");
        }
        let r = Warp::rotation(0.2, Vector2::new(1.0, 2.0));
        let d = r.displacement_at(10.0, 0.0);
        assert!(
            (d - Vector2::new(10.0 * 0.2f64.cos() - 10.0 + 1.0, 10.0 * 0.2f64.sin() + 2.0)).norm()
                < 1e-12
        );
    }
}
