#!/usr/bin/env python3
"""A remote pose controller for Horton over Zenoh, in Python.

The same PIAW controller as horton_controller.py (horton_piaw.py), but on
another machine: it reaches the stack through the Zenoh bridge
(services/horton-zenoh) with only `pip install eclipse-zenoh==1.10.2` and
the ctypes mirror horton_msgs.py; no iceoryx2. It

- subscribes to `<key_prefix>/<ns>/sensor`, `.../setpoint` and (for
  `anti_windup = "applied_duty"`) `.../safe_cmd`, each sample the contract's
  bytes with the encoding `application/octet-stream;<type name>`;
- puts one PoseCommand answering each sensor sample on `.../pose_cmd`.

The bridge puts the pose commands on the local bus, where the local
supervisor gates them like any other: a late answer is a `pose_cmd_wait_s`
miss (zeros), never an unsafe duty.

    python3 python/horton_zenoh_controller.py --connect tcp/ROBOT-HOST:7447

Config from --config, else $HORTON_CONFIG, else config/horton.toml (gains,
period, `[services.zenoh] key_prefix`, and its first `listen` endpoint as
the default --connect); namespace from --ns, else $HORTON_NS, else the
config's. SIGTERM or SIGINT stop it with exit 0; 78 means it refuses to
run (bad config, zenoh missing).

For tests: --record FILE writes each sensor sample received (receive time
on CLOCK_MONOTONIC, encoding, bytes in hex), --delay-every N --delay-s S
stalls every Nth answer by S seconds, --probe also puts, every 100 ms, a
full-duty SafeCommand on `.../safe_cmd` (which nothing may carry onto the
bus) and a Setpoint of seq MARKER_SEQ on `.../setpoint` (which the bridge
must carry onto the bus and must not send back: one that comes back is
counted as an echo).
"""

import argparse
import ctypes
import math
import os
import signal
import sys
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import horton_msgs as msgs  # noqa: E402
from horton_piaw import ConfigError, Piaw, antagonistic, load_config, tomllib  # noqa: E402

EXIT_REFUSED = 78
NAME = "horton_zenoh_controller.py"
# The seq a --rogue-safe-cmd sample carries, for the tests to look for.
ROGUE_SEQ = 0x0BAD_5AFE
MARKER_SEQ = 0x5E7_0001

try:
    import zenoh
except ImportError as e:
    print(
        f"{NAME}: cannot import zenoh ({e}); install it with "
        "`python3 -m pip install eclipse-zenoh==1.10.2`",
        file=sys.stderr,
        flush=True,
    )
    sys.exit(EXIT_REFUSED)

ENCODING = "application/octet-stream"


def monotonic_ns() -> int:
    return time.clock_gettime_ns(time.CLOCK_MONOTONIC)


def encoding_of(ctype) -> str:
    return f"{ENCODING};{ctype.type_name()}"


def decode(sample, ctype):
    """The sample's value, or None unless it is exactly the type's bytes and encoding."""
    data = sample.payload.to_bytes()
    if len(data) != ctypes.sizeof(ctype) or str(sample.encoding) != encoding_of(ctype):
        return None
    return ctype.from_buffer_copy(data)


def bridge_settings(path: Path) -> dict:
    """`[services.zenoh]` key_prefix and listen, with the stack's defaults."""
    with open(path, "rb") as f:
        cfg = tomllib.load(f)
    z = cfg.get("services", {}).get("zenoh", {})
    return {
        "key_prefix": z.get("key_prefix", "horton"),
        "listen": z.get("listen", ["tcp/127.0.0.1:7447"]),
    }


class Controller:
    """PIAW per limb, answering each sensor sample; callbacks come from
    Zenoh's threads, so the state is under one lock."""

    def __init__(self, cfg: dict, args, publisher, record):
        self.limbs = [Piaw(*g, cfg["dt_s"]) for g in cfg["gains"]]
        self.applied_duty = cfg["anti_windup"] == "applied_duty"
        self.publisher = publisher
        self.record = record
        self.delay_every = args.delay_every
        self.delay_s = args.delay_s
        self.lock = threading.Lock()
        self.sp = None
        self.last_answered = None
        self.seq = 0
        self.received = 0
        self.rejected = 0
        self.delayed = 0
        self.echoed = 0

    def on_setpoint(self, sample):
        sp = decode(sample, msgs.Setpoint)
        with self.lock:
            if sp is None:
                self.rejected += 1
            elif sp.seq == MARKER_SEQ:
                self.echoed += 1
            else:
                self.sp = sp

    def on_safe_cmd(self, sample):
        cmd = decode(sample, msgs.SafeCommand)
        with self.lock:
            if cmd is None or cmd.sensor_seq != self.last_answered:
                return
            for j, limb in enumerate(self.limbs):
                plus, minus = cmd.duty[2 * j], cmd.duty[2 * j + 1]
                if math.isfinite(plus) and math.isfinite(minus):
                    limb.report_applied(plus - minus)

    def on_sensor(self, sample):
        recv_ns = monotonic_ns()
        s = decode(sample, msgs.SensorSample)
        with self.lock:
            self.received += 1
            if self.record is not None:
                data = sample.payload.to_bytes()
                self.record.write(f"{recv_ns} {sample.encoding} {data.hex()}\n")
            if s is None:
                self.rejected += 1
                return
            if self.sp is None:
                return
            mu = [0.0] * msgs.LIMB_COUNT
            for j, limb in enumerate(self.limbs):
                error = self.sp.angle_deg[j] - s.angle_deg[j]
                if s.valid & msgs.angle_valid_bit(j) and math.isfinite(error):
                    mu[j] = limb.step(error)
                else:
                    limb.skip()
            out = msgs.PoseCommand()
            out.seq = self.seq
            out.sensor_seq = s.seq
            out.duty[:] = antagonistic(mu)
            self.seq += 1
            self.last_answered = s.seq
            if self.delay_every and self.seq % self.delay_every == 0:
                # A stalled remote: the answer comes after the supervisor's wait.
                self.delayed += 1
                time.sleep(self.delay_s)
            out.stamp_ns = monotonic_ns()
            self.publisher.put(bytes(out))


