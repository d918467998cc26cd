"""Perform a run's learned action again, report how it played, export it.

``play(run)`` loads the run's config, its final policy (or, for a run still in progress,
the latest checkpoint) and its internal model, and performs ``repeat`` takes on the
configured rig.  Take ``i`` plays ``mu(s_i)``, the deterministic policy on the onsets
of the take before (``s_0 = 0``), as in training; ``action`` fixes one action instead
(``"best"``: the best action the run found).  Each take reports its onsets, each note's
timing error, the extra and missed strokes and both extrinsic rewards, and keeps the
internal model's prediction of its onsets (the purple lines of the paper's Fig. 14).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .audio.features import onset_vector, vector_to_onsets
from .audio.onsets import Onsets
from .config import Config
from .errors import ConfigError
from .latent import action_to_params
from .reward import matched_reward, paper_reward
from .score import Pattern, load_midi, write_midi
from .train import Run, RunError

#: predicted bins above this fraction of the largest predicted value count as onsets
PREDICTION_FLOOR = 0.3


@dataclass
class PlayedTake:
    """One take of ``play``: what was played, heard and predicted."""

    action: np.ndarray
    onsets: Onsets
    predicted: Onsets
    errors: np.ndarray
    extra: int
    missed: int
    timing_error_ms: float
    r_ext: float         # the configured reward (reward.kind)
    r_matched: float
    r_paper: float
    audio: np.ndarray = field(repr=False, default=None)
    sr: int = 44100
    t0: float = 0.0
    hits: list = field(repr=False, default_factory=list)  # the simulator's hits (simulated rig only)

    def to_dict(self, pattern: Pattern, cfg: Config) -> dict[str, Any]:
        params = action_to_params(self.action, cfg)
        return {
            "action": [float(x) for x in self.action],
            "params": {a: {"f": p.f, "A": p.A} for a, p in params.items()},
            "onsets": self.onsets.to_list(),
            "notes": [{"time": n.time, "velocity": n.velocity, "arm": n.arm,
                       "error_ms": None if np.isnan(e) else float(e * 1e3)}
                      for n, e in zip(pattern.notes, self.errors)],
            "timing_error_ms": None if np.isnan(self.timing_error_ms) else self.timing_error_ms,
            "extra": self.extra, "missed": self.missed,
            "r_ext": self.r_ext, "r_matched": self.r_matched, "r_paper": self.r_paper,
            "predicted": self.predicted.to_list(),
        }


def _agents(run: Run):
    from .agent import DDPG, Curiosity, load_state

    ckpt = run.path / "checkpoint.pt"
    state = load_state(ckpt, "zrob-run") if ckpt.exists() else None
    if (run.path / "policy.pt").exists():
        agent = DDPG.load(run.path / "policy.pt")
    elif state is not None:
        agent = DDPG.from_state_dict(state["agent"])
    else:
        raise RunError(f"{str(run.path)!r} has neither a policy nor a checkpoint")
    curiosity = Curiosity.from_state_dict(state["curiosity"]) if state is not None else None
    return agent, curiosity


def _fixed_action(action: str | Sequence[float] | None, run: Run, dim: int) -> np.ndarray | None:
    if action is None:
        return None
    if isinstance(action, str):
        if action == "best":
            best = run.best
            if not best:
                raise RunError(f"{str(run.path)!r} has no best action yet")
            return np.asarray(best["action"], float)
        try:
            action = [float(x) for x in action.split(",")]
        except ValueError:
            raise ConfigError(f"--action must be 'best' or {dim} comma-separated numbers, got {action!r}") from None
    a = np.asarray(action, float).reshape(-1)
    if a.shape != (dim,) or np.any(np.abs(a) > 1.0) or not np.all(np.isfinite(a)):
        raise ConfigError(f"--action needs {dim} values in [-1, 1], got {a.tolist()}")
    return a


def play(run: str | Path | Run, cfg: Config | None = None, midi: str | Path | None = None,
         repeat: int = 1, action: str | Sequence[float] | None = None) -> tuple[Pattern, list[PlayedTake]]:
    """Perform the run's learned behaviour ``repeat`` times; returns the pattern and the takes."""
    from .env import DrumEnv

    run = run if isinstance(run, Run) else Run.open(run)
    cfg = cfg or run.cfg
    if repeat < 1:
        raise ConfigError(f"--repeat must be at least 1, got {repeat}")
    pattern = load_midi(midi if midi is not None else run.midi, cfg)
    agent, curiosity = _agents(run)
    env = DrumEnv(cfg, pattern=pattern)
    if env.observation_space.shape[0] != agent.obs_dim or env.action_space.shape[0] != agent.act_dim:
        env.close()
        raise RunError(f"the run's agent has {agent.obs_dim} onset bins and {agent.act_dim} actions, "
                       f"the config {env.observation_space.shape[0]} and {env.action_space.shape[0]}: "
                       "pattern.window, audio.bin and the arms must match the run")
    fixed = _fixed_action(action, run, agent.act_dim)
    takes: list[PlayedTake] = []
    s = np.zeros(agent.obs_dim, np.float32)
    try:
        for _ in range(repeat):
            a = fixed if fixed is not None else agent.act(s, explore=False).astype(float)
            res = env.evaluate(a)
            pred = Onsets(np.zeros(0), np.zeros(0))
            if curiosity is not None:
                p = curiosity.predict(s, a.astype(np.float32))
                pred = vector_to_onsets(p, cfg, floor=PREDICTION_FLOOR * max(float(p.max()), 1e-9))
            takes.append(PlayedTake(
                np.asarray(a, float), res.onsets, pred, res.match.errors, len(res.match.extra),
                res.match.missed, res.match.timing_error_ms, res.r_ext,
                matched_reward(res.onsets, pattern, cfg.reward, res.match), paper_reward(res.onsets, pattern, cfg),
                res.take.audio, res.take.sr, res.take.t0, list(res.take.hits)))
            s = onset_vector(res.onsets, cfg)
    finally:
        env.close()
    return pattern, takes


def export_midi(path: str | Path, take: PlayedTake, duration: float, pitch: int = 38) -> Path:
    """The performed onsets of ``take`` as a MIDI file (loudest onset = velocity 127).

    A stroke that lands up to 0.1 s before the pattern starts is written at 0 (a MIDI
    file cannot start earlier); onsets after the pattern's end are left out.
    """
    o = take.onsets
    keep = (o.times >= -0.1) & (o.times < duration)
    times, strengths = np.maximum(o.times[keep], 0.0), o.strengths[keep]
    top = float(strengths.max()) if len(strengths) else 1.0
    notes = [(float(t), pitch, int(np.clip(round(127 * s / top), 1, 127))) for t, s in zip(times, strengths)]
    write_midi(path, notes, duration, note_length=0.02)
    return Path(path)
