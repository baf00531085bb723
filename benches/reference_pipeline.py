#!/usr/bin/env python3
"""The yardstick for `alc-forensics analyze`: the same pipeline in numpy + scipy + osqp.

Written from ../shared/DESIGN.md (§5), not translated from the Rust code: what a competent
engineer would write in Python, vectorised where numpy allows it. On a canonical JSON MCAP log
(what `alc-forensics simulate` writes) it

  1. reads the perception, vehicle state, pose and ground-truth channels (`mcap` reader, `json`);
  2. per frame: OpenPilot v0.6.6's lane fits (pinned weighted cubic), lane-width estimate and
     `calc_d_poly` → the confidence `lr_prob`; σ_data / σ_model / σ_total near-range means;
  3. attack windows by hysteresis on the confidence (enter 0.9, exit 0.95, min 0.1 s, merge
     gaps < 0.5 s), with frame precision/recall against the ground truth;
  4. two closed-loop replays (the OpenPilot stack and the paper's mitigation: 7-frame state
     cache with re-projection, uncertainty-bounded lanes fitted by weighted L1 — an LP solved by
     scipy's HiGHS —, Algorithm 2's desired path, speed adaptation), each step re-perceiving the
     logged frame at the replayed car's place (geometric re-projection), planning, solving the
     lateral MPC (one Gauss-Newton/SQP iteration per step, condensed QP solved by OSQP with warm
     start) and integrating the dynamic bicycle model (RK4, 100 Hz) through a 0.12 s actuator
     delay and the steering-rate limit;
  5. deviations from the lane centre (ground truth) and lane departures (0.735 m);
  6. outputs (unless --no-outputs): report.json, frames.parquet (pyarrow) and six PNG figures
     (matplotlib, Agg) like the tool's.

It prints the wall time of each stage and writes `timings.json` beside the outputs. It is a
benchmark reference, not a second implementation of every detail (e.g. the speed follows the
adapted reference directly instead of through the longitudinal PID): its replayed deviations
land near the tool's, which the bench prints side by side.

    python3 benches/reference_pipeline.py LOG.mcap -o OUT_DIR [--no-outputs]

Requirements (pinned): benches/requirements.txt.
"""
import argparse
import json
import math
import os
import time

import numpy as np
import osqp
import scipy.optimize
import scipy.sparse as sp

# --- constants (DESIGN §5) -------------------------------------------------------------------
CAMERA_OFFSET = 0.06
CONF_THRESHOLD = 0.9
ENTER, EXIT, MIN_DUR_S, MERGE_GAP_S = 0.9, 0.95, 0.1, 0.5
DEPARTURE_M = (3.6 - 2.13) / 2.0
NEAR_M = 50.0
# Toyota RAV4 (OpenPilot)
MASS, L, SR, TSF, DELAY, RATE = 1791.6, 2.65, 16.88, 0.5533, 0.12, math.radians(0.25) / 0.01
AF = 0.44 * L
AR = L - AF
CF = 192150.0 * TSF * (MASS / 1462.0) * (AR / L) / (1.62 / 2.70)
CR = 202500.0 * TSF * (MASS / 1462.0) * (AF / L) / (1.08 / 2.70)
J = 2500.0 * MASS * L * L / (1462.0 * 2.70 * 2.70)
SLIP = MASS * (CF * AF - CR * AR) / (L * L * CF * CR)
# MPC
N = 20
DTS = np.array([0.05] * 5 + [0.15] * 15)
W_PATH, W_LANE, W_HEAD, W_RATE = 1.0, 3.0, 1.0, 1.0
PSI_MAX, DELTA_MAX = math.pi / 2, math.radians(50.0)
ALPHA_MAX, V_MIN = 2.5, 15.0


def curv_factor(u):
    return 1.0 / (1.0 - SLIP * u * u) / L


# --- reading -------------------------------------------------------------------------------
def stamp_ns(h):
    return h["stamp"]["sec"] * 1_000_000_000 + h["stamp"]["nanosec"]


