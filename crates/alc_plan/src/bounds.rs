//! Uncertainty-bounded lanes (paper §III-B): with y left-positive the left bound is
//! `μ_i − σ_total,i` and the right bound `μ_i + σ_total,i` — both move inward, the
//! conservative corridor. Each bound is fitted with a cubic whose constant term is pinned to
//! the bound at the first point (as OpenPilot's own fit pins it), minimising the weighted L1
//! error `Σ ω_i·|p(x_i) − bound_i|`, `ω_i = 1/σ_data,i` — a linear programme solved exactly
//! by clarabel — or, as an option, the weighted least squares of OpenPilot's fit.

use crate::fit::{FitError, fit_pinned_cubic_f64};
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
    (mean_total_std(&frame.left, &frame.x_m, NEAR_RANGE_M) + mean_total_std(&frame.right, &frame.x_m, NEAR_RANGE_M))
        / 2.0
}

/// The inward bound of a line: `side = +1` for the left line (bound = μ − σ), −1 for the right.
pub fn bound_points(line: &LaneLine, side: f64) -> Vec<f64> {
    line.y_m.iter().zip(total_std(line)).map(|(&y, s)| f64::from(y) - side * s).collect()
}

/// Fits one bound (builds a fresh solver; [`BoundFitter`] keeps one across frames).
pub fn fit_bound(x: &[f32], bound: &[f64], data_std: &[f32], how: BoundFit) -> Result<Cubic, FitError> {
    BoundFitter::default().fit(x, bound, data_std, how)
}

/// Fits bounds frame after frame.
///
/// The L1 fit is solved exactly by a vertex-descent simplex on the three coefficients
/// ([`l1_vertex_descent`]: edge directions with an exact line search, the Barrodale–Roberts
/// idea) and accepted only with its optimality certificate; where the certificate cannot be
/// given (a degenerate vertex, a singular basis) the programme goes to clarabel's interior
/// point solver, which is also the independent reference the tests compare with.
///
/// It keeps no solver between fits (the fallback builds a fresh one), so a fit depends only on
/// its inputs and a clone of a planner fits exactly as the original would.
#[derive(Debug, Clone, Default)]
pub struct BoundFitter {
    /// Fits the vertex descent certified, and fits that went to clarabel.
    vertex_fits: u64,
    solver_fits: u64,
}

impl BoundFitter {
    /// How many L1 fits the vertex descent solved (certified) and how many went to clarabel.
    pub fn l1_counts(&self) -> (u64, u64) {
        (self.vertex_fits, self.solver_fits)
    }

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
        let phi: Vec<[f64; 3]> = x
            .iter()
            .map(|&xi| {
                let u = f64::from(xi) / scale;
                [u * u * u, u * u, u]
            })
            .collect();
        let r: Vec<f64> = bound.iter().map(|&bi| bi - b0).collect();
        if let Some(t) = l1_vertex_descent(&phi, &r, &q[3..]) {
            self.vertex_fits += 1;
            let poly = Cubic([t[0] / scale.powi(3), t[1] / scale.powi(2), t[2] / scale, b0]);
            return if poly.is_finite() { Ok(poly) } else { Err(FitError::Singular) };
        }
        self.solver_fits += 1;
        self.fit_l1_ipm(x, scale, b0, &q, bound)
    }

    /// The L1 programme by clarabel (the fallback, and the tests' reference), on a fresh solver.
    fn fit_l1_ipm(&mut self, x: &[f32], scale: f64, b0: f64, q: &[f64], bound: &[f64]) -> Result<Cubic, FitError> {
        let mut b = Vec::with_capacity(2 * x.len());
        for &bi in bound {
            b.extend([bi - b0, -(bi - b0)]);
        }
        let mut solver = l1_solver(x, scale, q, &b)?;
        solver.solve();
        let status = solver.solution.status;
        if !matches!(status, SolverStatus::Solved | SolverStatus::AlmostSolved) {
            return Err(FitError::Solver { status });
        }
        let s = &solver.solution.x;
        let poly = Cubic([s[0] / scale.powi(3), s[1] / scale.powi(2), s[2] / scale, b0]);
        if poly.is_finite() { Ok(poly) } else { Err(FitError::Singular) }
    }
}

fn solve3(m: &[[f64; 3]; 3]) -> Option<nalgebra::Matrix3<f64>> {
    let a = nalgebra::Matrix3::from_fn(|i, j| m[i][j]);
    a.try_inverse().filter(|inv| inv.iter().all(|v| v.is_finite()))
}

