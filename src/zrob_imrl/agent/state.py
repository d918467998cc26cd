"""Atomic, checksummed checkpoint files.

File layout: ``MAGIC`` (8 bytes) + SHA-256 of the payload (32 bytes) + payload, where the
payload is a ``torch.save`` archive of a plain dict (tensors, numbers, strings, lists,
dicts). Loading checks the magic and the checksum *before* unpickling anything and reads
with ``weights_only=True`` (no arbitrary code runs on load), so a truncated or corrupt
file raises :class:`CheckpointError` and never yields a half-loaded object.

Writing is atomic (:func:`zrob_imrl.fsio.atomic_write_bytes`): the bytes go to a temporary
file in the target's directory, which is flushed and ``fsync``-ed, then ``os.replace``-d
over the target, then the directory is ``fsync``-ed. A crash or a full disk at any point
leaves either the old checkpoint or the new one, never a mix (a failed write raises
:class:`~zrob_imrl.errors.FileError`).
"""

from __future__ import annotations

import hashlib
import io
import os
from pathlib import Path
from typing import Any

import torch

from ..fsio import atomic_write_bytes
from .errors import CheckpointError

MAGIC = b"ZROBCKP1"
_HEADER = len(MAGIC) + 32


def save_state(path: str | os.PathLike, kind: str, state: dict[str, Any]) -> None:
    """Save ``state`` (a plain dict of tensors and builtins) as a checkpoint of ``kind``."""
    buf = io.BytesIO()
    torch.save({"kind": kind, "format": 1, "state": state}, buf)
    payload = buf.getvalue()
    atomic_write_bytes(path, MAGIC + hashlib.sha256(payload).digest() + payload)


def load_state(path: str | os.PathLike, kind: str) -> dict[str, Any]:
    """Read a checkpoint written by :func:`save_state`; check magic, checksum and kind."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise CheckpointError(f"checkpoint {str(path)!r} not found") from None
    except OSError as exc:
        raise CheckpointError(f"cannot read checkpoint {str(path)!r}: {exc}") from None
    if len(raw) < _HEADER or raw[: len(MAGIC)] != MAGIC:
        raise CheckpointError(f"{str(path)!r} is not a zrob checkpoint (bad header)")
    digest, payload = raw[len(MAGIC):_HEADER], raw[_HEADER:]
    if hashlib.sha256(payload).digest() != digest:
        raise CheckpointError(f"checkpoint {str(path)!r} is truncated or corrupt (checksum mismatch)")
    try:
        obj = torch.load(io.BytesIO(payload), map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001 - any unpickling failure is a bad file
        raise CheckpointError(f"checkpoint {str(path)!r} cannot be read: {exc}") from None
    if not isinstance(obj, dict) or obj.get("kind") != kind or not isinstance(obj.get("state"), dict):
        found = obj.get("kind") if isinstance(obj, dict) else type(obj).__name__
        raise CheckpointError(f"checkpoint {str(path)!r} holds {found!r}, expected {kind!r}")
    return obj["state"]


__all__ = ["atomic_write_bytes", "save_state", "load_state", "MAGIC"]
