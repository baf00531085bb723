//! Uncertainty-bounded lanes (paper §III-B): with y left-positive the left bound is
//! `μ_i − σ_total,i` and the right bound `μ_i + σ_total,i` — both move inward, the
//! conservative corridor. Each bound is fitted with a cubic whose constant term is pinned to
//! the bound at the first point (as OpenPilot's own fit pins it), minimising the weighted L1
//! error `Σ ω_i·|p(x_i) − bound_i|`, `ω_i = 1/σ_data,i` — a linear programme solved exactly
//! by clarabel — or, as an option, the weighted least squares of OpenPilot's fit.

use crate::fit::{fit_pinned_cubic_f64, FitError};
use alc_core::{Cubic, LaneLine};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use serde::{Deserialize, Serialize};

/// How a bound is fitted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum BoundFit {
    /// Weighted L1 (the paper's choice), solved as an LP.
    L1,
    /// Weighted least squares (OpenPilot's fit applied to the bound).
    Wls,
}

/// Total std per point: `sqrt(σ_data² + σ_model²)`; `σ_model` absent counts as unavailable,
/// not zero — the caller decides (`None` here returns the data std).
pub fn total_std(line: &LaneLine) -> Vec<f64> {
    let model = (!line.model_std_m.is_empty()).then_some(&line.model_std_m);
    line.std_m
        .iter()
        .enumerate()
        .map(|(i, &d)| {
            let d = f64::from(d);
            match model {
                Some(m) => (d * d + f64::from(m[i]).powi(2)).sqrt(),
                None => d,
            }
        })
        .collect()
}

/// The near range the per-frame uncertainty summaries cover, m.
pub const NEAR_RANGE_M: f32 = 50.0;

/// Mean total std of a line over its points with `x ≤ max_x`; NaN when there are none.
pub fn mean_total_std(line: &LaneLine, x: &[f32], max_x: f32) -> f64 {
    let sel: Vec<f64> = x.iter().zip(total_std(line)).filter(|(xi, _)| **xi <= max_x).map(|(_, s)| s).collect();
    if sel.is_empty() { f64::NAN } else { sel.iter().sum::<f64>() / sel.len() as f64 }
}

/// A frame's near-range σ_total: the mean over its left and right lines within
/// [`NEAR_RANGE_M`] — what the window detector and the mitigation's σ trigger key on.
pub fn sigma_total_near(frame: &alc_core::LanePerception) -> f64 {
    (mean_total_std(&frame.left, &frame.x_m, NEAR_RANGE_M) + mean_total_std(&frame.right, &frame.x_m, NEAR_RANGE_M)) / 2.0
}

/// The inward bound of a line: `side = +1` for the left line (bound = μ − σ), −1 for the right.
pub fn bound_points(line: &LaneLine, side: f64) -> Vec<f64> {
    line.y_m.iter().zip(total_std(line)).map(|(&y, s)| f64::from(y) - side * s).collect()
}

/// Fits one bound (builds a fresh solver; [`BoundFitter`] keeps one across frames).
pub fn fit_bound(x: &[f32], bound: &[f64], data_std: &[f32], how: BoundFit) -> Result<Cubic, FitError> {
    BoundFitter::default().fit(x, bound, data_std, how)
}

/// Fits bounds frame after frame. The L1 programme's constraint matrix depends only on the x
/// grid, so its clarabel solver is built once per grid and updated in place (`q`, `b`).
#[derive(Default)]
pub struct BoundFitter {
    l1: Option<(Vec<f32>, DefaultSolver<f64>)>,
}

impl std::fmt::Debug for BoundFitter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BoundFitter").field("grid_points", &self.l1.as_ref().map(|(x, _)| x.len())).finish()
    }
}

impl Clone for BoundFitter {
    fn clone(&self) -> Self {
        BoundFitter::default()
    }
}

