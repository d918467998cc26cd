"""The shared test vectors tests/vectors/*.json against the Python code.

The firmware host tests (``make -C firmware test-host``) check the C++ core against the
same files, so a change of the Python math (trajectory, MIT packing, framing) breaks one
of the two.  Regenerate deliberately with ``python firmware/tools/make_vectors.py``.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from zrob_imrl.robot import mit as M
from zrob_imrl.robot import protocol as P
from zrob_imrl.trajectory import RollPlan, Stroke, make_plan

VECTORS = Path(__file__).resolve().parent / "vectors"
ARMS = ("right", "left")


def load(name: str) -> dict:
    return json.loads((VECTORS / f"{name}.json").read_text())


def num(x) -> float:
    return float(x)  # "nan", "inf", "-inf" or a number


def is_f32(x: float) -> bool:
    return float(np.float32(x)) == x


# ------------------------------------------------------------------ trajectory


TRAJ = load("trajectory")


@pytest.mark.parametrize("vec", TRAJ["plans"], ids=[p["name"] for p in TRAJ["plans"]])
def test_trajectory_vectors(vec):
    arms = ARMS[:vec["n_arms"]]
    strokes = [Stroke(arms[a], t, f, A, B) for a, t, f, A, B in vec["strokes"]]
    # the firmware receives float32: the vectors only use float32-representable inputs
    assert all(is_f32(x) for s in vec["strokes"] for x in s[1:])
    assert all(is_f32(s[1]) for s in vec["samples"])
    plan = make_plan(vec["duration"], arms, strokes, hold=dict(zip(arms, vec["hold"])))
    assert [[ARMS.index(s.arm), s.time, s.f, s.A, s.B] for s in plan.strokes] == vec["strokes"]  # time order
    samples = np.array(vec["samples"], dtype=float)
    assert len(samples) > 500
    for i, arm in enumerate(arms):
        rows = samples[samples[:, 0] == i]
        angle, velocity, _ = plan.evaluate(arm, rows[:, 1])
        np.testing.assert_allclose(angle, rows[:, 2], rtol=0, atol=TRAJ["angle_tol"])
        np.testing.assert_allclose(velocity, rows[:, 3], rtol=0, atol=TRAJ["velocity_tol"])


@pytest.mark.parametrize("vec", TRAJ["rolls"], ids=[r["name"] for r in TRAJ["rolls"]])
def test_roll_vectors(vec):
    t0, length, f_r, f_l, A_r, A_l, B_r, B_l, phase = vec["roll"]
    assert all(is_f32(x) for x in vec["roll"])
    plan = RollPlan(3.0, ARMS, f_r, f_l, A_r, A_l, B_r, B_l, phase, length, t0)
    samples = np.array(vec["samples"], dtype=float)
    inside = (samples[:, 1] >= t0) & (samples[:, 1] <= t0 + length)
    assert inside.sum() > 400 and (~inside).sum() > 100   # the roll and the holds around it
    for i, arm in enumerate(ARMS):
        rows = samples[samples[:, 0] == i]
        angle, velocity, _ = plan.evaluate(arm, rows[:, 1])
        np.testing.assert_allclose(angle, rows[:, 2], rtol=0, atol=TRAJ["angle_tol"])
        np.testing.assert_allclose(velocity, rows[:, 3], rtol=0, atol=TRAJ["velocity_tol"])


def test_trajectory_vectors_cover_overlaps():
    overlapping = 0
    for vec in TRAJ["plans"]:
        arms = ARMS[:vec["n_arms"]]
        plan = make_plan(vec["duration"], arms, [Stroke(arms[a], t, f, A, B) for a, t, f, A, B in vec["strokes"]])
        for arm in arms:
            if len(plan.arm_strokes(arm)) > 1:
                times, half = plan.stroke_arrays(arm)[:2]
                overlapping += int(np.sum(times[:-1] + half[:-1] > times[1:] - half[1:]))
    assert overlapping >= 10


# ------------------------------------------------------------------------- MIT


MIT = load("mit")


def limits(name: str) -> M.MitLimits:
    return M.MitLimits(**dict(zip(MIT["limits_fields"], MIT["limits"][name])))


def test_mit_limits_match_models():
    for name, lim in M.MODELS.items():
        assert limits(name) == lim


def test_mit_command_vectors():
    assert len(MIT["commands"]) > 100
    for vec in MIT["commands"]:
        cmd = M.Command(*[num(x) for x in vec["cmd"]])
        if vec["data"] is None:
            with pytest.raises(M.DriverError):
                M.pack_command(cmd, limits(vec["model"]))
        else:
            assert M.pack_command(cmd, limits(vec["model"])).hex() == vec["data"], vec


def test_mit_reply_vectors():
    for vec in MIT["replies"]:
        data = bytes.fromhex(vec["data"])
        if vec["reply"] is None:
            with pytest.raises(M.DriverError):
                M.unpack_reply(data, limits(vec["model"]))
            continue
        r = M.unpack_reply(data, limits(vec["model"]))
        exp = vec["reply"]
        assert (r.motor_id, r.temperature, r.error) == (exp["motor_id"], exp["temperature"], exp["error"])
        for field in ("position", "velocity", "current"):
            assert getattr(r, field) == pytest.approx(exp[field], rel=1e-12, abs=1e-12)
    sp = MIT["special"]
    assert (M.ENTER.hex(), M.EXIT.hex(), M.ZERO.hex()) == (sp["enter"], sp["exit"], sp["zero"])


# ---------------------------------------------------------------------- frames


FR = load("frames")


def error_kind(exc: Exception) -> str:
    msg = str(exc)
    for key, kind in (("exceeds", "overlong"), ("too short", "short"), ("CRC", "crc"), ("COBS", "cobs")):
        if key in msg:
            return kind
    raise AssertionError(f"unclassified FrameError {msg!r}")


def test_frame_constants():
    assert (FR["max_frame"], FR["max_body"]) == (P.MAX_FRAME, P.MAX_BODY)


def test_crc_and_cobs_vectors():
    for vec in FR["crc"]:
        assert P.crc16(bytes.fromhex(vec["data"])) == vec["crc"]
    for vec in FR["cobs"]:
        raw, enc = bytes.fromhex(vec["raw"]), bytes.fromhex(vec["enc"])
        assert P.cobs_encode(raw) == enc
        assert P.cobs_decode(enc) == raw
    for vec in FR["cobs_decode"]:
        enc = bytes.fromhex(vec["enc"])
        if vec["raw"] is None:
            with pytest.raises(P.FrameError):
                P.cobs_decode(enc)
        else:
            assert P.cobs_decode(enc).hex() == vec["raw"]


def test_frame_encode_vectors():
    for vec in FR["encode"]:
        body = bytes.fromhex(vec["body"])
        if vec["wire"] is None:
            with pytest.raises(P.FrameError):
                P.encode_frame(vec["type"], vec["seq"], body)
        else:
            assert P.encode_frame(vec["type"], vec["seq"], body).hex() == vec["wire"]


def test_frame_decode_vectors():
    kinds = set()
    for vec in FR["decode"]:
        block = bytes.fromhex(vec["block"])
        kinds.add(vec["error"])
        if vec["error"] is None:
            fr = P.decode_frame(block)
            assert (fr.type, fr.seq, fr.body.hex()) == (vec["type"], vec["seq"], vec["body"])
        else:
            with pytest.raises(P.FrameError) as exc:
                P.decode_frame(block)
            assert error_kind(exc.value) == vec["error"], vec
    assert kinds == {None, "overlong", "cobs", "short", "crc"}


def test_deframer_stream_vectors():
    for vec in FR["streams"]:
        d = P.Deframer()
        frames = d.feed(bytes.fromhex(vec["stream"]))
        assert [[f.type, f.seq, f.body.hex()] for f in frames] == vec["frames"]
        assert (d.dropped, d.overlong) == (vec["dropped"], vec["overlong"])


def test_vectors_are_float32_safe_for_mit():
    # the firmware packs float32 commands: every vector input must be exactly a float32
    for vec in MIT["commands"]:
        assert all(not math.isfinite(num(x)) or is_f32(num(x)) for x in vec["cmd"])


# -------------------------------------------------------------------- messages


MSG = load("messages")

_PARSERS = {
    P.PLAN_BEGIN: (P.parse_plan_begin, lambda p: ([p[0], p[1]], [p[2]] + list(p[3]))),
    P.PLAN_STROKES: (P.parse_plan_strokes, lambda p: ([p[0], len(p[1])], [float(x) for s in p[1] for x in s])),
    P.PLAN_END: (P.parse_plan_end, lambda p: (list(p), [])),
    P.START: (P.parse_start, lambda p: ([p[2], p[3]], [p[0], p[1]])),
    P.PLAN_ROLL: (P.parse_plan_roll, lambda p: ([], list(p))),
}


def test_message_parse_vectors():
    assert {m["type"] for m in MSG["parse"]} == set(_PARSERS)
    for vec in MSG["parse"]:
        parser, flatten = _PARSERS[vec["type"]]
        body = bytes.fromhex(vec["body"])
        if not vec["ok"]:
            with pytest.raises(P.FrameError):
                parser(body)
            continue
        ints, floats = flatten(parser(body))
        assert ints == vec["ints"] and floats == vec["floats"], vec


def test_message_build_vectors():
    builders = {
        P.ACK: lambda v: P.ack(*v["ints"]), P.NACK: lambda v: P.nack(*v["ints"]),
        P.READY: lambda v: P.ready(*v["ints"], v["text"]), P.PONG: lambda v: P.u32(*v["ints"]),
        P.STARTED: lambda v: P.u32(*v["ints"]), P.DONE: lambda v: P.done(*v["ints"]),
        P.TELEMETRY: lambda v: P.telemetry(*v["ints"], v["floats"]),
        P.ERROR: lambda v: P.error(*v["ints"], v["text"]),
        P.STATUS: lambda v: P.status(*v["ints"], v["floats"]),
    }
    for vec in MSG["build"]:
        body = builders[vec["type"]](vec)
        assert body.hex() == vec["body"], vec
        P.PARSERS[vec["type"]](body)  # and the host parses it
