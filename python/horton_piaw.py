"""Horton's PIAW pose control in plain Python (no bus): the recurrence, the
antagonistic mapping and the controller's part of the config, the same as
the Rust crates/horton-control. Shared by the pose controller on iceoryx2
(horton_controller.py) and the remote one on Zenoh (horton_zenoh_controller.py).
"""

import math
from pathlib import Path

try:
    import tomllib  # Python >= 3.11
except ImportError:  # pragma: no cover - older Pythons
    import tomli as tomllib  # type: ignore[no-redef]

import horton_msgs as msgs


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
