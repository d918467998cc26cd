#!/usr/bin/env python3
"""Generate the shared test vectors tests/vectors/*.json from the real Python code.

The firmware host tests (firmware/tests, via firmware/tools/vectors_to_header.py) and
tests/test_vectors.py both check against these files, so they are the single source:
regenerate them with ``python firmware/tools/make_vectors.py`` after a deliberate change
of the Python math, and both sides must still pass.

All inputs are float32-representable (the firmware receives f32 on the wire and computes
in float), so the two sides differ only in arithmetic precision.
"""

from __future__ import annotations

import json
import math
import random
import struct
import sys
from pathlib import Path

import numpy as np

from zrob_imrl.robot import mit as M
from zrob_imrl.robot import protocol as P
from zrob_imrl.trajectory import RollPlan, Stroke, make_plan

ROOT = Path(__file__).resolve().parents[2]
OUT = ROOT / "tests" / "vectors"
ARMS = ("right", "left")

#: trajectory times closer than this to a stroke hand-over (where the angle may jump)
#: are left out: float32 time cannot decide the side there
BOUND_MARGIN = 2e-5


def f32(x: float) -> float:
    return float(np.float32(x))


def fval(x: float):
    """A JSON-safe float (non-finite values as strings)."""
    if math.isnan(x):
        return "nan"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return x


# ------------------------------------------------------------------ trajectory


def _stroke(arm: int, time: float, f: float, A: float, B: float) -> Stroke:
    return Stroke(ARMS[arm], f32(time), f32(f), f32(A), f32(B))


def trajectory_plans(rng: random.Random) -> list[tuple[str, object]]:
    p8, p4, p6 = math.pi / 8, math.pi / 4, math.pi / 6
    plans = []
    plans.append(("single stroke, other arm holds", make_plan(
        1.0, ARMS, [_stroke(0, 0.5, 4.0, 0.6, 0.3)], hold={"right": f32(0.2), "left": f32(0.45)})))
    plans.append(("strokes with rests, both arms", make_plan(2.0, ARMS, [
        _stroke(0, -0.05, 10.0, 0.5, 0.1), _stroke(0, 0.5, 2.5, 0.7, 0.4),
        _stroke(0, 1.25, 6.0, 0.45, 0.2), _stroke(1, 0.3, 3.0, 0.55, 0.5),
        _stroke(1, 1.1, 1.5, 0.75, 0.05)])))
    # equal strokes closer than one period: overlap split at the midpoint
    plans.append(("overlapping equal strokes (roll)", make_plan(1.0, ARMS, [
        _stroke(0, 0.1 + 0.05 * i, 12.0, 0.5, 0.3) for i in range(8)] + [
        _stroke(1, 0.125 + 0.06 * i, 11.0, 0.6, 0.25) for i in range(6)])))
    # different strokes overlapping: split in proportion to half periods
    plans.append(("overlapping different strokes", make_plan(1.5, ARMS, [
        _stroke(0, 0.2, 2.0, 0.7, 0.1), _stroke(0, 0.35, 9.0, 0.45, 0.45),
        _stroke(0, 0.42, 5.0, 0.6, 0.3), _stroke(0, 0.9, 1.2, 0.5, 0.2),
        _stroke(1, 0.0, 8.0, 0.4, 0.5), _stroke(1, 0.08, 3.0, 0.78, 0.0)])))
    # random plans
    for n in range(3):
        strokes = []
        for arm in (0, 1):
            t = rng.uniform(-0.3, 0.2)
            for _ in range(rng.randint(3, 10)):
                strokes.append(_stroke(arm, t, rng.uniform(1.0, 12.0), rng.uniform(p8, p4) * 0.999 + 1e-6,
                                       rng.uniform(0.0, p6) * 0.999))
                t += rng.uniform(0.03, 0.6)
        plans.append((f"random plan {n}", make_plan(3.0, ARMS, strokes,
                                                    hold={"right": f32(0.1), "left": f32(0.2)})))
    return plans


