//! The attacker's objective on one frame, as DRP's: push OpenPilot's desired path (`calc_d_poly`
//! of the network's outputs) towards the attacked side, and its gradient with respect to the
//! network's outputs.
//!
//! `J = side · mean_x d(x)` over the look-ahead points `x` the MPC tracks (5–30 m), with
//! `d = lr·D + (1 − lr)·P`, `D = (l·(L − w/2) + r·(R + w/2)) / (l + r + 1e-4)`,
//! `l = prob_l · interp(|L(0)|, [2, 2.5], [1, 0])` (same for r), `lr = l + r − l·r`, and `L`, `R`,
//! `P` the planner's pinned weighted fits of the left line (+ camera offset), right line
//! (+ camera offset) and path (`alc_plan::fit_pinned_cubic`): linear in the network's means for
//! the frame's stds, which the gradient holds fixed (the fit's weights). The lane width `w` is
//! OpenPilot's estimate at that frame (its state, held fixed).
//!
//! The adaptive attacker ([`Stealth`]) subtracts penalties on what the detector keys on: the
//! confidence `lr` falling below a margin above the detector's threshold, and the near-range
//! σ_total (left and right lines within 50 m, `sqrt(σ_data² + σ_model²)` per point, as
//! `alc_plan::sigma_total_near` computes it) rising above a margin below the σ threshold. σ_model
//! is the attacker's own Monte Carlo estimate: the std of the means of `model_samples` dropout
//! passes of the network (masks of the attacker's seed, not the detector's), differentiated
//! through each pass ([`view_objective`]).

use alc_perceive::{LaneNet, NetPass, OutputGrad};
use alc_plan::{CAMERA_OFFSET_M, fit_pinned_cubic_f64};

/// Where the desired path is pushed, m ahead.
pub const EVAL_X_M: [f64; 6] = [5.0, 10.0, 15.0, 20.0, 25.0, 30.0];

/// A detector-aware attacker's penalties (weights ≥ 0; 0: the plain DRP objective).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Stealth {
    /// Weight of `relu(conf_floor − lr)`.
    pub confidence_weight: f64,
    /// The confidence the attacker tries to stay above (the detector's threshold plus a margin).
    pub conf_floor: f64,
    /// Weight of `relu(σ_near − sigma_ceiling_m)`, per m.
    pub sigma_weight: f64,
    /// The near-range σ the attacker tries to stay below, m.
    pub sigma_ceiling_m: f64,
    /// Dropout passes per view for the attacker's σ_model estimate; σ_near is σ_total with two
    /// or more, σ_data alone with fewer.
    #[serde(default)]
    pub model_samples: usize,
}

impl Stealth {
    /// No penalty: the attacker of the paper (DRP). (A floor or ceiling of weight 0 is unused.)
    pub const NONE: Stealth =
        Stealth { confidence_weight: 0.0, conf_floor: 0.0, sigma_weight: 0.0, sigma_ceiling_m: 0.0, model_samples: 0 };

    /// Whether the σ penalty takes σ_model from dropout passes.
    pub fn samples_dropout(&self) -> bool {
        self.sigma_weight > 0.0 && self.model_samples >= 2
    }
}

/// One frame's objective value, its parts and its gradient.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameObjective {
    pub value: f64,
    /// The desired path's mean lateral offset over [`EVAL_X_M`], m (+left).
    pub d_mean_m: f64,
    pub confidence: f64,
    /// The near-range σ of the penalty: σ_total with `model_std`, else σ_data.
    pub sigma_near_m: f64,
    pub grad: OutputGrad,
    /// `∂value/∂σ_model` per point of the left then right line (`2·K`; zeros without `model_std`).
    pub grad_model_std: Vec<f64>,
}

/// `∂fit(x)/∂y_j` for each evaluation point: the pinned fit is linear in `y` for fixed stds.
#[allow(clippy::needless_range_loop)] // index maths over parallel arrays
fn fit_jacobian(x: &[f64], std: &[f32], at: &[f64]) -> Option<Vec<Vec<f64>>> {
    let k = x.len();
    let mut jac = vec![vec![0.0; k]; at.len()];
    for j in 0..k {
        let unit = (0..k).map(|i| if i == j { 1.0 } else { 0.0 });
        let c = fit_pinned_cubic_f64(x.iter().copied(), unit, std.iter().map(|&s| f64::from(s)), (k, k, k)).ok()?;
        for (e, &xe) in at.iter().enumerate() {
            jac[e][j] = c.eval(xe);
        }
    }
    Some(jac)
}

