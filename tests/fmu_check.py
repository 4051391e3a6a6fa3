#!/usr/bin/env python3
"""Checks the plant FMU (`mill-host fmu`) with FMPy against `mill-host simulate`.

Run by tests/tests/fmu.rs; by hand:

    python3 tests/fmu_check.py --mill-host target/release/mill-host --work /tmp/fmu-check

What it checks (one line each on stdout, a JSON summary as the last line):

1. FMPy validates the model description; fmpy.simulate_fmu runs the FMU.
2. Zero input = the control-off run (`controller.law=off`): x, y, z, their
   rates and the two measured channels, bit for bit at every tick; and with a
   communication step of 10 periods, the state at every 10th tick.
3. The CLI's own force sequence (`simulate --set controller.law=velocity`,
   column u_y_n) fed to the FMU: the state bit for bit.
4. The velocity law written in Python (numpy float32, as the board's f32
   code: observer, output stage, DAC codes decoded to the commanded force)
   closing the loop over the FMU through its input u_cmd_y_n (the FMU's own
   actuator model, the host's, makes the force: output actuator_force_y_n):
   x, y, z, rates, u_y_n and u_cmd_n against the CLI's trace, bit for bit.
   With actuator.delay_samples=4 set as an FMU parameter the trace differs
   from the default's and equals `simulate --set actuator.delay_samples=4`.
5. Bad use: out-of-range parameter, a step not a multiple of the period, a
   NaN input, calls out of order: an FMI error status with a logged message,
   the process goes on.
6. State get/set and serialize/deserialize: a rolled-back run repeats bit
   for bit, the actuator's force (delay line of 4 and dynamics) with it.
7. FMI 3.0 (`mill-host fmu --fmi 3`, the same library and slave): FMPy
   validates and simulates it; its zero-input run and its Python velocity-law
   run equal the FMI 2.0 FMU's bit for bit; state get/set and
   serialize/deserialize roll back bit for bit; bad use (a step that is not a
   multiple of the period, a NaN input, calls out of order, an enumeration
   item that does not exist, the wrong type's getter, event mode) is an error
   status with a logged message.
"""

import argparse
import csv
import json
import math
import os
import subprocess
import sys
import time

import numpy as np
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2StepFinishedTYPE,
)
from fmpy import calloc, free
from fmpy.fmi1 import FMICallException
from fmpy.fmi3 import FMU3Slave
from fmpy.validation import validate_fmu

STATE = ["x_m", "y_m", "z_m", "xdot_m_s", "ydot_m_s"]
F32 = np.float32


def run(cmd):
    out = subprocess.run(cmd, check=True, capture_output=True, text=True)
    return out.stdout


def read_trace(path):
    with open(path) as f:
        rows = list(csv.DictReader(f))
    return {k: [float(r[k]) for r in rows] for k in rows[0]}


class Slave:
    """One FMU instance through FMPy's low-level API, its log kept."""

    def __init__(self, fmu_path, unzipped, md, name="stand"):
        self.log = []

        def logger(env, instance, status, category, message):
            self.log.append((status, message.decode()))

        # Keep the ctypes callbacks alive as long as the instance.
        self._logger = fmi2CallbackLoggerTYPE(logger)
        cb = fmi2CallbackFunctions()
        cb.logger = self._logger
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        cb.stepFinished = fmi2StepFinishedTYPE()
        cb.componentEnvironment = None
        self._cb = cb
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.fmu = FMU2Slave(
            guid=md.guid, unzipDirectory=unzipped, modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name
        )
        self.fmu.instantiate(callbacks=cb)

    def init(self, reals=None, ints=None):
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        for k, v in (reals or {}).items():
            self.fmu.setReal([self.vr[k]], [v])
        for k, v in (ints or {}).items():
            self.fmu.setInteger([self.vr[k]], [v])
        self.fmu.exitInitializationMode()

    def get(self, names):
        return self.fmu.getReal([self.vr[n] for n in names])

    def set(self, name, value):
        self.fmu.setReal([self.vr[name]], [value])

    def step(self, t, h):
        self.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)

    def free(self):
        self.fmu.terminate()
        self.fmu.freeInstance()


