//! OpenPilot's lateral MPC (v0.6.6–v0.8.1 formulation), solved with clarabel by Gauss-Newton
//! SQP.
//!
//! States `z = [x, y, ψ, δ]` in the ego frame of the planning frame (x forward, y left, m; ψ
//! heading, δ road-wheel angle, rad); control `u = δ̇` (rad/s). Dynamics: `ẋ = v cos ψ`,
//! `ẏ = v sin ψ`, `ψ̇ = v·δ·cf(v)`, `δ̇ = u`, with `v = max(speed, 5 m/s)` and `cf` the vehicle
//! model's curvature factor. Horizon N = 20: 5 intervals of 0.05 s then 15 of 0.15 s (2.5 s),
//! integrated with RK4 in 0.05 s steps.
//!
//! Running residuals (nodes 0..N−1), with `l, r` the line probs, `lr = l + r − l·r`, `w` the
//! lane width, `p_l' = l·p_l + (1−l)·(p_d + w/2)`, `p_r' = r·p_r + (1−r)·(p_d − w/2)`:
//! `p_d(x) − y`, `lr·exp(−(p_l'(x) − y))`, `lr·exp(p_r'(x) − y)`, `(v+1)·(atan(p_d'(x)) − ψ)`,
//! `(v+1)·u`. Terminal: `p_d − y`, `l·exp(−(p_l' − y))`, `r·exp(p_r' − y)`,
//! `(2v+1)·(atan(p_d') − ψ)`. Weights path, lane, lane, heading, steer rate, ×3 on the 0.15 s
//! intervals and at the terminal. Bounds `|ψ| ≤ 90°`, `|δ| ≤ 50°` on nodes 1..N.
//!
//! Solve: linearise around a nominal control sequence (the previous solution, warm start),
//! simulate it from the initial state (single shooting), condense the states away (`dz = G·du`)
//! and solve the QP `min ½ duᵀ P du + qᵀ du` subject to the linearised bounds with clarabel.
//! The QP's sparsity never changes, so the solver is built once and its data updated in place.
//! RTI mode takes one Gauss-Newton step per call (as OpenPilot's ACADO setup does); converge
//! mode iterates until the step is small. Solver outcomes are data ([`MpcStatus`]).

use alc_core::Cubic;
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use serde::{Deserialize, Serialize};

/// Number of intervals.
pub const N: usize = 20;
const NX: usize = 4;
/// RK4 step inside an interval, s.
const RK_STEP_S: f64 = 0.05;
/// OpenPilot's `STEP_MULTIPLIER` on the long intervals and the terminal.
const STEP_MULTIPLIER: f64 = 3.0;
const PSI_MAX: f64 = std::f64::consts::FRAC_PI_2;
const DELTA_MAX: f64 = 50.0 * std::f64::consts::PI / 180.0;

/// Interval lengths of the horizon, s.
pub fn interval_s(k: usize) -> f64 {
    if k < 5 { 0.05 } else { 0.15 }
}

/// Node times of the horizon, s (N + 1 values, 0 to 2.5).
pub fn node_times() -> [f64; N + 1] {
    let mut t = [0.0; N + 1];
    for k in 0..N {
        t[k + 1] = t[k] + interval_s(k);
    }
    t
}

/// Cost weights (OpenPilot `MPC_COST_LAT`: path 1, lane 3, heading 1; steer rate per car).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct MpcWeights {
    pub path: f64,
    pub lane: f64,
    pub heading: f64,
    pub steer_rate: f64,
}

impl Default for MpcWeights {
    fn default() -> Self {
        MpcWeights { path: 1.0, lane: 3.0, heading: 1.0, steer_rate: 1.0 }
    }
}

/// How many Gauss-Newton iterations a call makes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case", tag = "mode", deny_unknown_fields)]
pub enum MpcMode {
    /// Real-time iteration: one step per call (OpenPilot).
    Rti,
    /// Iterate until the largest control change is below `tol` (rad/s) or `max_iter`.
    Converge { max_iter: u32, tol: f64 },
}

impl MpcMode {
    /// Converge mode as the toolkit runs it when asked to iterate: at most 10 Gauss-Newton
    /// steps, until the largest control change is below 1e-6 rad/s.
    pub const CONVERGE: MpcMode = MpcMode::Converge { max_iter: 10, tol: 1e-6 };
}

/// One MPC state.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct MpcState {
    pub x: f64,
    pub y: f64,
    pub psi: f64,
    pub delta: f64,
}

impl MpcState {
    fn arr(&self) -> [f64; NX] {
        [self.x, self.y, self.psi, self.delta]
    }
    fn from_arr(a: [f64; NX]) -> Self {
        MpcState { x: a[0], y: a[1], psi: a[2], delta: a[3] }
    }
}

/// The online data of one solve: the plan in the current ego frame and the vehicle's state.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MpcInput {
    pub d_poly: Cubic,
    pub l_poly: Cubic,
    pub r_poly: Cubic,
    pub l_prob: f64,
    pub r_prob: f64,
    pub lane_width_m: f64,
    /// Ego speed, m/s (the MPC uses max(speed, 5)).
    pub speed_mps: f64,
    pub curvature_factor: f64,
    pub x0: MpcState,
}

