"""replay.bin: the replay buffer's rows beside a small checkpoint, and exact resumes with it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from zrob_imrl.agent import CheckpointError, ReplayBuffer, load_state
from zrob_imrl.agent.replaylog import ReplayLog
from zrob_imrl.train import REPLAY_FILE, train

ROOT = Path(__file__).resolve().parent.parent
MIDI = ROOT / "midi" / "straight_eighths.mid"


def fill(buf: ReplayBuffer, start: int, stop: int) -> None:
    """Transitions ``start .. stop - 1``, each made of its own index."""
    for j in range(start, stop):
        buf.add(np.full(buf.obs_dim, j, np.float32), np.full(buf.act_dim, -j, np.float32), 0.5 * j,
                np.full(buf.obs_dim, j + 0.25, np.float32), float(j % 2))


def same(a: ReplayBuffer, b: ReplayBuffer) -> bool:
    return (a.ptr, a.size) == (b.ptr, b.size) and all(
        np.array_equal(x, y) for x, y in zip(a._arrays, b._arrays))


@pytest.mark.parametrize("capacity", [3, 5, 100])
def test_append_then_restore_gives_the_buffer_bit_for_bit(tmp_path, capacity):
    buf = ReplayBuffer(capacity, 4, 2)
    log = ReplayLog(tmp_path / "replay.bin", buf)
    for stop in (0, 4, 8, 9, 13):  # checkpoints after 4 transitions, 4 more (more than a small ring), ...
        fill(buf, log.rows, stop)
        assert log.append(buf, stop) == stop
        back = ReplayBuffer(capacity, 4, 2)
        back.load_state_dict(buf.state_dict(rows=False))
        ReplayLog(tmp_path / "replay.bin", back).restore(back, stop)
        assert same(back, buf)


def test_rows_after_the_last_checkpoint_are_ignored_then_overwritten(tmp_path):
    buf = ReplayBuffer(10, 3, 1)
    log = ReplayLog(tmp_path / "replay.bin", buf)
    fill(buf, 0, 5)
    log.append(buf, 5)
    meta = buf.state_dict(rows=False)
    saved = [a.copy() for a in buf._arrays]
    fill(buf, 5, 8)
    log.append(buf, 8)  # as if the checkpoint counting 8 rows was never written (a crash)
    back = ReplayBuffer(10, 3, 1)
    back.load_state_dict(meta)
    again = ReplayLog(tmp_path / "replay.bin", back)
    again.restore(back, 5)
    assert all(np.array_equal(x, y) for x, y in zip(back._arrays, saved))
    fill(back, 5, 6)  # the resumed run stores something else in row 5
    again.append(back, 6)
    assert (tmp_path / "replay.bin").stat().st_size == 6 * 4 * (2 * 3 + 1 + 2)


def test_a_short_or_mismatched_log_is_refused(tmp_path):
    buf = ReplayBuffer(10, 3, 1)
    log = ReplayLog(tmp_path / "replay.bin", buf)
    fill(buf, 0, 4)
    log.append(buf, 4)
    with pytest.raises(CheckpointError, match="has 4 rows, the checkpoint needs 6"):
        ReplayLog(tmp_path / "replay.bin", buf).restore(buf, 6)
    with pytest.raises(CheckpointError, match="does not match its replay log"):
        ReplayLog(tmp_path / "replay.bin", buf).restore(buf, 3)


class Crash(Exception):
    """Stands for a SIGKILL at a chosen point (no handler runs, nothing more is written)."""


def run(tmp: Path, **kw):
    sets = [f"train.runs_dir={tmp}", "agent.buffer_size=6"]  # a ring smaller than two episodes
    return train(midi=MIDI, intrinsic=True, quiet=True, seed=4, steps=4, overrides=sets, **kw)


def test_the_checkpoint_leaves_the_rows_to_replay_bin_and_resumes_exactly(tmp_path, monkeypatch):
    whole = run(tmp_path / "a", episodes=4)
    state = load_state(whole.path / "checkpoint.pt", "zrob-run")
    assert state["agent"]["buffer"].get("external") and state["replay_rows"] == 16
    assert "obs" not in state["agent"]["buffer"]
    assert (whole.path / REPLAY_FILE).stat().st_size == 16 * 4 * (2 * 75 + 4 + 2)

    first = run(tmp_path / "b", episodes=1)
    # a crash after the rows of episode 3 were appended but before its checkpoint was written
    import zrob_imrl.agent as agent

    real, calls = agent.save_state, []

    def crash_on_the_second(*args, **kw):
        calls.append(1)
        if len(calls) == 2:
            raise Crash("killed between replay.bin and checkpoint.pt")
        return real(*args, **kw)

    monkeypatch.setattr(agent, "save_state", crash_on_the_second)
    with pytest.raises(Crash):
        train(resume=first.path, episodes=4, quiet=True)
    monkeypatch.setattr(agent, "save_state", real)
    assert load_state(first.path / "checkpoint.pt", "zrob-run")["replay_rows"] == 8
    assert (first.path / REPLAY_FILE).stat().st_size > 8 * 4 * (2 * 75 + 4 + 2)  # rows no checkpoint counts
    resumed = train(resume=first.path, quiet=True)
    assert resumed.metrics() == whole.metrics()
