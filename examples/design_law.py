#!/usr/bin/env python3
"""Design a chatter-suppression law against the mill's plant and write it as
a law file (docs/control.md, "Bring your own law").

    mill-host linearize --out plant.json
    python3 examples/design_law.py plant.json --out law.toml
    mill-host run --set controller.law_file=law.toml

The plant (`mill-host linearize`) is the sampled loop without its law: the
roll's two modes and the film, the actuator, the amplifier's delay and the
output stage's DC rejection, discrete at the control rate; input the law's
force demand (N), outputs the board's measurements (y_m, ydd_m_s2, x_m,
xdd_m_s2). The law here is a discrete LQG on the vertical probe and
accelerometer:

- LQR: the vertical velocity ẏ weighted against the demand (active damping
  of the 180 Hz mode, the displacement lightly);
- a Kalman filter for the sensors' noise (0.2 µm probe, 0.05 m/s²
  accelerometer) and a force disturbance on the roll;
- in the board's timing: the demand of tick k uses the samples of tick k
  (a "current" estimator: x̂_k = x̄_k + M (m_k − C x̄_k), u_k = −K x̂_k).

The law is written in real Schur form (an orthogonal change of state), so
that rounding to the board's f32 leaves its poles where they are (the board refuses a law whose
rounding moves a pole; docs/control.md, "Checks").

Requirements: examples/requirements-design.txt (python-control, numpy, scipy).
"""

import argparse
import json
import sys

import control
import numpy as np
import scipy.linalg

# The board's names for its measurements, in linearize's output order.
MEASUREMENTS = ["y_m", "ydd_m_s2", "x_m", "xdd_m_s2"]


def load_plant(path):
    with open(path) as f:
        p = json.load(f)
    d = p["discrete"]
    plant = control.ss(d["A"], d["B"], d["C"], d["D"], d["dt"])
    return p, plant


def lqg(p, plant, inputs, velocity_weight, force_weight, disturbance_n, noise):
    d = p["discrete"]
    a, b = np.asarray(plant.A), np.asarray(plant.B)
    rows = [d["outputs"].index(next(o for o in d["outputs"] if o["name"] == name)) for name in inputs]
    c = np.asarray(plant.C)[rows, :]
    n = a.shape[0]
    states = d["states"]
    # LQR: penalise ẏ (and y a little) against the demand.
    q = np.zeros((n, n))
    q[states.index("yd_m_s"), states.index("yd_m_s")] = velocity_weight
    q[states.index("y_m"), states.index("y_m")] = 1e-3 * velocity_weight * p["operating_point"]["omega2_rad_s"] ** 2
    r = np.array([[force_weight]])
    s = scipy.linalg.solve_discrete_are(a, b, q, r)
    k = np.linalg.solve(r + b.T @ s @ b, b.T @ s @ a)
    # Kalman: a force disturbance on the roll (through the plant's input
    # path) and a little on every state, the sensors' noise.
    g = b * disturbance_n
    qn = g @ g.T + 1e-12 * np.eye(n) * np.maximum(np.abs(np.diag(g @ g.T)).max(), 1e-30)
    rn = np.diag([noise[name] ** 2 for name in inputs])
    pp = scipy.linalg.solve_discrete_are(a.T, c.T, qn, rn)
    m = pp @ c.T @ np.linalg.inv(c @ pp @ c.T + rn)
    # Current estimator: x̄_{k+1} = (A − BK)(I − MC) x̄ + (A − BK) M m_k,
    # u_k = −K (I − MC) x̄ − K M m_k.
    abk = a - b @ k
    imc = np.eye(n) - m @ c
    law = control.ss(abk @ imc, abk @ m, -k @ imc, -k @ m, d["dt"])
    return law


def schur_form(law):
    """The same law in real Schur form (A quasi upper triangular, by an
    orthogonal change of state): rounding to f32 then moves its poles only
    through the diagonal's 1×1 and 2×2 blocks, by about f32's resolution."""
    t, z = scipy.linalg.schur(np.asarray(law.A), output="real")
    # Exact zeros below the blocks, so that they stay zeros in f32.
    t = np.triu(t, -1)
    for i in range(t.shape[0] - 1):
        if abs(t[i + 1, i]) < 1e-14 * np.abs(t).max():
            t[i + 1, i] = 0.0
    return control.ss(t, z.T @ np.asarray(law.B), np.asarray(law.C) @ z, np.asarray(law.D), law.dt)


def rows(m):
    return "[\n" + "".join("    [" + ", ".join(repr(float(x)) for x in row) + "],\n" for row in np.atleast_2d(m)) + "]"


def write_law(path, law, inputs, note):
    text = "".join(f"# {line}\n" for line in note.splitlines())
    text += "inputs = [" + ", ".join(f'"{name}"' for name in inputs) + "]\n"
    text += f"dt = {law.dt!r}\ngain = 1.0\n"
    for key, m in [("a", law.A), ("b", law.B), ("c", law.C), ("d", law.D)]:
        text += f"{key} = {rows(np.asarray(m))}\n"
    with open(path, "w") as f:
        f.write(text)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("plant", help="plant.json from mill-host linearize")
    ap.add_argument("--out", default="law.toml", help="the law file to write")
    ap.add_argument("--velocity-weight", type=float, default=1.0, help="LQR weight on ẏ² (per (m/s)²)")
    ap.add_argument("--force-weight", type=float, default=1e-14, help="LQR weight on the demand² (per N²); lower is more aggressive: 1e-14 keeps a 7.7 dB gain margin")
    args = ap.parse_args()
    p, plant = load_plant(args.plant)
    inputs = ["y_m", "ydd_m_s2"]
    noise = {"y_m": 0.2e-6, "ydd_m_s2": 0.05, "x_m": 0.2e-6, "xdd_m_s2": 0.05}
    law = schur_form(lqg(p, plant, inputs, args.velocity_weight, args.force_weight, 1e5, noise))
    # The loop with the law, as python-control sees it: its poles and gain margin.
    picked = control.ss(plant.A, plant.B, np.asarray(plant.C)[[MEASUREMENTS.index(i) for i in inputs], :], np.zeros((2, 1)), plant.dt)
    loop = control.feedback(picked, law, sign=+1)
    poles = control.poles(loop)
    radius = max(abs(poles))
    f2 = p["operating_point"]["omega2_rad_s"] / (2 * np.pi)
    note = (
        f"LQG on {', '.join(inputs)} (examples/design_law.py, python-control {control.__version__}),\n"
        f"designed against {args.plant} at {1 / p['discrete']['dt']:.0f} Hz, f2 = {f2:.1f} Hz.\n"
        f"Closed loop (python-control): spectral radius {radius:.6f} (the margins: mill-host simulate's summary)."
    )
    write_law(args.out, law, inputs, note)
    print(json.dumps({
        "law": args.out,
        "order": int(law.nstates),
        "inputs": inputs,
        "closed_loop_spectral_radius": float(radius),
    }))
    return 0 if radius < 1 else 1


if __name__ == "__main__":
    sys.exit(main())
