"""How a finished run turned out: its learning curve and how its final policy plays.

``evaluate(run, takes)`` reads the episodic reward from ``metrics.jsonl`` and plays the
final policy ``takes`` times on the run's own rig, then measures the played onsets
against the MIDI notes:

- episodic reward (sum of r over an episode) over the first and the last 10 episodes,
  and the same for r_ext;
- precision, recall and F1 of the onsets against the notes at +-20 ms (one-to-one);
- extra strokes per take, and the share of notes followed by a double or triple stroke
  (see :func:`multi_strokes`).

The sweep report (``zrob sweep``) and ``benchmarks/reproduce_paper.py`` use it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .train import Run, RunError

#: onsets within this distance of a note match it (one-to-one)
MATCH_WINDOW = 0.020
#: episodes averaged at the start and at the end of the learning curve
CURVE_EPISODES = 10


def multi_strokes(onsets: np.ndarray, pairs: list[tuple[int, int]], notes: np.ndarray) -> int:
    """How many played notes are followed by a double or triple stroke: an extra onset (one
    matched to no note) 25-120 ms after the note's onset and 10 ms or more before the
    next note.  ``pairs``: (note, onset) index pairs of the one-to-one match.  Only extra
    onsets count: with notes 125 ms apart, the next note's own stroke played 10-20 ms
    early would otherwise count as a rebound."""
    matched = {o for _, o in pairs}
    extra = np.array([t for i, t in enumerate(onsets) if i not in matched])
    count = 0
    for n, o in pairs:
        t, nxt = onsets[o], notes[n + 1] if n + 1 < len(notes) else np.inf
        count += int(np.any((extra > t + 0.025) & (extra < min(t + 0.120, nxt - 0.010))))
    return count


def episodic(run: Run, key: str = "r") -> np.ndarray:
    """Per complete episode, the sum of ``key`` over its steps (metrics read in order)."""
    m = run.metrics()
    T = int(run.info["steps"])
    n = len(m) // T
    return np.array([x[key] or 0.0 for x in m[: n * T]], float).reshape(n, T).sum(axis=1)


def evaluate(run: str | Path | Run, takes: int) -> dict:
    """The learning curve's ends and ``takes`` plays of the final policy, as plain numbers."""
    from .play import play
    from .reward import match_onsets

    run = run if isinstance(run, Run) else Run.open(run)
    if not (run.path / "policy.pt").exists():
        raise RunError(f"{str(run.path)!r} has no final policy yet (the run is not finished)")
    cfg = run.cfg
    pattern, played = play(run, cfg, repeat=takes)
    r, r_ext = episodic(run, "r"), episodic(run, "r_ext")
    k = CURVE_EPISODES
    notes = np.array(pattern.times)
    prec, rec, extra, multi = [], [], [], []
    for t in played:
        match = match_onsets(t.onsets, pattern, MATCH_WINDOW)
        hits = len(match.pairs)
        prec.append(hits / max(len(t.onsets), 1))
        rec.append(hits / len(notes))
        extra.append(len(t.onsets) - hits)
        multi.append(multi_strokes(t.onsets.times, match.pairs, notes) / len(notes))
    p, q = float(np.mean(prec)), float(np.mean(rec))
    return {"path": str(run.path), "midi": run.info["midi"], "intrinsic": run.info["intrinsic"],
            "seed": run.info.get("seed"), "takes": takes,
            "r_first": float(r[:k].mean()), "r_last": float(r[-k:].mean()),
            "r_ext_first": float(r_ext[:k].mean()), "r_ext_last": float(r_ext[-k:].mean()),
            "precision": p, "recall": q, "f1": 0.0 if p + q == 0 else 2 * p * q / (p + q),
            "extra": float(np.mean(extra)), "multi": float(np.mean(multi)),
            "params": played[0].to_dict(pattern, cfg)["params"]}
