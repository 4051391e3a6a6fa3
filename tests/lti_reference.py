#!/usr/bin/env python3
"""A law as data against a float64 reference: the law file run by
scipy.signal on a trace's measurements (`y_meas_m`, `ydd_meas_m_s2`: the f32
values the board read, widened), then the output stage (DC rejection,
ramp, limits) and the DAC's code in float64, compared with the trace's
command (`u_cmd_n`, the board's DAC code decoded); and the same op for op
in float32, as the board computes it, which must give the board's codes
exactly.

    python3 tests/lti_reference.py --law law.toml --trace trace.csv \
        --summary summary.json

Prints one JSON line: ticks compared and, for each reference, the ticks
whose DAC code differs, the largest difference in codes and in newtons. Run by
`cargo test --release -p tests --test design_law`.
"""

import argparse
import csv
import json
import math
import sys
import tomllib

import numpy as np
import scipy.signal


def law_output(law, u):
    """The law's output y (before the gain) for inputs u (ticks × m), float64."""
    if "sos" in law:
        sos = np.asarray(law["sos"], dtype=float)
        return scipy.signal.sosfilt(sos, u[:, 0])
    a = np.atleast_2d(np.asarray(law["a"], dtype=float))
    b = np.atleast_2d(np.asarray(law["b"], dtype=float))
    c = np.atleast_2d(np.asarray(law["c"], dtype=float))
    d = np.atleast_2d(np.asarray(law.get("d", [[0.0] * u.shape[1]]), dtype=float))
    _, y, _ = scipy.signal.dlsim((a, b, c, d, law.get("dt", 1.0)), u)
    return np.asarray(y)[:, 0]


def law_output_f32(law, u):
    """The board's law op for op in float32 (shared::control::lti: sums in
    index order, C x + D u before the state update)."""
    f = np.float32
    u = u.astype(f)
    y = np.empty(len(u))
    if "sos" in law:
        sos = [[f(v / sec[3]) for v in (sec[0], sec[1], sec[2], sec[4], sec[5])] for sec in law["sos"]]
        z = [[f(0.0), f(0.0)] for _ in sos]
        for k, uk in enumerate(u):
            v = uk[0]
            for (b0, b1, b2, a1, a2), zz in zip(sos, z):
                out = f(b0 * v + zz[0])
                zz[0] = f(f(f(b1 * v) - f(a1 * out)) + zz[1])
                zz[1] = f(f(b2 * v) - f(a2 * out))
                v = out
            y[k] = v
        return y
    a = np.atleast_2d(np.asarray(law["a"])).astype(f)
    b = np.atleast_2d(np.asarray(law["b"])).astype(f)
    c = np.atleast_2d(np.asarray(law["c"])).astype(f).ravel()
    d = np.atleast_2d(np.asarray(law.get("d", [[0.0] * u.shape[1]]))).astype(f).ravel()
    x = np.zeros(len(c), dtype=f)
    for k, uk in enumerate(u):
        acc = f(0.0)
        for ci, xi in zip(c, x):
            acc = f(acc + f(ci * xi))
        for di, ui in zip(d, uk):
            acc = f(acc + f(di * ui))
        nx = np.empty_like(x)
        for i in range(len(x)):
            s = f(0.0)
            for aij, xj in zip(a[i], x):
                s = f(s + f(aij * xj))
            for bij, uj in zip(b[i], uk):
                s = f(s + f(bij * uj))
            nx[i] = s
        x = nx
        y[k] = acc
    return y


def output_stage(demand, t, ramp_s, dc_hz, limit, rate_limit, f=float):
    """shared::control::OutputStage (the law enabled from tick 0), in
    float64 or, f = numpy.float32, op for op as the board."""
    t, ramp_s, dc_hz, limit, rate_limit = f(t), f(ramp_s), f(dc_hz), f(limit), f(rate_limit)
    ramp = dc = last = f(0.0)
    out = np.empty(len(demand))
    step = t / ramp_s if ramp_s > 0 else f(1.0)
    max_step = f(rate_limit * t)
    for k, d in enumerate(demand):
        d = f(d)
        ramp = min(f(ramp + step), f(1.0))
        w = f(d - dc)
        wanted = f(ramp * w)
        clipped = min(max(wanted, -limit), limit)
        change = f(clipped - last)
        rate_limited = abs(change) > max_step
        o = f(last + f(math.copysign(max_step, change))) if rate_limited else clipped
        if not (rate_limited or clipped != wanted) and dc_hz > 0:
            dc = f(dc + f(f(f(f(2.0 * math.pi) * dc_hz) * t) * w))
        last = o
        out[k] = o
    return out


def dac(force, full_scale, f=float):
    """shared::devices::dac_encode's code."""
    codes = []
    for v in force:
        x = min(max(f(f(v) / f(full_scale)), f(-1.0)), f(1.0))
        codes.append(min(max(int(f(f(32768.0) + f(x * f(32768.0))) + f(0.5)), 0), 0xFFFF))
    return np.array(codes)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--law", required=True)
    ap.add_argument("--trace", required=True)
    ap.add_argument("--summary", required=True, help="simulate's JSON summary of the run")
    ap.add_argument("--ramp-s", type=float, default=0.05)
    ap.add_argument("--dc-reject-hz", type=float, default=2.0)
    ap.add_argument("--rate-limit-n-s", type=float, default=1e10)
    args = ap.parse_args()
    with open(args.law, "rb") as f:
        law = tomllib.load(f)
    with open(args.summary) as f:
        summary = json.load(f)
    with open(args.trace) as f:
        rows = list(csv.DictReader(f))
    names = {"y_m": "y_meas_m", "ydd_m_s2": "ydd_meas_m_s2"}
    u = np.array([[float(r[names[i]]) for i in law["inputs"]] for r in rows])
    t = float(law["dt"])
    limit = summary["controller"]["force_limit_n"]
    full_scale = summary["actuator"]["force_limit_n"]
    got_n = np.array([float(r["u_cmd_n"]) for r in rows])
    got = np.rint(got_n / full_scale * 32768.0 + 32768.0).astype(int)
    report = {"ticks": len(rows), "peak_command_n": float(np.abs(got_n).max())}
    f32 = np.float32
    for name, y, f in [
        ("float64", law_output(law, u), float),
        ("float32", law_output_f32(law, u), f32),
    ]:
        gain = f(law.get("gain", 1.0))
        demand = np.array([f(gain * f(v)) for v in y]) if f is f32 else gain * y
        force = output_stage(demand, f(t) if f is f32 else t, args.ramp_s, args.dc_reject_hz, limit, args.rate_limit_n_s, f)
        want = dac(force, full_scale, f)
        diff = np.abs(got - want)
        want_n = (want - 32768.0) / 32768.0 * full_scale
        report[name] = {
            "ticks_differing": int((diff > 0).sum()),
            "max_code_difference": int(diff.max()),
            "max_difference_n": float(np.abs(got_n - want_n).max()),
        }
    print(json.dumps(report))
    return 0


if __name__ == "__main__":
    sys.exit(main())