def read_log(path):
    from mcap.reader import make_reader

    frames, state, pose, gt = [], [], [], []
    with open(path, "rb") as f:
        for _, ch, msg in make_reader(f).iter_messages():
            t = ch.topic
            if t == "/alc/perception":
                d = json.loads(msg.data)
                frames.append((stamp_ns(d["header"]), np.asarray(d["x"], np.float64),
                               [np.asarray(d[k]["y"]) for k in ("left", "right", "path")],
                               [np.asarray(d[k]["std"]) for k in ("left", "right", "path")],
                               [np.asarray(d[k]["model_std"]) for k in ("left", "right", "path")],
                               d["left"]["prob"], d["right"]["prob"]))
            elif t == "/alc/vehicle_state":
                d = json.loads(msg.data)
                state.append((stamp_ns(d["header"]), d["speed_mps"], d["yaw_rate_rps"], d["steering_wheel_angle_rad"]))
            elif t == "/alc/pose":
                d = json.loads(msg.data)
                q = d["pose"]["orientation"]
                yaw = math.atan2(2 * (q["w"] * q["z"] + q["x"] * q["y"]), 1 - 2 * (q["y"] ** 2 + q["z"] ** 2))
                pose.append((stamp_ns(d["header"]), d["pose"]["position"]["x"], d["pose"]["position"]["y"], yaw))
            elif t == "/alc/ground_truth":
                d = json.loads(msg.data)
                gt.append((stamp_ns(d["header"]), d["lateral_offset_from_center_m"], d["attack_active"]))
    return frames, np.array(state), np.array(pose), gt


def latest_at(table, t):
    """Row of the newest sample at or before t (the first one before any)."""
    i = np.searchsorted(table[:, 0], t, side="right") - 1
    return table[max(i, 0)]


# --- OpenPilot v0.6.6 planner (DESIGN §5.1–5.2) ---------------------------------------------
def pinned_fit(x, y, std):
    """Weighted LSQ cubic, weights 1/std (rows), constant pinned to y[0]: returns [c3,c2,c1,c0]."""
    w = 1.0 / np.maximum(std, 1e-4)
    a = np.stack([x ** 3, x ** 2, x], axis=1) * w[:, None]
    c, *_ = np.linalg.lstsq(a, (y - y[0]) * w, rcond=None)
    return np.array([c[0], c[1], c[2], y[0]])


def interp(v, xp, fp):
    return float(np.interp(v, xp, fp))


class LanePlanner:
    def __init__(self):
        self.cert, self.est, self.width = 1.0, 3.7, 3.7

    def plan(self, x, ys, stds, lp, rp, v):
        l = pinned_fit(x, ys[0], stds[0])
        r = pinned_fit(x, ys[1], stds[1])
        p = pinned_fit(x, ys[2], stds[2])
        l[3] += CAMERA_OFFSET
        r[3] += CAMERA_OFFSET
        self.cert += 0.05 * (lp * rp - self.cert)
        self.est += 0.005 * (abs(l[3] - r[3]) - self.est)
        self.width = self.cert * self.est + (1 - self.cert) * interp(v, [0, 31], [2.8, 3.5])
        d, conf = self.d_poly(l, r, p, lp, rp, self.width)
        return l, r, p, d, conf

    @staticmethod
    def d_poly(l, r, p, lp, rp, width):
        w = min(4.0, width)
        lp *= interp(abs(l[3]), [2, 2.5], [1, 0])
        rp *= interp(abs(r[3]), [2, 2.5], [1, 0])
        pl, pr = l.copy(), r.copy()
        pl[3] -= w / 2
        pr[3] += w / 2
        lr = lp + rp - lp * rp
        d_lane = (lp * pl + rp * pr) / (lp + rp + 1e-4)
        return lr * d_lane + (1 - lr) * p, lr