/// How a solve ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum MpcStatus {
    /// RTI: the one Gauss-Newton step's QP solved; converge mode: the step fell below `tol`.
    Solved,
    /// clarabel reached reduced accuracy.
    AlmostSolved,
    /// Converge mode stopped at `max_iter` with the last step still at or above `tol`: the
    /// iterate is used, but it is not a converged solution.
    IterationLimit,
    /// The linearised bounds cannot be met.
    Infeasible,
    /// clarabel stopped on iterations, time, numerical trouble or lack of progress.
    SolverFailed,
    /// Inputs or the solution hold NaN/inf.
    NonFinite,
}

impl MpcStatus {
    /// Whether the solution is applied (otherwise the stack holds the current angle).
    pub fn is_ok(self) -> bool {
        matches!(self, MpcStatus::Solved | MpcStatus::AlmostSolved | MpcStatus::IterationLimit)
    }

    /// Every status, in report order.
    pub const ALL: [MpcStatus; 6] = [
        MpcStatus::Solved,
        MpcStatus::AlmostSolved,
        MpcStatus::IterationLimit,
        MpcStatus::Infeasible,
        MpcStatus::SolverFailed,
        MpcStatus::NonFinite,
    ];

    /// The status as `report.json` spells it.
    pub fn name(self) -> &'static str {
        match self {
            MpcStatus::Solved => "solved",
            MpcStatus::AlmostSolved => "almost_solved",
            MpcStatus::IterationLimit => "iteration_limit",
            MpcStatus::Infeasible => "infeasible",
            MpcStatus::SolverFailed => "solver_failed",
            MpcStatus::NonFinite => "non_finite",
        }
    }
}

/// The result of one call.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MpcSolution {
    pub status: MpcStatus,
    pub states: Vec<MpcState>,
    /// Steering rates `u_k`, rad/s.
    pub rates: Vec<f64>,
    /// The nonlinear cost of the returned trajectory.
    pub cost: f64,
    pub gauss_newton_iterations: u32,
    pub qp_iterations: u32,
}

impl MpcSolution {
    /// Road-wheel angle at node 1 (0.05 s ahead): what OpenPilot commands.
    pub fn delta_cmd(&self) -> f64 {
        self.states.get(1).map_or(f64::NAN, |s| s.delta)
    }
}

/// The lateral MPC with its warm start and its clarabel solver, built once.
pub struct LateralMpc {
    pub weights: MpcWeights,
    pub mode: MpcMode,
    /// The previous solution's controls, the next call's linearisation point.
    warm_u: [f64; N],
    solver: Option<DefaultSolver<f64>>,
    /// The same QP without the bound rows: when its minimiser satisfies the bounds it is the
    /// bounded QP's minimiser too (the cost is strictly convex), and it solves in a fraction of
    /// the time. Otherwise the bounded QP is solved.
    p_pattern: (Vec<usize>, Vec<usize>),
    a_pattern: (Vec<usize>, Vec<usize>),
}

impl std::fmt::Debug for LateralMpc {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LateralMpc")
            .field("weights", &self.weights)
            .field("mode", &self.mode)
            .field("warm_u", &self.warm_u)
            .finish_non_exhaustive()
    }
}

impl Clone for LateralMpc {
    fn clone(&self) -> Self {
        LateralMpc {
            weights: self.weights,
            mode: self.mode,
            warm_u: self.warm_u,
            solver: None,
            p_pattern: self.p_pattern.clone(),
            a_pattern: self.a_pattern.clone(),
        }
    }
}

/// Sparsity of P: the dense upper triangle, column by column.
fn p_pattern() -> (Vec<usize>, Vec<usize>) {
    let mut colptr = vec![0];
    let mut rowval = Vec::new();
    for j in 0..N {
        rowval.extend(0..=j);
        colptr.push(rowval.len());
    }
    (colptr, rowval)
}

