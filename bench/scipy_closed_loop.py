#!/usr/bin/env python3
"""The closed loop of `mill-host simulate --set controller.law=velocity`,
written the straightforward way with SciPy, to time it beside the Rust one
(issue 8: at least 100x faster per simulated second).

The same reduced plant (Eq. 31, the Taylor coefficients that
`mill-host coefficients --json` derives), the same film (Eq. 10), the same
drive P2 cos((w2 + s2) t), and velocity feedback u = -c_a ydot at 10 kHz with
the same gain and force limit, held over each control period (zero-order
hold) and integrated period by period with solve_ivp (RK45, rtol 1e-8). It
skips what the Rust loop adds on top: the ADC and DAC models, the frame codec,
the observer (it feeds back the true velocity) and the trace digest, so the
comparison favours SciPy.

    pip install -r bench/requirements.txt
    python3 bench/scipy_closed_loop.py [--seconds 0.2] [--mill-host target/release/mill-host]

Prints the simulated seconds per wall second of both, their ratio, and the
steady amplitudes (which agree to the observer's difference).

    python3 bench/scipy_closed_loop.py --peer --seconds 0.05 --mill-host PATH

prints only SciPy's simulated seconds per wall second (its period loop
timed, Python's start and the set-up not): `mill-host bench` runs it in
each round beside its in-process loop, for the ratio of the two.
"""
import argparse
import json
import subprocess
import time

import numpy as np
from scipy.integrate import solve_ivp


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=0.2)
    ap.add_argument("--mill-host", default="target/release/mill-host")
    ap.add_argument("--peer", action="store_true", help="print SciPy's simulated s per wall s only")
    a = ap.parse_args()

    # The Rust run is longer (2 s at least), so that its start-up does not hide its speed;
    # as a peer, only its controller's numbers are needed.
    rust_seconds = 0.001 if a.peer else max(a.seconds, 2.0)
    sets = ["--set", "controller.law=velocity", "--set", f"sim.duration_s={rust_seconds}"]
    co = json.loads(subprocess.run([a.mill_host, "coefficients", "--json"], check=True, capture_output=True, text=True).stdout)
    t0 = time.perf_counter()
    rust = json.loads(subprocess.run([a.mill_host, "simulate", *sets], check=True, capture_output=True, text=True).stdout)
    rust_wall = time.perf_counter() - t0  # includes start-up and model set-up: favours SciPy again

    m = co["mass_kg"]
    A, B = np.array(co["a"]) / m, np.array(co["b"]) / m
    a1, a2, w1, w2 = co["alpha1_1_s"], co["alpha2_1_s"], co["omega1_rad_s"], co["omega2_rad_s"]
    theta, phi, z0 = co["theta_rad"], co["phi_1_s"], co["film_thickness_m"]
    f2, omega = 7.7e5 / m, w2  # built-in scenario: P2 = 7.7e5 N at sigma2 = 0
    ca = rust["controller"]["velocity_gain_n_s_m"]
    limit = rust["controller"]["force_limit_n"]
    rate = 10_000.0

    def rhs(t, s, u):
        x, xd, y, yd, z = s
        dz = z - z0
        xdd = -(a1 * xd + w1**2 * x + A[1] * y + A[3] * yd + A[4] * dz + A[5] * x**3 + A[6] * y**3)
        ydd = -(a2 * yd + w2**2 * y + B[0] * x + B[2] * xd + B[4] * dz + B[5] * x**3 + B[6] * y**3) + f2 * np.cos(omega * t) + u / m
        zd = phi * z0 + 0.5 * theta * xd - phi * z
        return [xd, xdd, yd, ydd, zd]

    state = np.array([0.0, 0.0, 0.0, 0.0, z0])
    periods = int(round(a.seconds * rate))
    ys = []
    t0 = time.perf_counter()
    for k in range(periods):
        u = float(np.clip(-ca * state[3], -limit, limit))
        sol = solve_ivp(rhs, (k / rate, (k + 1) / rate), state, args=(u,), rtol=1e-8, atol=1e-12)
        state = sol.y[:, -1]
        ys.append(state[2])
    wall = time.perf_counter() - t0
    tail = np.array(ys[-len(ys) // 4:])
    scipy_factor = a.seconds / wall
    if a.peer:
        print(f"{scipy_factor:.6g}")
        return
    rust_factor = rust_seconds / rust_wall
    print(f"scipy  {scipy_factor:9.3f} x real time ({wall:.2f} s for {a.seconds} s), steady amplitude {0.5 * (tail.max() - tail.min()):.3e} m")
    print(f"rust   {rust_factor:9.3f} x real time ({rust_wall:.3f} s for {rust_seconds} s, whole process), steady amplitude {rust['y_amplitude_m']:.3e} m")
    print(f"ratio  {rust_factor / scipy_factor:9.0f} x faster per simulated second")


if __name__ == "__main__":
    main()
