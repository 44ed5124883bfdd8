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

try:
    import tomllib  # Python >= 3.11
except ImportError:  # pragma: no cover - older Pythons
    import tomli as tomllib  # type: ignore[no-redef]

sys.path.insert(0, str(Path(__file__).resolve().parent))
import horton_msgs as msgs  # noqa: E402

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


class ConfigError(Exception):
    pass


class Piaw:
    """One limb's PIAW controller, the paper's recurrence with e = setpoint - angle:

    eta(k) = K_P e(k) + K_I dt S(k)
    mu(k)  = sat(eta(k))                     (clamp to [-1, 1])
    S(k+1) = S(k) + e(k) + K_A (mu_fb(k-1) - eta(k-1))

    mu_fb(k-1) is the previous step's own mu, or the input really applied at
    that step when the supervisor's answer reported one (report_applied).
    """

    def __init__(self, k_p: float, k_i: float, k_a: float, dt_s: float):
        self.k_p, self.k_i, self.k_a, self.dt_s = k_p, k_i, k_a, dt_s
        self.sum = 0.0
        self.prev_eta = 0.0
        self.prev_mu = 0.0
        self.applied_prev = None
        self.stepped = False

    def step(self, error: float) -> float:
        if not math.isfinite(error):
            self.skip()
            return 0.0
        eta = self.k_p * error + self.k_i * self.dt_s * self.sum
        mu = sat(eta)
        mu_fb = self.prev_mu if self.applied_prev is None else self.applied_prev
        self.applied_prev = None
        nxt = self.sum + error + self.k_a * (mu_fb - self.prev_eta)
        # Never let an overflow poison the state for good.
        if math.isfinite(nxt):
            self.sum = nxt
        self.prev_eta = eta if math.isfinite(eta) else mu
        self.prev_mu = mu
        self.stepped = True
        return mu

    def skip(self) -> None:
        """No valid measurement: output 0, state frozen, pending report dropped."""
        self.applied_prev = None
        self.stepped = False

    def report_applied(self, mu_applied: float) -> None:
        if self.stepped and math.isfinite(mu_applied):
            self.applied_prev = max(-1.0, min(1.0, mu_applied))


def sat(eta: float) -> float:
    """Clamp to [-1, 1]; NaN gives 0 (an undefined command heats nothing)."""
    if math.isnan(eta):
        return 0.0
    return max(-1.0, min(1.0, eta))


def antagonistic(mu: list) -> list:
    """Limb inputs onto wires: mu >= 0 drives wire 2j, mu < 0 wire 2j+1."""
    duty = [0.0] * msgs.SMA_COUNT
    for j, m in enumerate(mu):
        m = sat(m)
        if m > 0.0:
            duty[2 * j] = m
        elif m < 0.0:
            duty[2 * j + 1] = -m
    return duty


def load_config(path: Path) -> dict:
    """The controller's part of the config: gains, period, anti-windup source."""
    try:
        with open(path, "rb") as f:
            cfg = tomllib.load(f)
    except (OSError, tomllib.TOMLDecodeError) as e:
        raise ConfigError(f"cannot read {path}: {e}") from e
    try:
        period_ms = float(cfg["robot"]["period_ms"])
        limbs = cfg["controller"]["limb"]
    except (KeyError, TypeError, ValueError) as e:
        raise ConfigError(f"{path}: missing robot.period_ms or [[controller.limb]]: {e}") from e
    if not (math.isfinite(period_ms) and period_ms > 0):
        raise ConfigError(f"{path}: robot.period_ms must be > 0, not {period_ms}")
    if len(limbs) != msgs.LIMB_COUNT:
        raise ConfigError(
            f"{path}: {len(limbs)} [[controller.limb]] tables, need {msgs.LIMB_COUNT}"
        )
    gains = []
    for j, (limb, want) in enumerate(zip(limbs, msgs.LIMB_NAMES)):
        if limb.get("name") != want:
            raise ConfigError(
                f"{path}: controller.limb[{j}] is {limb.get('name')!r}, expected {want!r}"
            )
        g = (float(limb["k_p"]), float(limb["k_i"]), float(limb.get("k_a", 0.0)))
        if not all(math.isfinite(x) and x >= 0 for x in g):
            raise ConfigError(
                f"{path}: controller.limb[{j}] gains must be finite and >= 0: {g}"
            )
        gains.append(g)
    anti_windup = cfg["controller"].get("anti_windup", "applied_duty")
    if anti_windup not in ("applied_duty", "own_saturation"):
        raise ConfigError(
            f"{path}: controller.anti_windup {anti_windup!r} "
            "is not applied_duty or own_saturation"
        )
    namespace = cfg.get("bus", {}).get("namespace", msgs.DEFAULT_NAMESPACE)
    return {
        "dt_s": period_ms / 1000.0,
        "gains": gains,
        "anti_windup": anti_windup,
        "namespace": namespace,
    }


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
    node = (
        iox2.NodeBuilder.new()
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