# --- uncertainty-bounded lanes (DESIGN §5.5), weighted L1 by HiGHS ------------------------------
def l1_pinned_fit(x, b, wts):
    n = len(x)
    s = max(abs(x[-1]), 1.0)
    u = x / s
    phi = np.stack([u ** 3, u ** 2, u], axis=1)
    r = b - b[0]
    # min Σ w t  s.t.  φθ − t ≤ r,  −φθ − t ≤ −r
    c = np.concatenate([np.zeros(3), wts])
    eye = sp.identity(n, format="csr")
    a = sp.vstack([sp.hstack([sp.csr_matrix(phi), -eye]), sp.hstack([sp.csr_matrix(-phi), -eye])], format="csr")
    res = scipy.optimize.linprog(c, A_ub=a, b_ub=np.concatenate([r, -r]), bounds=[(None, None)] * 3 + [(0, None)] * n, method="highs")
    th = res.x[:3]
    return np.array([th[0] / s ** 3, th[1] / s ** 2, th[2] / s, b[0]])


# --- geometry --------------------------------------------------------------------------------
def reproject(x, lines, from_pose, to_pose):
    """Moves lane points (x, y) of `lines` from the ego frame at from_pose to to_pose, resampled on x."""
    fx, fy, fyaw = from_pose
    tx, ty, tyaw = to_pose
    cf, sf, ct, st = math.cos(fyaw), math.sin(fyaw), math.cos(tyaw), math.sin(tyaw)
    out = []
    for y, extra in lines:
        wx, wy = fx + cf * x - sf * y, fy + sf * x + cf * y
        dx, dy = wx - tx, wy - ty
        ex, ey = ct * dx + st * dy, -st * dx + ct * dy
        out.append((np.interp(x, ex, ey), [np.maximum(np.interp(x, ex, e), 0.0) for e in extra]))
    return out


# --- lateral MPC (DESIGN §5.6): one SQP iteration, condensed QP, OSQP ----------------------------
def poly(c, x):
    return ((c[0] * x + c[1]) * x + c[2]) * x + c[3]


def dpoly(c, x):
    return (3 * c[0] * x + 2 * c[1]) * x + c[2]


