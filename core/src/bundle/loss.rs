//! Robust losses on the squared residual norm of one observation.

/// Robust loss on the squared residual norm `s = ‖r‖²` of one observation (px²).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Loss {
    /// Ordinary least squares, `ρ(s) = s`.
    Squared,
    /// Huber, quadratic up to `scale_px`, linear beyond.
    Huber {
        /// Residual norm where the loss turns linear (px).
        scale_px: f64,
    },
    /// Cauchy, `ρ(s) = c² ln(1 + s/c²)`.
    Cauchy {
        /// Scale c (px).
        scale_px: f64,
    },
}

impl Loss {
    /// `(ρ(s), ρ'(s))` for a squared residual norm `s`.
    pub fn evaluate(&self, s: f64) -> (f64, f64) {
        match *self {
            Loss::Squared => (s, 1.0),
            Loss::Huber { scale_px } => {
                let c2 = scale_px * scale_px;
                if s <= c2 {
                    (s, 1.0)
                } else {
                    let r = s.sqrt();
                    (2.0 * scale_px * r - c2, scale_px / r)
                }
            }
            Loss::Cauchy { scale_px } => {
                let c2 = scale_px * scale_px;
                (c2 * (s / c2).ln_1p(), 1.0 / (1.0 + s / c2))
            }
        }
    }
}
