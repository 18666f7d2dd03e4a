//! The non-linear response curve of the simulated camera's 8-bit (JPEG-like) frames: a gamma
//! followed by a soft shoulder, `y = (1 + s)·u / (u + s)` with `u = x^(1/γ)`, mapping normalised
//! exposure x ∈ [0, 1] (0 = black level, 1 = white level) to y ∈ [0, 1]; the byte is round(255·y).

/// Gamma and shoulder of the response curve; monotone, with f(0) = 0 and f(1) = 1.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ResponseCurve {
    pub gamma: f64,
    /// Smaller values compress the highlights more; > 0.
    pub shoulder: f64,
}

impl Default for ResponseCurve {
    /// The curve every simulated camera uses: γ = 2.2, shoulder 0.6.
    fn default() -> Self {
        Self {
            gamma: 2.2,
            shoulder: 0.6,
        }
    }
}

impl ResponseCurve {
    /// Response to normalised exposure `x` (clamped to [0, 1]).
    pub fn apply(&self, x: f64) -> f64 {
        let u = x.clamp(0.0, 1.0).powf(1.0 / self.gamma);
        (1.0 + self.shoulder) * u / (u + self.shoulder)
    }

    /// Normalised exposure giving response `y` (clamped to [0, 1]).
    pub fn inverse(&self, y: f64) -> f64 {
        let y = y.clamp(0.0, 1.0);
        let u = self.shoulder * y / (1.0 + self.shoulder - y);
        u.powf(self.gamma)
    }

    /// The 8-bit value of normalised exposure `x`.
    pub fn to_byte(&self, x: f64) -> u8 {
        (255.0 * self.apply(x)).round() as u8
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn endpoints_monotone_and_invertible() {
        let curve = ResponseCurve::default();
        assert_eq!(curve.apply(0.0), 0.0);
        assert!((curve.apply(1.0) - 1.0).abs() < 1e-15);
        let mut previous = -1.0;
        for i in 0..=1000 {
            let x = i as f64 / 1000.0;
            let y = curve.apply(x);
            assert!(y > previous, "not increasing at x = {x}");
            previous = y;
            assert!(
                (curve.inverse(y) - x).abs() < 1e-12,
                "inverse off at x = {x}"
            );
        }
    }

    #[test]
    fn is_non_linear_with_lifted_shadows() {
        let curve = ResponseCurve::default();
        // Independent evaluation at x = 0.18: u = 0.18^(1/2.2) = 0.45865, y = 1.6·u / (u + 0.6).
        let u = 0.18f64.powf(1.0 / 2.2);
        assert!((curve.apply(0.18) - 1.6 * u / (u + 0.6)).abs() < 1e-15);
        assert!(curve.apply(0.18) > 0.6);
        assert_eq!(curve.to_byte(1.0), 255);
        assert_eq!(curve.to_byte(0.0), 0);
    }
}