class Slave3:
    """One FMI 3.0 instance through FMPy's low-level API, the same methods as Slave."""

    def __init__(self, fmu_path, unzipped, md, name="stand3"):
        self.log = []

        def logger(env, status, category, message):
            self.log.append((status, message.decode()))

        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.fmu = FMU3Slave(
            guid=md.guid, unzipDirectory=unzipped, modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name
        )
        self.fmu.instantiate(logMessage=logger)

    def init(self, reals=None, ints=None):
        self.fmu.enterInitializationMode(startTime=0.0)
        for k, v in (reals or {}).items():
            self.fmu.setFloat64([self.vr[k]], [v])
        for k, v in (ints or {}).items():
            self.fmu.setInt32([self.vr[k]], [v])
        self.fmu.exitInitializationMode()

    def get(self, names):
        return self.fmu.getFloat64([self.vr[n] for n in names])

    def set(self, name, value):
        self.fmu.setFloat64([self.vr[name]], [value])

    def step(self, t, h):
        return self.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)

    def free(self):
        self.fmu.terminate()
        self.fmu.freeInstance()


def zero_input_run(s, names, n, period):
    """The outputs `names` at each of n ticks with the inputs at 0."""
    s.init()
    got = {k: [] for k in names}
    for k in range(n):
        for name, v in zip(names, s.get(names)):
            got[name].append(v)
        s.step(k * period, period)
    s.free()
    return got


def velocity_law_run(s, summary, period, n, ints=None):
    """The Python velocity law closing the loop over the slave s through
    u_cmd_y_n; the FMU's actuator model makes the force (actuator_force_y_n).
    `ints`: integer parameters set in the initialization."""
    act = summary["actuator"]
    law = VelocityLaw(summary, period, (2.5e-3, 1000.0), act["force_limit_n"])
    s.init(ints=ints)
    py = {k: [] for k in STATE + ["u_y_n", "u_cmd_n"]}
    for k in range(n):
        out = s.get(STATE + ["y_meas_m", "ydd_meas_m_s2"])
        for name, v in zip(STATE, out):
            py[name].append(v)
        code = law.command(out[5], out[6])
        # The DAC code decoded as the host's amplifier does (dac_decode).
        command = (float(code) - 32768.0) / 32768.0 * act["force_limit_n"]
        py["u_cmd_n"].append(command)
        s.set("u_cmd_y_n", command)
        s.step(k * period, period)
        py["u_y_n"].append(s.get(["actuator_force_y_n"])[0])
    s.free()
    return py


def roll_back3(s, period):
    """FMI 3.0: steps 50 periods with a varying command (actuator delay 4),
    saves, runs 100 more with varying inputs,
    rolls back by set-state and by deserialize, reruns: [(label, equal)], bytes."""
    s.init(reals={"sensor.probe_noise_m": 1e-6}, ints={"actuator.delay_samples": 4})
    for k in range(50):
        s.set("u_cmd_y_n", 2e5 * math.cos(0.3 * k))
        s.step(k * period, period)
    saved = s.fmu.getFMUState()
    blob = s.fmu.serializeFMUState(saved)

    def rerun():
        out = []
        for k in range(50, 150):
            s.set("u_y_n", 1e4 * math.sin(k))
            s.set("u_cmd_y_n", 0.0 if k < 54 else 2e5 * math.cos(0.3 * k))
            s.step(k * period, period)
            out.append(s.get(STATE + ["y_meas_m", "ydd_meas_m_s2", "actuator_force_y_n"]))
        return out

    first = rerun()
    results = []
    restored = s.fmu.deserializeFMUState(blob)
    for label, state in [("fmi3SetFMUState", saved), ("fmi3DeserializeFMUState", restored)]:
        s.fmu.setFMUState(state)
        results.append((label, rerun() == first))
    s.fmu.freeFMUState(saved)
    s.fmu.freeFMUState(restored)
    s.free()
    return results, len(blob)


def compare(name, got, want):
    """Max relative error (|a-b| / max(|b|, tiny)) and whether every value is the same double."""
    got, want = np.asarray(got, dtype=float), np.asarray(want, dtype=float)
    same = bool(np.array_equal(got.view(np.uint64), want.view(np.uint64)))
    scale = np.maximum(np.abs(want), 1e-300)
    rel = float(np.max(np.abs(got - want) / scale)) if len(want) else 0.0
    return {"signal": name, "max_rel": rel, "bit_identical": same}