def parse_args():
    p = argparse.ArgumentParser(prog=NAME, description=__doc__.split("\n\n")[0])
    p.add_argument("--config", type=Path, default=None)
    p.add_argument("--ns", default=None)
    p.add_argument("--connect", default=None, help="Zenoh endpoint of the bridge, e.g. tcp/127.0.0.1:7447")
    p.add_argument("--record", type=Path, default=None)
    p.add_argument("--delay-every", type=int, default=0)
    p.add_argument("--delay-s", type=float, default=0.0)
    p.add_argument("--probe", action="store_true")
    return p.parse_args()


def run() -> int:
    args = parse_args()
    config_path = args.config or Path(os.environ.get("HORTON_CONFIG") or "config/horton.toml")
    try:
        cfg = load_config(config_path)
        bridge = bridge_settings(config_path)
    except (ConfigError, OSError, tomllib.TOMLDecodeError) as e:
        print(f"{NAME}: {e}", file=sys.stderr, flush=True)
        return EXIT_REFUSED
    ns = args.ns or os.environ.get("HORTON_NS") or cfg["namespace"]
    connect = args.connect or bridge["listen"][0]
    prefix = f"{bridge['key_prefix']}/{ns}"

    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())

    zconf = zenoh.Config()
    zconf.insert_json5("mode", '"peer"')
    zconf.insert_json5("connect/endpoints", f'["{connect}"]')
    zconf.insert_json5("listen/endpoints", "[]")
    zconf.insert_json5("scouting/multicast/enabled", "false")
    session = zenoh.open(zconf)
    record = open(args.record, "w", buffering=1) if args.record else None
    pose_pub = session.declare_publisher(
        f"{prefix}/pose_cmd", encoding=zenoh.Encoding(encoding_of(msgs.PoseCommand)), express=True
    )
    ctl = Controller(cfg, args, pose_pub, record)
    subs = [
        session.declare_subscriber(f"{prefix}/setpoint", ctl.on_setpoint),
        session.declare_subscriber(f"{prefix}/sensor", ctl.on_sensor),
    ]
    if ctl.applied_duty:
        subs.append(session.declare_subscriber(f"{prefix}/safe_cmd", ctl.on_safe_cmd))
    print(
        f"{NAME}: namespace {ns}, connect {connect}, keys {prefix}/<topic>, dt {cfg['dt_s']} s, "
        f"anti-windup {cfg['anti_windup']}",
        flush=True,
    )
    rogue = msgs.SafeCommand()
    rogue.seq = ROGUE_SEQ
    for i in range(msgs.SMA_COUNT):
        rogue.duty[i] = 1.0
        rogue.u_max[i] = 1.0
        rogue.requested[i] = 1.0
    marker = msgs.Setpoint()
    marker.seq = MARKER_SEQ
    while not stop.wait(0.1):
        if args.probe:
            # To the bridge only: this session's own subscribers must not hear them.
            remote = zenoh.Locality.REMOTE
            session.put(
                f"{prefix}/safe_cmd",
                bytes(rogue),
                encoding=zenoh.Encoding(encoding_of(msgs.SafeCommand)),
                allowed_destination=remote,
            )
            marker.stamp_ns = monotonic_ns()
            session.put(
                f"{prefix}/setpoint",
                bytes(marker),
                encoding=zenoh.Encoding(encoding_of(msgs.Setpoint)),
                allowed_destination=remote,
            )
    for s in subs:
        s.undeclare()
    with ctl.lock:
        print(
            f"{NAME}: {ctl.received} sensor samples received, {ctl.rejected} rejected, "
            f"{ctl.delayed} answers delayed by {args.delay_s} s, {ctl.echoed} marker setpoints echoed",
            flush=True,
        )
        print(f"{NAME}: stopping after {ctl.seq} pose commands", flush=True)
    session.close()
    if record is not None:
        record.close()
    return 0


if __name__ == "__main__":
    sys.exit(run())