/// Solves `P x = −q` for the symmetric positive definite P given by its upper triangle in the
/// column order of [`p_pattern`] (column j: rows 0..=j), by Cholesky (P = L Lᵀ). `None` when P
/// is not positive definite or the solution is not finite.
#[allow(clippy::needless_range_loop, reason = "the factorisation reads clearest with the textbook's indices")]
fn solve_spd_upper(p_vals: &[f64], q: &[f64]) -> Option<[f64; N]> {
    if p_vals.len() != N * (N + 1) / 2 || q.len() != N {
        return None;
    }
    let mut a = [[0.0f64; N]; N];
    let mut k = 0;
    for j in 0..N {
        for i in 0..=j {
            a[i][j] = p_vals[k];
            a[j][i] = p_vals[k];
            k += 1;
        }
    }
    // In place: the lower triangle becomes L.
    for j in 0..N {
        let mut d = a[j][j];
        for m in 0..j {
            d -= a[j][m] * a[j][m];
        }
        if !(d > 0.0 && d.is_finite()) {
            return None;
        }
        let d = d.sqrt();
        a[j][j] = d;
        for i in (j + 1)..N {
            let mut v = a[i][j];
            for m in 0..j {
                v -= a[i][m] * a[j][m];
            }
            a[i][j] = v / d;
        }
    }
    let mut y = [0.0f64; N];
    for i in 0..N {
        let mut v = -q[i];
        for m in 0..i {
            v -= a[i][m] * y[m];
        }
        y[i] = v / a[i][i];
    }
    let mut x = [0.0f64; N];
    for i in (0..N).rev() {
        let mut v = y[i];
        for m in (i + 1)..N {
            v -= a[m][i] * x[m];
        }
        x[i] = v / a[i][i];
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

/// Rows of the bound constraints: for node k = 1..N, ψ upper/lower and δ upper/lower
/// (4 rows per node); control j affects nodes k > j.
fn a_pattern() -> (Vec<usize>, Vec<usize>) {
    let mut colptr = vec![0];
    let mut rowval = Vec::new();
    for j in 0..N {
        for k in (j + 1)..=N {
            let base = 4 * (k - 1);
            rowval.extend([base, base + 1, base + 2, base + 3]);
        }
        colptr.push(rowval.len());
    }
    (colptr, rowval)
}

fn settings() -> DefaultSettings<f64> {
    DefaultSettingsBuilder::default()
        .verbose(false)
        .presolve_enable(false)
        .max_iter(100)
        .build()
        .expect("static clarabel settings are valid")
}

impl Default for LateralMpc {
    fn default() -> Self {
        LateralMpc::new(MpcWeights::default(), MpcMode::Rti)
    }
}

impl LateralMpc {
    pub fn new(weights: MpcWeights, mode: MpcMode) -> Self {
        LateralMpc { weights, mode, warm_u: [0.0; N], solver: None, p_pattern: p_pattern(), a_pattern: a_pattern() }
    }

    /// Forgets the warm start (OpenPilot resets after a failed solve).
    pub fn reset(&mut self) {
        self.warm_u = [0.0; N];
    }

    /// Solves one step. Never panics: failures are a status.
    pub fn solve(&mut self, input: &MpcInput) -> MpcSolution {
        let inputs_finite = [input.l_prob, input.r_prob, input.lane_width_m, input.speed_mps, input.curvature_factor]
            .iter()
            .chain(&input.x0.arr())
            .all(|v| v.is_finite())
            && input.d_poly.is_finite()
            && input.l_poly.is_finite()
            && input.r_poly.is_finite();
        if !inputs_finite {
            self.reset();
            return self.failed(input, MpcStatus::NonFinite, 0, 0);
        }
        let problem = Problem::new(input, &self.weights);

        let mut u = self.warm_u;
        let (max_iter, tol) = match self.mode {
            MpcMode::Rti => (1, f64::INFINITY),
            MpcMode::Converge { max_iter, tol } => (max_iter.max(1), tol),
        };
        let mut qp_iterations = 0;
        let mut status = MpcStatus::Solved;
        let mut iterations = 0;
        let mut converged = false;
        for _ in 0..max_iter {
            iterations += 1;
            let (mut du, mut st, it) = self.qp_step(&problem, &u);
            qp_iterations += it;
            if !st.is_ok() && iterations == 1 && u.iter().any(|&x| x != 0.0) {
                // A warm start far from this frame's optimum can make the linearised problem
                // badly scaled: retry once from rest (a cold start).
                u = [0.0; N];
                let (du2, st2, it2) = self.qp_step(&problem, &u);
                (du, st) = (du2, st2);
                qp_iterations += it2;
            }
            status = st;
            if !status.is_ok() {
                break;
            }
            let mut step = 0.0f64;
            for k in 0..N {
                u[k] += du[k];
                step = step.max(du[k].abs());
            }
            converged = step < tol;
            if converged {
                break;
            }
        }
        if status.is_ok() && !converged && matches!(self.mode, MpcMode::Converge { .. }) {
            // Converge mode stopped at max_iter with the last step still above tol: usable, but
            // not converged, and said so.
            status = MpcStatus::IterationLimit;
        }
        if !status.is_ok() {
            self.reset();
            return self.failed(input, status, iterations, qp_iterations);
        }
        let states = problem.simulate(&u);
        let cost = problem.cost(&states, &u);
        if !cost.is_finite() || states.iter().any(|s| !s.iter().all(|v| v.is_finite())) {
            self.reset();
            return self.failed(input, MpcStatus::NonFinite, iterations, qp_iterations);
        }
        self.warm_u = u;
        MpcSolution {
            status,
            states: states.into_iter().map(MpcState::from_arr).collect(),
            rates: u.to_vec(),
            cost,
            gauss_newton_iterations: iterations,
            qp_iterations,
        }
    }

    fn failed(&self, input: &MpcInput, status: MpcStatus, gn: u32, qp: u32) -> MpcSolution {
        // Hold the current road-wheel angle, as OpenPilot does after a failed solve.
        let hold = MpcState { delta: input.x0.delta, ..input.x0 };
        MpcSolution {
            status,
            states: vec![hold; N + 1],
            rates: vec![0.0; N],
            cost: f64::NAN,
            gauss_newton_iterations: gn,
            qp_iterations: qp,
        }
    }

    /// One Gauss-Newton step around `u`: the control change, the status, QP iterations.
    fn qp_step(&mut self, problem: &Problem, u: &[f64; N]) -> ([f64; N], MpcStatus, u32) {
        let lin = problem.linearise(u);
        let (p_vals, q) = lin.hessian_gradient(&self.p_pattern);
        let (a_vals, b) = lin.bounds(&self.a_pattern);
        if !p_vals.iter().chain(&q).chain(&a_vals).chain(&b).all(|v| v.is_finite()) {
            return ([0.0; N], MpcStatus::NonFinite, 0);
        }
        if let Some(du) = self.free_step(&p_vals, &q, &a_vals, &b) {
            return du;
        }
        self.bounded_step(p_vals, q, a_vals, b)
    }

    /// The QP with its bound rows.
    fn bounded_step(
        &mut self,
        p_vals: Vec<f64>,
        q: Vec<f64>,
        a_vals: Vec<f64>,
        b: Vec<f64>,
    ) -> ([f64; N], MpcStatus, u32) {
        let updated = match self.solver.as_mut() {
            Some(solver) => solver
                .update_P(&p_vals)
                .and_then(|_| solver.update_q(&q))
                .and_then(|_| solver.update_A(&a_vals))
                .and_then(|_| solver.update_b(&b))
                .is_ok(),
            None => false,
        };
        if updated {
            let (du, status, it) = self.run_solver();
            if status.is_ok() {
                return (du, status, it);
            }
            // The in-place update keeps the first problem's equilibration; a problem scaled very
            // differently can fail with it. Rebuild (fresh equilibration) and try again.
        }
        let p = CscMatrix::new(N, N, self.p_pattern.0.clone(), self.p_pattern.1.clone(), p_vals);
        let a = CscMatrix::new(4 * N, N, self.a_pattern.0.clone(), self.a_pattern.1.clone(), a_vals);
        let cones = [SupportedConeT::NonnegativeConeT(4 * N)];
        match DefaultSolver::new(&p, &q, &a, &b, &cones, settings()) {
            Ok(s) => self.solver = Some(s),
            Err(_) => return ([0.0; N], MpcStatus::SolverFailed, 0),
        }
        self.run_solver()
    }

    /// The QP without its bound rows, `min ½ duᵀ P du + qᵀ du`: its minimiser solves `P du = −q`
    /// (P positive definite: the steer-rate rows alone make it so), by a dense Cholesky
    /// factorisation of the 20×20 P — exact where an interior point method stops at its
    /// tolerance, and a fraction of the cost. `Some` when that minimiser satisfies every bound
    /// (else, or when P is not positive definite, the bounded QP decides).
    fn free_step(
        &mut self,
        p_vals: &[f64],
        q: &[f64],
        a_vals: &[f64],
        b: &[f64],
    ) -> Option<([f64; N], MpcStatus, u32)> {
        let du = solve_spd_upper(p_vals, q)?;
        // A du ≤ b, row by row (A in CSC).
        let mut lhs = vec![0.0; b.len()];
        let (colptr, rowval) = &self.a_pattern;
        for j in 0..N {
            for k in colptr[j]..colptr[j + 1] {
                lhs[rowval[k]] += a_vals[k] * du[j];
            }
        }
        lhs.iter().zip(b).all(|(l, r)| *l <= *r).then_some((du, MpcStatus::Solved, 0))
    }

    fn run_solver(&mut self) -> ([f64; N], MpcStatus, u32) {
        let Some(solver) = self.solver.as_mut() else { return ([0.0; N], MpcStatus::SolverFailed, 0) };
        solver.solve();
        let sol = &solver.solution;
        let status = match sol.status {
            SolverStatus::Solved => MpcStatus::Solved,
            SolverStatus::AlmostSolved => MpcStatus::AlmostSolved,
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => MpcStatus::Infeasible,
            _ => MpcStatus::SolverFailed,
        };
        let mut du = [0.0; N];
        du.copy_from_slice(&sol.x[..N]);
        if status.is_ok() && !du.iter().all(|v| v.is_finite()) {
            return (du, MpcStatus::NonFinite, sol.iterations);
        }
        (du, status, sol.iterations)
    }
}

/// The nonlinear problem of one solve.
struct Problem {
    input: MpcInput,
    v: f64,
    w: MpcWeights,
}

/// Linearisation around a nominal control sequence.
/// One node's residual values, their Jacobian rows with respect to du, and their weights.
type Residuals = (Vec<f64>, Vec<[f64; N]>, Vec<f64>);

struct Linearisation {
    /// Nominal states, nodes 0..N.
    states: Vec<[f64; NX]>,
    /// Residual values and their Jacobians with respect to du, per node.
    residuals: Vec<Residuals>,
    /// State sensitivities G_k (NX × N), per node.
    sens: Vec<[[f64; N]; NX]>,
}

impl Problem {
    fn new(input: &MpcInput, w: &MpcWeights) -> Self {
        Problem { input: *input, v: input.speed_mps.max(5.0), w: *w }
    }

    fn f(&self, z: &[f64; NX], u: f64) -> [f64; NX] {
        let [_, _, psi, delta] = *z;
        [self.v * psi.cos(), self.v * psi.sin(), self.v * delta * self.input.curvature_factor, u]
    }

    /// One interval of RK4 steps.
    fn step(&self, z: &[f64; NX], u: f64, k: usize) -> [f64; NX] {
        let h = interval_s(k);
        let steps = (h / RK_STEP_S).round() as usize;
        let dt = h / steps as f64;
        let mut z = *z;
        for _ in 0..steps {
            let add = |a: &[f64; NX], b: &[f64; NX], s: f64| std::array::from_fn::<f64, NX, _>(|i| a[i] + s * b[i]);
            let k1 = self.f(&z, u);
            let k2 = self.f(&add(&z, &k1, dt / 2.0), u);
            let k3 = self.f(&add(&z, &k2, dt / 2.0), u);
            let k4 = self.f(&add(&z, &k3, dt), u);
            z = std::array::from_fn(|i| z[i] + dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]));
        }
        z
    }

    fn simulate(&self, u: &[f64; N]) -> Vec<[f64; NX]> {
        let mut states = Vec::with_capacity(N + 1);
        states.push(self.input.x0.arr());
        for k in 0..N {
            let next = self.step(&states[k], u[k], k);
            states.push(next);
        }
        states
    }

    /// Residuals at a node and their Jacobian with respect to the state (rows) and control.
    fn residual(&self, z: &[f64; NX], u: Option<f64>) -> (Vec<f64>, Vec<[f64; NX]>, Vec<f64>) {
        let i = &self.input;
        let [x, y, psi, _] = *z;
        let (l, r) = (i.l_prob, i.r_prob);
        let lr = l + r - l * r;
        let w2 = i.lane_width_m / 2.0;
        let pd = i.d_poly.eval(x);
        let dpd = i.d_poly.slope(x);
        let ddpd = i.d_poly.curvature_term(x);
        let pl = l * i.l_poly.eval(x) + (1.0 - l) * (pd + w2);
        let dpl = l * i.l_poly.slope(x) + (1.0 - l) * dpd;
        let pr = r * i.r_poly.eval(x) + (1.0 - r) * (pd - w2);
        let dpr = r * i.r_poly.slope(x) + (1.0 - r) * dpd;
        let el = (-(pl - y)).exp();
        let er = (pr - y).exp();
        let (kl, kr, kh) = match u {
            Some(_) => (lr, lr, self.v + 1.0),
            None => (l, r, 2.0 * self.v + 1.0),
        };
        let heading = dpd.atan() - psi;
        let mut h = vec![pd - y, kl * el, kr * er, kh * heading];
        let mut jz = vec![
            [dpd, -1.0, 0.0, 0.0],
            [-kl * el * dpl, kl * el, 0.0, 0.0],
            [kr * er * dpr, -kr * er, 0.0, 0.0],
            [kh * ddpd / (1.0 + dpd * dpd), 0.0, -kh, 0.0],
        ];
        let mut ju = vec![0.0; 4];
        if let Some(u) = u {
            h.push((self.v + 1.0) * u);
            jz.push([0.0; NX]);
            ju.push(self.v + 1.0);
        }
        (h, jz, ju)
    }

    fn weights(&self, k: usize) -> Vec<f64> {
        let w = &self.w;
        if k == N {
            return [w.path, w.lane, w.lane, w.heading].map(|x| x * STEP_MULTIPLIER).to_vec();
        }
        let f = if k > 4 { STEP_MULTIPLIER } else { 1.0 };
        [w.path, w.lane, w.lane, w.heading, w.steer_rate].map(|x| x * f).to_vec()
    }

    fn cost(&self, states: &[[f64; NX]], u: &[f64; N]) -> f64 {
        let mut c = 0.0;
        for k in 0..=N {
            let (h, _, _) = self.residual(&states[k], (k < N).then(|| u[k]));
            c += h.iter().zip(self.weights(k)).map(|(hi, wi)| wi * hi * hi).sum::<f64>();
        }
        c
    }

    fn linearise(&self, u: &[f64; N]) -> Linearisation {
        let mut states = Vec::with_capacity(N + 1);
        states.push(self.input.x0.arr());
        let mut sens = vec![[[0.0; N]; NX]; N + 1];
        for k in 0..N {
            let (next, a, b) = self.step_with_jacobian(&states[k], u[k], k);
            states.push(next);
            let mut next = [[0.0; N]; NX];
            for (r, next_row) in next.iter_mut().enumerate() {
                for (c, a_rc) in a[r].iter().enumerate() {
                    if *a_rc != 0.0 {
                        for j in 0..k {
                            next_row[j] += a_rc * sens[k][c][j];
                        }
                    }
                }
                next_row[k] += b[r];
            }
            sens[k + 1] = next;
        }
        let mut residuals = Vec::with_capacity(N + 1);
        for k in 0..=N {
            let (h, jz, ju) = self.residual(&states[k], (k < N).then(|| u[k]));
            let mut m = vec![[0.0; N]; h.len()];
            for (row, jzr) in m.iter_mut().zip(&jz) {
                for (c, jzc) in jzr.iter().enumerate() {
                    if *jzc != 0.0 {
                        for j in 0..k {
                            row[j] += jzc * sens[k][c][j];
                        }
                    }
                }
            }
            if k < N {
                for (row, juk) in m.iter_mut().zip(&ju) {
                    row[k] += juk;
                }
            }
            residuals.push((h, m, self.weights(k)));
        }
        Linearisation { states, residuals, sens }
    }

    /// One interval of RK4 with its exact discrete Jacobians `∂z⁺/∂z` and `∂z⁺/∂u`, by
    /// propagating the tangent through every RK4 stage (forward-mode differentiation).
    fn step_with_jacobian(&self, z: &[f64; NX], u: f64, k: usize) -> ([f64; NX], [[f64; NX]; NX], [f64; NX]) {
        let h = interval_s(k);
        let steps = (h / RK_STEP_S).round() as usize;
        let dt = h / steps as f64;
        let (v, cf) = (self.v, self.input.curvature_factor);
        // T = ∂z/∂(z0, u): NX rows, NX + 1 columns (the last is u).
        type Tan = [[f64; NX + 1]; NX];
        let mut t: Tan = [[0.0; NX + 1]; NX];
        for (i, row) in t.iter_mut().enumerate() {
            row[i] = 1.0;
        }
        let deriv = |z: &[f64; NX], t: &Tan| -> ([f64; NX], Tan) {
            let (sin, cos) = z[2].sin_cos();
            let f = [v * cos, v * sin, v * z[3] * cf, u];
            let mut d = [[0.0; NX + 1]; NX];
            for c in 0..=NX {
                d[0][c] = -v * sin * t[2][c];
                d[1][c] = v * cos * t[2][c];
                d[2][c] = v * cf * t[3][c];
            }
            d[3][NX] = 1.0;
            (f, d)
        };
        let mut z = *z;
        for _ in 0..steps {
            let (k1, d1) = deriv(&z, &t);
            let z2: [f64; NX] = std::array::from_fn(|i| z[i] + dt / 2.0 * k1[i]);
            let t2: Tan = std::array::from_fn(|i| std::array::from_fn(|c| t[i][c] + dt / 2.0 * d1[i][c]));
            let (k2, d2) = deriv(&z2, &t2);
            let z3: [f64; NX] = std::array::from_fn(|i| z[i] + dt / 2.0 * k2[i]);
            let t3: Tan = std::array::from_fn(|i| std::array::from_fn(|c| t[i][c] + dt / 2.0 * d2[i][c]));
            let (k3, d3) = deriv(&z3, &t3);
            let z4: [f64; NX] = std::array::from_fn(|i| z[i] + dt * k3[i]);
            let t4: Tan = std::array::from_fn(|i| std::array::from_fn(|c| t[i][c] + dt * d3[i][c]));
            let (k4, d4) = deriv(&z4, &t4);
            z = std::array::from_fn(|i| z[i] + dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]));
            t = std::array::from_fn(|i| {
                std::array::from_fn(|c| t[i][c] + dt / 6.0 * (d1[i][c] + 2.0 * d2[i][c] + 2.0 * d3[i][c] + d4[i][c]))
            });
        }
        let a = std::array::from_fn(|r| std::array::from_fn(|c| t[r][c]));
        let b = std::array::from_fn(|r| t[r][NX]);
        (z, a, b)
    }
}