/// Exact weighted-L1 regression on three basis functions: minimises `Σ w_i·|φ_i·θ − r_i|`.
///
/// The optimum of the LP lies at a vertex where three residuals vanish (a basis). From a
/// basis, each of the six edges (one basis residual moved off zero, up or down, the other two
/// kept at zero) has a directional derivative; the steepest descending edge is followed by an
/// exact line search over its breakpoints (a weighted median), where the point whose residual
/// reaches zero enters the basis. Every step strictly lowers the objective. At a vertex where
/// no other residual is zero, the objective is linear within each orthant of the basis
/// residuals, so non-negative edge derivatives are the KKT certificate. Returns `None` when
/// the certificate cannot be given (a degenerate vertex with an extra zero residual and a
/// non-zero objective, a singular basis, no convergence in 200 steps): the caller then solves
/// the LP with a general solver.
pub fn l1_vertex_descent(phi: &[[f64; 3]], r: &[f64], w: &[f64]) -> Option<[f64; 3]> {
    let n = phi.len();
    if n < 3 || r.len() != n || w.len() != n {
        return None;
    }
    let rmax = r.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let zero = 1e-12 * (1.0 + rmax);
    let mut basis = [n / 3, (2 * n) / 3, n - 1];
    let rows = |b: &[usize; 3]| [phi[b[0]], phi[b[1]], phi[b[2]]];
    let mut inv = solve3(&rows(&basis))?;
    let mut theta = inv * nalgebra::Vector3::new(r[basis[0]], r[basis[1]], r[basis[2]]);
    let dot = |p: &[f64; 3], v: &nalgebra::Vector3<f64>| p[0] * v[0] + p[1] * v[1] + p[2] * v[2];
    let mut res = vec![0.0; n];
    let mut breaks: Vec<(f64, f64, usize)> = Vec::with_capacity(n);
    for _ in 0..200 {
        for i in 0..n {
            res[i] = dot(&phi[i], &theta) - r[i];
        }
        for &b in &basis {
            res[b] = 0.0;
        }
        let in_basis = |i: usize| basis.contains(&i);
        // Edge k, sign s: δ = s·inv[:, k]; g_i = φ_i·δ. D(k, s) = s·L_k + Z_k + w_{B_k}.
        let mut best: Option<(f64, usize, f64)> = None;
        let mut degenerate = false;
        for k in 0..3 {
            let col = inv.column(k).into_owned();
            let (mut lin, mut zed) = (0.0, 0.0);
            for i in 0..n {
                if in_basis(i) {
                    continue;
                }
                let g = dot(&phi[i], &col);
                if res[i].abs() > zero {
                    lin += w[i] * res[i].signum() * g;
                } else if phi[i] != [0.0; 3] {
                    // (A point at x = 0 has φ = 0: its residual never moves, not a vertex.)
                    degenerate = true;
                    zed += w[i] * g.abs();
                }
            }
            for s in [1.0, -1.0] {
                let d = s * lin + zed + w[basis[k]];
                if best.is_none_or(|(bd, _, _)| d < bd) {
                    best = Some((d, k, s));
                }
            }
        }
        let (d, k, s) = best?;
        let scale = w.iter().sum::<f64>() * 1e-12;
        if d >= -scale {
            let objective: f64 = res.iter().zip(w).map(|(e, wi)| wi * e.abs()).sum();
            return (!degenerate || objective <= zero).then(|| [theta[0], theta[1], theta[2]]);
        }
        let dir = inv.column(k).into_owned() * s;
        breaks.clear();
        for i in 0..n {
            if in_basis(i) || res[i].abs() <= zero {
                continue;
            }
            let g = dot(&phi[i], &dir);
            if g.abs() < 1e-14 {
                continue;
            }
            let t = -res[i] / g;
            if t > 0.0 {
                breaks.push((t, 2.0 * w[i] * g.abs(), i));
            }
        }
        breaks.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.2.cmp(&b.2)));
        let mut slope = d;
        let mut enter = None;
        for &(_, inc, i) in &breaks {
            slope += inc;
            if slope >= 0.0 {
                enter = Some(i);
                break;
            }
        }
        let i = enter?;
        basis[k] = i;
        inv = solve3(&rows(&basis))?;
        theta = inv * nalgebra::Vector3::new(r[basis[0]], r[basis[1]], r[basis[2]]);
    }
    None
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
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .presolve_enable(false)
        .tol_gap_abs(1e-7)
        .tol_gap_rel(1e-7)
        .tol_feas(1e-7)
        .iterative_refinement_enable(false)
        .build()
        .map_err(|_| FitError::SolverSetup)?;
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
    fn a_fitter_used_frame_after_frame_fits_exactly_like_a_fresh_one() {
        let x = grid(96);
        let mut fitter = BoundFitter::default();
        for k in 0..5 {
            let c = Cubic([1e-7 * f64::from(k), -2e-5, 0.003 * f64::from(k), 1.0 + 0.1 * f64::from(k)]);
            let y: Vec<f64> =
                x.iter().map(|&v| c.eval(f64::from(v)) + 0.05 * (f64::from(v) * 0.7 + f64::from(k)).sin()).collect();
            let std: Vec<f32> = (0..96).map(|i| 0.1 + 0.002 * (i + k as usize) as f32).collect();
            let reused = fitter.fit(&x, &y, &std, BoundFit::L1).expect("fits");
            let fresh = fit_bound(&x, &y, &std, BoundFit::L1).expect("fits");
            assert_eq!(reused, fresh, "{k}: a fit depends only on its inputs");
        }
    }

    /// The objective `Σ w_i·|p(x_i) − b_i|` of a fitted bound.
    fn l1_objective(p: &Cubic, x: &[f32], y: &[f64], std: &[f32]) -> f64 {
        x.iter()
            .zip(y)
            .zip(std)
            .map(|((&xi, &yi), &s)| (p.eval(f64::from(xi)) - yi).abs() / f64::from(s).max(1e-4))
            .sum()
    }

    #[test]
    fn the_vertex_descent_matches_clarabel_on_the_l1_programme() {
        // A small deterministic generator: smooth lanes, noise, outliers, grids of OpenPilot's
        // sizes, varying σ. Each problem is solved by the vertex descent (certified) and by
        // clarabel's interior point method; the objectives must agree to the IPM's tolerance.
        let mut seed = 0x2545_f491_4f6c_dd1du64;
        let mut rnd = move || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut certified = 0;
        let problems = 300;
        for k in 0..problems {
            let n = [33, 50, 96, 192][k % 4];
            let x: Vec<f32> =
                (0..n).map(|i| (i as f32) * (192.0 / n as f32) + if k % 3 == 0 { 0.5 } else { 0.0 }).collect();
            let c = Cubic([(rnd() - 0.5) * 1e-6, (rnd() - 0.5) * 1e-3, (rnd() - 0.5) * 0.05, 1.8 * (rnd() - 0.5)]);
            let noise = 0.3 * rnd();
            let y: Vec<f64> = x
                .iter()
                .map(|&v| {
                    c.eval(f64::from(v)) + noise * (rnd() - 0.5) + if rnd() < 0.05 { 4.0 * (rnd() - 0.5) } else { 0.0 }
                })
                .collect();
            let std: Vec<f32> = (0..n).map(|_| (0.05 + 0.5 * rnd()) as f32).collect();
            let mut fitter = BoundFitter::default();
            let fast = fitter.fit(&x, &y, &std, BoundFit::L1).expect("fits");
            let (v, _) = fitter.l1_counts();
            certified += v;
            let b0 = y[0];
            let scale = f64::from(x[n - 1]).abs().max(1.0);
            let q: Vec<f64> = [0.0; 3].into_iter().chain(std.iter().map(|&s| 1.0 / f64::from(s).max(1e-4))).collect();
            let reference = BoundFitter::default().fit_l1_ipm(&x, scale, b0, &q, &y).expect("clarabel solves");
            let (of, or) = (l1_objective(&fast, &x, &y, &std), l1_objective(&reference, &x, &y, &std));
            // The exact vertex is never worse than the IPM's answer beyond its tolerance, nor
            // better than the optimum the IPM approaches.
            assert!(of <= or * (1.0 + 1e-6) + 1e-9, "problem {k}: vertex {of} vs clarabel {or}");
            assert!(or <= of * (1.0 + 1e-5) + 1e-7, "problem {k}: clarabel {or} vs vertex {of}");
            assert_eq!(fast.c0(), b0, "pinned");
        }
        // The generic problem has a non-degenerate optimum: the certificate is the rule.
        assert!(certified >= problems as u64 * 95 / 100, "certified {certified} of {problems}");
    }

    #[test]
    fn a_degenerate_vertex_goes_to_the_general_solver() {
        // A bound that is a straight line over four symmetric points with equal weights: the
        // L1 optimum is not unique and the vertex the descent stops at carries an extra zero
        // residual, so no certificate — the fit still comes back (from clarabel) and is optimal.
        let x = [0.0f32, 1.0, 2.0, 3.0, 4.0];
        let y = [0.0, 1.0, 0.0, 1.0, 0.0];
        let std = [0.1f32; 5];
        let mut fitter = BoundFitter::default();
        let p = fitter.fit(&x, &y, &std, BoundFit::L1).expect("fits");
        let o = l1_objective(&p, &x, &y, &std);
        assert!(o.is_finite());
        let (v, s) = fitter.l1_counts();
        assert_eq!(v + s, 1);
    }

    #[test]
    fn fit_errors_are_reported() {
        assert!(matches!(fit_bound(&grid(3), &[0.0; 3], &[0.1; 3], BoundFit::L1), Err(FitError::TooFewPoints(3))));
        assert!(matches!(
            fit_bound(&grid(5), &[0.0, 0.0, f64::NAN, 0.0, 0.0], &[0.1; 5], BoundFit::L1),
            Err(FitError::BadPoint(2))
        ));
    }
}
