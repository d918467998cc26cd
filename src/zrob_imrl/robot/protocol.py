"""The host <-> Arduino serial protocol (specified in ``docs/protocol.md``).

A frame on the wire is ``COBS(type | seq | body | crc16_le) 0x00``: CRC-16/CCITT-FALSE
(poly 0x1021, init 0xFFFF, no reflection, no final xor) over ``type | seq | body``,
COBS-encoded so that 0x00 only ever delimits frames.  All multi-byte fields are little
endian; reals are IEEE-754 float32.  An encoded frame with its delimiter is at most
``MAX_FRAME`` = 128 bytes (``MAX_BODY`` = 120 bytes of body).

Everything here is pure Python and total: the decoders raise :class:`FrameError` (a
:class:`~zrob_imrl.errors.DriverError`) for any malformed input and nothing else.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

from ..errors import DriverError

VERSION = 1
MAX_FRAME = 128           # bytes on the wire, delimiter included
MAX_BODY = 120            # body bytes of one frame
STROKE_SIZE = 17          # u8 arm, f32 time, f32 f, f32 A, f32 B
STROKES_PER_FRAME = 6     # 3 + 6 * 17 = 105 <= MAX_BODY
ROLL_SIZE = 36            # f32 t0, duration, f_r, f_l, A_r, A_l, B_r, B_l, phase

# host -> board
HELLO, PING, PLAN_BEGIN, PLAN_STROKES, PLAN_END, PLAN_ROLL, START, STOP, STATUS_REQ = (
    0x01, 0x02, 0x10, 0x11, 0x12, 0x13, 0x20, 0x21, 0x22)
# board -> host
ACK, NACK, READY, PONG, STARTED, DONE, TELEMETRY, ERROR, STATUS = (
    0x80, 0x81, 0x82, 0x83, 0x84, 0x85, 0x86, 0x87, 0x88)

NAMES = {HELLO: "HELLO", PING: "PING", PLAN_BEGIN: "PLAN_BEGIN", PLAN_STROKES: "PLAN_STROKES",
         PLAN_END: "PLAN_END", PLAN_ROLL: "PLAN_ROLL", START: "START", STOP: "STOP", STATUS_REQ: "STATUS_REQ",
         ACK: "ACK", NACK: "NACK", READY: "READY", PONG: "PONG", STARTED: "STARTED",
         DONE: "DONE", TELEMETRY: "TELEMETRY", ERROR: "ERROR", STATUS: "STATUS"}

NACK_REASONS = {1: "unknown message type", 2: "bad length", 3: "not allowed in this state",
                4: "plan incomplete or inconsistent", 5: "setpoint outside the board's limits",
                6: "plan too large for the board"}
ERROR_CODES = {1: "angle or velocity limit", 2: "heartbeat lost", 3: "motor fault",
               4: "over temperature", 5: "internal error", 6: "control loop overrun"}
STATES = {0: "idle", 1: "loaded", 2: "running", 3: "done", 4: "fault"}


class FrameError(DriverError):
    """A frame that cannot be decoded (counted and dropped by the driver)."""


# ------------------------------------------------------------------ CRC and COBS


def _crc_table() -> list[int]:
    table = []
    for byte in range(256):
        crc = byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) if crc & 0x8000 else (crc << 1)
        table.append(crc & 0xFFFF)
    return table


_TABLE = _crc_table()


def crc16(data: bytes, crc: int = 0xFFFF) -> int:
    """CRC-16/CCITT-FALSE; ``crc16(b"123456789") == 0x29B1``."""
    for b in data:
        crc = ((crc << 8) & 0xFFFF) ^ _TABLE[((crc >> 8) ^ b) & 0xFF]
    return crc


def cobs_encode(data: bytes) -> bytes:
    out = bytearray()
    block = bytearray()
    for b in data:
        if b == 0:
            out.append(len(block) + 1)
            out += block
            block.clear()
        else:
            block.append(b)
            if len(block) == 254:
                out.append(255)
                out += block
                block.clear()
    out.append(len(block) + 1)
    out += block
    return bytes(out)


def cobs_decode(data: bytes) -> bytes:
    out = bytearray()
    i, n = 0, len(data)
    if n == 0:
        raise FrameError("empty COBS block")
    while i < n:
        code = data[i]
        if code == 0:
            raise FrameError("zero byte inside a COBS block")
        end = i + code
        if end > n:
            raise FrameError("truncated COBS block")
        chunk = data[i + 1:end]
        if 0 in chunk:
            raise FrameError("zero byte inside a COBS block")
        out += chunk
        i = end
        if code != 255 and i < n:
            out.append(0)
    return bytes(out)


# ------------------------------------------------------------------------ frames


@dataclass(frozen=True)
class Frame:
    type: int
    seq: int
    body: bytes = b""

    @property
    def name(self) -> str:
        return NAMES.get(self.type, f"0x{self.type:02x}")


def encode_frame(type_: int, seq: int, body: bytes = b"") -> bytes:
    """The wire bytes of one frame, delimiter included."""
    if len(body) > MAX_BODY:
        raise FrameError(f"frame body of {len(body)} bytes exceeds {MAX_BODY}")
    raw = bytes([type_ & 0xFF, seq & 0xFF]) + bytes(body)
    enc = cobs_encode(raw + struct.pack("<H", crc16(raw)))
    return enc + b"\x00"


def decode_frame(block: bytes) -> Frame:
    """One frame from the bytes between two delimiters (delimiter excluded)."""
    if len(block) + 1 > MAX_FRAME:
        raise FrameError(f"frame of {len(block) + 1} bytes exceeds {MAX_FRAME}")
    raw = cobs_decode(block)
    if len(raw) < 4:
        raise FrameError(f"frame of {len(raw)} bytes is too short")
    (crc,) = struct.unpack("<H", raw[-2:])
    if crc16(raw[:-2]) != crc:
        raise FrameError("CRC mismatch")
    return Frame(raw[0], raw[1], raw[2:-2])


class Deframer:
    """Splits a byte stream at 0x00 and decodes frames; counts what it drops.

    Bytes before the first delimiter after a (re)start, a block longer than a frame,
    a bad COBS block or CRC all count as ``dropped``; decoding never raises.
    """

    def __init__(self) -> None:
        self._buf = bytearray()
        self.dropped = 0
        self.overlong = 0
        self.frames = 0

    def feed(self, data: bytes) -> list[Frame]:
        out = []
        for b in data:
            if b == 0:
                if self._buf and len(self._buf) <= MAX_FRAME:   # overlong ones were counted
                    try:
                        out.append(decode_frame(bytes(self._buf)))
                        self.frames += 1
                    except FrameError:
                        self.dropped += 1
                self._buf.clear()
            else:
                if len(self._buf) >= MAX_FRAME:  # garbage: wait for the next delimiter
                    if len(self._buf) == MAX_FRAME:
                        self.overlong += 1
                        self.dropped += 1
                        self._buf.append(b)
                    continue
                self._buf.append(b)
        return out


# ------------------------------------------------------------- message bodies


def _need(body: bytes, n: int, what: str, exact: bool = True) -> None:
    if (len(body) != n) if exact else (len(body) < n):
        raise FrameError(f"{what} body has {len(body)} bytes, expected {'' if exact else 'at least '}{n}")


def plan_begin(n_arms: int, n_strokes: int, duration: float, hold: list[float]) -> bytes:
    return struct.pack("<BHf", n_arms, n_strokes, duration) + struct.pack(f"<{len(hold)}f", *hold)


def parse_plan_begin(body: bytes) -> tuple[int, int, float, list[float]]:
    _need(body, 7, "PLAN_BEGIN", exact=False)
    n_arms, n_strokes, duration = struct.unpack_from("<BHf", body)
    _need(body, 7 + 4 * n_arms, "PLAN_BEGIN")
    return n_arms, n_strokes, duration, list(struct.unpack_from(f"<{n_arms}f", body, 7))


def pack_stroke(arm: int, time: float, f: float, A: float, B: float) -> bytes:
    return struct.pack("<Bffff", arm, time, f, A, B)


def plan_strokes(first: int, strokes: list[bytes]) -> bytes:
    if len(strokes) > STROKES_PER_FRAME:
        raise FrameError(f"at most {STROKES_PER_FRAME} strokes per frame")
    return struct.pack("<HB", first, len(strokes)) + b"".join(strokes)


def parse_plan_strokes(body: bytes) -> tuple[int, list[tuple[int, float, float, float, float]]]:
    _need(body, 3, "PLAN_STROKES", exact=False)
    first, count = struct.unpack_from("<HB", body)
    if count > STROKES_PER_FRAME:
        raise FrameError(f"PLAN_STROKES with {count} strokes")
    _need(body, 3 + STROKE_SIZE * count, "PLAN_STROKES")
    return first, [struct.unpack_from("<Bffff", body, 3 + STROKE_SIZE * i) for i in range(count)]


def plan_roll(t0: float, duration: float, f_r: float, f_l: float, A_r: float, A_l: float,
              B_r: float, B_l: float, phase: float) -> bytes:
    """A Table 1 roll of both arms (the plan's only content; PLAN_END's CRC covers this body)."""
    return struct.pack("<9f", t0, duration, f_r, f_l, A_r, A_l, B_r, B_l, phase)


def parse_plan_roll(body: bytes) -> tuple[float, ...]:
    _need(body, ROLL_SIZE, "PLAN_ROLL")
    return struct.unpack("<9f", body)


def plan_end(n_strokes: int, crc: int) -> bytes:
    return struct.pack("<HH", n_strokes, crc)


def parse_plan_end(body: bytes) -> tuple[int, int]:
    _need(body, 4, "PLAN_END")
    return struct.unpack("<HH", body)


def start(t_begin: float, t_end: float, delay_ms: int, watchdog_ms: int) -> bytes:
    return struct.pack("<ffHH", t_begin, t_end, delay_ms, watchdog_ms)


def parse_start(body: bytes) -> tuple[float, float, int, int]:
    _need(body, 12, "START")
    return struct.unpack("<ffHH", body)


def ready(n_arms: int, max_strokes: int, name: str) -> bytes:
    return struct.pack("<BBH", VERSION, n_arms, max_strokes) + name.encode("ascii", "replace")[:32]


def parse_ready(body: bytes) -> tuple[int, int, int, str]:
    _need(body, 4, "READY", exact=False)
    if len(body) > 36:
        raise FrameError("READY body too long")
    version, n_arms, max_strokes = struct.unpack_from("<BBH", body)
    return version, n_arms, max_strokes, body[4:].decode("ascii", "replace")


def u32(value: int) -> bytes:
    return struct.pack("<I", value & 0xFFFFFFFF)


def parse_u32(body: bytes, what: str) -> int:
    _need(body, 4, what)
    return struct.unpack("<I", body)[0]


def ack(type_acked: int) -> bytes:
    return bytes([type_acked & 0xFF])


def parse_ack(body: bytes) -> int:
    _need(body, 1, "ACK")
    return body[0]


def nack(type_nacked: int, reason: int) -> bytes:
    return bytes([type_nacked & 0xFF, reason & 0xFF])


def parse_nack(body: bytes) -> tuple[int, int]:
    _need(body, 2, "NACK")
    return body[0], body[1]


def done(micros: int, overruns: int, max_loop_us: int) -> bytes:
    return struct.pack("<IHH", micros & 0xFFFFFFFF, overruns, max_loop_us)


def parse_done(body: bytes) -> tuple[int, int, int]:
    _need(body, 8, "DONE")
    return struct.unpack("<IHH", body)


def telemetry(micros: int, angles: list[float]) -> bytes:
    return u32(micros) + struct.pack(f"<{len(angles)}f", *angles)


def parse_telemetry(body: bytes) -> tuple[int, list[float]]:
    if len(body) < 4 or (len(body) - 4) % 4:
        raise FrameError(f"TELEMETRY body has {len(body)} bytes")
    n = (len(body) - 4) // 4
    return struct.unpack_from("<I", body)[0], list(struct.unpack_from(f"<{n}f", body, 4))


def error(code: int, arm: int, text: str) -> bytes:
    return bytes([code & 0xFF, arm & 0xFF]) + text.encode("ascii", "replace")[:48]


def parse_error(body: bytes) -> tuple[int, int, str]:
    _need(body, 2, "ERROR", exact=False)
    if len(body) > 50:
        raise FrameError("ERROR body too long")
    return body[0], body[1], body[2:].decode("ascii", "replace")


def status(state: int, micros: int, errors: int, angles: list[float]) -> bytes:
    return struct.pack("<BIH", state, micros & 0xFFFFFFFF, errors) + struct.pack(f"<{len(angles)}f", *angles)


def parse_status(body: bytes) -> tuple[int, int, int, list[float]]:
    if len(body) < 7 or (len(body) - 7) % 4:
        raise FrameError(f"STATUS body has {len(body)} bytes")
    state, micros, errors = struct.unpack_from("<BIH", body)
    n = (len(body) - 7) // 4
    return state, micros, errors, list(struct.unpack_from(f"<{n}f", body, 7))


#: body parser of every message type (the fuzz tests run each on random bytes)
PARSERS = {
    PLAN_BEGIN: parse_plan_begin, PLAN_STROKES: parse_plan_strokes, PLAN_END: parse_plan_end,
    PLAN_ROLL: parse_plan_roll, START: parse_start, READY: parse_ready, PONG: lambda b: parse_u32(b, "PONG"),
    STARTED: lambda b: parse_u32(b, "STARTED"), ACK: parse_ack, NACK: parse_nack, DONE: parse_done,
    TELEMETRY: parse_telemetry, ERROR: parse_error, STATUS: parse_status,
}


def plan_records(plan, arm_index: dict[str, int]) -> list[bytes]:
    """The plan's strokes as PLAN_STROKES records, in time order."""
    return [pack_stroke(arm_index[s.arm], s.time, s.f, s.A, s.B) for s in plan.strokes]


__all__ = [n for n in dir() if n.isupper() or n.startswith(("parse_", "encode", "decode"))] + [
    "Frame", "FrameError", "Deframer", "crc16", "cobs_encode", "cobs_decode", "plan_begin",
    "pack_stroke", "plan_strokes", "plan_roll", "plan_end", "start", "ready", "u32", "ack", "nack", "done",
    "telemetry", "error", "status", "plan_records"]
