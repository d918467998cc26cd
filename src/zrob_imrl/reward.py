"""Extrinsic reward: detected onsets against the MIDI pattern (``docs/reward.md``).

``paper``   Eq. 6 exactly: ``r = -sum_n (t_onset - t_nearest_note)^2`` in s^2, every
            detected onset against its nearest note.  A silent take scores 0, perfect.
``matched`` (default) one-to-one matching of onsets to notes within ``reward.window``:

    r = -(1/N) * [ sum_matched (dt / w)^2                 timing, 0..1 per note
                 + missed                                 1 per unplayed note
                 + sum_extra min((d / w)^2, 1)            an extra onset d s from its nearest note
                 + lambda * sum_matched (s_rel - v_rel)^2 ]  loudness vs velocity

    with N notes, w the window, s_rel an onset's strength over the strongest matched
    onset's and v_rel a note's velocity over the loudest note's.  0 is a perfect take,
    a silent take scores -1, so the reward is comparable across patterns.

Neither is ever NaN or infinite, for empty onsets, empty patterns or single notes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .audio.onsets import Onsets
from .config import Config, RewardConfig, load_config
from .score import Pattern


@dataclass(frozen=True)
class Match:
    """Onsets matched one-to-one to notes within a window."""

    pairs: tuple[tuple[int, int], ...]   # (note index, onset index)
    errors: np.ndarray                   # per note: onset - note (s), NaN where missed
    missed: int
    extra: tuple[int, ...]               # indices of onsets that matched no note

    @property
    def timing_error_ms(self) -> float:
        """Mean absolute timing error of the matched notes (ms), NaN if none matched."""
        e = self.errors[~np.isnan(self.errors)]
        return float(np.mean(np.abs(e)) * 1e3) if len(e) else float("nan")


def match_onsets(onsets: Onsets, pattern: Pattern, window: float) -> Match:
    """Optimal one-to-one matching minimising the total |dt|, pairs within ``window`` only."""
    return match_times(pattern.times, onsets.times, window)


def match_times(reference, detected, window: float) -> Match:
    """:func:`match_onsets` for plain arrays of times: reference (notes, true hits) and detected."""
    notes = np.asarray(reference, dtype=float)
    times = np.asarray(detected, dtype=float)
    errors = np.full(len(notes), np.nan)
    pairs: list[tuple[int, int]] = []
    if len(notes) and len(times):
        from scipy.optimize import linear_sum_assignment

        d = np.abs(notes[:, None] - times[None, :])
        big = 1e6
        cost = np.where(d <= window, d, big)
        rows, cols = linear_sum_assignment(cost)
        for r, c in zip(rows, cols):
            if cost[r, c] < big:
                pairs.append((int(r), int(c)))
                errors[r] = times[c] - notes[r]
    used = {c for _, c in pairs}
    extra = tuple(i for i in range(len(times)) if i not in used)
    return Match(tuple(sorted(pairs)), errors, len(notes) - len(pairs), extra)


def paper_reward(onsets: Onsets, pattern: Pattern, cfg: Config | None = None) -> float:
    """Eq. 6: minus the sum of squared distances (s^2) of each onset to its nearest note.

    Without notes, Eq. 6 is undefined; each onset then costs ``pattern.window^2``.
    """
    times = np.asarray(onsets.times, dtype=float)
    notes = np.array(pattern.times, dtype=float)
    if len(times) == 0:
        return 0.0
    if len(notes) == 0:
        w = (cfg or load_config()).pattern.window
        return -float(len(times) * w * w)
    d = np.min(np.abs(times[:, None] - notes[None, :]), axis=1)
    return -float(np.sum(d * d))


def matched_reward(onsets: Onsets, pattern: Pattern, rc: RewardConfig,
                   match: Match | None = None) -> float:
    """The default reward (see the module docstring); in [-(1 + extras/N + lambda), 0]."""
    m = match or match_onsets(onsets, pattern, rc.window)
    times = np.asarray(onsets.times, dtype=float)
    strengths = np.asarray(onsets.strengths, dtype=float)
    notes = np.array(pattern.times, dtype=float)
    w = rc.window
    cost = float(m.missed)
    if m.pairs:
        dt = np.array([m.errors[n] for n, _ in m.pairs])
        cost += float(np.sum((dt / w) ** 2))
        if rc.velocity_weight > 0:
            s = np.array([strengths[o] for _, o in m.pairs])
            v = np.array([pattern.notes[n].velocity for n, _ in m.pairs], dtype=float)
            s_rel = s / s.max() if s.max() > 0 else np.zeros_like(s)
            v_rel = v / max(n.velocity for n in pattern.notes)
            cost += rc.velocity_weight * float(np.sum((s_rel - v_rel) ** 2))
    if m.extra:
        if len(notes):
            d = np.min(np.abs(times[list(m.extra)][:, None] - notes[None, :]), axis=1)
            cost += float(np.sum(np.minimum((d / w) ** 2, 1.0)))
        else:
            cost += float(len(m.extra))
    return -cost / max(len(notes), 1)


def extrinsic_reward(onsets: Onsets, pattern: Pattern, cfg: Config | None = None,
                     match: Match | None = None) -> float:
    """The configured extrinsic reward (``reward.kind``: ``matched`` or ``paper``).

    ``match``: the onsets already matched to the notes within ``reward.window``, so that
    a caller that needs the match too does not compute it twice.
    """
    cfg = cfg or load_config()
    if cfg.reward.kind == "paper":
        return paper_reward(onsets, pattern, cfg)
    return matched_reward(onsets, pattern, cfg.reward, match)