impl BoundFitter {
    /// Fits one bound.
    pub fn fit(&mut self, x: &[f32], bound: &[f64], data_std: &[f32], how: BoundFit) -> Result<Cubic, FitError> {
        if x.len() != bound.len() || x.len() != data_std.len() {
            return Err(FitError::LengthMismatch { x: x.len(), y: bound.len(), std: data_std.len() });
        }
        if x.len() < 4 {
            return Err(FitError::TooFewPoints(x.len()));
        }
        match how {
            BoundFit::Wls => fit_pinned_cubic_f64(
                x.iter().map(|&v| f64::from(v)),
                bound.iter().copied(),
                data_std.iter().map(|&v| f64::from(v)),
                (x.len(), bound.len(), data_std.len()),
            ),
            BoundFit::L1 => self.fit_l1(x, bound, data_std),
        }
    }

    /// The weighted-L1 pinned fit as an LP: variables `[a', b', c', t_1..t_n]` (coefficients in
    /// x scaled to 0..1 for conditioning), minimise `Σ ω_i t_i` s.t. `|p(x_i) − (b_i − b_0)| ≤ t_i`.
    fn fit_l1(&mut self, x: &[f32], bound: &[f64], data_std: &[f32]) -> Result<Cubic, FitError> {
        let n = x.len();
        for i in 0..n {
            if !(x[i].is_finite() && bound[i].is_finite() && data_std[i].is_finite() && data_std[i] > 0.0) {
                return Err(FitError::BadPoint(i));
            }
        }
        let b0 = bound[0];
        let scale = f64::from(x[n - 1]).abs().max(1.0);
        let mut q = vec![0.0; 3 + n];
        for i in 0..n {
            q[3 + i] = 1.0 / f64::from(data_std[i]).max(1e-4);
        }
        let mut b = Vec::with_capacity(2 * n);
        for &bi in bound {
            b.extend([bi - b0, -(bi - b0)]);
        }
        let reuse = self.l1.as_mut().filter(|(grid, _)| grid.as_slice() == x).is_some_and(|(_, s)| s.update_q(&q).and_then(|_| s.update_b(&b)).is_ok());
        if !reuse {
            let solver = l1_solver(x, scale, &q, &b)?;
            self.l1 = Some((x.to_vec(), solver));
        }
        let Some((_, solver)) = self.l1.as_mut() else { return Err(FitError::SolverSetup) };
        solver.solve();
        let status = solver.solution.status;
        if !matches!(status, SolverStatus::Solved | SolverStatus::AlmostSolved) {
            self.l1 = None;
            return Err(FitError::Solver { status });
        }
        let s = &solver.solution.x;
        let poly = Cubic([s[0] / scale.powi(3), s[1] / scale.powi(2), s[2] / scale, b0]);
        if poly.is_finite() { Ok(poly) } else { Err(FitError::Singular) }
    }
}

