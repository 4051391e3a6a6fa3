#!/usr/bin/env python3
"""Live telemetry tap: subscribes to the mill's iceoryx2 telemetry service.

Usage:
    python3 examples/telemetry_tap.py --prefix PREFIX --run-id RUN_ID [--samples N] [--timeout S]

Needs the iceoryx2 Python package of the same version as the Rust crate:
    pip install -r examples/requirements-tap.txt

Prints one line per received sample. Exits 0 once N samples arrived, 1 (with a
one-line message on stderr) if the service never appeared or too few samples
arrived within the timeout.
"""

import argparse
import ctypes
import sys
import time

import iceoryx2 as iox2


class Telemetry(ctypes.Structure):
    """Mirror of the Rust `#[repr(C)] Telemetry` struct (80 bytes, 8-byte aligned).

    Field order and types must match the Rust side exactly; iceoryx2 checks the
    type name, size and alignment when the service is opened.
    """

    _fields_ = [
        ("tick", ctypes.c_uint64),
        ("t_s", ctypes.c_double),
        ("x_m", ctypes.c_double),
        ("y_m", ctypes.c_double),
        ("z_m", ctypes.c_double),
        ("xdot_m_s", ctypes.c_double),
        ("ydot_m_s", ctypes.c_double),
        ("u_y_n", ctypes.c_double),
        ("u_cmd_n", ctypes.c_double),
        ("status", ctypes.c_uint32),
        ("_reserved", ctypes.c_uint32),
    ]

    @classmethod
    def type_name(cls) -> str:
        # Must equal the Rust `#[type_name("MillTelemetry")]`.
        return "MillTelemetry"


def fail(msg: str) -> None:
    print(f"telemetry_tap: {msg}", file=sys.stderr)
    sys.exit(1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--prefix", required=True, help="iceoryx2 global prefix, e.g. mill_")
    ap.add_argument("--run-id", required=True, help="run id; service is mill/<RUN_ID>/telemetry")
    ap.add_argument("--samples", type=int, default=10, help="samples to receive (default 10)")
    ap.add_argument("--timeout", type=float, default=10.0, help="seconds to wait (default 10)")
    args = ap.parse_args()

    iox2.set_log_level_from_env_or(iox2.LogLevel.Error)  # keep iceoryx2 quiet unless IOX2_LOG_LEVEL set

    # The global prefix must match the publisher's, or the service is invisible.
    config = iox2.config.default()
    config.global_cfg.prefix = iox2.FileName.new(args.prefix)
    node = iox2.NodeBuilder.new().config(config).create(iox2.ServiceType.Ipc)

    service_name = f"mill/{args.run_id}/telemetry"
    deadline = time.monotonic() + args.timeout
    cycle = iox2.Duration.from_millis(1)  # the default subscriber buffer holds only 2 samples

    # The run may start after the tap: retry opening until the deadline.
    # `open()` (not open_or_create) so the tap never creates the service itself,
    # and without QoS settings so it accepts whatever the creator chose.
    builder = node.service_builder(iox2.ServiceName.new(service_name)).publish_subscribe(Telemetry)
    service = None
    while service is None:
        try:
            service = builder.open()
        except iox2.PublishSubscribeOpenError as e:
            if str(e) in ("IncompatibleTypes", "IncompatibleMessagingPattern"):
                fail(f"service {service_name} exists but is not MillTelemetry publish-subscribe ({e})")
            if time.monotonic() >= deadline:
                fail(f"service {service_name} (prefix {args.prefix!r}) did not appear within {args.timeout} s ({e})")
            time.sleep(0.05)

    subscriber = service.subscriber_builder().create()
    received = 0
    try:
        while received < args.samples and time.monotonic() < deadline:
            sample = subscriber.receive()
            if sample is None:
                node.wait(cycle)  # raises NodeWaitFailure on SIGINT/SIGTERM
                continue
            t = sample.payload().contents
            print(f"tick={t.tick} t_s={t.t_s:.4f} y_m={t.y_m:.6e} u_y_n={t.u_y_n:.3f} status={t.status}",
                  flush=True)
            sample.delete()  # hand the slot back to the publisher right away
            received += 1
    except (iox2.NodeWaitFailure, KeyboardInterrupt):
        pass

    if received < args.samples:
        fail(f"received {received} of {args.samples} samples on {service_name} within {args.timeout} s")


if __name__ == "__main__":
    main()
