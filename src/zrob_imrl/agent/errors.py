"""Errors raised by the agent package (both are :class:`~zrob_imrl.errors.ZRobError`)."""

from __future__ import annotations

from ..errors import ZRobError


class AgentError(ZRobError, ValueError):
    """Bad input to the agent: wrong shapes, an unbounded action space, a bad option."""


class CheckpointError(ZRobError):
    """A checkpoint file is missing, truncated, corrupt or of the wrong kind."""


__all__ = ["AgentError", "CheckpointError"]