impl Linearisation {
    /// `P = 2 Σ Mᵀ W M` (upper triangle, CSC order of `pattern`) and `q = 2 Σ Mᵀ W h`.
    fn hessian_gradient(&self, pattern: &(Vec<usize>, Vec<usize>)) -> (Vec<f64>, Vec<f64>) {
        let mut h = [[0.0; N]; N];
        let mut q = vec![0.0; N];
        for (res, m, w) in &self.residuals {
            for ((ri, row), wi) in res.iter().zip(m).zip(w) {
                for i in 0..N {
                    if row[i] == 0.0 {
                        continue;
                    }
                    q[i] += 2.0 * wi * row[i] * ri;
                    for j in i..N {
                        h[i][j] += 2.0 * wi * row[i] * row[j];
                    }
                }
            }
        }
        let (colptr, rowval) = pattern;
        let mut vals = Vec::with_capacity(rowval.len());
        for j in 0..N {
            for &i in &rowval[colptr[j]..colptr[j + 1]] {
                vals.push(h[i][j]);
            }
        }
        (vals, q)
    }

    /// Bound rows `A du ≤ b` for |ψ_k| ≤ 90°, |δ_k| ≤ 50°, nodes 1..N (CSC order of `pattern`).
    fn bounds(&self, pattern: &(Vec<usize>, Vec<usize>)) -> (Vec<f64>, Vec<f64>) {
        let (colptr, rowval) = pattern;
        let mut vals = Vec::with_capacity(rowval.len());
        for j in 0..N {
            for &row in &rowval[colptr[j]..colptr[j + 1]] {
                let k = row / 4 + 1;
                let g = &self.sens[k];
                vals.push(match row % 4 {
                    0 => g[2][j],
                    1 => -g[2][j],
                    2 => g[3][j],
                    _ => -g[3][j],
                });
            }
        }
        let mut b = Vec::with_capacity(4 * N);
        for k in 1..=N {
            let z = &self.states[k];
            b.extend([PSI_MAX - z[2], PSI_MAX + z[2], DELTA_MAX - z[3], DELTA_MAX + z[3]]);
        }
        (vals, b)
    }
}

