"""CubeMars AK-series MIT mode: the frames, their packing and the per-model ranges.

Pure Python, no python-can import: the driver (``robot.can``) turns these byte strings
into ``can.Message(arbitration_id=motor_id, is_extended_id=False, data=...)``.

Command frame (8 bytes, host -> motor, standard 11-bit ID = motor id)::

    byte 0-1  position   16 bit, big endian        linear over [-p_max, p_max] rad
    byte 2    velocity   bits 11..4                linear over [-v_max, v_max] rad/s
    byte 3    velocity   bits 3..0 | kp bits 11..8 kp linear over [kp_min, kp_max]
    byte 4    kp         bits 7..0
    byte 5    kd         bits 11..4                kd linear over [kd_min, kd_max]
    byte 6    kd bits 3..0 | torque bits 11..8     torque linear over [-t_max, t_max] N*m
    byte 7    torque     bits 7..0

Reply frame (motor -> host, 8 bytes; some firmware sends only the first 6)::

    byte 0    motor id
    byte 1-2  position   16 bit
    byte 3    velocity   bits 11..4
    byte 4    velocity   bits 3..0 | current bits 11..8
    byte 5    current    bits 7..0                 current (torque) over [-t_max, t_max]
    byte 6    temperature, signed 8 bit, degC      (8-byte replies only)
    byte 7    error code (ERROR_CODES)             (8-byte replies only)

Special frames: ``FF FF FF FF FF FF FF FC`` enter motor mode, ``... FD`` exit,
``... FE`` set the current position as zero.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from ..errors import DriverError

ENTER = bytes([0xFF] * 7 + [0xFC])
EXIT = bytes([0xFF] * 7 + [0xFD])
ZERO = bytes([0xFF] * 7 + [0xFE])

#: error byte of the 8-byte reply (CubeMars manual)
ERROR_CODES = {
    0: "no error",
    1: "over temperature",
    2: "over current",
    3: "over voltage",
    4: "under voltage",
    5: "encoder fault",
    6: "phase current unbalance",
}


@dataclass(frozen=True)
class MitLimits:
    """The ranges one model's firmware packs its fields over (symmetric for p, v, t)."""

    p_max: float = 12.5     # rad
    v_max: float = 50.0     # rad/s
    t_max: float = 18.0     # N*m
    kp_min: float = 0.0
    kp_max: float = 500.0
    kd_min: float = 0.0
    kd_max: float = 5.0

    def overridden(self, **values: float) -> "MitLimits":
        """These limits with the non-zero ``values`` replacing the model's."""
        return replace(self, **{k: float(v) for k, v in values.items() if v})


#: per-model ranges (CubeMars manual, MIT mode); firmware versions differ: override in config
MODELS: dict[str, MitLimits] = {
    "AK80-6": MitLimits(p_max=12.5, v_max=76.0, t_max=12.0),
    "AK60-6": MitLimits(p_max=12.5, v_max=45.0, t_max=15.0),
    "AK80-9": MitLimits(p_max=12.5, v_max=50.0, t_max=18.0),
    "AK70-10": MitLimits(p_max=12.5, v_max=50.0, t_max=25.0),
}


def limits_for(model: str, **overrides: float) -> MitLimits:
    try:
        base = MODELS[model]
    except KeyError:
        raise DriverError(f"unknown AK motor model {model!r}; known: {', '.join(MODELS)}") from None
    return base.overridden(**overrides)


def float_to_uint(x: float, lo: float, hi: float, bits: int) -> int:
    """Linear map of ``x`` clipped to [lo, hi] onto 0 .. 2**bits - 1 (rounded)."""
    x = min(max(float(x), lo), hi)
    return int(round((x - lo) * ((1 << bits) - 1) / (hi - lo)))


def uint_to_float(u: int, lo: float, hi: float, bits: int) -> float:
    return lo + u * (hi - lo) / ((1 << bits) - 1)


def step(lo: float, hi: float, bits: int) -> float:
    """One quantisation step of a field."""
    return (hi - lo) / ((1 << bits) - 1)