def trajectory_vectors(rng: random.Random) -> dict:
    out = []
    for name, plan in trajectory_plans(rng):
        arm_index = {a: i for i, a in enumerate(plan.arms)}
        lo, hi = plan.start - 0.1, plan.end + 0.1
        times = sorted({f32(t) for t in list(np.linspace(lo, hi, 301)) + [rng.uniform(lo, hi) for _ in range(150)]})
        samples = []
        for arm in plan.arms:
            bounds = plan.stroke_arrays(arm)[5] if plan.arm_strokes(arm) else np.array([])
            ts = [t for t in times if not bounds.size or np.min(np.abs(bounds - t)) > BOUND_MARGIN]
            ang, vel, _ = plan.evaluate(arm, np.array(ts))
            samples += [[arm_index[arm], t, float(a), float(v)] for t, a, v in zip(ts, ang, vel)]
        out.append({
            "name": name, "duration": plan.duration, "n_arms": len(plan.arms),
            "hold": [float(plan.hold.get(a, 0.0)) for a in plan.arms],
            "strokes": [[arm_index[s.arm], s.time, s.f, s.A, s.B] for s in plan.strokes],
            "samples": samples,   # [arm, t, angle, velocity]
        })
    return {"angle_tol": 1e-4, "velocity_tol": 1e-3, "bound_margin": BOUND_MARGIN, "plans": out,
            "rolls": roll_vectors(rng)}


def roll_vectors(rng: random.Random) -> list[dict]:
    """Table 1 rolls (RollPlan, as PLAN_ROLL carries them): both arms, samples in and
    around the roll (left out within BOUND_MARGIN of its start and end, where it jumps)."""
    p8, p4, p6 = math.pi / 8, math.pi / 4, math.pi / 6
    cases = [("roll in phase", dict(f_r=8.0, f_l=8.0, A_r=0.5, A_l=0.5, B_r=0.3, B_l=0.3, phase=0.0), 1.0, 0.0),
             ("roll half a period apart", dict(f_r=10.0, f_l=10.0, A_r=0.6, A_l=0.6, B_r=0.2, B_l=0.2,
                                               phase=math.pi), 0.75, 0.1),
             ("fast roll, odd length", dict(f_r=15.0, f_l=14.0, A_r=p8, A_l=0.45, B_r=0.0, B_l=0.5,
                                            phase=1.3), 0.537, -0.2)]
    for n in range(3):
        cases.append((f"random roll {n}", dict(
            f_r=rng.uniform(1.0, 15.0), f_l=rng.uniform(1.0, 15.0), A_r=rng.uniform(p8, p4) * 0.999 + 1e-6,
            A_l=rng.uniform(p8, p4) * 0.999 + 1e-6, B_r=rng.uniform(0.0, p6) * 0.999,
            B_l=rng.uniform(0.0, p6) * 0.999, phase=rng.uniform(0.0, 2 * math.pi) * 0.999),
            rng.uniform(0.1, 2.5), rng.uniform(-0.5, 0.5)))
    out = []
    for name, params, length, t0 in cases:
        plan = RollPlan(3.0, ARMS, length=f32(length), t0=f32(t0), **{k: f32(v) for k, v in params.items()})
        lo, hi = plan.t0 - 0.2, plan.t0 + plan.length + 0.2
        times = sorted({f32(t) for t in list(np.linspace(lo, hi, 401)) + [rng.uniform(lo, hi) for _ in range(100)]
                        if min(abs(t - plan.t0), abs(t - plan.t0 - plan.length)) > BOUND_MARGIN})
        samples = []
        for i, arm in enumerate(ARMS):
            ang, vel, _ = plan.evaluate(arm, np.array(times))
            samples += [[i, t, float(a), float(v)] for t, a, v in zip(times, ang, vel)]
        out.append({"name": name, "roll": list(plan.wire()), "samples": samples})
    return out


# ------------------------------------------------------------------------- MIT


