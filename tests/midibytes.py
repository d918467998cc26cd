"""Build MIDI files byte by byte, independently of mido, the way other programs write them.

Used to test the reader on running status, format 0, tempo changes and broken files.
"""

from __future__ import annotations

import struct


def vlq(n: int) -> bytes:
    """MIDI variable-length quantity."""
    out = [n & 0x7F]
    n >>= 7
    while n:
        out.append(0x80 | (n & 0x7F))
        n >>= 7
    return bytes(reversed(out))


def tempo(us_per_quarter: int) -> bytes:
    return b"\xff\x51\x03" + us_per_quarter.to_bytes(3, "big")


END = b"\xff\x2f\x00"


def track(events: list[tuple[int, bytes]]) -> bytes:
    """``events``: (delta ticks, raw event bytes, possibly without status byte)."""
    body = b"".join(vlq(d) + e for d, e in events)
    return b"MTrk" + struct.pack(">I", len(body)) + body


def header(fmt: int, ntracks: int, division: int) -> bytes:
    return b"MThd" + struct.pack(">IHHH", 6, fmt, ntracks, division)


def midi(fmt: int, division: int, *tracks: list[tuple[int, bytes]]) -> bytes:
    return header(fmt, len(tracks), division) + b"".join(track(t) for t in tracks)
