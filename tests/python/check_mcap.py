"""Reads an MCAP file written by `horton log export --mcap` with the `mcap`
package, validates every message against its channel's JSON Schema
(`jsonschema`), and compares every message, field by field, with the CSV
export of the same log (`horton log export --csv`).

Usage: check_mcap.py OUT.mcap CSV_DIR. Prints one JSON line of message
counts per topic; exits 1 naming the first mismatch.
"""

import csv
import json
import math
import struct
import sys

import jsonschema
from mcap.reader import make_reader


def f32(x):
    return struct.unpack("<f", struct.pack("<f", x))[0]


def csv_value(text):
    if text == "NaN":
        return None
    if text in ("inf", "-inf"):
        return None  # JSON has no infinity: horton-json writes null
    return float(text)


def main(mcap_path, csv_dir):
    messages = {}
    validators = {}
    with open(mcap_path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        metadata = {m.name for m in reader.iter_metadata()}
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            if schema.encoding != "jsonschema" or channel.message_encoding != "json":
                sys.exit(f"{channel.topic}: encodings {schema.encoding}/{channel.message_encoding}")
            if channel.topic not in validators:
                validators[channel.topic] = jsonschema.Draft202012Validator(json.loads(schema.data))
            value = json.loads(message.data)
            errors = list(validators[channel.topic].iter_errors(value))
            if errors:
                sys.exit(f"{channel.topic} message {len(messages.get(channel.topic, []))}: {errors[0].message}")
            if message.log_time != value["stamp_ns"] or message.publish_time != value["stamp_ns"]:
                sys.exit(f"{channel.topic}: log_time {message.log_time} is not stamp_ns {value['stamp_ns']}")
            messages.setdefault(channel.topic, []).append(value)
    for needed in ("horton.session", "horton.config"):
        if needed not in metadata:
            sys.exit(f"no {needed} metadata record (have {sorted(metadata)})")

    counts = {}
    for topic in ("sensor", "setpoint", "pose_cmd", "safe_cmd", "driver_stats", "supervisor_state"):
        with open(f"{csv_dir}/{topic}.csv", newline="") as f:
            rows = list(csv.DictReader(f))
        got = messages.get(topic, [])
        if len(got) != len(rows):
            sys.exit(f"{topic}: {len(got)} MCAP messages, {len(rows)} CSV rows")
        for k, (value, row) in enumerate(zip(got, rows)):
            for name, field in value.items():
                items = field if isinstance(field, list) else [field]
                for i, item in enumerate(items):
                    column = f"{name}_{i}" if isinstance(field, list) else name
                    expected = row[column]
                    if isinstance(item, int):
                        ok = item == int(expected)
                    else:
                        want = csv_value(expected)
                        ok = (item is None and want is None) or (
                            item is not None and want is not None and f32(item) == f32(want)
                        )
                    if not ok:
                        sys.exit(f"{topic} row {k} {column}: MCAP {item!r}, CSV {expected!r}")
        counts[topic] = len(got)
    print(json.dumps(counts))


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
