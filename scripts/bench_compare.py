#!/usr/bin/env python3
"""kincal against scipy on the same data, in the same run.

scipy: least_squares(method="trf") with an analytic Jacobian (vectorised numpy kinematics),
the same bounds and tolerances (1e-12) and Jacobian scaling. kincal: the `elapsed_ms` its
`calibrate --json` reports (solve, covariance and statistics; process start excluded, as
scipy's timing excludes the interpreter start), a fresh process each time. Stage 2 runs are
paired, one kincal process then one scipy solve, so both see the same machine; the speed-up
is the median of the pairs' ratios. Usage: scripts/bench.sh (builds and simulates).
"""
import json
import statistics
import subprocess
import sys
import time

import numpy as np
from scipy.optimize import least_squares

KINCAL = sys.argv[1] if len(sys.argv) > 1 else "target/release/kincal"
DIR = sys.argv[2] if len(sys.argv) > 2 else "/tmp/kincal-bench"


def kincal_json(*args):
    out = subprocess.run([KINCAL, *args], check=True, capture_output=True, text=True)
    return json.loads(out.stdout)


def robot_geometry(name):
    spec = next(r for r in kincal_json("robots", "--json") if r["name"] == name)
    geo = []
    for j in spec["joints"]:
        geo += [j["d"], j["a"], np.radians(j["alpha"]), np.radians(j["theta"])]
    t = spec["tool"]
    geo += [t["x"], t["y"], t["z"], 0.0, 0.0, 0.0]
    return np.array(geo), len(spec["joints"])


def param_index(name, n):
    tool = ["tool_x", "tool_y", "tool_z", "tool_rx", "tool_ry", "tool_rz"]
    if name in tool:
        return 4 * n + tool.index(name)
    for k, prefix in enumerate(["d", "a", "alpha", "theta"]):
        rest = name[len(prefix):]
        if name.startswith(prefix) and rest.isdigit() and not (prefix == "a" and name.startswith("alpha")):
            return 4 * (int(rest) - 1) + k
    raise ValueError(name)


def fk_jac(geo, q, sel, n):
    """Tool points (N,3) and their analytic Jacobians (N,3,m) w.r.t. geometry entries `sel`."""
    N = q.shape[0]
    R = np.broadcast_to(np.eye(3), (N, 3, 3)).copy()
    o = np.zeros((N, 3))
    Rs, os_ = [R], [o]
    for i in range(n):
        d, a, al, th = geo[4 * i: 4 * i + 4]
        t = q[:, i] + th
        ct, st = np.cos(t), np.sin(t)
        ca, sa = np.cos(al), np.sin(al)
        local = np.zeros((N, 3, 3))
        local[:, 0, 0], local[:, 0, 1], local[:, 0, 2] = ct, -st * ca, st * sa
        local[:, 1, 0], local[:, 1, 1], local[:, 1, 2] = st, ct * ca, -ct * sa
        local[:, 2, 1], local[:, 2, 2] = sa, ca
        o = o + np.einsum("nij,nj->ni", R, np.stack([a * ct, a * st, np.full(N, d)], axis=1))
        R = R @ local
        Rs.append(R)
        os_.append(o)
    p = o + R @ geo[4 * n: 4 * n + 3]
    J = np.zeros((N, 3, len(sel)))
    for c, idx in enumerate(sel):
        if idx >= 4 * n:
            k = idx - 4 * n
            J[:, :, c] = R[:, :, k] if k < 3 else 0.0
            continue
        i, kind = divmod(idx, 4)
        if kind == 0:
            J[:, :, c] = Rs[i][:, :, 2]
        elif kind == 1:
            J[:, :, c] = Rs[i + 1][:, :, 0]
        elif kind == 2:
            J[:, :, c] = np.cross(Rs[i + 1][:, :, 0], p - os_[i + 1])
        else:
            J[:, :, c] = np.cross(Rs[i][:, :, 2], p - os_[i])
    return p, J


