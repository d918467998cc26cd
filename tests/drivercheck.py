"""Checks of the drivers' telemetry that hold however slow the machine is (shared by
test_can.py, test_serial.py and test_hardware_rig.py)."""

from __future__ import annotations

import numpy as np
import pytest


def check_timeline(tel):
    """The stream's own account of its ticks, which holds however slow the machine is:
    every setpoint is sent or skipped, none is sent before it is due (``start`` is the
    deadline of pattern time ``t_begin``) or more than a period after (overdue ones are
    skipped instead; the last one is always sent), and the misses are the ticks that
    woke more than half a period after the first setpoint they owed."""
    t, sent, at, period = tel["t"], tel["sent"], tel["sent_at"], tel["period"]
    assert sent[-1] and sent.sum() + tel["skipped"] == len(t) and tel["ticks"] == sent.sum()
    assert np.all(np.isnan(at[~sent])) and np.all(np.diff(at[sent]) > 0)
    due = tel["start"] + (t - tel["t_begin"])
    idx = np.flatnonzero(sent)
    assert np.all(at[idx] >= due[idx] - 1e-9), "a setpoint left before it was due"
    assert np.all(at[idx[:-1]] <= due[idx[:-1]] + period + 1e-9), "a stale setpoint was sent"
    owed = np.concatenate([[0], idx[:-1] + 1])      # the first setpoint after the previous sent one
    late = at[idx] - due[owed]
    assert tel["misses"] == np.count_nonzero(late > 0.5 * period)
    assert np.all(late[idx > owed] > period), "setpoints were skipped by a tick that was not late"
    return idx


def check_clock_map(drv, tel, board, t_begin, t_end):
    """The board's start, mapped onto the host clock by the PONG with the shortest round
    trip, is within half that round trip of the truth (the fake board's clock is
    perf_counter; only PONGs received before the start can have been used), and the
    board played the whole window by its own clock."""
    rtt = min(recv - sent for sent, recv, _ in drv._pongs if recv < board._t_start)
    assert abs(tel["start"] - board._t_start) <= rtt / 2 + 2e-6
    played = (tel["board_end_us"] - tel["board_start_us"]) % 2**32
    assert played >= 1e6 * (t_end - t_begin) - 1
    assert tel["end"] - tel["start"] == pytest.approx(played * 1e-6, abs=1e-9)
