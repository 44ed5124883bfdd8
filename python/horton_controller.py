#!/usr/bin/env python3
"""A third-party pose controller for Horton, in Python.

PI with anti-windup (PIAW) per limb, the same recurrence and gains as the Rust
`horton-controller` (crates/horton-control/src/piaw.rs), written only against
`pip install iceoryx2==0.10.0` and the ctypes mirror `horton_msgs.py`:

- subscribes to `<ns>/sensor` and `<ns>/setpoint`, and reads `<ns>/safe_cmd`
  (never writes it) to feed the duty really applied into the anti-windup term
  when the config says `anti_windup = "applied_duty"`;
- publishes `<ns>/pose_cmd`, one PoseCommand answering each sensor sample,
  and notifies the event service `<ns>/pose_cmd` after each send (that is
  what wakes the supervisor);
- sleeps in a WaitSet on the event service `<ns>/sensor`: no polling.

Every service is opened with plain builders (`open_or_create()`, no
settings): `horton up` creates them first with the stack's settings, and an
open only checks the settings it is given. Start it inside a running stack:

    horton up --controller 'python3 python/horton_controller.py'

Namespace from $HORTON_NS (else the config's [bus] namespace, else "horton"),
config from $HORTON_CONFIG (default config/horton.toml). SIGTERM and SIGINT
stop it cleanly with exit code 0; exit code 78 means it refuses to run (bad
config, iceoryx2 missing): the launcher does not restart it then.
"""

import ctypes
import math
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import horton_msgs as msgs  # noqa: E402
from horton_piaw import ConfigError, Piaw, antagonistic, load_config, sat  # noqa: E402,F401

# The launcher's "refused, do not restart" exit code (EX_CONFIG).
EXIT_REFUSED = 78
NAME = "horton_controller.py"

try:
    import iceoryx2 as iox2
except ImportError as e:
    print(
        f"{NAME}: cannot import iceoryx2 ({e}); install it with "
        "`python3 -m pip install iceoryx2==0.10.0`",
        file=sys.stderr,
        flush=True,
    )
    sys.exit(EXIT_REFUSED)


def monotonic_ns() -> int:
    return time.clock_gettime_ns(time.CLOCK_MONOTONIC)


def copy_out(sample, ctype):
    """Copies a received sample out of shared memory and releases it.

    payload().contents is a view into the publisher's shared memory; it must
    not be kept after the sample is released.
    """
    value = ctype.from_buffer_copy(sample.payload().contents)
    sample.delete()
    return value


def latest(subscriber, ctype):
    """The newest queued sample (a copy), discarding older ones; None if none."""
    newest = None
    while True:
        sample = subscriber.receive()
        if sample is None:
            return newest
        newest = copy_out(sample, ctype)


class Topic:
    """A publish-subscribe service and the event service of the same name."""

    def __init__(self, node, namespace: str, topic: str, ctype):
        self.name = msgs.service_name(namespace, topic)
        name = iox2.ServiceName.new(self.name)
        self.pubsub = node.service_builder(name).publish_subscribe(ctype).open_or_create()
        self.event = node.service_builder(name).event().open_or_create()


