"""ctypes mirror of Horton's four samples (crates/horton-msgs).

Byte for byte the Rust `#[repr(C)]` layouts; `type_name()` returns the name
iceoryx2 matches services on, so a Python program can join the stack with
`pip install iceoryx2==0.10.0` and plain builders. A Rust test
(crates/horton-msgs/tests/python_mirror.rs) proves sizes, offsets and names match.
"""

import ctypes

SMA_COUNT = 10
LIMB_COUNT = 5
SMA_NAMES = ["L1+", "L1-", "L2+", "L2-", "L3+", "L3-", "S1+", "S1-", "S2+", "S2-"]
LIMB_NAMES = ["L1", "L2", "L3", "S1", "S2"]
DEFAULT_NAMESPACE = "horton"


def temp_valid_bit(wire: int) -> int:
    return 1 << wire


def angle_valid_bit(limb: int) -> int:
    return 1 << (16 + limb)


def service_name(namespace: str, topic: str) -> str:
    """topic is one of sensor, setpoint, pose_cmd, safe_cmd."""
    return f"{namespace}/{topic}"


class SensorSample(ctypes.Structure):
    _fields_ = [
        ("seq", ctypes.c_uint64),
        ("stamp_ns", ctypes.c_uint64),
        ("mcu_time_us", ctypes.c_uint64),
        ("temperature_c", ctypes.c_float * SMA_COUNT),
        ("angle_deg", ctypes.c_float * LIMB_COUNT),
        ("valid", ctypes.c_uint32),
        ("mcu_seq", ctypes.c_uint32),
        ("_pad", ctypes.c_uint32),
    ]

    @staticmethod
    def type_name() -> str:
        return "horton.SensorSample.v1"


class Setpoint(ctypes.Structure):
    _fields_ = [
        ("seq", ctypes.c_uint64),
        ("stamp_ns", ctypes.c_uint64),
        ("angle_deg", ctypes.c_float * LIMB_COUNT),
        ("_pad", ctypes.c_uint32),
    ]

    @staticmethod
    def type_name() -> str:
        return "horton.Setpoint.v1"


class PoseCommand(ctypes.Structure):
    _fields_ = [
        ("seq", ctypes.c_uint64),
        ("stamp_ns", ctypes.c_uint64),
        ("sensor_seq", ctypes.c_uint64),
        ("duty", ctypes.c_float * SMA_COUNT),
    ]

    @staticmethod
    def type_name() -> str:
        return "horton.PoseCommand.v1"


class SafeCommand(ctypes.Structure):
    _fields_ = [
        ("seq", ctypes.c_uint64),
        ("stamp_ns", ctypes.c_uint64),
        ("sensor_seq", ctypes.c_uint64),
        ("duty", ctypes.c_float * SMA_COUNT),
        ("u_max", ctypes.c_float * SMA_COUNT),
        ("requested", ctypes.c_float * SMA_COUNT),
        ("limited", ctypes.c_uint32),
        ("faults", ctypes.c_uint32),
    ]

    @staticmethod
    def type_name() -> str:
        return "horton.SafeCommand.v1"


class SupervisorState(ctypes.Structure):
    """Internal topic <ns>/supervisor_state: the supervisor's view per wire."""

    _fields_ = [
        ("seq", ctypes.c_uint64),
        ("stamp_ns", ctypes.c_uint64),
        ("sensor_seq", ctypes.c_uint64),
        ("residual_c", ctypes.c_float * SMA_COUNT),
        ("envelope_lo_c", ctypes.c_float * SMA_COUNT),
        ("envelope_hi_c", ctypes.c_float * SMA_COUNT),
        ("bound_temp_c", ctypes.c_float * SMA_COUNT),
        ("u_max", ctypes.c_float * SMA_COUNT),
        ("suspect", ctypes.c_uint32),
        ("distrusted", ctypes.c_uint32),
    ]

    @staticmethod
    def type_name() -> str:
        return "horton.SupervisorState.v1"


ALL_TYPES = [SensorSample, Setpoint, PoseCommand, SafeCommand, SupervisorState]


def describe():
    """Layout of every type: what the Rust test compares against."""
    return [
        {
            "type_name": t.type_name(),
            "size": ctypes.sizeof(t),
            "align": ctypes.alignment(t),
            "fields": [[name, getattr(t, name).offset] for name, _ in t._fields_],
        }
        for t in ALL_TYPES
    ]


if __name__ == "__main__":
    import json

    print(json.dumps(describe()))
