//! OpenPilot's lane polynomial fit (`poly_fit` in modeld, v0.6.6).
//!
//! Weighted least squares of a cubic with the constant term pinned to the first point:
//! `y0 = y[0]`; fit `a, b, c` of `a·x³ + b·x² + c·x` to `y − y0`, each row scaled by `1/std_i`
//! (so squared residuals are weighted by `1/std_i²`); columns are scaled for conditioning as
//! OpenPilot does. Units: x and y in metres, std in metres.

pub use crate::error::FitError;
use alc_core::Cubic;
use nalgebra::{Matrix3, Vector3};

/// Smallest std accepted as a weight (avoids infinite weights on a zero std).
const MIN_STD_M: f64 = 1e-4;

/// Fits `y(x)` by OpenPilot's pinned weighted least squares.
pub fn fit_pinned_cubic(x: &[f32], y: &[f32], std: &[f32]) -> Result<Cubic, FitError> {
    fit_pinned_cubic_f64(
        x.iter().map(|&v| f64::from(v)),
        y.iter().map(|&v| f64::from(v)),
        std.iter().map(|&v| f64::from(v)),
        (x.len(), y.len(), std.len()),
    )
}

/// The same fit on f64 inputs (e.g. uncertainty bounds).
pub fn fit_pinned_cubic_f64(
    x: impl Iterator<Item = f64> + Clone,
    y: impl Iterator<Item = f64> + Clone,
    std: impl Iterator<Item = f64> + Clone,
    lens: (usize, usize, usize),
) -> Result<Cubic, FitError> {
    let (nx, ny, ns) = lens;
    if nx != ny || nx != ns {
        return Err(FitError::LengthMismatch { x: nx, y: ny, std: ns });
    }
    if nx < 4 {
        return Err(FitError::TooFewPoints(nx));
    }
    let mut y0 = f64::NAN;
    // Accumulate the normal equations of the row-scaled system.
    let mut ata = Matrix3::<f64>::zeros();
    let mut atb = Vector3::<f64>::zeros();
    for (i, ((xi, yi), si)) in x.zip(y).zip(std).enumerate() {
        if !(xi.is_finite() && yi.is_finite() && si.is_finite() && si > 0.0) {
            return Err(FitError::BadPoint(i));
        }
        if i == 0 {
            y0 = yi;
        }
        let w = 1.0 / si.max(MIN_STD_M);
        let row = Vector3::new(xi * xi * xi, xi * xi, xi) * w;
        ata += row * row.transpose();
        atb += row * ((yi - y0) * w);
    }
    // Column scaling (OpenPilot: 1/sqrt(sum of squares) per column).
    let scale = Vector3::from_fn(|j, _| {
        let s = ata[(j, j)].sqrt();
        if s > 0.0 { 1.0 / s } else { 1.0 }
    });
    let d = Matrix3::from_diagonal(&scale);
    let scaled = d * ata * d;
    let rhs = d * atb;
    let p = scaled.cholesky().ok_or(FitError::Singular)?.solve(&rhs);
    let p = d * p;
    let poly = Cubic([p[0], p[1], p[2], y0]);
    if poly.is_finite() { Ok(poly) } else { Err(FitError::Singular) }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn grid(n: usize) -> Vec<f32> {
        (0..n).map(|i| i as f32).collect()
    }

    #[test]
    fn exact_cubic_is_recovered() {
        let x = grid(192);
        let truth = Cubic([1e-6, -2e-4, 0.01, 1.8]);
        let y: Vec<f32> = x.iter().map(|&v| truth.eval(f64::from(v)) as f32).collect();
        let std: Vec<f32> = x.iter().map(|&v| 0.05 + 0.003 * v).collect();
        let p = fit_pinned_cubic(&x, &y, &std).expect("fits");
        for (a, b) in p.0.iter().zip(truth.0) {
            assert!((a - b).abs() < 1e-6 * (1.0 + b.abs()), "{p:?}");
        }
    }

    #[test]
    fn constant_term_is_pinned_to_the_first_point() {
        // A line with an outlier at x = 0: an unpinned fit would ignore it, the pinned one keeps it.
        let x = grid(50);
        let mut y = vec![1.0f32; 50];
        y[0] = 1.5;
        let p = fit_pinned_cubic(&x, &y, &[0.1; 50]).expect("fits");
        assert_eq!(p.c0(), 1.5);
    }

    #[test]
    fn weights_are_one_over_std() {
        // Two clusters disagree; the low-std points win in proportion to 1/std².
        let x: Vec<f32> = vec![0.0, 10.0, 10.0, 20.0, 20.0, 30.0, 30.0];
        let y: Vec<f32> = vec![0.0, 1.0, -1.0, 2.0, -2.0, 3.0, -3.0];
        let std: Vec<f32> = vec![1.0, 0.1, 1.0, 0.1, 1.0, 0.1, 1.0];
        let p = fit_pinned_cubic(&x, &y, &std).expect("fits");
        // Hand-computed: with 1/std² weights 100:1 the fit follows y = x/10 almost exactly.
        let expect = 99.0 / 101.0;
        for &xi in &[10.0, 20.0, 30.0] {
            assert!((p.eval(xi) - expect * xi / 10.0).abs() < 1e-6, "{}", p.eval(xi));
        }
    }

    #[test]
    fn degenerate_inputs_are_errors() {
        assert_eq!(fit_pinned_cubic(&[0.0, 1.0], &[0.0, 1.0], &[1.0, 1.0]), Err(FitError::TooFewPoints(2)));
        assert!(matches!(fit_pinned_cubic(&grid(5), &[0.0; 4], &[1.0; 5]), Err(FitError::LengthMismatch { .. })));
        let mut y = vec![0.0; 10];
        y[3] = f32::NAN;
        assert_eq!(fit_pinned_cubic(&grid(10), &y, &[1.0; 10]), Err(FitError::BadPoint(3)));
        assert_eq!(fit_pinned_cubic(&grid(10), &[0.0; 10], &[0.0; 10]), Err(FitError::BadPoint(0)));
        // All x equal: no information on the shape.
        assert_eq!(fit_pinned_cubic(&[1.0; 6], &[0.0; 6], &[1.0; 6]), Err(FitError::Singular));
    }

    proptest! {
        #[test]
        fn fit_of_noise_free_cubic_is_exact(a in -1e-5f64..1e-5, b in -1e-3f64..1e-3, c in -0.05f64..0.05, d in -3.0f64..3.0) {
            let x = grid(100);
            let truth = Cubic([a, b, c, d]);
            let y: Vec<f32> = x.iter().map(|&v| truth.eval(f64::from(v)) as f32).collect();
            let p = fit_pinned_cubic(&x, &y, &[0.2; 100]).expect("fits");
            for xi in [0.0, 30.0, 60.0, 99.0] {
                prop_assert!((p.eval(xi) - truth.eval(xi)).abs() < 1e-3);
            }
        }
    }
}
