#!/usr/bin/env python3
"""Retune a running mill from outside: a new gain for the running law, or a
law file's law (docs/control.md, "Switching and retuning").

    mill-host simulate --link ipc --pacing realtime --run-id live \\
        --set controller.retune=on --set controller.law=velocity --set sim.duration_s=30 &
    python3 examples/retune.py --prefix mill_ --run-id live --gain 1.5e7
    python3 examples/retune.py --prefix mill_ --run-id live --law law.toml

The request goes to the run's iceoryx2 service `mill/<RUN_ID>/retune`; the
run applies it at its next tick boundary (through the board's own checks)
and answers on `mill/<RUN_ID>/retune-ack`: the first tick of the new law and
the CRC of the configuration the board acknowledged, or why it was refused
(the running law then goes on). Prints that answer as one JSON line; exits
0 if accepted, 1 if refused or not answered within the timeout.

Needs the iceoryx2 Python package of the same version as the Rust crate:
    pip install -r examples/requirements-tap.txt
"""

import argparse
import ctypes
import json
import os
import sys
import time
import tomllib

import iceoryx2 as iox2

STATES, INPUTS, SECTIONS = 16, 4, 8
KIND_GAIN, KIND_STATE_SPACE, KIND_SECTIONS = 0, 1, 2
SIGNALS = ["y_m", "ydd_m_s2", "x_m", "xdd_m_s2"]


class Retune(ctypes.Structure):
    """Mirror of the Rust `#[repr(C)] ipc::retune::Retune` (`MillRetune`)."""

    _fields_ = [
        ("seq", ctypes.c_uint64),
        ("kind", ctypes.c_uint32),
        ("order", ctypes.c_uint32),
        ("n_inputs", ctypes.c_uint32),
        ("sections", ctypes.c_uint32),
        ("inputs", ctypes.c_uint32 * INPUTS),
        ("gain", ctypes.c_double),
        ("a", ctypes.c_double * (STATES * STATES)),
        ("b", ctypes.c_double * (STATES * INPUTS)),
        ("c", ctypes.c_double * STATES),
        ("d", ctypes.c_double * INPUTS),
        ("sos", (ctypes.c_double * 6) * SECTIONS),
    ]

    @classmethod
    def type_name(cls) -> str:
        return "MillRetune"


class RetuneAck(ctypes.Structure):
    """Mirror of the Rust `#[repr(C)] ipc::retune::RetuneAck` (`MillRetuneAck`)."""

    _fields_ = [
        ("seq", ctypes.c_uint64),
        ("tick", ctypes.c_uint64),
        ("crc", ctypes.c_uint32),
        ("accepted", ctypes.c_uint32),
        ("refused", ctypes.c_uint32),
        ("_reserved", ctypes.c_uint32),
        ("reason", ctypes.c_uint8 * 120),
    ]

    @classmethod
    def type_name(cls) -> str:
        return "MillRetuneAck"


def fail(msg):
    print(f"retune: {msg}", file=sys.stderr)
    sys.exit(1)


def request_of_law(path, seq):
    """A law file (the keys of controller.lti) as a request; sizes beyond the
    board's capacity are sent as they are for the run to refuse."""
    with open(path, "rb") as f:
        law = tomllib.load(f)
    r = Retune(seq=seq)
    names = law.get("inputs", [])
    r.n_inputs = len(names)
    for i, name in enumerate(names[:INPUTS]):
        r.inputs[i] = SIGNALS.index(name) if name in SIGNALS else 99
    r.gain = float(law.get("gain", 1.0))
    if "sos" in law:
        r.kind = KIND_SECTIONS
        r.sections = len(law["sos"])
        for i, sec in enumerate(law["sos"][:SECTIONS]):
            for j, v in enumerate(sec[:6]):
                r.sos[i][j] = float(v)
        return r
    r.kind = KIND_STATE_SPACE
    a = law["a"]
    n = len(a)
    r.order = n
    flat = lambda rows: [float(v) for row in rows for v in (row if isinstance(row, list) else [row])]
    for i, v in enumerate(flat(a)[: STATES * STATES]):
        r.a[i] = v
    for i, v in enumerate(flat(law["b"])[: STATES * INPUTS]):
        r.b[i] = v
    for i, v in enumerate(flat(law["c"])[:STATES]):
        r.c[i] = v
    for i, v in enumerate(flat(law.get("d", [[0.0] * len(names)]))[:INPUTS]):
        r.d[i] = v
    return r


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--prefix", required=True, help="iceoryx2 global prefix of the run (mill-host's --ipc-prefix)")
    ap.add_argument("--run-id", required=True, help="the run's id (mill-host's --run-id)")
    what = ap.add_mutually_exclusive_group(required=True)
    what.add_argument("--gain", type=float, help="the running law's new gain (c_a, g or controller.lti.gain)")
    what.add_argument("--law", help="a law file (the keys of controller.lti) to switch to")
    ap.add_argument("--timeout", type=float, default=10.0, help="seconds to wait for the run and its answer")
    args = ap.parse_args()

    iox2.set_log_level_from_env_or(iox2.LogLevel.Error)
    config = iox2.config.default()
    config.global_cfg.prefix = iox2.FileName.new(args.prefix)
    node = iox2.NodeBuilder.new().config(config).create(iox2.ServiceType.Ipc)
    deadline = time.monotonic() + args.timeout

    def opened(name, payload):
        builder = node.service_builder(iox2.ServiceName.new(name)).publish_subscribe(payload)
        while True:
            try:
                return builder.open()
            except iox2.PublishSubscribeOpenError as e:
                if str(e) in ("IncompatibleTypes", "IncompatibleMessagingPattern"):
                    fail(f"service {name} exists but is not {payload.type_name()} publish-subscribe ({e})")
                if time.monotonic() >= deadline:
                    fail(f"service {name} (prefix {args.prefix!r}) did not appear within {args.timeout} s ({e}): is the run up with controller.retune = on?")
                time.sleep(0.05)

    requests = opened(f"mill/{args.run_id}/retune", Retune)
    acks = opened(f"mill/{args.run_id}/retune-ack", RetuneAck)
    subscriber = acks.subscriber_builder().create()
    publisher = requests.publisher_builder().create()
    seq = (os.getpid() << 20) | (int(time.time() * 1000) & 0xFFFFF)
    request = Retune(seq=seq, kind=KIND_GAIN, gain=args.gain) if args.law is None else request_of_law(args.law, seq)
    publisher.send_copy(request)
    cycle = iox2.Duration.from_millis(1)
    while time.monotonic() < deadline:
        got = subscriber.receive()
        if got is None:
            node.wait(cycle)
            continue
        ack = got.payload().contents
        mine = ack.seq == seq
        answer = {
            "seq": ack.seq,
            "accepted": bool(ack.accepted),
            "tick": ack.tick,
            "crc": f"{ack.crc:08x}",
            "refused_so_far": ack.refused,
            "reason": bytes(ack.reason).rstrip(b"\0").decode("ascii", "replace"),
        }
        got.delete()
        if mine:
            print(json.dumps(answer), flush=True)
            return 0 if answer["accepted"] else 1
    fail(f"no answer to retune {seq} within {args.timeout} s")


if __name__ == "__main__":
    sys.exit(main())