class Mpc:
    def __init__(self):
        self.u = np.zeros(N)
        self.solver = None

    def rollout(self, x0, u, v, cfv):
        xs = np.zeros((N + 1, 4))
        xs[0] = x0
        for k in range(N):
            x, y, psi, d = xs[k]
            dt = DTS[k]
            xs[k + 1] = (x + v * math.cos(psi) * dt, y + v * math.sin(psi) * dt, psi + v * d * cfv * dt, d + u[k] * dt)
        return xs

    def solve(self, x0, v, d_poly, l_poly, r_poly, lp, rp, width):
        v = max(v, 5.0)
        cfv = curv_factor(v)
        u0 = np.concatenate([self.u[1:], self.u[-1:]])
        xs = self.rollout(x0, u0, v, cfv)
        # Sensitivities of the states to u (condensed): S[k][:, j] = d x_k / d u_j.
        sens = np.zeros((N + 1, 4, N))
        for k in range(N):
            x, y, psi, d = xs[k]
            dt = DTS[k]
            a = np.array([[1, 0, -v * math.sin(psi) * dt, 0], [0, 1, v * math.cos(psi) * dt, 0], [0, 0, 1, v * cfv * dt], [0, 0, 0, 1]])
            sens[k + 1] = a @ sens[k]
            sens[k + 1, 3, k] += dt
        rows, rhs = [], []
        lw, rw = lp * l_poly + (1 - lp) * (d_poly + np.array([0, 0, 0, width / 2])), rp * r_poly + (1 - rp) * (d_poly - np.array([0, 0, 0, width / 2]))
        for k in range(1, N + 1):
            x, y, psi, _ = xs[k]
            m = 3.0 if k > 4 else 1.0
            sx, sy, spsi = sens[k, 0], sens[k, 1], sens[k, 2]
            sw = math.sqrt(W_PATH * m)
            rows.append(sw * (dpoly(d_poly, x) * sx - sy))  # p_d(x) − y
            rhs.append(sw * (poly(d_poly, x) - y))
            sw = math.sqrt(W_LANE * m)
            el = lp * math.exp(-(poly(lw, x) - y))  # lr·exp(−(p_l'(x) − y))
            rows.append(sw * (-el * (dpoly(lw, x) * sx - sy)))
            rhs.append(sw * el)
            er = rp * math.exp(poly(rw, x) - y)  # lr·exp(p_r'(x) − y)
            rows.append(sw * (er * (dpoly(rw, x) * sx - sy)))
            rhs.append(sw * er)
            hv = (2 * v + 1) if k == N else (v + 1)  # (v+1)·(atan(p_d'(x)) − ψ)
            slope = dpoly(d_poly, x)
            curv = 6 * d_poly[0] * x + 2 * d_poly[1]
            sw = math.sqrt(W_HEAD * m) * hv
            rows.append(sw * (curv / (1 + slope * slope) * sx - spsi))
            rhs.append(sw * (math.atan(slope) - psi))
        for k in range(N):
            m = 3.0 if k > 4 else 1.0
            e = np.zeros(N)
            e[k] = 1.0
            rows.append(math.sqrt(W_RATE * m) * (v + 1) * e)
            rhs.append(math.sqrt(W_RATE * m) * (v + 1) * u0[k])
        jm = np.array(rows)
        r0 = np.array(rhs)
        p = sp.csc_matrix(np.triu(jm.T @ jm))
        q = jm.T @ r0
        # bounds on ψ and δ at nodes 1..N, linearised: lo ≤ x_k + S_k du ≤ hi
        a = sp.csc_matrix(np.vstack([sens[1:, 2], sens[1:, 3]]))
        lo = np.concatenate([-PSI_MAX - xs[1:, 2], -DELTA_MAX - xs[1:, 3]])
        hi = np.concatenate([PSI_MAX - xs[1:, 2], DELTA_MAX - xs[1:, 3]])
        if self.solver is None:
            self.solver = osqp.OSQP()
            self.solver.setup(P=p, q=q, A=a, l=lo, u=hi, verbose=False, eps_abs=1e-6, eps_rel=1e-6, polishing=False)
        else:
            self.solver.update(Px=p.data, q=q, Ax=a.data, l=lo, u=hi)
        res = self.solver.solve()
        du = res.x if res.x is not None and np.all(np.isfinite(res.x)) else np.zeros(N)
        self.u = u0 + du
        xs = self.rollout(x0, self.u, v, cfv)
        return xs[1, 3]


# --- the plant (DESIGN §5.7): dynamic bicycle, RK4 at 100 Hz, delay and rate limit ------------------
class Plant:
    def __init__(self, x, y, yaw, u, r, sa):
        self.x, self.y, self.yaw, self.u, self.r = x, y, yaw, u, r
        self.v = 0.0
        self.sa = sa
        self.queue = []  # (time the command takes effect, angle)
        self.target = sa

    def deriv(self, s, sa):
        v, r, yaw = s[0], s[1], s[2]
        u = max(self.u, 1.0)
        a11 = -(CF + CR) / (MASS * u)
        a12 = -(CF * AF - CR * AR) / (MASS * u) - u
        a21 = -(CF * AF - CR * AR) / (J * u)
        a22 = -(CF * AF ** 2 + CR * AR ** 2) / (J * u)
        b1, b2 = CF / MASS / SR, CF * AF / J / SR
        dv = a11 * v + a12 * r + b1 * sa
        dr = a21 * v + a22 * r + b2 * sa
        return np.array([dv, dr, r, self.u * math.cos(yaw) - v * math.sin(yaw), self.u * math.sin(yaw) + v * math.cos(yaw)])

    def step(self, t, dt):
        while self.queue and self.queue[0][0] <= t + 1e-9:
            self.target = self.queue.pop(0)[1]
        lim = RATE * dt
        self.sa += max(-lim, min(lim, self.target - self.sa))
        s = np.array([self.v, self.r, self.yaw, self.x, self.y])
        k1 = self.deriv(s, self.sa)
        k2 = self.deriv(s + dt / 2 * k1, self.sa)
        k3 = self.deriv(s + dt / 2 * k2, self.sa)
        k4 = self.deriv(s + dt * k3, self.sa)
        s = s + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        self.v, self.r, self.yaw, self.x, self.y = s