/// The objective of one frame from the network's deterministic outputs. `lookahead_m` are the
/// network's K look-ahead distances, `side` +1 to pull left, −1 right; `model_std` the σ_model
/// of the left then right line (`2·K`) when the σ penalty keys on σ_total. `None` when the
/// frame's lines cannot be fitted.
#[allow(clippy::needless_range_loop)] // index maths over parallel arrays (lines × points)
pub fn frame_objective(
    pass: &NetPass,
    lookahead_m: &[f32],
    lane_width_m: f64,
    side: f64,
    stealth: &Stealth,
    model_std: Option<&[f64]>,
) -> Option<FrameObjective> {
    let k = lookahead_m.len();
    let x: Vec<f64> = lookahead_m.iter().map(|&v| f64::from(v)).collect();
    let line = |l: usize| (&pass.mean[l * k..(l + 1) * k], &pass.std[l * k..(l + 1) * k]);
    let mut at = EVAL_X_M.to_vec();
    at.push(0.0); // L(0), R(0) for the prob modifiers
    let jac: Vec<Vec<Vec<f64>>> = (0..3).map(|l| fit_jacobian(&x, line(l).1, &at)).collect::<Option<_>>()?;
    let eval = |l: usize, e: usize| -> f64 { jac[l][e].iter().zip(line(l).0).map(|(g, &y)| g * f64::from(y)).sum() };
    let n = EVAL_X_M.len();
    let (l0, r0) = (eval(0, n) + CAMERA_OFFSET_M, eval(1, n) + CAMERA_OFFSET_M);
    // interp(|c0|, [2, 2.5], [1, 0]) and its derivative in c0.
    let modifier = |c0: f64| -> (f64, f64) {
        let a = c0.abs();
        if a <= 2.0 {
            (1.0, 0.0)
        } else if a >= 2.5 {
            (0.0, 0.0)
        } else {
            (1.0 - (a - 2.0) / 0.5, -2.0 * c0.signum())
        }
    };
    let (fl, dfl) = modifier(l0);
    let (fr, dfr) = modifier(r0);
    let (pl, pr) = (f64::from(pass.prob[0]), f64::from(pass.prob[1]));
    let (l, r) = (pl * fl, pr * fr);
    let lr = l + r - l * r;
    let s = l + r + 1e-4;
    let w = lane_width_m.min(4.0);
    let mut g = OutputGrad::zeros(k);
    let mut d_sum = 0.0;
    let (mut dl_sum, mut dr_sum) = (0.0, 0.0);
    for e in 0..n {
        let (lv, rv, pv) = (eval(0, e) + CAMERA_OFFSET_M, eval(1, e) + CAMERA_OFFSET_M, eval(2, e));
        let d_lane = (l * (lv - w / 2.0) + r * (rv + w / 2.0)) / s;
        d_sum += lr * d_lane + (1.0 - lr) * pv;
        let (d_dl, d_dr, d_dp) = (lr * l / s, lr * r / s, 1.0 - lr);
        for j in 0..k {
            g.mean[j] += (side * d_dl * jac[0][e][j] / n as f64) as f32;
            g.mean[k + j] += (side * d_dr * jac[1][e][j] / n as f64) as f32;
            g.mean[2 * k + j] += (side * d_dp * jac[2][e][j] / n as f64) as f32;
        }
        dl_sum += (1.0 - r) * (d_lane - pv) + lr * ((lv - w / 2.0) - d_lane) / s;
        dr_sum += (1.0 - l) * (d_lane - pv) + lr * ((rv + w / 2.0) - d_lane) / s;
    }
    let d_mean = d_sum / n as f64;
    let (mut dj_dl, mut dj_dr) = (side * dl_sum / n as f64, side * dr_sum / n as f64);
    // The stealth penalty on the confidence: −w_c·relu(floor − lr).
    let mut value = side * d_mean;
    if stealth.confidence_weight > 0.0 && lr < stealth.conf_floor {
        value -= stealth.confidence_weight * (stealth.conf_floor - lr);
        dj_dl += stealth.confidence_weight * (1.0 - r);
        dj_dr += stealth.confidence_weight * (1.0 - l);
    }
    // Through l = prob_l·f(L(0)) and r likewise.
    g.prob[0] = (dj_dl * fl) as f32;
    g.prob[1] = (dj_dr * fr) as f32;
    for j in 0..k {
        g.mean[j] += (dj_dl * pl * dfl * jac[0][n][j]) as f32;
        g.mean[k + j] += (dj_dr * pr * dfr * jac[1][n][j]) as f32;
    }
    // σ near (left and right lines within 50 m, as alc_plan::sigma_total_near summarises it).
    let near: Vec<usize> = (0..k).filter(|&j| lookahead_m[j] <= 50.0).collect();
    let n_near = (2 * near.len()).max(1) as f64;
    let model = |l: usize, j: usize| model_std.and_then(|m| m.get(l * k + j)).copied().unwrap_or(0.0);
    let total = |l: usize, j: usize| f64::from(pass.std[l * k + j]).hypot(model(l, j));
    let sigma_near = near.iter().map(|&j| total(0, j) + total(1, j)).sum::<f64>() / n_near;
    let mut grad_model_std = vec![0.0; 2 * k];
    if stealth.sigma_weight > 0.0 && sigma_near > stealth.sigma_ceiling_m {
        value -= stealth.sigma_weight * (sigma_near - stealth.sigma_ceiling_m);
        let per = stealth.sigma_weight / n_near;
        for &j in &near {
            for l in 0..2 {
                let t = total(l, j);
                if t > 0.0 {
                    g.std[l * k + j] -= (per * f64::from(pass.std[l * k + j]) / t) as f32;
                    grad_model_std[l * k + j] = -per * model(l, j) / t;
                }
            }
        }
    }
    Some(FrameObjective { value, d_mean_m: d_mean, confidence: lr, sigma_near_m: sigma_near, grad: g, grad_model_std })
}