/// The L1 programme for grid `x`: A in CSC, columns a', b', c' touch every row, column t_i
/// touches rows 2i, 2i+1.
fn l1_solver(x: &[f32], scale: f64, q: &[f64], b: &[f64]) -> Result<DefaultSolver<f64>, FitError> {
    let n = x.len();
    let nv = 3 + n;
    let mut colptr = vec![0];
    let mut rowval = Vec::with_capacity(8 * n);
    let mut nzval = Vec::with_capacity(8 * n);
    for p in (1..=3).rev() {
        for (i, &xi) in x.iter().enumerate() {
            let u = (f64::from(xi) / scale).powi(p);
            rowval.extend([2 * i, 2 * i + 1]);
            nzval.extend([u, -u]);
        }
        colptr.push(rowval.len());
    }
    for i in 0..n {
        rowval.extend([2 * i, 2 * i + 1]);
        nzval.extend([-1.0, -1.0]);
        colptr.push(rowval.len());
    }
    let a = CscMatrix::new(2 * n, nv, colptr, rowval, nzval);
    let p = CscMatrix::zeros((nv, nv));
    let settings = DefaultSettingsBuilder::default().verbose(false).presolve_enable(false).tol_gap_abs(1e-7).tol_gap_rel(1e-7).tol_feas(1e-7).iterative_refinement_enable(false).build().map_err(|_| FitError::SolverSetup)?;
    let cones = [SupportedConeT::NonnegativeConeT(2 * n)];
    DefaultSolver::new(&p, q, &a, b, &cones, settings).map_err(|_| FitError::SolverSetup)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(n: usize) -> Vec<f32> {
        (0..n).map(|i| i as f32).collect()
    }

    #[test]
    fn bounds_move_inward() {
        let l = LaneLine { y_m: vec![1.8; 3], std_m: vec![0.3, 0.4, 0.0], prob: 0.9, model_std_m: vec![0.4, 0.3, 0.0] };
        let b = bound_points(&l, 1.0);
        assert!((b[0] - 1.3).abs() < 1e-6 && (b[1] - 1.3).abs() < 1e-6 && (b[2] - 1.8).abs() < 1e-6);
        let r = LaneLine { y_m: vec![-1.8; 3], ..l.clone() };
        assert!((bound_points(&r, -1.0)[0] + 1.3).abs() < 1e-6);
        let no_model = LaneLine { model_std_m: vec![], ..l };
        assert!((total_std(&no_model)[1] - 0.4).abs() < 1e-6);
    }

    #[test]
    fn l1_fit_is_exact_on_a_cubic_and_ignores_outliers_that_wls_follows() {
        let x = grid(192);
        let truth = Cubic([2e-7, -1e-4, 0.01, 1.5]);
        let mut y: Vec<f64> = x.iter().map(|&v| truth.eval(f64::from(v))).collect();
        let std = vec![0.2f32; 192];
        let p = fit_bound(&x, &y, &std, BoundFit::L1).expect("fits");
        for xi in [0.0, 50.0, 120.0, 191.0] {
            assert!((p.eval(xi) - truth.eval(xi)).abs() < 1e-4, "{xi}: {} vs {}", p.eval(xi), truth.eval(xi));
        }
        // Ten wild points: L1 keeps the curve, least squares is pulled.
        for i in (100..110).step_by(1) {
            y[i] += 5.0;
        }
        let l1 = fit_bound(&x, &y, &std, BoundFit::L1).expect("fits");
        let wls = fit_bound(&x, &y, &std, BoundFit::Wls).expect("fits");
        assert!((l1.eval(150.0) - truth.eval(150.0)).abs() < 0.05, "{}", l1.eval(150.0) - truth.eval(150.0));
        assert!((wls.eval(150.0) - truth.eval(150.0)).abs() > 0.1);
        assert_eq!(l1.c0(), 1.5, "pinned");
    }

    #[test]
    fn a_reused_solver_fits_like_a_fresh_one() {
        let x = grid(96);
        let mut fitter = BoundFitter::default();
        for k in 0..5 {
            let c = Cubic([1e-7 * f64::from(k), -2e-5, 0.003 * f64::from(k), 1.0 + 0.1 * f64::from(k)]);
            let y: Vec<f64> = x.iter().map(|&v| c.eval(f64::from(v)) + 0.05 * (f64::from(v) * 0.7 + f64::from(k)).sin()).collect();
            let std: Vec<f32> = (0..96).map(|i| 0.1 + 0.002 * (i + k as usize) as f32).collect();
            let reused = fitter.fit(&x, &y, &std, BoundFit::L1).expect("fits");
            let fresh = fit_bound(&x, &y, &std, BoundFit::L1).expect("fits");
            for xi in [10.0, 60.0, 95.0] {
                assert!((reused.eval(xi) - fresh.eval(xi)).abs() < 1e-5, "{k} {xi}");
            }
        }
    }

    #[test]
    fn fit_errors_are_reported() {
        assert!(matches!(fit_bound(&grid(3), &[0.0; 3], &[0.1; 3], BoundFit::L1), Err(FitError::TooFewPoints(3))));
        assert!(matches!(fit_bound(&grid(5), &[0.0, 0.0, f64::NAN, 0.0, 0.0], &[0.1; 5], BoundFit::L1), Err(FitError::BadPoint(2))));
    }
}