# --- replay -----------------------------------------------------------------------------------
def replay(frames, poses, speeds, stations, centre, mitigated):
    x0, y0, yaw0 = poses[0]
    _, u0, r0, sa0 = speeds[0]
    plant = Plant(x0, y0, yaw0, u0, r0, sa0)
    planner, mpc = LanePlanner(), Mpc()
    cache = []
    v_ref = None
    devs, steers, used_l1 = [], [], 0
    t0 = frames[0][0]
    last = 0
    for i, fr in enumerate(frames):
        t = (fr[0] - t0) / 1e9
        pose = (plant.x, plant.y, plant.yaw)
        # the logged frame at the replayed car's place: nearest station on the logged track
        lo, hi = max(last - 10, 0), min(i + 1, len(frames))
        seg = poses[lo:hi, :2]
        d2 = (seg[:, 0] - pose[0]) ** 2 + (seg[:, 1] - pose[1]) ** 2
        j = lo + int(np.argmin(d2))
        last = j
        src = frames[j]
        x = src[1]
        moved = reproject(x, [(src[2][k], (src[3][k], src[4][k])) for k in range(3)], poses[j], pose)
        ys = [m[0] for m in moved]
        stds = [m[1][0] for m in moved]
        mstds = [m[1][1] for m in moved]
        v = speeds[i][1]
        if mitigated and v_ref is not None:
            v = v_ref
        plant.u = v
        l, r, p, d, conf = planner.plan(x, ys, stds, src[5], src[6], v)
        if mitigated:
            low = conf < CONF_THRESHOLD
            cache.append((conf, ys, stds, mstds, pose, src[5], src[6]))
            cache = cache[-7:]
            if low:
                best = max(range(len(cache)), key=lambda k: (cache[k][0], k))
                bc = cache[best]
                if best != len(cache) - 1:
                    moved = reproject(x, [(bc[1][k], (bc[2][k], bc[3][k])) for k in range(3)], bc[4], pose)
                    uys, ustd, umod = [m[0] for m in moved], [m[1][0] for m in moved], [m[1][1] for m in moved]
                else:
                    uys, ustd, umod = ys, stds, mstds
                lf = pinned_fit(x, uys[0], ustd[0])
                rf = pinned_fit(x, uys[1], ustd[1])
                pf = pinned_fit(x, uys[2], ustd[2])
                lf[3] += CAMERA_OFFSET
                rf[3] += CAMERA_OFFSET
                p_op, _ = LanePlanner.d_poly(lf, rf, pf, bc[5], bc[6], planner.width)
                tot = [np.sqrt(ustd[k] ** 2 + umod[k] ** 2) for k in range(2)]
                pl = l1_pinned_fit(x, uys[0] - tot[0], 1.0 / np.maximum(ustd[0], 1e-4))
                pr = l1_pinned_fit(x, uys[1] + tot[1], 1.0 / np.maximum(ustd[1], 1e-4))
                pl[3] += CAMERA_OFFSET
                pr[3] += CAMERA_OFFSET
                used_l1 += 2
                s_l, s_r = tot[0].sum(), tot[1].sum()
                wl, wr = s_r / (s_l + s_r), s_l / (s_l + s_r)
                d = (1 - conf) * (wl * pl + wr * pr) + conf * p_op
                l, r = pl, pr
                v_ref = max((v_ref if v_ref is not None else v) - ALPHA_MAX * 0.05, V_MIN)
            else:
                v_ref = None
        # MPC with delay compensation; the command acts after the actuator delay
        x0s = (v * DELAY, 0.0, v * curv_factor(max(v, 5.0)) * (plant.sa / SR) * DELAY, plant.sa / SR)
        delta = mpc.solve(np.array(x0s), v, d, l, r, src[5], src[6], planner.width)
        cmd = delta * SR
        plant.queue.append((t + DELAY, cmd))
        steers.append(cmd)
        dev = deviation(centre, plant.x, plant.y)
        devs.append(dev)
        for k in range(5):
            plant.step(t + k * 0.01, 0.01)
    return np.array(devs), np.array(steers), used_l1