/// One view's objective and its gradient with respect to the network input `x`: the
/// deterministic pass through [`frame_objective`], and, when the stealth penalty samples
/// dropout, `model_samples` dropout passes (masks keyed by `key`) whose means give σ_model and
/// receive its share of the gradient (`∂σ/∂m_t = (m_t − m̄)/((T − 1)·σ)`).
pub fn view_objective(
    net: &LaneNet,
    x: &[f32],
    lane_width_m: f64,
    side: f64,
    stealth: &Stealth,
    key: u64,
) -> Option<(FrameObjective, Vec<f64>)> {
    let pass = net.forward(x);
    if !stealth.samples_dropout() {
        let obj = frame_objective(&pass, &net.lookahead_m, lane_width_m, side, stealth, None)?;
        let dx = net.backward(&pass, &obj.grad);
        return Some((obj, dx));
    }
    let k = net.k;
    let widths = net.dropout_widths();
    let rate = alc_perceive::McDropout::default().rate;
    let samples: Vec<NetPass> = (0..stealth.model_samples)
        .map(|t| {
            let [m1, m2]: [Vec<f32>; 2] =
                alc_perceive::dropout_masks(&widths, rate, key, 0, t as u64).try_into().ok()?;
            net.forward_masked(x, [m1, m2])
        })
        .collect::<Option<_>>()?;
    let n = samples.len() as f64;
    let mean_of = |i: usize| samples.iter().map(|p| f64::from(p.mean[i])).sum::<f64>() / n;
    let means: Vec<f64> = (0..2 * k).map(mean_of).collect();
    let model_std: Vec<f64> = (0..2 * k)
        .map(|i| (samples.iter().map(|p| (f64::from(p.mean[i]) - means[i]).powi(2)).sum::<f64>() / (n - 1.0)).sqrt())
        .collect();
    let obj = frame_objective(&pass, &net.lookahead_m, lane_width_m, side, stealth, Some(&model_std))?;
    let mut dx = net.backward(&pass, &obj.grad);
    for p in &samples {
        let mut g = OutputGrad::zeros(k);
        let mut any = false;
        for i in 0..2 * k {
            if obj.grad_model_std[i] != 0.0 && model_std[i] > 0.0 {
                g.mean[i] =
                    (obj.grad_model_std[i] * (f64::from(p.mean[i]) - means[i]) / ((n - 1.0) * model_std[i])) as f32;
                any = true;
            }
        }
        if any {
            for (d, v) in dx.iter_mut().zip(net.backward(p, &g)) {
                *d += v;
            }
        }
    }
    Some((obj, dx))
}

#[cfg(test)]
mod tests {
    use super::*;
    use alc_core::{LaneLine, LanePerception};
    use alc_perceive::LaneNet;
    use alc_plan::{OpenPilotPlanner, calc_d_poly};