class VelocityLaw:
    """The firmware's velocity law (shared::control, f32) and the board's
    DAC (shared::devices::dac_encode), op for op in numpy float32."""

    def __init__(self, summary, period_s, adc_fs, dac_fs):
        c = summary["controller"]
        self.t = F32(period_s)
        self.gain = F32(c["velocity_gain_n_s_m"])
        self.l1, self.l2 = F32(c["observer_gains"][0]), F32(c["observer_gains"][1])
        self.limit = F32(c["force_limit_n"])
        # The scenario defaults (host::scenario::ControllerSpec), as f32.
        self.rate_limit, self.ramp_s, self.dc_hz = F32(1e10), F32(0.05), F32(2.0)
        self.dac_fs = F32(dac_fs)
        self.adc_fs = adc_fs
        self.x = self.v = self.last_a = F32(0.0)
        self.primed = False
        self.ramp = self.dc = self.last = F32(0.0)

    def observer(self, y, a):
        t = self.t
        if not self.primed:
            self.x, self.v, self.last_a, self.primed = y, F32(0.0), a, True
            return F32(0.0)
        a0, a1 = self.last_a, a
        x = self.x + t * self.v + t * t * (F32(2.0) * a0 + a1) / F32(6.0)
        v = self.v + F32(0.5) * t * (a0 + a1)
        e = y - x
        self.x = x + self.l1 * e
        self.v = v + self.l2 * e / t
        self.last_a = a1
        return self.v

    def output_stage(self, demand):
        t = self.t
        step = t / self.ramp_s
        target = F32(1.0)
        self.ramp = min(self.ramp + step, target) if self.ramp < target else max(self.ramp - step, target)
        w = demand - self.dc
        wanted = self.ramp * w
        clipped = min(max(wanted, -self.limit), self.limit)
        max_step = self.rate_limit * t
        change = clipped - self.last
        rate_limited = abs(change) > max_step
        out = self.last + F32(math.copysign(max_step, change)) if rate_limited else clipped
        limited = rate_limited or clipped != wanted
        if not limited:
            self.dc = self.dc + F32(2.0 * math.pi) * self.dc_hz * t * w
        self.last = out
        return out

    def command(self, y_meas, ydd_meas):
        """The DAC code of one tick from the FMU's measured outputs (f32 values widened)."""
        y, a = F32(y_meas), F32(ydd_meas)
        v = self.observer(y, a)
        demand = -self.gain * v
        force = self.output_stage(demand if np.isfinite(demand) else F32(0.0))
        x = min(max(force / self.dac_fs, F32(-1.0)), F32(1.0))
        code = int(F32(32768.0) + x * F32(32768.0) + F32(0.5))
        return min(max(code, 0), 0xFFFF)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--mill-host", required=True)
    ap.add_argument("--work", required=True)
    ap.add_argument("--duration", type=float, default=0.3)
    a = ap.parse_args()
    os.makedirs(a.work, exist_ok=True)
    mh = a.mill_host
    results, failures = {}, []

    def check(ok, what):
        print(("ok   " if ok else "FAIL ") + what, flush=True)
        if not ok:
            failures.append(what)

    dur = ["--set", f"sim.duration_s={a.duration}"]
    fmu_path = os.path.join(a.work, "mill-stand.fmu")
    run([mh, "fmu", "--out", fmu_path, *dur])
    problems = validate_fmu(fmu_path)
    check(problems == [], f"fmpy.validate_fmu: {problems or 'no problems'}")
    md = read_model_description(fmu_path)
    unzipped = extract(fmu_path)
    period = md.defaultExperiment.stepSize and float(md.defaultExperiment.stepSize)
    check(period == 1e-4, f"default step {period}")

    sim = simulate_fmu(fmu_path, stop_time=0.01, step_size=1e-4, output=["y_m", "rolling_force_n"])
    check(len(sim) == 101 and np.all(np.isfinite(sim["rolling_force_n"])), f"fmpy.simulate_fmu: {len(sim)} rows")

    # 2. Zero input against the control-off run.
    off_csv = os.path.join(a.work, "off.csv")
    run([mh, "simulate", "--out", off_csv, *dur, "--set", "controller.law=off"])
    off = read_trace(off_csv)
    n = len(off["t_s"])
    s = Slave(fmu_path, unzipped, md)
    s.init()
    names = STATE + ["y_meas_m", "ydd_meas_m_s2"]
    got = {k: [] for k in names}
    for k in range(n):
        for name, v in zip(names, s.get(names)):
            got[name].append(v)
        s.step(k * period, period)
    s.free()
    zero = [compare(k, got[k], off[k]) for k in names]
    results["zero_input_vs_law_off"] = zero
    check(all(c["bit_identical"] for c in zero), f"zero input = controller.law=off, bit for bit over {n} ticks")

    s = Slave(fmu_path, unzipped, md)
    s.init()
    coarse = {k: [] for k in STATE}
    for j in range(n // 10):
        for name, v in zip(STATE, s.get(STATE)):
            coarse[name].append(v)
        s.step(j * 10 * period, 10 * period)
    s.free()
    multi = [compare(k, coarse[k], off[k][::10][: n // 10]) for k in STATE]
    results["step_of_10_periods_vs_law_off"] = multi
    check(all(c["bit_identical"] for c in multi), "communication step of 10 periods: the state bit for bit")

    # 3. and 4. The velocity law.
    vel_csv = os.path.join(a.work, "velocity.csv")
    summary = json.loads(run([mh, "simulate", "--out", vel_csv, *dur, "--set", "controller.law=velocity"]))
    vel = read_trace(vel_csv)
    s = Slave(fmu_path, unzipped, md)
    s.init()
    fed = {k: [] for k in STATE}
    for k in range(n):
        for name, v in zip(STATE, s.get(STATE)):
            fed[name].append(v)
        s.set("u_y_n", vel["u_y_n"][k])
        s.step(k * period, period)
    s.free()
    replay = [compare(k, fed[k], vel[k]) for k in STATE]
    results["cli_force_sequence_replayed"] = replay
    check(all(c["bit_identical"] for c in replay), "the CLI's u_y_n fed to the FMU: the state bit for bit")

    py = velocity_law_run(Slave(fmu_path, unzipped, md), summary, period, n)
    closed = [compare(k, py[k], vel[k]) for k in STATE + ["u_y_n", "u_cmd_n"]]
    results["python_velocity_law_vs_cli"] = closed
    worst = max(c["max_rel"] for c in closed)
    check(
        all(c["bit_identical"] for c in closed),
        f"Python velocity law through u_cmd_y_n vs simulate --set controller.law=velocity: bit for bit (max rel {worst:.3e})",
    )
    check(max(abs(x) for x in vel["u_y_n"]) > 1e3, "the law acts (the force is not zero)")

    # The actuator's delay as an FMU parameter: its own trace, the CLI's
    # with the same setting (whose design, observer and gain, follows it).
    vel4_csv = os.path.join(a.work, "velocity-delay4.csv")
    delay4 = ["--set", "actuator.delay_samples=4"]
    summary4 = json.loads(run([mh, "simulate", "--out", vel4_csv, *dur, "--set", "controller.law=velocity", *delay4]))
    vel4 = read_trace(vel4_csv)
    check(summary4["actuator"]["delay_samples"] == 4, "simulate --set actuator.delay_samples=4 took the delay")
    py4 = velocity_law_run(Slave(fmu_path, unzipped, md), summary4, period, n, ints={"actuator.delay_samples": 4})
    closed4 = [compare(k, py4[k], vel4[k]) for k in STATE + ["u_y_n", "u_cmd_n"]]
    results["python_velocity_law_delay4_vs_cli"] = closed4
    worst4 = max(c["max_rel"] for c in closed4)
    check(
        all(c["bit_identical"] for c in closed4),
        f"actuator.delay_samples=4 (FMU parameter) vs simulate --set actuator.delay_samples=4: bit for bit (max rel {worst4:.3e})",
    )
    check(py4["y_m"] != py["y_m"] and py4["u_y_n"] != py["u_y_n"], "actuator.delay_samples=4 changes the trace")
    # Baked in (`mill-host fmu --set actuator.delay_samples=4`): the same.
    fmu4_path = os.path.join(a.work, "mill-stand-delay4.fmu")
    run([mh, "fmu", "--out", fmu4_path, *dur, *delay4])
    md4 = read_model_description(fmu4_path)
    start4 = next(v.start for v in md4.modelVariables if v.name == "actuator.delay_samples")
    baked4 = velocity_law_run(Slave(fmu4_path, extract(fmu4_path), md4), summary4, period, n)
    same4 = all(compare(k, baked4[k], vel4[k])["bit_identical"] for k in baked4)
    check(
        same4 and str(start4) == "4",
        f"mill-host fmu --set actuator.delay_samples=4 (start {start4}): the CLI's delay-4 trace, bit for bit",
    )

    # 5. Bad use.
    bad = {}

    def refused(what, f, s):
        before = len(s.log)
        try:
            f()
            ok = False
        except FMICallException as e:
            ok = e.status >= 3
        msg = s.log[before:] and s.log[-1][1]
        bad[what] = msg
        check(ok and bool(msg), f"refused with a logged message: {what}: {msg}")

    s = Slave(fmu_path, unzipped, md)
    refused("doStep before initialization", lambda: s.step(0.0, period), s)
    s.fmu.setupExperiment(startTime=0.0)
    s.fmu.enterInitializationMode()
    refused("mill.mass_kg = -1", lambda: s.set("mill.mass_kg", -1.0), s)
    refused("sim.plant_substeps = 0", lambda: s.fmu.setInteger([s.vr["sim.plant_substeps"]], [0]), s)
    refused("sim.model = 7", lambda: s.fmu.setInteger([s.vr["sim.model"]], [7]), s)
    refused("setting an output", lambda: s.set("y_m", 1.0), s)
    s.fmu.exitInitializationMode()
    refused("setting a parameter after initialization", lambda: s.set("mill.mass_kg", 1e5), s)
    refused("step 1.5e-4 s (not a multiple of 1e-4)", lambda: s.step(0.0, 1.5e-4), s)
    refused("step at the wrong time", lambda: s.step(0.5, period), s)
    refused("NaN input", lambda: s.set("u_y_n", float("nan")), s)
    refused("unknown value reference", lambda: s.fmu.getReal([999999]), s)
    s.step(0.0, period)
    check(s.get(["y_m"])[0] == off["y_m"][1], "after the refusals the slave steps on as before")
    s.free()
    s = Slave(fmu_path, unzipped, md)
    s.fmu.setupExperiment(startTime=0.0)
    s.fmu.enterInitializationMode()
    s.set("mill.exit_thickness_m", 0.2)  # in range, but above the entry thickness
    refused("exit thickness above entry thickness (at exitInitializationMode)", s.fmu.exitInitializationMode, s)
    s.fmu.freeInstance()
    s = Slave(fmu_path, unzipped, md)
    s.init(reals={"disturbance.p2_n": 1e9, "sim.initial_y_m": 2.9e-3})
    t, failed = 0.0, None
    for k in range(2000):
        try:
            s.step(k * period, period)
        except FMICallException:
            failed = s.log[-1][1]
            break
    bad["plant leaves its domain"] = failed
    check(failed is not None and "domain" in failed, f"a plant leaving its domain is an error status: {failed}")
    s.fmu.freeInstance()
    results["bad_use"] = bad

    # 6. Roll back. The commanded force varies before the save too, so at
    # the save the actuator's delay line (4 periods) and its lag hold
    # commands the rerun's first forces are made of.
    s = Slave(fmu_path, unzipped, md)
    s.init(reals={"sensor.probe_noise_m": 1e-6}, ints={"actuator.delay_samples": 4})
    rolled_out = STATE + ["y_meas_m", "ydd_meas_m_s2", "actuator_force_y_n"]
    for k in range(50):
        s.set("u_cmd_y_n", 2e5 * math.cos(0.3 * k))
        s.step(k * period, period)
    saved = s.fmu.getFMUstate()
    blob = s.fmu.serializeFMUstate(saved)

    def rerun2():
        out = []
        for k in range(50, 150):
            s.set("u_y_n", 1e4 * math.sin(k))
            s.set("u_cmd_y_n", 0.0 if k < 54 else 2e5 * math.cos(0.3 * k))
            s.step(k * period, period)
            out.append(s.get(rolled_out))
        return out

    first = rerun2()
    check(
        all(row[-1] != 0.0 for row in first[:4]),
        "after the save the actuator's first forces come from the commands before it (delay line, lag)",
    )
    for label, state in [("fmi2SetFMUstate", saved), ("fmi2DeSerializeFMUstate", s.fmu.deSerializeFMUstate(blob))]:
        s.fmu.setFMUstate(state)
        again = rerun2()
        check(
            again == first,
            f"rolled back with {label} ({len(blob)} bytes serialized): the run and the actuator's force repeat bit for bit",
        )
    s.fmu.freeFMUstate(saved)
    s.free()

    # 7. FMI 3.0: the same library and slave under the 3.0 interface.
    fmu3_path = os.path.join(a.work, "mill-stand-3.fmu")
    summary3 = json.loads(run([mh, "fmu", "--out", fmu3_path, "--fmi", "3", *dur]))
    check(summary3["fmi_version"] == "3.0", "mill-host fmu --fmi 3 writes FMI 3.0")
    problems = validate_fmu(fmu3_path)
    check(problems == [], f"FMI 3.0: fmpy.validate_fmu: {problems or 'no problems'}")
    md3 = read_model_description(fmu3_path)
    check(md3.fmiVersion == "3.0" and md3.coSimulation is not None, f"FMI 3.0: fmiVersion {md3.fmiVersion}")
    unzipped3 = extract(fmu3_path)
    sim3 = simulate_fmu(
        fmu3_path, stop_time=0.01, step_size=1e-4, output=["y_m", "rolling_force_n"], start_values={"sim.model": 2}
    )
    ok3 = len(sim3) == 101 and np.all(np.isfinite(sim3["rolling_force_n"]))
    check(ok3, f"FMI 3.0: fmpy.simulate_fmu: {len(sim3)} rows")
    zero3 = zero_input_run(Slave3(fmu3_path, unzipped3, md3), names, n, period)
    cmp3 = [compare(k, zero3[k], got[k]) for k in names]
    results["fmi3_zero_input_vs_fmi2"] = cmp3
    check(all(c["bit_identical"] for c in cmp3), f"FMI 3.0 zero input = FMI 2.0 zero input, bit for bit over {n} ticks")
    py3 = velocity_law_run(Slave3(fmu3_path, unzipped3, md3), summary, period, n)
    cmp3 = [compare(k, py3[k], py[k]) for k in py]
    results["fmi3_velocity_law_vs_fmi2"] = cmp3
    check(all(c["bit_identical"] for c in cmp3), "FMI 3.0 Python velocity law = FMI 2.0's, bit for bit")
    rolled, size3 = roll_back3(Slave3(fmu3_path, unzipped3, md3), period)
    for label, same in rolled:
        check(
            same,
            f"FMI 3.0: rolled back with {label} ({size3} bytes serialized): the run and the actuator's force repeat bit for bit",
        )

    bad3 = {}

    def refused3(what, f, s):
        before = len(s.log)
        try:
            f()
            ok = False
        except FMICallException as e:
            ok = e.status >= 3
        msg = s.log[before:] and s.log[-1][1]
        bad3[what] = msg
        check(ok and bool(msg), f"FMI 3.0 refused with a logged message: {what}: {msg}")

    s = Slave3(fmu3_path, unzipped3, md3)
    refused3("doStep before initialization", lambda: s.step(0.0, period), s)
    s.fmu.enterInitializationMode(startTime=0.0)
    refused3("sim.model = 7 (fmi3SetInt64)", lambda: s.fmu.setInt64([s.vr["sim.model"]], [7]), s)
    refused3("fmi3GetInt32 of an enumeration", lambda: s.fmu.getInt32([s.vr["sim.model"]]), s)
    refused3("mill.mass_kg = -1", lambda: s.set("mill.mass_kg", -1.0), s)
    s.fmu.exitInitializationMode()
    refused3("step 1.5e-4 s (not a multiple of 1e-4)", lambda: s.step(0.0, 1.5e-4), s)
    refused3("NaN input", lambda: s.set("u_y_n", float("nan")), s)
    refused3("fmi3EnterEventMode (no event mode)", s.fmu.enterEventMode, s)
    check(s.fmu.getInt64([s.vr["sim.model"]]) == [1], "FMI 3.0: sim.model read back as Int64")
    ret = s.step(0.0, period)
    check(
        s.get(["y_m"])[0] == off["y_m"][1] and ret == (False, False, False, period),
        f"FMI 3.0: after the refusals the slave steps on as before (doStep gave {ret})",
    )
    s.free()
    results["fmi3_bad_use"] = bad3

    # Speed through FMPy (Python's own overhead included).
    s = Slave(fmu_path, unzipped, md)
    s.init()
    steps = 20000
    outs = [s.vr[k] for k in STATE + ["y_meas_m", "ydd_meas_m_s2"]]
    inp = [s.vr["u_cmd_y_n"]]
    t0 = time.perf_counter()
    for k in range(steps):
        s.fmu.setReal(inp, [0.0])
        s.fmu.doStep(k * period, period)
        s.fmu.getReal(outs)
    results["fmpy_us_per_step"] = (time.perf_counter() - t0) / steps * 1e6
    s.free()
    print(f"info FMPy loop (setReal, doStep, getReal): {results['fmpy_us_per_step']:.2f} us per communication step")

    results["failures"] = failures
    print(json.dumps(results))
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