def _pack_f32(x: float, lo: float, hi: float, bits: int) -> int:
    """float_to_uint as the firmware computes it: float32 arithmetic, round half even."""
    F = np.float32
    x = min(max(F(x), F(lo)), F(hi))
    y = F(F(F(x) - F(lo)) * F((1 << bits) - 1)) / F(F(hi) - F(lo))
    return int(round(float(F(y))))


def mit_vectors(rng: random.Random) -> dict:
    models = dict(M.MODELS)
    models["AK80-9 override"] = M.MODELS["AK80-9"].overridden(p_max=95.5, v_max=30.0, t_max=18.0, kd_max=4.0)
    cmds, dropped = [], 0
    for name, lim in models.items():
        base = [(0, 0, 0, 0, 0), (lim.p_max, lim.v_max, lim.kp_max, lim.kd_max, lim.t_max),
                (-lim.p_max, -lim.v_max, lim.kp_min, lim.kd_min, -lim.t_max),
                (2 * lim.p_max, -3 * lim.v_max, 1e4, -1.0, 99.0),   # clipped
                (0.5, -1.25, 40.0, 1.0, 0.25), (-0.785, 12.0, 250.0, 2.5, -3.0)]
        for _ in range(25):
            base.append((rng.uniform(-lim.p_max, lim.p_max), rng.uniform(-lim.v_max, lim.v_max),
                         rng.uniform(lim.kp_min, lim.kp_max), rng.uniform(lim.kd_min, lim.kd_max),
                         rng.uniform(-lim.t_max, lim.t_max)))
        for vals in base:
            vals = [f32(v) for v in vals]
            cmd = M.Command(*vals)
            data = M.pack_command(cmd, lim)
            ranges = [(-lim.p_max, lim.p_max, 16), (-lim.v_max, lim.v_max, 12), (lim.kp_min, lim.kp_max, 12),
                      (lim.kd_min, lim.kd_max, 12), (-lim.t_max, lim.t_max, 12)]
            if any(_pack_f32(v, *r) != M.float_to_uint(v, *r) for v, r in zip(vals, ranges)):
                dropped += 1   # within float32 rounding of a tie: not portable to float
                continue
            cmds.append({"model": name, "cmd": vals, "data": data.hex()})
        for bad in ([math.nan, 0, 0, 0, 0], [0, math.inf, 0, 0, 0], [0, 0, 0, 0, -math.inf]):
            try:
                M.pack_command(M.Command(*bad), lim)
                raise SystemExit("pack_command accepted a non-finite command")
            except M.DriverError:
                cmds.append({"model": name, "cmd": [fval(v) for v in bad], "data": None})
    replies = []
    for name, lim in models.items():
        datas = [bytes(8), bytes([1, 0x7F, 0xFF, 0x7F, 0xF7, 0xFF, 0x19, 0]), bytes([2] + [0xFF] * 7),
                 bytes([3, 0x80, 0x00, 0x80, 0x08, 0x00, 0xF6, 0x02])]
        datas += [bytes(rng.randrange(256) for _ in range(rng.choice((6, 8)))) for _ in range(12)]
        datas += [bytes(5), bytes(7), bytes(9), b""]
        for d in datas:
            try:
                r = M.unpack_reply(d, lim)
            except M.DriverError:
                replies.append({"model": name, "data": d.hex(), "reply": None})
                continue
            replies.append({"model": name, "data": d.hex(), "reply": {
                "motor_id": r.motor_id, "position": r.position, "velocity": r.velocity, "current": r.current,
                "temperature": r.temperature, "error": r.error}})
    lims = {n: [l.p_max, l.v_max, l.t_max, l.kp_min, l.kp_max, l.kd_min, l.kd_max] for n, l in models.items()}
    return {"limits_fields": ["p_max", "v_max", "t_max", "kp_min", "kp_max", "kd_min", "kd_max"],
            "limits": lims, "commands": cmds, "dropped_near_ties": dropped, "replies": replies,
            "reply_tol": 1e-5, "special": {"enter": M.ENTER.hex(), "exit": M.EXIT.hex(), "zero": M.ZERO.hex()}}