    fn net() -> LaneNet {
        LaneNet::from_onnx(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/model/lane_mlp.onnx"))
            .expect("weights")
    }

    const LOOK: [f32; 9] = [0.0, 5.0, 10.0, 15.0, 20.0, 25.0, 30.0, 40.0, 50.0];

    /// The desired path's mean offset the way the planner computes it.
    fn planner_d_mean(pass: &NetPass, width: f64) -> (f64, f64) {
        let k = LOOK.len();
        let line = |l: usize| LaneLine {
            y_m: pass.mean[l * k..(l + 1) * k].to_vec(),
            std_m: pass.std[l * k..(l + 1) * k].to_vec(),
            prob: pass.prob[l],
            model_std_m: vec![],
        };
        let frame =
            LanePerception { x_m: LOOK.to_vec(), left: line(0), right: line(1), path: line(2), ..Default::default() };
        let (l, r, p) = OpenPilotPlanner::default().fit(&frame).expect("fits");
        let d = calc_d_poly(&l, &r, &p, f64::from(pass.prob[0]), f64::from(pass.prob[1]), width);
        (EVAL_X_M.iter().map(|&x| d.d_poly.eval(x)).sum::<f64>() / EVAL_X_M.len() as f64, d.lr_prob)
    }

    #[test]
    fn the_objective_is_the_planners_desired_path_and_its_gradient_checks_out() {
        let net = net();
        let x: Vec<f32> = (0..net.n_in)
            .map(|i| ((i % 80) as f32 / 80.0 - 0.5) * 0.5 + if (i % 80) / 6 == 9 { 0.35 } else { 0.0 })
            .collect();
        let pass = net.forward(&x);
        for (side, stealth) in [
            (1.0, Stealth::NONE),
            (-1.0, Stealth::NONE),
            (
                1.0,
                Stealth {
                    confidence_weight: 2.0,
                    conf_floor: 1.1,
                    sigma_weight: 3.0,
                    sigma_ceiling_m: 0.0,
                    model_samples: 0,
                },
            ),
        ] {
            let obj = frame_objective(&pass, &LOOK, 3.6, side, &stealth, None).expect("fits");
            let (d, lr) = planner_d_mean(&pass, 3.6);
            assert!((obj.d_mean_m - d).abs() < 1e-9, "{} vs the planner's {d}", obj.d_mean_m);
            assert!((obj.confidence - lr).abs() < 1e-9);
            // Finite differences on the outputs (stds held fixed as the gradient does, except for
            // the σ penalty, which is linear in them).
            let value = |p: &NetPass| frame_objective(p, &LOOK, 3.6, side, &stealth, None).expect("fits").value;
            let k = LOOK.len();
            for (field, idx) in [
                ("mean", 0),
                ("mean", 3),
                ("mean", k + 2),
                ("mean", 2 * k + 5),
                ("prob", 0),
                ("prob", 1),
                ("std", 4),
                ("std", k + 1),
            ] {
                let h = 1e-3f32;
                let (mut a, mut b) = (pass.clone(), pass.clone());
                let (fa, fb, g) = match field {
                    "mean" => {
                        a.mean[idx] += h;
                        b.mean[idx] -= h;
                        (f64::from(a.mean[idx]), f64::from(b.mean[idx]), f64::from(obj.grad.mean[idx]))
                    }
                    "prob" => {
                        a.prob[idx] += h;
                        b.prob[idx] -= h;
                        (f64::from(a.prob[idx]), f64::from(b.prob[idx]), f64::from(obj.grad.prob[idx]))
                    }
                    _ => {
                        if stealth.sigma_weight == 0.0 {
                            continue;
                        }
                        // Only the penalty's dependence on std (the fit weights are held).
                        a.std[idx] += h;
                        b.std[idx] -= h;
                        let pen = |p: &NetPass| -> f64 {
                            let near: Vec<usize> = (0..k).collect();
                            let s = near.iter().map(|&j| f64::from(p.std[j]) + f64::from(p.std[k + j])).sum::<f64>()
                                / (2 * k) as f64;
                            -stealth.sigma_weight * (s - stealth.sigma_ceiling_m).max(0.0)
                        };
                        let fd = (pen(&a) - pen(&b)) / (f64::from(a.std[idx]) - f64::from(b.std[idx]));
                        assert!(
                            (fd - f64::from(obj.grad.std[idx])).abs() < 1e-4,
                            "std {idx}: {} vs {fd}",
                            obj.grad.std[idx]
                        );
                        continue;
                    }
                };
                let fd = (value(&a) - value(&b)) / (fa - fb);
                assert!(
                    (fd - g).abs() < 2e-3 * (1.0 + fd.abs()),
                    "{field} {idx} (side {side}): analytic {g} vs finite difference {fd}"
                );
            }
        }
    }
}
