"""The replay buffer's rows in an append-only file beside the checkpoint.

A checkpoint that held the whole replay buffer rewrote every transition seen so far
after every episode: 3 MB at the end of a paper-scale run, and O(N^2) bytes over it.
Instead the run's ``replay.bin`` gets only the rows stored since the last checkpoint,
and the checkpoint keeps the buffer's pointer and size and how many rows the file has
(``rows``), like ``metrics.jsonl`` and its byte count.

Row ``j`` of the file is the ``j``-th transition stored (``DDPG.steps`` counts them):
``obs, action, reward, next_obs, done`` as float32, so transition ``j`` sits in the ring
buffer at slot ``j % capacity``.  Rows the ring had already overwritten when they
were due (a buffer smaller than an episode) are written as zeros: they are never read.

Crash safety: :meth:`ReplayLog.append` writes and ``fsync``-s the new rows *before* the
checkpoint that counts them is written; whatever was appended after the last whole
checkpoint (a SIGKILL between the two, a full disk) is cut off by :meth:`restore`, which
reads back exactly the rows the checkpoint counts.  So every checkpoint, with the file,
gives the buffer bit for bit as it was.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ..fsio import file_error
from .ddpg import ReplayBuffer
from .errors import CheckpointError


class ReplayLog:
    """``replay.bin`` of one run: append the new rows, restore a buffer from the first ``rows``."""

    def __init__(self, path: str | os.PathLike, buffer: ReplayBuffer) -> None:
        self.path = Path(path)
        self.width = 2 * buffer.obs_dim + buffer.act_dim + 2  # float32 per row
        self.rows = 0  # rows in the file that a checkpoint counts

    def _row_bytes(self) -> int:
        return 4 * self.width

    def append(self, buffer: ReplayBuffer, stored: int) -> int:
        """Write rows ``self.rows .. stored - 1`` (the ``stored`` transitions so far) and fsync.

        Returns the new row count, for the checkpoint written next.
        """
        first = self.rows
        if stored < first:
            raise CheckpointError(f"replay log has {first} rows, more than the {stored} transitions stored")
        block = np.zeros((stored - first, self.width), np.float32)
        oldest = stored - len(buffer)  # the ring holds transitions oldest .. stored - 1
        lo = max(first, oldest)
        if lo < stored:
            slots = np.arange(lo, stored) % buffer.capacity
            k, d = buffer.obs_dim, buffer.act_dim
            rows = block[lo - first:]
            rows[:, :k] = buffer.obs[slots]
            rows[:, k:k + d] = buffer.act[slots]
            rows[:, k + d] = buffer.rew[slots]
            rows[:, k + d + 1:2 * k + d + 1] = buffer.next_obs[slots]
            rows[:, -1] = buffer.done[slots]
        try:
            fd = os.open(self.path, os.O_WRONLY | os.O_CREAT, 0o644)
            try:
                os.ftruncate(fd, first * self._row_bytes())  # drop rows no checkpoint counts
                os.lseek(fd, 0, os.SEEK_END)
                data = memoryview(block.tobytes())
                while data:
                    data = data[os.write(fd, data):]
                os.fsync(fd)
            finally:
                os.close(fd)
        except OSError as exc:
            raise file_error(exc, "write", self.path) from None
        self.rows = stored
        return stored

    def restore(self, buffer: ReplayBuffer, rows: int) -> None:
        """Fill ``buffer`` (pointer and size already restored) from the first ``rows`` rows."""
        need = rows * self._row_bytes()
        try:
            size = self.path.stat().st_size if self.path.exists() else 0
            if size < need:
                raise CheckpointError(f"replay log {str(self.path)!r} has {size // self._row_bytes()} rows, "
                                      f"the checkpoint needs {rows}")
            if buffer.ptr != rows % buffer.capacity or len(buffer) != min(rows, buffer.capacity):
                raise CheckpointError("replay buffer in the checkpoint does not match its replay log")
            n = len(buffer)
            with open(self.path, "rb") as f:
                f.seek((rows - n) * self._row_bytes())
                block = np.frombuffer(f.read(n * self._row_bytes()), np.float32).reshape(n, self.width)
        except OSError as exc:
            raise file_error(exc, "read", self.path) from None
        slots = np.arange(rows - n, rows) % buffer.capacity
        k, d = buffer.obs_dim, buffer.act_dim
        buffer.obs[slots] = block[:, :k]
        buffer.act[slots] = block[:, k:k + d]
        buffer.rew[slots] = block[:, k + d]
        buffer.next_obs[slots] = block[:, k + d + 1:2 * k + d + 1]
        buffer.done[slots] = block[:, -1]
        self.rows = rows


__all__ = ["ReplayLog"]