# ---------------------------------------------------------------------- frames


def error_kind(exc: Exception) -> str:
    """The category of a decoding failure, from the Python message."""
    msg = str(exc)
    if "exceeds" in msg:
        return "overlong"
    if "too short" in msg:
        return "short"
    if "CRC" in msg:
        return "crc"
    if "COBS" in msg:
        return "cobs"
    raise SystemExit(f"unclassified FrameError {msg!r}")


def decode_case(block: bytes) -> dict:
    try:
        fr = P.decode_frame(block)
    except P.FrameError as exc:
        return {"block": block.hex(), "error": error_kind(exc)}
    return {"block": block.hex(), "error": None, "type": fr.type, "seq": fr.seq, "body": fr.body.hex()}


def frame_vectors(rng: random.Random) -> dict:
    def rbytes(n, zeros=True):
        return bytes(rng.randrange(256) if zeros or rng.random() < 0.5 else rng.randrange(1, 256) for _ in range(n))

    crc = [{"data": d.hex(), "crc": P.crc16(d)} for d in
           [b"", b"123456789", b"\x00", b"\xff" * 4] + [rbytes(rng.randrange(1, 130)) for _ in range(10)]]
    cobs = []
    for d in [b"", b"\x00", b"\x00\x00", b"\x11\x22\x00\x33", bytes(range(1, 255)), bytes(range(1, 256)),
              bytes([1] * 300), bytes(range(256)) * 2] + [rbytes(rng.randrange(0, 130)) for _ in range(12)]:
        cobs.append({"raw": d.hex(), "enc": P.cobs_encode(d).hex()})
    cobs_bad = []
    for e in [b"", b"\x00", b"\x05\x01\x02", b"\x03\x01\x00\x01", b"\x02\x01\x04\x01\x02\x03"]:
        try:
            raw = P.cobs_decode(e)
            cobs_bad.append({"enc": e.hex(), "raw": raw.hex()})
        except P.FrameError:
            cobs_bad.append({"enc": e.hex(), "raw": None})
    encode = []
    bodies = [(P.PING, 5, b""), (P.HELLO, 0, b""), (P.PLAN_BEGIN, 1, P.plan_begin(2, 8, 1.5, [0.1, 0.2])),
              (P.PLAN_STROKES, 2, P.plan_strokes(0, [P.pack_stroke(i % 2, 0.1 * i, 5.0, 0.5, 0.2) for i in range(6)])),
              (P.PLAN_END, 4, P.plan_end(8, 0x1234)), (P.PLAN_ROLL, 5, P.plan_roll(0, 1, 8, 8, .5, .5, .3, .3, 0)),
              (P.START, 6, P.start(-0.5, 1.5, 50, 600)),
              (P.ACK, 255, P.ack(P.START)), (P.NACK, 7, P.nack(P.START, 3)),
              (P.READY, 0, P.ready(2, 64, "zrob-uno")), (P.PONG, 9, P.u32(0xDEADBEEF)),
              (P.DONE, 1, P.done(123456, 0, 180)), (P.TELEMETRY, 3, P.telemetry(77, [0.5, -0.25])),
              (P.ERROR, 2, P.error(2, 0xFF, "heartbeat lost")), (P.STATUS, 4, P.status(2, 99, 3, [0.1, 0.2])),
              (0x55, 0, bytes(120)), (0x00, 0x00, bytes([0, 0, 0])), (0x33, 1, rbytes(120))]
    bodies += [(rng.randrange(256), rng.randrange(256), rbytes(rng.randrange(0, 121))) for _ in range(10)]
    for t, s, b in bodies:
        encode.append({"type": t, "seq": s, "body": b.hex(), "wire": P.encode_frame(t, s, b).hex()})
    for t, s, b in [(0x10, 1, bytes(121)), (0x10, 1, bytes(200))]:
        try:
            P.encode_frame(t, s, b)
            raise SystemExit("encode_frame accepted an overlong body")
        except P.FrameError:
            encode.append({"type": t, "seq": s, "body": b.hex(), "wire": None})
    decode = []
    for e in encode:
        if e["wire"] is None:
            continue
        block = bytes.fromhex(e["wire"])[:-1]
        decode.append(decode_case(block))
        flipped = bytearray(block)                         # a flipped bit (zero-free) -> CRC or COBS error
        i = rng.randrange(len(flipped))
        flipped[i] ^= 1 << rng.randrange(8)
        if 0 not in flipped:
            decode.append(decode_case(bytes(flipped)))
        decode.append(decode_case(block[:-1]))             # truncated
    raw126 = bytes([0x40, 1]) + bytes(range(1, 123))       # 126 raw bytes -> 127-byte block (largest accepted)
    raw126 += struct.pack("<H", P.crc16(raw126))
    decode.append(decode_case(P.cobs_encode(raw126)))
    decode.append(decode_case(P.cobs_encode(raw126 + b"\x01")))  # 128-byte block: overlong
    decode.append(decode_case(bytes([0x01] * 200)))
    for blk in [b"\x01", b"\x02\x01", b"\x03\x01\x02\x01", b"\x04\x01\x02\x03", b"\x02\x00\x01",
                b"\x05\x01\x02\x03\x04", b"\x09\x01"]:
        decode.append(decode_case(blk))
    for _ in range(30):
        decode.append(decode_case(rbytes(rng.randrange(1, 140), zeros=False)))
    # byte streams through the Deframer
    streams = []
    wires = [bytes.fromhex(e["wire"]) for e in encode if e["wire"]]
    pieces_sets = [[b"\x13\xfe boot\r\n", wires[0], wires[1]],
                   [wires[2], b"\x00\x00\x00", wires[3]],
                   [bytes([0x01] * 300), b"\x00", wires[4]],
                   [bytes([0x07] * 128), b"\x00", wires[5]],
                   [bytes([0x07] * 127), b"\x00", wires[6]],
                   [wires[7][:-3], wires[8]]]
    for _ in range(6):
        pieces = []
        for _ in range(rng.randrange(2, 8)):
            pieces.append(rng.choice(wires) if rng.random() < 0.6 else rbytes(rng.randrange(1, 40)))
        pieces_sets.append(pieces)
    for pieces in pieces_sets:
        stream = b"".join(pieces)
        d = P.Deframer()
        frames = d.feed(stream)
        streams.append({"stream": stream.hex(), "frames": [[f.type, f.seq, f.body.hex()] for f in frames],
                        "dropped": d.dropped, "overlong": d.overlong})
    return {"max_frame": P.MAX_FRAME, "max_body": P.MAX_BODY, "crc": crc, "cobs": cobs, "cobs_decode": cobs_bad,
            "encode": encode, "decode": decode, "streams": streams}


