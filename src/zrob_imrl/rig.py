"""Rigs: perform a :class:`~zrob_imrl.trajectory.Plan` and return a :class:`Take`.

The environment sees only ``rig.perform(plan) -> Take``.  :class:`SimRig`, the default,
simulates both arms (``zrob_imrl.sim.arm``) and renders what the microphone hears
(``zrob_imrl.sim.acoustics``).  Hardware rigs (CAN, serial) perform the plan on the
robots while recording.

A take covers pattern time ``[-audio.pre_roll, pattern.window)``.  ``Take.t0`` is the
pattern time of audio sample 0 *after* removing the rig's calibrated latency
(``audio.latency``): an onset heard ``x`` seconds into the audio happened at pattern
time ``t0 + x``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .config import Config, load_config
from .errors import ConfigError, NotAvailableError
from .trajectory import Plan, make_plan


@dataclass
class Take:
    """One recorded performance: mono ``audio`` at ``sr`` Hz, sample 0 at pattern time ``t0``."""

    audio: np.ndarray
    sr: int
    t0: float
    bad: bool = False            # samples lost or a fault: retake, never learn from it
    hits: list = field(default_factory=list)       # ground truth (simulated rigs only)
    telemetry: dict[str, Any] = field(default_factory=dict)

    @property
    def duration(self) -> float:
        return len(self.audio) / self.sr


class SimRig:
    """The built-in simulated pair of ZRob arms with a microphone.

    Deterministic for a seed: take ``n`` draws its timing jitter, parameter noise and
    microphone noise from ``SeedSequence([seed, n])``, so a run resumed at take ``n``
    (``rig.takes = n``) hears exactly what the uninterrupted run heard.
    """

    def __init__(self, cfg: Config | None = None, seed: int | None = None) -> None:
        self.cfg = cfg or load_config()
        self.seed = self.cfg.seed if seed is None else int(seed)
        self.takes = 0
        self.arms = {a.name: a.physics for a in self.cfg.arms}

    def _rng(self, take: int) -> np.random.Generator:
        return np.random.default_rng(np.random.SeedSequence([self.seed, take]))

    def _jittered(self, plan: Plan, rng: np.random.Generator) -> Plan:
        sd = self.cfg.sim.jitter
        if sd <= 0 or not plan.strokes:
            return plan
        strokes = []
        last: dict[str, float] = {}
        for s in plan.strokes:  # time order; keep each arm's strokes in order
            t = s.time + float(rng.normal(0.0, sd))
            t = max(t, last.get(s.arm, -np.inf) + 2e-3)
            last[s.arm] = t
            strokes.append(dataclasses.replace(s, time=t))
        return make_plan(plan.duration, plan.arms, strokes, plan.hold)

    def _noisy_arms(self, rng: np.random.Generator) -> dict:
        sd = self.cfg.sim.param_noise
        if sd <= 0:
            return self.arms
        out = {}
        for name, p in self.arms.items():
            g = 1.0 + rng.normal(0.0, sd, size=3)
            out[name] = dataclasses.replace(p, k=p.k * g[0], c=p.c * abs(g[1]),
                                            phi_rest=p.phi_rest * g[2])
        return out

    def perform(self, plan: Plan) -> Take:
        """Simulate ``plan`` on both arms and render the microphone signal."""
        from .sim.acoustics import render
        from .sim.arm import simulate

        missing = [a for a in plan.arms if a not in self.arms]
        if missing:
            raise ConfigError(f"the plan plays arm(s) {missing} that the config does not define")
        take_no = self.takes
        rng = self._rng(take_no)
        played = self._jittered(plan, rng)
        arms = self._noisy_arms(rng)
        a = self.cfg.audio
        start = -a.pre_roll
        end = self.cfg.pattern.window
        result = simulate(played, arms, self.cfg.drum, self.cfg.sim, t_start=start, t_end=end)
        audio = render(result.hits, end - start, sr=a.sr, params=self.cfg.acoustics,
                       seed=int(rng.integers(2**31)), t_start=start)
        self.takes += 1
        return Take(audio, a.sr, start - a.latency, hits=result.hits,
                    telemetry={"take": take_no, "traces": result.traces, "plan": played})

    def close(self) -> None:
        """Nothing to release (hardware rigs stop their motors here)."""

    def __enter__(self) -> "SimRig":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def make_rig(cfg: Config | None = None, seed: int | None = None):
    """The rig the config names: :class:`SimRig` for ``rig: sim`` (the default)."""
    cfg = cfg or load_config()
    if cfg.rig == "sim":
        return SimRig(cfg, seed)
    raise NotAvailableError(f"rig {cfg.rig!r} needs the hardware drivers, which this version "
                            "does not have yet; use rig: sim")


__all__ = ["Take", "SimRig", "make_rig"]
