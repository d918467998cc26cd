"""The serial framing (COBS + CRC-16) and message bodies; hypothesis fuzzes every decoder."""

from __future__ import annotations

import pytest
from hypothesis import given, settings, strategies as st

from zrob_imrl.robot import protocol as P


def test_crc_check_value_and_cobs_vectors():
    assert P.crc16(b"123456789") == 0x29B1          # CRC-16/CCITT-FALSE check value
    assert P.cobs_encode(b"\x00") == b"\x01\x01"
    assert P.cobs_encode(b"\x11\x22\x00\x33") == b"\x03\x11\x22\x02\x33"
    assert P.cobs_encode(bytes(range(1, 255))) == b"\xff" + bytes(range(1, 255)) + b"\x01"


@given(st.binary(max_size=600))
def test_cobs_round_trip(data):
    enc = P.cobs_encode(data)
    assert 0 not in enc
    assert P.cobs_decode(enc) == data


@settings(max_examples=300)
@given(st.integers(0, 255), st.integers(0, 255), st.binary(max_size=P.MAX_BODY))
def test_frame_round_trip_and_size(type_, seq, body):
    wire = P.encode_frame(type_, seq, body)
    assert len(wire) <= P.MAX_FRAME and wire[-1] == 0 and 0 not in wire[:-1]
    assert P.decode_frame(wire[:-1]) == P.Frame(type_, seq, body)


def test_oversized_body_is_refused():
    with pytest.raises(P.FrameError):
        P.encode_frame(P.PLAN_STROKES, 1, bytes(P.MAX_BODY + 1))


@settings(max_examples=300)
@given(st.integers(0, 255), st.binary(min_size=1, max_size=40), st.integers(0, 1000), st.integers(1, 255))
def test_any_single_corruption_is_detected(seq, body, pos, flip):
    wire = bytearray(P.encode_frame(P.START, seq, body)[:-1])
    wire[pos % len(wire)] ^= flip
    try:
        fr = P.decode_frame(bytes(wire))
    except P.FrameError:
        return
    assert fr != P.Frame(P.START, seq, body) or bytes(wire) == P.encode_frame(P.START, seq, body)[:-1]


@settings(max_examples=500)
@given(st.binary(max_size=300))
def test_decoders_only_raise_frame_error(data):
    for decode in (P.cobs_decode, P.decode_frame):
        try:
            decode(data)
        except P.FrameError:
            pass


@settings(max_examples=300)
@given(st.sampled_from(sorted(P.PARSERS)), st.binary(max_size=140))
def test_every_body_parser_only_raises_frame_error(type_, body):
    try:
        P.PARSERS[type_](body)
    except P.FrameError:
        pass


@settings(max_examples=200)
@given(st.lists(st.tuples(st.integers(0, 255), st.binary(max_size=60)), max_size=6),
       st.lists(st.binary(max_size=50), max_size=7))
def test_deframer_recovers_frames_between_garbage(frames, garbage):
    stream = bytearray()
    for i, (t, body) in enumerate(frames):
        if i < len(garbage):
            stream += garbage[i] + b"\x00"   # noise, then a delimiter
        stream += P.encode_frame(t, i, body)
    d = P.Deframer()
    got = []
    for k in range(0, len(stream), 7):    # fed in arbitrary chunks
        got += d.feed(bytes(stream[k:k + 7]))
    for i, (t, body) in enumerate(frames):
        assert P.Frame(t, i, body) in got
    assert d.frames == len(got) and len(got) <= len(frames) + len(garbage)


def test_deframer_counts_drops_and_survives_overlong_garbage():
    d = P.Deframer()
    good = P.encode_frame(P.PONG, 3, P.u32(7))
    bad = bytearray(good)
    bad[2] ^= 0x01
    out = d.feed(b"\x01" * 1000 + b"\x00" + bytes(bad) + good[:4] + b"\x00" + good)
    assert out == [P.Frame(P.PONG, 3, P.u32(7))]
    assert d.dropped == 3 and d.overlong == 1


def test_message_bodies_round_trip():
    assert P.parse_plan_begin(P.plan_begin(2, 9, 1.5, [0.5, 0.25])) == (2, 9, 1.5, [0.5, 0.25])
    recs = [P.pack_stroke(1, 0.5, 8.0, 0.5, 0.25)] * P.STROKES_PER_FRAME
    body = P.plan_strokes(12, recs)
    assert len(body) <= P.MAX_BODY
    first, strokes = P.parse_plan_strokes(body)
    assert first == 12 and strokes[0] == (1, 0.5, 8.0, 0.5, 0.25)
    assert P.parse_plan_end(P.plan_end(9, 0xBEEF)) == (9, 0xBEEF)
    assert P.parse_start(P.start(-0.5, 1.5, 50, 600)) == (-0.5, 1.5, 50, 600)
    assert P.parse_ready(P.ready(2, 64, "uno")) == (P.VERSION, 2, 64, "uno")
    assert P.parse_done(P.done(2**32 + 5, 1, 300)) == (5, 1, 300)
    assert P.parse_telemetry(P.telemetry(9, [0.5, 1.0])) == (9, [0.5, 1.0])
    assert P.parse_error(P.error(3, 1, "motor")) == (3, 1, "motor")
    assert P.parse_status(P.status(2, 10, 4, [0.5])) == (2, 10, 4, [0.5])
    assert P.parse_nack(P.nack(P.START, 3)) == (P.START, 3)