def centre_line(poses, gt_off):
    """The lane centre: each logged pose moved by −(offset from centre) along its normal."""
    return np.stack([poses[:, 0] + np.sin(poses[:, 2]) * gt_off, poses[:, 1] - np.cos(poses[:, 2]) * gt_off], axis=1)


def deviation(centre, x, y):
    d2 = (centre[:, 0] - x) ** 2 + (centre[:, 1] - y) ** 2
    k = int(np.argmin(d2))
    k = min(max(k, 0), len(centre) - 2)
    ax, ay = centre[k]
    bx, by = centre[k + 1]
    tx, ty = bx - ax, by - ay
    n = math.hypot(tx, ty) or 1.0
    return (tx * (y - ay) - ty * (x - ax)) / n  # left of the centre line: positive


def windows(times, conf):
    wins, start, below = [], None, False
    for t, c in zip(times, conf):
        if not below and c < ENTER:
            below, start = True, t
        elif below and c >= EXIT:
            below = False
            wins.append([start, t])
    if below:
        wins.append([start, times[-1]])
    merged = []
    for w in wins:
        if merged and w[0] - merged[-1][1] < MERGE_GAP_S:
            merged[-1][1] = w[1]
        else:
            merged.append(w)
    return [w for w in merged if w[1] - w[0] >= MIN_DUR_S]


def first_departure(times, devs):
    idx = np.nonzero(np.abs(devs) > DEPARTURE_M)[0]
    return float(times[idx[0]]) if len(idx) else None