def bounds_of(names, tool_mm=10.0, deg=3.0, mm=2.0):
    w = []
    for nm in names:
        if nm.startswith("tool_") and nm in ("tool_x", "tool_y", "tool_z"):
            w.append(tool_mm)
        elif nm.startswith(("alpha", "theta", "tool_r")):
            w.append(np.radians(deg))
        else:
            w.append(mm)
    w = np.array(w)
    return -w, w


def load_csv(path, n):
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    return np.radians(data[:, :n]), data[:, n:]


def problem_3d(geo, q, meas, sel, n):
    iu, ju = np.triu_indices(q.shape[0], 1)
    lm = np.linalg.norm(meas[iu] - meas[ju], axis=1)

    def geo_at(e):
        g = geo.copy()
        g[sel] += e
        return g

    def fun(e):
        p, _ = fk_jac(geo_at(e), q, sel, n)
        return np.linalg.norm(p[iu] - p[ju], axis=1) - lm

    def jac(e):
        p, J = fk_jac(geo_at(e), q, sel, n)
        d = p[iu] - p[ju]
        u = d / np.linalg.norm(d, axis=1)[:, None]
        return np.einsum("pk,pkm->pm", u, J[iu] - J[ju])

    return fun, jac


def problem_1d(geo, q, r, sel, n, pe0):
    m = len(sel)

    def geo_at(x):
        g = geo.copy()
        g[sel] += x[:m]
        return g

    def fun(x):
        p, _ = fk_jac(geo_at(x), q, sel, n)
        return np.linalg.norm(x[m:] - p, axis=1) - r

    def jac(x):
        p, J = fk_jac(geo_at(x), q, sel, n)
        d = x[m:] - p
        u = d / np.linalg.norm(d, axis=1)[:, None]
        return np.hstack([-np.einsum("pk,pkm->pm", u, J), u])

    return fun, jac


def time_scipy(fun, jac, x0, lb, ub, repeats):
    times, res = [], None
    for _ in range(repeats):
        t = time.perf_counter()
        res = least_squares(fun, x0, jac=jac, bounds=(lb, ub), method="trf", x_scale="jac",
                            ftol=1e-12, xtol=1e-12, gtol=1e-12)
        times.append(time.perf_counter() - t)
    return statistics.median(times) * 1e3, res


def time_kincal(args, repeats):
    runs = [kincal_json(*args, "--json") for _ in range(repeats)]
    return statistics.median(r["elapsed_ms"] for r in runs), runs[0]


def stage2_case(label, robot, kind, csv, model_args, repeats=20):
    geo, n = robot_geometry(robot)
    model = kincal_json("model", "--robot", robot, *model_args, "--json")
    names = model["parameters"]
    sel = np.array([param_index(p, n) for p in names])
    q, vals = load_csv(csv, n)
    lb, ub = bounds_of(names)
    args = ["calibrate", "--robot", robot, "--data", csv, *model_args, "--json"]
    doc = kincal_json(*args)
    if kind == "3d":
        fun, jac = problem_3d(geo, q, vals, sel, n)
        x0 = np.zeros(len(sel))
    else:
        enc = doc["encoder"]
        pe0 = np.array([enc["x"], enc["y"], enc["z"]])
        # Start scipy from kincal's encoder pre-fit (eq. 3.15) widened as V: the same problem.
        fun, jac = problem_1d(geo, q, vals[:, 0], sel, n, pe0)
        x0 = np.concatenate([np.zeros(len(sel)), pe0 + 1.0])
        lb, ub = np.concatenate([lb, pe0 - 50]), np.concatenate([ub, pe0 + 50])
    ours, theirs = [], []
    for _ in range(repeats):
        ours.append(kincal_json(*args)["elapsed_ms"])
        theirs.append(time_scipy(fun, jac, x0, lb, ub, 1)[0])
    res = time_scipy(fun, jac, x0, lb, ub, 1)[1]
    ours_ms, scipy_ms = statistics.median(ours), statistics.median(theirs)
    ratio = statistics.median(t / o for o, t in zip(ours, theirs))
    ours_d = np.array([p["delta"] for p in doc["parameters"]])
    theirs_d = np.array([np.degrees(v) if nm.startswith("theta") else v for nm, v in zip(names, res.x[: len(names)])])
    agree = float(np.max(np.abs(ours_d - theirs_d)))
    print(f"| {label} | {ours_ms:.3f} | {scipy_ms:.1f} | {ratio:.1f}x | {doc['iterations']} / {res.nfev} | {agree:.1e} |")