def run() -> int:
    config_path = Path(os.environ.get("HORTON_CONFIG") or "config/horton.toml")
    try:
        cfg = load_config(config_path)
    except ConfigError as e:
        print(f"{NAME}: {e}", file=sys.stderr, flush=True)
        return EXIT_REFUSED
    ns = os.environ.get("HORTON_NS") or cfg["namespace"]
    applied_duty = cfg["anti_windup"] == "applied_duty"
    limbs = [Piaw(*g, cfg["dt_s"]) for g in cfg["gains"]]

    iox2.set_log_level_from_env_or(iox2.LogLevel.Error)
    builder = iox2.NodeBuilder.new()
    # The launcher's iceoryx2 config: a non-root user's stack has its own
    # root path and prefix (crates/horton-bus/src/iceoryx_config.rs).
    iox2_config = os.environ.get("HORTON_ICEORYX2_CONFIG")
    if iox2_config:
        builder = builder.config(iox2.config.from_file(iox2.FilePath.new(iox2_config)))
    node = (
        builder
        .name(iox2.NodeName.new(f"horton-controller-py@{ns}"))
        # SIGINT/SIGTERM end the WaitSet's wait instead of killing the process.
        .signal_handling_mode(iox2.SignalHandlingMode.HandleTerminationRequests)
        .create(iox2.ServiceType.Ipc)
    )
    sensor = Topic(node, ns, "sensor", msgs.SensorSample)
    setpoint = Topic(node, ns, "setpoint", msgs.Setpoint)
    pose_cmd = Topic(node, ns, "pose_cmd", msgs.PoseCommand)
    sensor_sub = sensor.pubsub.subscriber_builder().create()
    sensor_listener = sensor.event.listener_builder().create()
    setpoint_sub = setpoint.pubsub.subscriber_builder().create()
    pose_pub = pose_cmd.pubsub.publisher_builder().create()
    pose_notifier = pose_cmd.event.notifier_builder().create()
    safe_sub = None
    if applied_duty:
        safe = Topic(node, ns, "safe_cmd", msgs.SafeCommand)
        safe_sub = safe.pubsub.subscriber_builder().create()

    waitset = (
        iox2.WaitSetBuilder.new()
        .signal_handling_mode(iox2.SignalHandlingMode.HandleTerminationRequests)
        .create(iox2.ServiceType.Ipc)
    )
    # Detaches when dropped: keep the guard for the whole loop.
    guard = waitset.attach_notification(sensor_listener)
    timeout = iox2.Duration.from_millis(200)

    print(
        f"{NAME}: namespace {ns}, config {config_path}, dt {cfg['dt_s']} s, "
        f"anti-windup {cfg['anti_windup']}, gains {cfg['gains']}",
        flush=True,
    )
    sp = None
    last_answered = None
    seq = 0
    while True:
        _, result = waitset.wait_and_process_with_timeout(timeout)
        if result in (iox2.WaitSetRunResult.TerminationRequest, iox2.WaitSetRunResult.Interrupt):
            break
        # Consume the wake-up first: a sample arriving meanwhile wakes the next wait.
        sensor_listener.try_wait()
        new_sp = latest(setpoint_sub, msgs.Setpoint)
        if new_sp is not None:
            sp = new_sp
        if safe_sub is not None:
            # The supervisor's answer to our last command: what the wires really got.
            while (sample := safe_sub.receive()) is not None:
                cmd = copy_out(sample, msgs.SafeCommand)
                if cmd.sensor_seq == last_answered:
                    for j, limb in enumerate(limbs):
                        plus, minus = cmd.duty[2 * j], cmd.duty[2 * j + 1]
                        if math.isfinite(plus) and math.isfinite(minus):
                            limb.report_applied(plus - minus)
        # Answer only the newest sample: the supervisor has zeroed older ones.
        s = latest(sensor_sub, msgs.SensorSample)
        if s is None or sp is None:
            continue
        mu = [0.0] * msgs.LIMB_COUNT
        for j, limb in enumerate(limbs):
            error = sp.angle_deg[j] - s.angle_deg[j]
            if s.valid & msgs.angle_valid_bit(j) and math.isfinite(error):
                mu[j] = limb.step(error)
            else:
                limb.skip()
        out = msgs.PoseCommand()
        out.seq = seq
        out.sensor_seq = s.seq
        out.duty[:] = antagonistic(mu)
        out.stamp_ns = monotonic_ns()
        pose_pub.send_copy(out)
        pose_notifier.notify()
        last_answered = s.seq
        seq += 1
    del guard
    print(f"{NAME}: stopping after {seq} pose commands", flush=True)
    return 0


if __name__ == "__main__":
    try:
        sys.exit(run())
    except KeyboardInterrupt:
        # A SIGINT that arrived outside the WaitSet's wait.
        sys.exit(0)