def write_outputs(out, times, rows, report):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pyarrow as pa
    import pyarrow.parquet as pq

    os.makedirs(os.path.join(out, "plots"), exist_ok=True)
    with open(os.path.join(out, "report.json"), "w") as f:
        json.dump(report, f, indent=2)
    pq.write_table(pa.table({k: np.asarray(v) for k, v in rows.items()}), os.path.join(out, "frames.parquet"), compression="zstd")
    figs = [
        ("confidence.png", [("confidence", rows["confidence"])], "confidence"),
        ("uncertainty_time.png", [("σ_data", rows["sigma_data_near_m"]), ("σ_model", rows["sigma_model_near_m"]), ("σ_total", rows["sigma_total_near_m"])], "σ near, m"),
        ("uncertainty_distance.png", [("σ_total", rows["sigma_total_near_m"])], "σ_total, m"),
        ("bounded_lanes.png", [("left", rows["left_c0_m"]), ("right", rows["right_c0_m"])], "c0, m"),
        ("deviation.png", [("logged", rows["logged_deviation_m"]), ("openpilot", rows["openpilot_deviation_m"]), ("mitigated", rows["mitigated_deviation_m"])], "deviation, m"),
        ("trajectory.png", [("openpilot", rows["openpilot_deviation_m"]), ("mitigated", rows["mitigated_deviation_m"])], "y, m"),
    ]
    for name, series, ylabel in figs:
        fig, ax = plt.subplots(figsize=(14, 6.2), dpi=100)
        for label, ys in series:
            ax.plot(times, ys, label=label)
        for w in report["attack_windows"]:
            ax.axvspan(w[0], w[1], color="0.85")
        ax.set_xlabel("time, s")
        ax.set_ylabel(ylabel)
        ax.legend(loc="center left", bbox_to_anchor=(1.0, 0.5))
        fig.tight_layout()
        fig.savefig(os.path.join(out, "plots", name))
        plt.close(fig)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("log")
    ap.add_argument("-o", "--output", required=True)
    ap.add_argument("--no-outputs", action="store_true")
    args = ap.parse_args()
    clock = {}
    t = time.perf_counter()
    frames, state, pose, gt = read_log(args.log)
    clock["read_s"] = time.perf_counter() - t
    t = time.perf_counter()
    times = np.array([(f[0] - frames[0][0]) / 1e9 for f in frames])
    fposes = np.array([latest_at(pose, f[0])[1:] for f in frames])
    fstate = np.array([latest_at(state, f[0]) for f in frames])
    gt_arr = np.array([(g[0], g[1], float(g[2])) for g in gt])
    fgt = np.array([latest_at(gt_arr, f[0]) for f in frames])
    planner = LanePlanner()
    conf, sd, sm, st, lc0, rc0 = [], [], [], [], [], []
    for f, s in zip(frames, fstate):
        l, r, _, _, c = planner.plan(f[1], f[2], f[3], f[5], f[6], s[1])
        near = f[1] <= NEAR_M
        conf.append(c)
        sd.append(np.mean([f[3][k][near].mean() for k in range(2)]))
        sm.append(np.mean([f[4][k][near].mean() for k in range(2)]))
        st.append(np.mean([np.sqrt(f[3][k][near] ** 2 + f[4][k][near] ** 2).mean() for k in range(2)]))
        lc0.append(l[3])
        rc0.append(r[3])
    conf = np.array(conf)
    wins = windows(times, conf)
    flagged = np.zeros(len(frames), bool)
    for w in wins:
        flagged |= (times >= w[0]) & (times <= w[1])
    attack = fgt[:, 2] > 0.5
    tp = int(np.sum(flagged & attack))
    precision = tp / max(int(flagged.sum()), 1)
    recall = tp / max(int(attack.sum()), 1)
    clock["analysis_s"] = time.perf_counter() - t
    centre = centre_line(fposes, fgt[:, 1])
    logged_dev = fgt[:, 1]
    pipelines = {}
    for name, mit in (("openpilot", False), ("mitigated", True)):
        t = time.perf_counter()
        devs, steers, l1 = replay(frames, fposes, fstate, None, centre, mit)
        clock[f"replay_{name}_s"] = time.perf_counter() - t
        pipelines[name] = {"max_abs_deviation_m": float(np.max(np.abs(devs))), "first_departure_s": first_departure(times, devs), "l1_fits": l1, "deviation": devs}
    report = {
        "frames": len(frames),
        "attack_windows": wins,
        "frame_precision": precision,
        "frame_recall": recall,
        "logged": {"max_abs_deviation_m": float(np.max(np.abs(logged_dev))), "first_departure_s": first_departure(times, logged_dev)},
        "pipelines": {k: {kk: vv for kk, vv in v.items() if kk != "deviation"} for k, v in pipelines.items()},
    }
    op, mi = pipelines["openpilot"]["max_abs_deviation_m"], pipelines["mitigated"]["max_abs_deviation_m"]
    report["deviation_reduction"] = (op - mi) / op if op > 0 else None
    if not args.no_outputs:
        t = time.perf_counter()
        rows = {"time_s": times, "confidence": conf, "sigma_data_near_m": np.array(sd), "sigma_model_near_m": np.array(sm), "sigma_total_near_m": np.array(st),
                "left_c0_m": np.array(lc0), "right_c0_m": np.array(rc0), "logged_deviation_m": logged_dev,
                "openpilot_deviation_m": pipelines["openpilot"]["deviation"], "mitigated_deviation_m": pipelines["mitigated"]["deviation"]}
        write_outputs(args.output, times, rows, report)
        clock["outputs_s"] = time.perf_counter() - t
    clock["total_s"] = sum(clock.values())
    os.makedirs(args.output, exist_ok=True)
    with open(os.path.join(args.output, "timings.json"), "w") as f:
        json.dump({"timings": clock, "report": report}, f, indent=2)
    print(json.dumps({"timings": {k: round(v, 3) for k, v in clock.items()}, "windows": wins, "precision": round(precision, 3), "recall": round(recall, 3),
                      "max_abs_deviation_m": {"logged": round(report["logged"]["max_abs_deviation_m"], 3), "openpilot": round(op, 3), "mitigated": round(mi, 3)}}))


if __name__ == "__main__":
    main()