@dataclass(frozen=True)
class Command:
    position: float
    velocity: float = 0.0
    kp: float = 0.0
    kd: float = 0.0
    torque: float = 0.0


@dataclass(frozen=True)
class Reply:
    motor_id: int
    position: float
    velocity: float
    current: float
    temperature: float | None = None   # degC; None in 6-byte replies
    error: int = 0

    @property
    def error_text(self) -> str:
        return ERROR_CODES.get(self.error, f"unknown error code {self.error}")


def pack_command(cmd: Command, lim: MitLimits) -> bytes:
    """The 8 data bytes of an MIT command; values outside the ranges are clipped.

    Callers check limits *before* packing (the driver refuses unsafe setpoints);
    non-finite values raise :class:`DriverError`.
    """
    vals = (cmd.position, cmd.velocity, cmd.kp, cmd.kd, cmd.torque)
    if not all(math.isfinite(v) for v in vals):
        raise DriverError(f"non-finite MIT command {cmd}")
    p = float_to_uint(cmd.position, -lim.p_max, lim.p_max, 16)
    v = float_to_uint(cmd.velocity, -lim.v_max, lim.v_max, 12)
    kp = float_to_uint(cmd.kp, lim.kp_min, lim.kp_max, 12)
    kd = float_to_uint(cmd.kd, lim.kd_min, lim.kd_max, 12)
    t = float_to_uint(cmd.torque, -lim.t_max, lim.t_max, 12)
    return bytes([p >> 8, p & 0xFF, v >> 4, ((v & 0xF) << 4) | (kp >> 8), kp & 0xFF,
                  kd >> 4, ((kd & 0xF) << 4) | (t >> 8), t & 0xFF])


def unpack_command(data: bytes, lim: MitLimits) -> Command:
    """Inverse of :func:`pack_command` (tests, logging)."""
    if len(data) != 8:
        raise DriverError(f"MIT command needs 8 bytes, got {len(data)}")
    p = (data[0] << 8) | data[1]
    v = (data[2] << 4) | (data[3] >> 4)
    kp = ((data[3] & 0xF) << 8) | data[4]
    kd = (data[5] << 4) | (data[6] >> 4)
    t = ((data[6] & 0xF) << 8) | data[7]
    return Command(uint_to_float(p, -lim.p_max, lim.p_max, 16),
                   uint_to_float(v, -lim.v_max, lim.v_max, 12),
                   uint_to_float(kp, lim.kp_min, lim.kp_max, 12),
                   uint_to_float(kd, lim.kd_min, lim.kd_max, 12),
                   uint_to_float(t, -lim.t_max, lim.t_max, 12))


def unpack_reply(data: bytes, lim: MitLimits) -> Reply:
    """Decode a 6- or 8-byte reply; any other length raises :class:`DriverError`."""
    data = bytes(data)
    if len(data) not in (6, 8):
        raise DriverError(f"MIT reply must have 6 or 8 bytes, got {len(data)}")
    p = (data[1] << 8) | data[2]
    v = (data[3] << 4) | (data[4] >> 4)
    i = ((data[4] & 0xF) << 8) | data[5]
    temp = err = None
    if len(data) == 8:
        temp = float(data[6] - 256 if data[6] > 127 else data[6])
        err = data[7]
    return Reply(data[0], uint_to_float(p, -lim.p_max, lim.p_max, 16),
                 uint_to_float(v, -lim.v_max, lim.v_max, 12),
                 uint_to_float(i, -lim.t_max, lim.t_max, 12), temp, err or 0)


def is_special(data: bytes) -> bool:
    return len(data) == 8 and data[:7] == b"\xff" * 7 and data[7] in (0xFC, 0xFD, 0xFE)


__all__ = ["ENTER", "EXIT", "ZERO", "ERROR_CODES", "MitLimits", "MODELS", "limits_for",
           "Command", "Reply", "pack_command", "unpack_command", "unpack_reply",
           "float_to_uint", "uint_to_float", "step", "is_special"]