/// OpenPilot's delay compensation (`calc_states_after_delay`): the state the car will be in
/// when a command now takes effect, in the current ego frame. `steer_angle_rad` is the measured
/// steering-wheel angle, `delta_prev` the previous road-wheel command.
pub fn state_after_delay(
    speed_mps: f64,
    steer_angle_rad: f64,
    curvature_factor: f64,
    steer_ratio: f64,
    delay_s: f64,
    delta_prev: f64,
) -> MpcState {
    MpcState {
        x: speed_mps * delay_s,
        y: 0.0,
        psi: speed_mps * curvature_factor * steer_angle_rad / steer_ratio * delay_s,
        delta: delta_prev,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::VehicleParams;

    fn straight_input(offset: f64, v: f64) -> MpcInput {
        // The car is `offset` left of the centre: in its frame the path is at -offset.
        let p = VehicleParams::rav4();
        MpcInput {
            d_poly: Cubic::constant(-offset),
            l_poly: Cubic::constant(1.8 - offset),
            r_poly: Cubic::constant(-1.8 - offset),
            l_prob: 0.9,
            r_prob: 0.9,
            lane_width_m: 3.6,
            speed_mps: v,
            curvature_factor: p.curvature_factor(v),
            x0: MpcState::default(),
        }
    }

    #[test]
    fn horizon_grid() {
        let t = node_times();
        assert!((t[5] - 0.25).abs() < 1e-12 && (t[N] - 2.5).abs() < 1e-12);
    }

    #[test]
    fn steers_towards_the_path() {
        let mut mpc = LateralMpc::default();
        let sol = mpc.solve(&straight_input(0.5, 25.0));
        assert_eq!(sol.status, MpcStatus::Solved);
        assert!(sol.delta_cmd() < 0.0, "path to the right: steer right, got {}", sol.delta_cmd());
        let sol = mpc.solve(&straight_input(-0.5, 25.0));
        assert!(sol.delta_cmd() > 0.0);
    }

    #[test]
    fn converge_mode_lowers_the_cost_and_gauss_newton_matches_a_finer_solve() {
        let input = straight_input(0.8, 30.0);
        let rti = LateralMpc::new(MpcWeights::default(), MpcMode::Rti).solve(&input);
        let conv = LateralMpc::new(MpcWeights::default(), MpcMode::Converge { max_iter: 20, tol: 1e-9 }).solve(&input);
        assert_eq!(conv.status, MpcStatus::Solved);
        assert!(conv.cost <= rti.cost + 1e-9, "{} vs {}", conv.cost, rti.cost);
        assert!(conv.gauss_newton_iterations > 1);
        // A converged solution is a fixed point: solving again from it changes nothing.
        let mut again = LateralMpc::new(MpcWeights::default(), MpcMode::Converge { max_iter: 20, tol: 1e-9 });
        let first = again.solve(&input);
        let second = again.solve(&input);
        assert!((first.delta_cmd() - second.delta_cmd()).abs() < 1e-6);
        assert!(second.gauss_newton_iterations <= 2, "{}", second.gauss_newton_iterations);
    }

    #[test]
    fn converge_mode_says_when_it_stops_at_the_iteration_cap() {
        // Far off the path at speed from a cold start: two Gauss-Newton steps are not enough.
        let input = straight_input(1.5, 35.0);
        let capped = LateralMpc::new(MpcWeights::default(), MpcMode::Converge { max_iter: 2, tol: 1e-9 }).solve(&input);
        assert_eq!(capped.status, MpcStatus::IterationLimit);
        assert_eq!(capped.gauss_newton_iterations, 2);
        assert!(capped.status.is_ok(), "the capped iterate is still applied");
        let full = LateralMpc::new(MpcWeights::default(), MpcMode::Converge { max_iter: 50, tol: 1e-9 }).solve(&input);
        assert_eq!(full.status, MpcStatus::Solved);
        assert!(
            full.gauss_newton_iterations > 2 && full.gauss_newton_iterations < 50,
            "{}",
            full.gauss_newton_iterations
        );
        // The cap was real: the capped iterate is not the converged solution.
        assert!((capped.delta_cmd() - full.delta_cmd()).abs() > 1e-9, "{} vs {}", capped.delta_cmd(), full.delta_cmd());
        // RTI is one step by design, not a cap.
        assert_eq!(LateralMpc::default().solve(&input).status, MpcStatus::Solved);
        for (i, s) in MpcStatus::ALL.iter().enumerate() {
            assert_eq!(serde_json::to_string(s).expect("json"), format!("\"{}\"", s.name()));
            assert_eq!(MpcStatus::ALL.iter().position(|t| t == s), Some(i));
        }
    }

    #[test]
    fn the_unbounded_shortcut_gives_the_bounded_qp_minimiser() {
        for (offset, v) in [(0.5, 29.0), (-1.2, 15.0), (0.05, 35.0)] {
            let input = straight_input(offset, v);
            let mut mpc = LateralMpc::default();
            let problem = Problem::new(&input, &mpc.weights);
            let lin = problem.linearise(&[0.01; N]);
            let (p_vals, q) = lin.hessian_gradient(&mpc.p_pattern);
            let (a_vals, b) = lin.bounds(&mpc.a_pattern);
            let (free, status, _) =
                mpc.free_step(&p_vals, &q, &a_vals, &b).expect("bounds inactive on a straight road");
            assert_eq!(status, MpcStatus::Solved);
            let (bounded, status, iterations) = mpc.bounded_step(p_vals, q, a_vals, b);
            assert!(status.is_ok() && iterations > 0);
            for k in 0..N {
                assert!(
                    (free[k] - bounded[k]).abs() < 1e-6 * (1.0 + bounded[k].abs()),
                    "{k}: {} vs {}",
                    free[k],
                    bounded[k]
                );
            }
        }
    }

    #[test]
    fn bounds_hold() {
        // At 5 m/s, already steering near the 50° bound, with the path 8 m to the left: the
        // unconstrained optimum would steer further than the bound allows.
        let mut input = straight_input(-8.0, 5.0);
        input.x0.delta = 0.85;
        let sol = LateralMpc::new(MpcWeights::default(), MpcMode::Converge { max_iter: 30, tol: 1e-9 }).solve(&input);
        assert!(sol.status.is_ok(), "{:?}", sol.status);
        for s in &sol.states[1..] {
            assert!(s.delta.abs() <= DELTA_MAX + 1e-4, "delta {}", s.delta);
            assert!(s.psi.abs() <= PSI_MAX + 1e-4, "psi {}", s.psi);
        }
        let max_delta = sol.states.iter().map(|s| s.delta).fold(f64::MIN, f64::max);
        assert!(max_delta > DELTA_MAX - 1e-3, "the bound is active: {max_delta}");
    }

    #[test]
    fn infeasible_and_non_finite_steps_report_their_status() {
        let mut mpc = LateralMpc::default();
        let mut nan = straight_input(0.0, 20.0);
        nan.d_poly = Cubic([f64::NAN, 0.0, 0.0, 0.0]);
        let sol = mpc.solve(&nan);
        assert_eq!(sol.status, MpcStatus::NonFinite);
        assert!(sol.delta_cmd().is_finite(), "a failed solve holds the current angle");
        let mut wild = straight_input(0.0, 20.0);
        wild.x0.psi = 3.0; // heading far outside ±90°: the linearised bound at node 1 cannot be met
        wild.curvature_factor = 0.0; // and steering cannot change the heading
        let sol = mpc.solve(&wild);
        assert_eq!(sol.status, MpcStatus::Infeasible, "{:?}", sol.status);
    }
}

#[cfg(test)]
mod jacobian_tests {
    use super::*;

    /// The forward-mode Jacobian equals central differences of the same RK4 step.
    #[test]
    fn analytic_jacobian_matches_finite_differences() {
        let input = MpcInput {
            d_poly: Cubic::ZERO,
            l_poly: Cubic::ZERO,
            r_poly: Cubic::ZERO,
            l_prob: 0.5,
            r_prob: 0.5,
            lane_width_m: 3.6,
            speed_mps: 27.0,
            curvature_factor: 0.21,
            x0: MpcState::default(),
        };
        let p = Problem::new(&input, &MpcWeights::default());
        let z = [3.0, 0.4, 0.07, -0.02];
        for k in [0, 7] {
            let (zn, a, b) = p.step_with_jacobian(&z, 0.03, k);
            assert_eq!(zn, p.step(&z, 0.03, k));
            for c in 0..NX {
                let e = 1e-6;
                let (mut zp, mut zm) = (z, z);
                zp[c] += e;
                zm[c] -= e;
                let (fp, fm) = (p.step(&zp, 0.03, k), p.step(&zm, 0.03, k));
                for r in 0..NX {
                    assert!((a[r][c] - (fp[r] - fm[r]) / (2.0 * e)).abs() < 1e-6, "A[{r}][{c}]");
                }
            }
            let (fp, fm) = (p.step(&z, 0.03 + 1e-6, k), p.step(&z, 0.03 - 1e-6, k));
            for r in 0..NX {
                assert!((b[r] - (fp[r] - fm[r]) / 2e-6).abs() < 1e-6, "B[{r}]");
            }
        }
    }

    #[test]
    fn the_free_step_solves_the_unconstrained_qp_as_clarabel_does() {
        // Random positive definite P = JᵀJ + I in the MPC's upper-triangle pattern and random
        // q: the Cholesky solve against clarabel's interior point method without constraints.
        let mut seed = 0x9e37_79b9_7f4a_7c15u64;
        let mut rnd = move || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let (colptr, rowval) = p_pattern();
        for _ in 0..20 {
            let j: Vec<Vec<f64>> = (0..3 * N).map(|_| (0..N).map(|_| rnd() * 10.0).collect()).collect();
            let mut p_vals = Vec::new();
            for c in 0..N {
                for r in 0..=c {
                    p_vals.push(j.iter().map(|row| row[r] * row[c]).sum::<f64>() + if r == c { 1.0 } else { 0.0 });
                }
            }
            let q: Vec<f64> = (0..N).map(|_| rnd() * 100.0).collect();
            let x = solve_spd_upper(&p_vals, &q).expect("positive definite");
            let p = CscMatrix::new(N, N, colptr.clone(), rowval.clone(), p_vals.clone());
            let a = CscMatrix::<f64>::zeros((0, N));
            let mut solver = DefaultSolver::new(&p, &q, &a, &[] as &[f64], &[], settings()).expect("sets up");
            solver.solve();
            assert!(matches!(solver.solution.status, SolverStatus::Solved));
            for (xi, ci) in x.iter().zip(&solver.solution.x) {
                assert!((xi - ci).abs() <= 1e-6 * (1.0 + ci.abs()), "{xi} vs {ci}");
            }
        }
        // Not positive definite: no free step (the bounded QP decides).
        let mut p_vals = vec![0.0; N * (N + 1) / 2];
        p_vals[0] = -1.0;
        assert!(solve_spd_upper(&p_vals, &[0.0; N]).is_none());
    }
}