# -------------------------------------------------------------------- messages


def message_vectors(rng: random.Random) -> dict:
    def rf():
        return f32(rng.uniform(-5, 5))

    parse = []

    def case(type_, body, parser, flatten):
        try:
            parsed = parser(body)
        except P.FrameError:
            parse.append({"type": type_, "body": body.hex(), "ok": False})
            return
        ints, floats = flatten(parsed)
        parse.append({"type": type_, "body": body.hex(), "ok": True, "ints": ints, "floats": floats})

    def fl_begin(p):
        return [p[0], p[1]], [p[2]] + list(p[3])

    def fl_strokes(p):
        return [p[0], len(p[1])], [float(x) for s in p[1] for x in s]

    def fl_end(p):
        return list(p), []

    def fl_start(p):
        return [p[2], p[3]], [p[0], p[1]]

    for n_arms in (0, 1, 2, 3):
        body = P.plan_begin(n_arms, rng.randrange(65536), rf(), [rf() for _ in range(n_arms)])
        case(P.PLAN_BEGIN, body, P.parse_plan_begin, fl_begin)
        case(P.PLAN_BEGIN, body[:-1], P.parse_plan_begin, fl_begin)
        case(P.PLAN_BEGIN, body + b"\x00", P.parse_plan_begin, fl_begin)
    case(P.PLAN_BEGIN, b"", P.parse_plan_begin, fl_begin)
    for count in (0, 1, 5, 6):
        recs = [P.pack_stroke(rng.randrange(2), rf(), rf(), rf(), rf()) for _ in range(count)]
        body = P.plan_strokes(rng.randrange(65536), recs)
        case(P.PLAN_STROKES, body, P.parse_plan_strokes, fl_strokes)
        case(P.PLAN_STROKES, body[:-1], P.parse_plan_strokes, fl_strokes)
    body = bytearray(P.plan_strokes(0, [P.pack_stroke(0, 1, 2, 3, 4)] * 6)) + P.pack_stroke(0, 1, 2, 3, 4)
    body[2] = 7                                                   # 7 strokes: too many
    case(P.PLAN_STROKES, bytes(body), P.parse_plan_strokes, fl_strokes)
    case(P.PLAN_STROKES, b"\x01\x00", P.parse_plan_strokes, fl_strokes)
    for body in (P.plan_end(8, 0xBEEF), P.plan_end(0, 0), b"\x01\x02\x03", b"\x01\x02\x03\x04\x05"):
        case(P.PLAN_END, body, P.parse_plan_end, fl_end)
    for body in (P.start(-0.5, 1.5, 50, 600), P.start(rf(), rf(), 65535, 0), bytes(11), bytes(13)):
        case(P.START, body, P.parse_start, fl_start)
    roll = P.plan_roll(*[rf() for _ in range(9)])
    for body in (roll, roll[:-1], roll + b"\x00"):
        case(P.PLAN_ROLL, body, P.parse_plan_roll, lambda p: ([], list(p)))

    build = []

    def b(type_, body, ints, floats=(), text=None):
        build.append({"type": type_, "ints": list(ints), "floats": list(floats), "text": text, "body": body.hex()})

    b(P.ACK, P.ack(P.START), [P.START])
    b(P.NACK, P.nack(P.PLAN_END, 4), [P.PLAN_END, 4])
    for name in ("zrob-uno", "", "x" * 40):
        b(P.READY, P.ready(2, 64, name), [2, 64], text=name)
    b(P.PONG, P.u32(0xDEADBEEF), [0xDEADBEEF])
    b(P.STARTED, P.u32(12345678), [12345678])
    b(P.DONE, P.done(0xFFFFFFFF, 3, 180), [0xFFFFFFFF, 3, 180])
    angles = [rf(), rf()]
    b(P.TELEMETRY, P.telemetry(42, angles), [42], angles)
    b(P.TELEMETRY, P.telemetry(43, angles[:1]), [43], angles[:1])
    for text in ("heartbeat lost", "", "y" * 60):
        b(P.ERROR, P.error(2, 0xFF, text), [2, 0xFF], text=text)
    b(P.STATUS, P.status(2, 99, 3, angles), [2, 99, 3], angles)
    b(P.STATUS, P.status(0, 1, 0, []), [0, 1, 0], [])
    return {"parse": parse, "build": build}


def main() -> int:
    OUT.mkdir(parents=True, exist_ok=True)
    for name, fn, seed in (("trajectory", trajectory_vectors, 1), ("mit", mit_vectors, 2), ("frames", frame_vectors, 3),
                            ("messages", message_vectors, 4)):
        data = fn(random.Random(seed))
        data = {"generated_by": "firmware/tools/make_vectors.py", **data}
        (OUT / f"{name}.json").write_text(json.dumps(data, indent=1) + "\n")
        print(f"wrote {OUT / (name + '.json')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
