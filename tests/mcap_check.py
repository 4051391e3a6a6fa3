#!/usr/bin/env python3
"""Reads a run's MCAP trace with the `mcap` reader (PyPI `mcap`) and checks
it against the CSV trace of the same run: every value bit for bit, each
message logged at its row's simulated time, the schemas' units, the chunk
and message indexes, the scenario and summary metadata.

    python3 tests/mcap_check.py TRACE.csv TRACE.mcap DIGEST

Prints one JSON line (rows, topics, fields per topic) and exits 0, or names
the first difference and exits 1.
"""

import json
import re
import struct
import sys

from mcap.reader import make_reader

# ros2msg type -> struct code and size (CDR aligns a field to its size).
TYPES = {"float64": ("d", 8), "uint32": ("I", 4), "uint16": ("H", 2), "bool": ("?", 1)}
FIELD = re.compile(r"^(\w+) (\w+)  # \[([^\]]+)\] (.*)$")
BIT = re.compile(r"^bit (\d+) of (\w+): ")


def fail(why):
    print(f"mcap_check: {why}", file=sys.stderr)
    sys.exit(1)


def fields(schema_text):
    """(type, name, unit, comment) of each field of a ros2msg schema."""
    out = []
    for line in schema_text.splitlines():
        if not line or line.startswith("#"):
            continue
        m = FIELD.match(line)
        if not m or m.group(1) not in TYPES:
            fail(f"schema line without a type, a name and [unit]: {line!r}")
        out.append(m.groups())
    return out


def decode(data, layout):
    """The values of a CDR little-endian message of these fields."""
    if data[:4] != b"\x00\x01\x00\x00":
        fail(f"not CDR little-endian: {data[:4].hex()}")
    body, at, values = data[4:], 0, []
    for kind, _, _, _ in layout:
        code, size = TYPES[kind]
        at += -at % size
        values.append(struct.unpack_from("<" + code, body, at)[0])
        at += size
    if at != len(body):
        fail(f"{len(body) - at} bytes after the last field")
    return values


def bits(v):
    return struct.pack("<d", float(v))


def main():
    csv_path, mcap_path, digest = sys.argv[1:4]
    with open(csv_path) as f:
        header = f.readline().strip().split(",")
        rows = [line.strip().split(",") for line in f]
    index = {name: i for i, name in enumerate(header)}
    with open(mcap_path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        if summary is None or not summary.chunk_indexes:
            fail("no summary section or no chunk index")
        for c in summary.chunk_indexes:
            if not c.message_index_offsets:
                fail(f"chunk at {c.chunk_start_offset} has no message index")
        if summary.statistics.message_count != len(rows) * len(summary.channels):
            fail(f"{summary.statistics.message_count} messages for {len(rows)} rows")
        layouts, seen = {}, {}
        for schema, channel, message in reader.iter_messages():
            if channel.message_encoding != "cdr" or schema.encoding != "ros2msg":
                fail(f"{channel.topic}: {channel.message_encoding}/{schema.encoding}")
            layout = layouts.get(channel.topic)
            if layout is None:
                layout = layouts[channel.topic] = fields(schema.data.decode())
            row = rows[message.sequence]
            values = decode(message.data, layout)
            for (kind, name, unit, comment), v in zip(layout, values):
                bit = BIT.match(comment)
                if bit:
                    word = int(float(row[index[bit.group(2)]]))
                    if v != bool(word >> int(bit.group(1)) & 1):
                        fail(f"{channel.topic}.{name} of row {message.sequence}: {v}, status {word}")
                elif bits(v) != bits(row[index[name]]):
                    fail(f"{channel.topic}.{name} of row {message.sequence}: {v!r} != {row[index[name]]}")
            # The writer rounds t_s in ns half away from zero; Python's round() would round half to even.
            if abs(message.log_time - float(row[index["t_s"]]) * 1e9) > 0.5:
                fail(f"{channel.topic} row {message.sequence}: log time {message.log_time}, t_s {row[index['t_s']]}")
            seen[channel.topic] = seen.get(channel.topic, 0) + 1
        # Every column but the time in exactly one channel.
        columns = [n for layout in layouts.values() for (_, n, _, c) in layout if not BIT.match(c) and n != "t_s"]
        if sorted(columns) != sorted(h for h in header if h != "t_s"):
            fail(f"the channels hold {sorted(columns)}, the CSV {header}")
        if any(n != len(rows) for n in seen.values()):
            fail(f"messages per topic {seen}, rows {len(rows)}")
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
        if metadata.get("summary", {}).get("digest") != digest:
            fail(f"summary metadata digest {metadata.get('summary', {}).get('digest')}, the run's {digest}")
        if "sim.duration_s" not in metadata.get("scenario", {}):
            fail("no scenario metadata")
    units = {t: {n: u for (_, n, u, _) in layout} for t, layout in layouts.items()}
    print(json.dumps({"rows": len(rows), "units": units}))


if __name__ == "__main__":
    main()