def stage1_case(csv, repeats=5):
    robot = "HP20D"
    geo, n = robot_geometry(robot)
    names = "a1,a2,a3,d4,d6,theta1,theta2,theta3,theta4,theta5,theta6,tool_x,tool_y,tool_z".split(",")
    sel = np.array([param_index(p, n) for p in names])
    q, vals = load_csv(csv, n)
    lb, ub = bounds_of(names)
    args = ["calibrate", "--robot", robot, "--data", csv, "--params", ",".join(names), "--stage", "assess"]
    ours_ms, doc = time_kincal(args, repeats)
    uni_ms, uni = time_kincal(args + ["--starts-from", "uniform"], repeats)
    fun, jac = problem_3d(geo, q, vals, sel, n)
    rng = np.random.default_rng(1)
    t = time.perf_counter()
    sols, nfev = [], []
    for _ in range(50):
        x0 = rng.uniform(lb, ub)
        r = least_squares(fun, x0, jac=jac, bounds=(lb, ub), method="trf", x_scale="jac",
                          ftol=1e-12, xtol=1e-12, gtol=1e-12)
        sols.append(r.x)
        nfev.append(r.nfev)
    scipy_ms = (time.perf_counter() - t) * 1e3
    print(f"| Stage 1 HP20D 14 params, 50 SA starts | {ours_ms:.1f} | {scipy_ms:.0f} (50 uniform starts) | {scipy_ms / ours_ms:.0f}x | dissertation: 271 s -> {271e3 / ours_ms:.0f}x |")
    var = lambda d, nm: next(p["variance"] for p in d["parameters"] if p["name"] == nm)
    print()
    print("| starts from | mean TR iterations per start | theta1 variance (deg^2) | flagged | time ms |")
    print("|---|---|---|---|---|")
    print(f"| SA (kincal) | {doc['mean_tr_iterations']:.1f} | {var(doc, 'theta1'):.3f} | {','.join(doc['flagged'])} | {ours_ms:.1f} |")
    print(f"| uniform (kincal) | {uni['mean_tr_iterations']:.1f} | {var(uni, 'theta1'):.3f} | {','.join(uni['flagged'])} | {uni_ms:.1f} |")
    th1 = np.degrees(np.array(sols)[:, names.index("theta1")])
    print(f"| uniform (scipy trf) | {np.mean(nfev):.1f} evaluations | {np.var(th1, ddof=1):.3f} | - | {scipy_ms:.0f} |")


if __name__ == "__main__":
    print("| case | kincal ms | scipy trf ms | speed-up | kincal iterations / scipy evaluations | max estimate difference |")
    print("|---|---|---|---|---|---|")
    stage2_case("Stage 2 HP20D DH(-) 3D, 87 points (3,741 distances)", "HP20D", "3d", f"{DIR}/hp20d/calibration.csv",
                ["--model", "dh-", "--calibrate-tool"])
    stage2_case("Stage 2 MH6 DH(-) 1D, 105 points", "MH6", "1d", f"{DIR}/mh6/calibration.csv", ["--model", "dh-"])
    print()
    print("| case | kincal ms | scipy ms | speed-up | vs dissertation |")
    print("|---|---|---|---|---|")
    stage1_case(f"{DIR}/hp20d/calibration.csv")
