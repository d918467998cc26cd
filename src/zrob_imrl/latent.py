"""The latent space (paper Fig. 10): action in [-1, 1]^D <-> per-arm stroke parameters.

``D = 2 * arms``, ordered arm by arm as in the config: ``(f, A)`` of the first arm,
then of the second.  Each coordinate maps linearly onto the arm's configured
exploration range (``arms[i].f_range``, ``arms[i].A_range``), which lies inside
Table 1.  The vertical shift ``B`` comes from the config.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .config import Config
from .errors import TrajectoryError
from .score import Pattern
from .trajectory import Plan, Stroke, make_plan


@dataclass(frozen=True)
class StrokeParams:
    """Physical stroke parameters of one arm: frequency (Hz) and amplitude (rad)."""

    f: float
    A: float


def action_dim(cfg: Config) -> int:
    return 2 * len(cfg.arms)


def _lerp(u: float, lo_hi: list[float]) -> float:
    lo, hi = lo_hi
    return lo + (u + 1.0) * 0.5 * (hi - lo)


def _check_action(action, cfg: Config) -> np.ndarray:
    a = np.asarray(action, dtype=float).reshape(-1)
    d = action_dim(cfg)
    if a.shape != (d,):
        raise TrajectoryError(f"action must have {d} values (f and A per arm), got {a.size}")
    if not np.all(np.isfinite(a)):
        raise TrajectoryError(f"action must be finite, got {a.tolist()}")
    if np.any(np.abs(a) > 1.0 + 1e-9):
        raise TrajectoryError(f"action values must lie in [-1, 1], got {a.tolist()}")
    return a


def action_to_params(action, cfg: Config) -> dict[str, StrokeParams]:
    """Map an action in [-1, 1]^D to ``{arm: StrokeParams(f, A)}``."""
    a = _check_action(action, cfg)
    return {arm.name: StrokeParams(_lerp(a[2 * i], arm.f_range), _lerp(a[2 * i + 1], arm.A_range))
            for i, arm in enumerate(cfg.arms)}


def params_to_action(params: dict[str, StrokeParams], cfg: Config) -> np.ndarray:
    """Inverse of :func:`action_to_params`; raises if a value is outside its range."""
    out = []
    for arm in cfg.arms:
        if arm.name not in params:
            raise TrajectoryError(f"no parameters for arm {arm.name!r}")
        p = params[arm.name]
        for value, (lo, hi), key in ((p.f, arm.f_range, "f"), (p.A, arm.A_range, "A")):
            if not lo - 1e-9 <= value <= hi + 1e-9:
                raise TrajectoryError(
                    f"{arm.name}.{key} = {value:.6g} is outside the exploration range [{lo:.6g}, {hi:.6g}]")
            out.append(0.0 if hi == lo else 2.0 * (value - lo) / (hi - lo) - 1.0)
    return np.array(out)


ParamsLike = StrokeParams | tuple[float, float] | dict


def stroke_params(value: ParamsLike) -> StrokeParams:
    """One arm's parameters from a StrokeParams, an ``(f, A)`` pair or ``{"f": .., "A": ..}``."""
    if isinstance(value, StrokeParams):
        return value
    try:
        if isinstance(value, dict):
            return StrokeParams(float(value["f"]), float(value["A"]))
        f, A = value
        return StrokeParams(float(f), float(A))
    except (KeyError, TypeError, ValueError):
        raise TrajectoryError(f"stroke parameters must be StrokeParams(f, A), an (f, A) pair or "
                              f"{{'f': .., 'A': ..}}, got {value!r}") from None


def plan_from_params(pattern: Pattern, params: dict[str, ParamsLike], cfg: Config) -> Plan:
    """Each note becomes one single stroke of its arm whose lowest point is on the note.

    ``params``: for every arm, its frequency (Hz) and amplitude (rad), as
    ``StrokeParams(f, A)``, an ``(f, A)`` pair or a dict ``{"f": .., "A": ..}``.
    """
    missing = [a for a in cfg.arm_names if a not in params]
    if missing:
        raise TrajectoryError(f"plan_from_params needs parameters for every arm; missing {missing}")
    params = {a: stroke_params(v) for a, v in params.items()}
    strokes = []
    for n in pattern.notes:
        p = params[n.arm]
        strokes.append(Stroke(n.arm, n.time, p.f, p.A, cfg.arm(n.arm).B, n.velocity))
    hold = {arm.name: arm.B + params[arm.name].A for arm in cfg.arms}
    return make_plan(pattern.duration, cfg.arm_names, strokes, hold)


def plan_from_action(pattern: Pattern, action, cfg: Config) -> Plan:
    """Action in [-1, 1]^D -> the :class:`Plan` both arms execute for ``pattern``."""
    return plan_from_params(pattern, action_to_params(action, cfg), cfg)
