//! Cubic polynomials in x (m), stored highest power first `[c3, c2, c1, c0]` as OpenPilot does.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// `y(x) = c3·x³ + c2·x² + c1·x + c0`; coefficients highest power first.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(transparent)]
pub struct Cubic(pub [f64; 4]);

impl Cubic {
    pub const ZERO: Cubic = Cubic([0.0; 4]);

    /// A constant offset.
    pub fn constant(c0: f64) -> Cubic {
        Cubic([0.0, 0.0, 0.0, c0])
    }

    pub fn c0(&self) -> f64 {
        self.0[3]
    }

    pub fn eval(&self, x: f64) -> f64 {
        let [a, b, c, d] = self.0;
        ((a * x + b) * x + c) * x + d
    }

    /// dy/dx.
    pub fn slope(&self, x: f64) -> f64 {
        let [a, b, c, _] = self.0;
        (3.0 * a * x + 2.0 * b) * x + c
    }

    /// d²y/dx².
    pub fn curvature_term(&self, x: f64) -> f64 {
        let [a, b, _, _] = self.0;
        6.0 * a * x + 2.0 * b
    }

    /// The same curve shifted by `dy`.
    pub fn offset(&self, dy: f64) -> Cubic {
        let mut c = self.0;
        c[3] += dy;
        Cubic(c)
    }

    pub fn scale(&self, k: f64) -> Cubic {
        Cubic(self.0.map(|c| c * k))
    }

    /// Coefficient-wise sum.
    pub fn add(&self, other: &Cubic) -> Cubic {
        Cubic(std::array::from_fn(|i| self.0[i] + other.0[i]))
    }

    pub fn is_finite(&self) -> bool {
        self.0.iter().all(|c| c.is_finite())
    }
}

/// OpenPilot's `interp`: piecewise linear through `(xp, fp)`, clamped at both ends.
pub fn interp(x: f64, xp: &[f64], fp: &[f64]) -> f64 {
    debug_assert_eq!(xp.len(), fp.len());
    let (Some(&x0), Some(&xn)) = (xp.first(), xp.last()) else { return f64::NAN };
    if x <= x0 {
        return fp[0];
    }
    if x >= xn {
        return fp[fp.len() - 1];
    }
    let i = xp.partition_point(|&v| v <= x).max(1) - 1;
    let t = (x - xp[i]) / (xp[i + 1] - xp[i]);
    fp[i] + t * (fp[i + 1] - fp[i])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eval_and_derivatives() {
        let p = Cubic([1.0, -2.0, 3.0, 4.0]);
        assert_eq!(p.eval(2.0), 8.0 - 8.0 + 6.0 + 4.0);
        assert_eq!(p.slope(2.0), 12.0 - 8.0 + 3.0);
        assert_eq!(p.curvature_term(2.0), 12.0 - 4.0);
        assert_eq!(p.offset(1.0).c0(), 5.0);
        assert_eq!(p.add(&p.scale(-1.0)), Cubic::ZERO);
    }

    #[test]
    fn interp_clamps_and_interpolates() {
        assert_eq!(interp(-1.0, &[0.0, 31.0], &[2.8, 3.5]), 2.8);
        assert_eq!(interp(40.0, &[0.0, 31.0], &[2.8, 3.5]), 3.5);
        assert!((interp(15.5, &[0.0, 31.0], &[2.8, 3.5]) - 3.15).abs() < 1e-12);
        assert_eq!(interp(2.25, &[2.0, 2.5], &[1.0, 0.0]), 0.5);
        assert_eq!(interp(1.0, &[0.0, 1.0, 2.0], &[0.0, 10.0, 0.0]), 10.0);
    }
}
