#!/usr/bin/env python3
"""Closes a velocity-feedback loop around the plant FMU in Python (FMPy).

    mill-host fmu --out mill-stand.fmu
    python3 -m pip install -r examples/requirements-fmu.txt
    python3 examples/fmu_velocity_law.py mill-stand.fmu [--gain 2.5e7] [--duration 1.0]

Each communication step (the control period, 1e-4 s): read the outputs, set
the amplifier's commanded vertical force u_cmd_y_n = -gain * ydot (the true
velocity), step. The FMU's actuator model (the scenario's actuator.*: the
piezo's one-period transport delay, its 1 kHz lag, its force limit) turns
the command into the force on the roll, as in `mill-host simulate`; the
output actuator_force_y_n is that force. Runs once with the law off and once
on, and prints the vertical amplitude of the last 0.2 s of each. For the
board's own law (observer on the measured channels, f32, DAC codes) see
tests/fmu_check.py, which matches `mill-host simulate` bit for bit.
"""

import argparse

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave


def run(path, gain, duration, p2_n):
    md = read_model_description(path)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = FMU2Slave(
        guid=md.guid,
        unzipDirectory=extract(path),
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName="stand",
    )
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.setReal([vr["disturbance.p2_n"]], [p2_n])  # a parameter: before the initialization ends
    fmu.exitInitializationMode()
    h = float(md.defaultExperiment.stepSize)
    n = round(duration / h)
    ys, peak = [], 0.0
    for k in range(n):
        y, ydot, force = fmu.getReal([vr["y_m"], vr["ydot_m_s"], vr["actuator_force_y_n"]])
        ys.append(y)
        peak = max(peak, abs(force))
        # The command of this period; the actuator applies it a period later.
        fmu.setReal([vr["u_cmd_y_n"]], [-gain * ydot])
        fmu.doStep(currentCommunicationPoint=k * h, communicationStepSize=h)
    fmu.terminate()
    fmu.freeInstance()
    tail = ys[-round(0.2 / h):]
    return (max(tail) - min(tail)) / 2, peak


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("fmu")
    ap.add_argument("--gain", type=float, default=2.5e7, help="velocity gain c_a, N*s/m")
    ap.add_argument("--duration", type=float, default=1.0, help="simulated time, s")
    ap.add_argument("--p2", type=float, default=7.7e5, help="vertical disturbance amplitude P2, N")
    a = ap.parse_args()
    off, _ = run(a.fmu, 0.0, a.duration, a.p2)
    on, peak = run(a.fmu, a.gain, a.duration, a.p2)
    print(
        f"vertical amplitude, last 0.2 s: law off {off * 1e6:.1f} um, velocity law {on * 1e6:.1f} um ({on / off:.2f}x);"
        f" peak actuator force {peak / 1e3:.1f} kN"
    )


if __name__ == "__main__":
    main()
